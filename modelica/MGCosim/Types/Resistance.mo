within MGCosim.Types;
type Resistance = Real(final quantity = "Resistance", final unit = "Ohm") "Resistance in ohms";
