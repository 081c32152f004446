within MGCosim.Tests.Controls;
model SecondaryFrequencyControlRamp "Centre-of-inertia frequency and sampled SFC answering rotor-speed ramps of four SGs"
  import MGCosim.Types;
  parameter Types.Time t_start = 0.25 "start of the speed ramps";
  parameter Types.Time t_end = 1.25 "end of the speed ramps (speeds held after it)";
  parameter Types.Rate a[4] = {-0.01, -0.008, -0.012, -0.006} "speed ramp rate of SG g (pu per second)";
  MGCosim.Controls.CentreOfInertia coi(M = {2.0, 2.0, 2.5, 1.5}) "centre of inertia of four SGs";
  MGCosim.Controls.SecondaryFrequencyControl sfc "sampled SFC (Table II)";
protected
  Types.Time tau = min(max(time - t_start, 0.0), t_end - t_start) "time into the ramp";
equation
  for g in 1:4 loop
    coi.omega[g] = 1.0 + a[g] * tau;
  end for;
  sfc.df = coi.df;
end SecondaryFrequencyControlRamp;
