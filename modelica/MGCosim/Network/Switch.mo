within MGCosim.Network;
model Switch "Ideal switch (sectionalizing or tie switch) between two pins, closed while the input closed is true"
  extends MGCosim.Interfaces.PartialTwoPin;
  import MGCosim.Types;
  input Boolean closed "switch state (true = closed)";
protected
  Types.PerUnit s_re "curve parameter, real part: voltage across when open, current through when closed";
  Types.PerUnit s_im "curve parameter, imaginary part";
equation
  p.ir + n.ir = 0.0;
  p.ii + n.ii = 0.0;
  p.vr - n.vr = if closed then 0.0 else s_re;
  p.vi - n.vi = if closed then 0.0 else s_im;
  p.ir = if closed then s_re else 0.0;
  p.ii = if closed then s_im else 0.0;
  annotation (Documentation(info = "<html><p>Ideal switch written in the parametric form of the
Modelica Standard Library's IdealSwitch with zero on-resistance and zero off-conductance: the
equation count does not depend on the state, so a switch operation is an event, not a
structural change.</p></html>"));
end Switch;
