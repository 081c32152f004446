within MGCosim.Network;
model SmallNetwork "Four-bus test network: SG Norton source at bus 1, IG current source and load at bus 2, load at bus 3, a switch from bus 3 to the load at bus 4"
  import MGCosim.Types;
  // ---- DG Norton admittances (SG: the SynchronousGenerator defaults; IG: ideal current source)
  parameter Types.PerUnit G_N[2] = {0.35958904109589046, 0.0} "Norton conductance of DG 1 (SG) and DG 2 (IG) (pu on S_base)";
  parameter Types.PerUnit B_N[2] = {-1.0787671232876712, 0.0} "Norton susceptance of DG 1 (SG) and DG 2 (IG) (pu on S_base)";
  // ---- lines (positive sequence, pu on S_base = 2.92 MVA, V_base = 4.8 kV)
  parameter Types.PerUnit R_12 = 0.03 "series resistance of line 1-2";
  parameter Types.PerUnit X_12 = 0.02 "series reactance of line 1-2";
  parameter Types.PerUnit B_12 = 0.0005 "shunt charging of line 1-2";
  parameter Types.PerUnit R_23 = 0.02 "series resistance of line 2-3";
  parameter Types.PerUnit X_23 = 0.015 "series reactance of line 2-3";
  parameter Types.PerUnit B_23 = 0.0004 "shunt charging of line 2-3";
  // ---- ZIP loads (paper: Z = 1.4, I = -2.0, P = 1.6)
  parameter Types.PerUnit P_L[3] = {0.08, 0.06, 0.1} "nominal active power of the loads at buses 2, 3, 4 (pu on S_base)";
  parameter Types.PerUnit Q_L[3] = {0.025, 0.02, 0.03} "nominal reactive power of the loads at buses 2, 3, 4 (pu on S_base)";
  parameter Types.PerUnit Z = 1.4 "constant-impedance share of the ZIP loads";
  parameter Types.PerUnit I = -2.0 "constant-current share of the ZIP loads";
  parameter Types.PerUnit Pc = 1.6 "constant-power share of the ZIP loads (the paper's P)";
  parameter Types.PerUnit V_lo = 0.7 "low-voltage threshold of the loads (pu)";
  // ---- interface (as the Network FMU's)
  input Types.PerUnit I_re[2] "Norton current of each DG, real part (pu on S_base, into the network)";
  input Types.PerUnit I_im[2] "Norton current of each DG, imaginary part (pu on S_base, into the network)";
  input Boolean sw "state of the switch 3-4 (true = closed)";
  output Types.PerUnit V_re[2] "terminal voltage of each DG, real part (pu, network frame)";
  output Types.PerUnit V_im[2] "terminal voltage of each DG, imaginary part (pu, network frame)";
  output Types.PerUnit Vmag[4] "voltage magnitude at each bus (pu; 0 when de-energized)";
  output Types.PerUnit P_load "total active power drawn by the loads (pu on S_base)";
  output Types.PerUnit Q_load "total reactive power drawn by the loads (pu on S_base)";
  output Types.PerUnit P_loss "active power loss in the lines (pu on S_base)";
  MGCosim.Network.NortonSource dg1(G_N = G_N[1], B_N = B_N[1]) "DG 1 at bus 1";
  MGCosim.Network.NortonSource dg2(G_N = G_N[2], B_N = B_N[2]) "DG 2 at bus 2";
  MGCosim.Network.PiLine line12(R = R_12, X = X_12, B = B_12) "line from bus 1 to bus 2";
  MGCosim.Network.PiLine line23(R = R_23, X = X_23, B = B_23) "line from bus 2 to bus 3";
  MGCosim.Network.Switch sw34 "switch from bus 3 to bus 4";
  MGCosim.Network.ZIPLoad load2(P_L = P_L[1], Q_L = Q_L[1], Z = Z, I = I, Pc = Pc, V_lo = V_lo) "load at bus 2";
  MGCosim.Network.ZIPLoad load3(P_L = P_L[2], Q_L = Q_L[2], Z = Z, I = I, Pc = Pc, V_lo = V_lo) "load at bus 3";
  MGCosim.Network.ZIPLoad load4(P_L = P_L[3], Q_L = Q_L[3], Z = Z, I = I, Pc = Pc, V_lo = V_lo) "load at bus 4";
equation
  connect(dg1.p, line12.p);
  connect(line12.n, line23.p);
  connect(line12.n, dg2.p);
  connect(line12.n, load2.p);
  connect(line23.n, load3.p);
  connect(line23.n, sw34.p);
  connect(sw34.n, load4.p);
  dg1.I_re = I_re[1];
  dg1.I_im = I_im[1];
  dg2.I_re = I_re[2];
  dg2.I_im = I_im[2];
  sw34.closed = sw;
  V_re = {dg1.p.vr, dg2.p.vr};
  V_im = {dg1.p.vi, dg2.p.vi};
  Vmag = {dg1.V, dg2.V, load3.V, load4.V};
  P_load = load2.P + load3.P + load4.P;
  Q_load = load2.Q + load3.Q + load4.Q;
  P_loss = line12.p.vr * line12.p.ir + line12.p.vi * line12.p.ii + line12.n.vr * line12.n.ir + line12.n.vi * line12.n.ii
         + line23.p.vr * line23.p.ir + line23.p.vi * line23.p.ii + line23.n.vr * line23.n.ir + line23.n.vi * line23.n.ii;
  annotation (Documentation(info = "<html><p>Same modelling as the Network FMU
(fmus/Network/README.md): positive-sequence pi lines, ZIP loads with the constant-impedance
fallback below V_lo, DG Norton current injections with their Norton admittances. Bus 4 has
no path to a source while the switch is open, so its voltage is 0 and its load draws
nothing; closing the switch picks its load up at once.</p></html>"));
end SmallNetwork;
