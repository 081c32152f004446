within MGCosim.Interfaces;
partial model PartialTwoPin "Series network element between two pins"
  MGCosim.Interfaces.PwPin p "pin a (from side)";
  MGCosim.Interfaces.PwPin n "pin b (to side)";
end PartialTwoPin;
