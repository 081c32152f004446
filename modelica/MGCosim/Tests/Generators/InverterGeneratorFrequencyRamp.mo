within MGCosim.Tests.Generators;
model InverterGeneratorFrequencyRamp "InverterGenerator on a terminal voltage whose frequency ramps: PLL, frequency filter, droop and IRE"
  import MGCosim.Types;
  parameter Types.Time t_start = 0.5 "start of the frequency ramp";
  parameter Types.Time t_end = 1.5 "end of the frequency ramp (the frequency is held after it)";
  parameter Types.Rate a = -0.01 "frequency ramp rate (pu of f0 per second)";
  MGCosim.Generators.InverterGenerator ig "unit under test at its default operating point";
  Types.PerUnit f_V "frequency of the terminal voltage (pu)";
  Types.Angle phi "angle of the terminal voltage against the nominal frame";
protected
  Types.Time tau = min(max(time - t_start, 0.0), t_end - t_start) "time into the ramp";
equation
  f_V = 1.0 + a * tau;
  phi = ig.theta0 + ig.w_b * a * (tau ^ 2 / 2 + tau * max(time - t_end, 0.0));
  ig.V_re = ig.V0 * cos(phi);
  ig.V_im = ig.V0 * sin(phi);
  ig.dFR = 0.0;
end InverterGeneratorFrequencyRamp;
