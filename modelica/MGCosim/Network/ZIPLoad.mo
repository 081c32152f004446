within MGCosim.Network;
model ZIPLoad "ZIP load P = P_L (Z V^2 + I V + P), same for Q, that turns to the constant impedance drawing its power at V_lo below V_lo"
  extends MGCosim.Interfaces.PartialOnePin;
  import MGCosim.Types;
  parameter Types.PerUnit P_L "nominal active power at 1 pu voltage (pu on S_base)";
  parameter Types.PerUnit Q_L "nominal reactive power at 1 pu voltage (pu on S_base)";
  parameter Types.PerUnit Z = 1.4 "constant-impedance share of the ZIP model";
  parameter Types.PerUnit I = -2.0 "constant-current share of the ZIP model";
  parameter Types.PerUnit Pc = 1.6 "constant-power share of the ZIP model (the paper's P)";
  parameter Types.PerUnit V_lo = 0.7 "low-voltage threshold (pu): below it the load is the constant impedance that draws its power at V_lo";
protected
  Types.PerUnit Vc "voltage magnitude used by the ZIP characteristic: max(V, V_lo)";
  Types.PerUnit G "equivalent conductance P(Vc)/Vc^2";
  Types.PerUnit Bl "equivalent susceptance Q(Vc)/Vc^2";
equation
  Vc = sqrt(max(p.vr ^ 2 + p.vi ^ 2, V_lo ^ 2));
  G = P_L * (Z + I / Vc + Pc / Vc ^ 2);
  Bl = Q_L * (Z + I / Vc + Pc / Vc ^ 2);
  // I = conj(S / V) = (G - jB) V
  p.ir = G * p.vr + Bl * p.vi;
  p.ii = G * p.vi - Bl * p.vr;
  annotation (Documentation(info = "<html><p>At and above V_lo the load draws
S = (P_L + jQ_L)(Z V^2 + I V + Pc) (paper: Z = 1.4, I = -2.0, P = 1.6); below V_lo it is
the admittance S(V_lo)/V_lo^2, so a node cut off from every source settles at V = 0 with
no load, and the solve never meets the singular constant-power branch.</p></html>"));
end ZIPLoad;
