within MGCosim.Types;
type Angle = Real(final quantity = "Angle", final unit = "rad") "Angle in radians";
