within MGCosim;
package Network "Positive-sequence network elements and a small test network with one switch"
end Network;
