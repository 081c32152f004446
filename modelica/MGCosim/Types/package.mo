within MGCosim;
package Types "Physical types with units (the library does not use the Modelica Standard Library)"
end Types;
