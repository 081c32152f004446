within;
package MGCosim "Feedforward frequency control of a self-healing microgrid: Modelica twins of the project's FMUs"
  annotation (
    version = "0.1.0",
    Documentation(info = "<html><p>Modelica twins of the C FMUs of mgcosim (fmus/): the same
equations, parameter names and defaults, and per-unit conventions. No Modelica Standard
Library is needed. Interface quantities are in system per unit (S_base = 2.92 MVA,
V_base = 4.8 kV); phasors rotate at the nominal frequency f0. Source: Y.-J. Kim,
Feedforward Control of DGs for a Self-healing Microgrid (Table II, equations (13), (19)-(23),
(27)-(29)).</p></html>"));
end MGCosim;
