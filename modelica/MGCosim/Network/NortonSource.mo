within MGCosim.Network;
model NortonSource "DG seen by the network: Norton current I_N (input) in parallel with the Norton admittance G_N + jB_N"
  extends MGCosim.Interfaces.PartialOnePin;
  import MGCosim.Types;
  parameter Types.PerUnit G_N = 0.0 "Norton conductance of the DG (pu on S_base)";
  parameter Types.PerUnit B_N = 0.0 "Norton susceptance of the DG (pu on S_base)";
  input Types.PerUnit I_re "Norton current, real part (pu on S_base, into the network)";
  input Types.PerUnit I_im "Norton current, imaginary part (pu on S_base, into the network)";
equation
  // current into the network I_N - Y_N V = -(current into this component)
  p.ir = -(I_re - (G_N * p.vr - B_N * p.vi));
  p.ii = -(I_im - (G_N * p.vi + B_N * p.vr));
end NortonSource;
