within MGCosim.Types;
type ApparentPower = Real(final quantity = "ApparentPower", final unit = "MVA") "Apparent power in megavolt-amperes";
