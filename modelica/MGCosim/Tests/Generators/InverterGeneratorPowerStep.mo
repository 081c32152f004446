within MGCosim.Tests.Generators;
model InverterGeneratorPowerStep "InverterGenerator on a fixed terminal voltage: step of the power reference dFR"
  import MGCosim.Types;
  parameter Types.Time t_step = 0.5 "time of the dFR step";
  parameter Types.PerUnit dFR_step = 0.01 "height of the dFR step (pu on S_base)";
  MGCosim.Generators.InverterGenerator ig "unit under test at its default operating point";
equation
  ig.V_re = ig.V0 * cos(ig.theta0);
  ig.V_im = ig.V0 * sin(ig.theta0);
  ig.dFR = if time >= t_step then dFR_step else 0.0;
end InverterGeneratorPowerStep;
