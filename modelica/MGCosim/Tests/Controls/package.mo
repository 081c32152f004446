within MGCosim.Tests;
package Controls "Harnesses of MGCosim.Controls"
end Controls;
