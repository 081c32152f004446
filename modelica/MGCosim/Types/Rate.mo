within MGCosim.Types;
type Rate = Real(final quantity = "Rate", final unit = "1/s") "Rate or integral gain per second";
