within MGCosim.Interfaces;
partial model PartialOnePin "Shunt network element at one pin"
  MGCosim.Interfaces.PwPin p "pin";
  MGCosim.Types.PerUnit V = sqrt(p.vr ^ 2 + p.vi ^ 2) "voltage magnitude at the pin (pu)";
  MGCosim.Types.PerUnit P = p.vr * p.ir + p.vi * p.ii "active power drawn from the pin (pu on S_base)";
  MGCosim.Types.PerUnit Q = p.vi * p.ir - p.vr * p.ii "reactive power drawn from the pin (pu on S_base)";
end PartialOnePin;
