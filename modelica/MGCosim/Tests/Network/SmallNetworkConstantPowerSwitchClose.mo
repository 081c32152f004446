within MGCosim.Tests.Network;
model SmallNetworkConstantPowerSwitchClose "SmallNetworkSwitchClose with constant-power loads (Z = 0, I = 0, P = 1), the case a standard power flow solves without an outer loop on the loads"
  extends MGCosim.Tests.Network.SmallNetworkSwitchClose(net(Z = 0.0, I = 0.0, Pc = 1.0));
end SmallNetworkConstantPowerSwitchClose;
