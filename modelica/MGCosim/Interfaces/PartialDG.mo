within MGCosim.Interfaces;
partial model PartialDG "Distributed generator as the FMUs see it: terminal voltage and dFR in, Norton current out"
  import MGCosim.Types;
  constant Real pi = 3.14159265358979323846 "pi";
  parameter Types.ApparentPower S_rated "rating of the unit (base of its own parameters)";
  parameter Types.ApparentPower S_base = 2.92 "system power base of the interface variables";
  parameter Types.Frequency f0 = 60.0 "nominal frequency (rotating frame of the phasors)";
  parameter Types.PerUnit P0 "initial active power at the terminal (pu on S_base)";
  parameter Types.PerUnit Q0 "initial reactive power at the terminal (pu on S_base)";
  parameter Types.PerUnit V0 = 1.0 "initial terminal voltage magnitude (pu)";
  parameter Types.Angle theta0 = 0.0 "initial terminal voltage angle in the network frame";
  final parameter Types.PerUnit k = S_rated / S_base "rating conversion S_rated / S_base";
  final parameter Types.Rate w_b = 2 * pi * f0 "nominal angular frequency";
  input Types.PerUnit V_re(start = 1.0) "terminal voltage, real part (pu, network frame)";
  input Types.PerUnit V_im(start = 0.0) "terminal voltage, imaginary part (pu, network frame)";
  input Types.PerUnit dFR(start = 0.0) "frequency-regulation reference from the Supervisor (SFC share + FFC, pu on S_base)";
  output Types.PerUnit I_re "Norton current injection, real part (pu on S_base); from states only";
  output Types.PerUnit I_im "Norton current injection, imaginary part (pu on S_base); from states only";
  annotation (Documentation(info = "<html><p>Common interface of the SynchronousGenerator and
InverterGenerator FMUs (fmus/README.md): inputs V_re, V_im, dFR; outputs the Norton
current I_re, I_im computed from states only. The Norton admittance G_N + jB_N of each unit is
a parameter the network folds into its admittance matrix.</p></html>"));
end PartialDG;
