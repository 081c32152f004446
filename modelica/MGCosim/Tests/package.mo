within MGCosim;
package Tests "Test harnesses: every source is a function of time (no external inputs)"
end Tests;
