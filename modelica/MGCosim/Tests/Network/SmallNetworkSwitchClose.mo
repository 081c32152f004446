within MGCosim.Tests.Network;
model SmallNetworkSwitchClose "SmallNetwork with fixed DG currents: the switch 3-4 closes and bus 4 is energized"
  import MGCosim.Types;
  parameter Types.Time t_close = 0.5 "time at which the switch closes";
  parameter Types.PerUnit E_mag = 1.08 "magnitude of the SG internal voltage E = I_N / Y_N (pu)";
  parameter Types.Angle E_ang = 0.15 "angle of the SG internal voltage (rad)";
  parameter Types.PerUnit I2_mag = 0.06 "magnitude of the IG current (pu on S_base)";
  parameter Types.Angle I2_ang = -0.1 "angle of the IG current (rad)";
  MGCosim.Network.SmallNetwork net "network under test";
equation
  net.I_re[1] = net.G_N[1] * E_mag * cos(E_ang) - net.B_N[1] * E_mag * sin(E_ang);
  net.I_im[1] = net.G_N[1] * E_mag * sin(E_ang) + net.B_N[1] * E_mag * cos(E_ang);
  net.I_re[2] = I2_mag * cos(I2_ang);
  net.I_im[2] = I2_mag * sin(I2_ang);
  net.sw = time >= t_close;
end SmallNetworkSwitchClose;
