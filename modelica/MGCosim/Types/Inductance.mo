within MGCosim.Types;
type Inductance = Real(final quantity = "Inductance", final unit = "H") "Inductance in henries";
