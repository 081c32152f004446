within MGCosim.Types;
type PerUnit = Real(final quantity = "PerUnit", final unit = "1") "Per-unit or dimensionless quantity";
