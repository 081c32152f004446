within MGCosim.Types;
type Frequency = Real(final quantity = "Frequency", final unit = "Hz") "Frequency in hertz";
