within MGCosim.Network;
model PiLine "Positive-sequence pi line: series R + jX, half the shunt charging B at each end (pu on S_base, V_base)"
  extends MGCosim.Interfaces.PartialTwoPin;
  import MGCosim.Types;
  parameter Types.PerUnit R "series resistance (pu on S_base, V_base)";
  parameter Types.PerUnit X "series reactance (pu on S_base, V_base)";
  parameter Types.PerUnit B = 0.0 "total shunt charging susceptance (pu on S_base, V_base)";
protected
  final parameter Types.PerUnit g = R / (R ^ 2 + X ^ 2) "series conductance";
  final parameter Types.PerUnit b = -X / (R ^ 2 + X ^ 2) "series susceptance";
  Types.PerUnit is_re "series current from p to n, real part";
  Types.PerUnit is_im "series current from p to n, imaginary part";
equation
  is_re = g * (p.vr - n.vr) - b * (p.vi - n.vi);
  is_im = g * (p.vi - n.vi) + b * (p.vr - n.vr);
  p.ir = is_re - B / 2 * p.vi;
  p.ii = is_im + B / 2 * p.vr;
  n.ir = -is_re - B / 2 * n.vi;
  n.ii = -is_im + B / 2 * n.vr;
end PiLine;
