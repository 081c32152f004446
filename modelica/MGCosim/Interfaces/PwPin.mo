within MGCosim.Interfaces;
connector PwPin "Positive-sequence phasor pin (OpenIPSL style): voltage and current into the component, system per unit"
  MGCosim.Types.PerUnit vr "voltage, real part (pu)";
  MGCosim.Types.PerUnit vi "voltage, imaginary part (pu)";
  flow MGCosim.Types.PerUnit ir "current into the component, real part (pu on S_base)";
  flow MGCosim.Types.PerUnit ii "current into the component, imaginary part (pu on S_base)";
end PwPin;
