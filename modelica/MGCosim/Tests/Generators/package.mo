within MGCosim.Tests;
package Generators "Harnesses of MGCosim.Generators"
end Generators;
