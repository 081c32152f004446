within MGCosim.Tests.Generators;
model SynchronousGeneratorPowerStep "SynchronousGenerator on a fixed terminal voltage: step of the power reference dFR"
  import MGCosim.Types;
  parameter Types.Time t_step = 0.5 "time of the dFR step";
  parameter Types.PerUnit dFR_step = 0.005 "height of the dFR step (pu on S_base)";
  MGCosim.Generators.SynchronousGenerator sg "unit under test at its default operating point";
equation
  sg.V_re = sg.V0 * cos(sg.theta0);
  sg.V_im = sg.V0 * sin(sg.theta0);
  sg.dFR = if time >= t_step then dFR_step else 0.0;
end SynchronousGeneratorPowerStep;
