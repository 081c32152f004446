within MGCosim;
package Generators "Distributed generators: the SynchronousGenerator and InverterGenerator FMUs"
end Generators;
