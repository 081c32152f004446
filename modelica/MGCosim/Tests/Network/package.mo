within MGCosim.Tests;
package Network "Harnesses of MGCosim.Network"
end Network;
