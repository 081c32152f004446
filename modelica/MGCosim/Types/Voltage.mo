within MGCosim.Types;
type Voltage = Real(final quantity = "Voltage", final unit = "kV") "Voltage in kilovolts";
