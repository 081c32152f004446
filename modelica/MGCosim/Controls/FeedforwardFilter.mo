within MGCosim.Controls;
model FeedforwardFilter "FFC S_g(s) (28) or H_i(s) (29) as a state-space filter driven by an NR-initiating signal"
  import MGCosim.Types;
  parameter Integer nc = 1 "filter order (degree of the denominator)";
  parameter Types.PerUnit b[nc + 1] = cat(1, {1.0}, zeros(nc)) "numerator coefficients of s^0 .. s^nc (ascending powers)";
  parameter Types.PerUnit a[nc] = ones(nc) "denominator coefficients of s^1 .. s^nc (the s^0 coefficient is 1); a[nc] must be nonzero";
  input Types.PerUnit nr "NR-initiating signal (0 -> 1 at the switch operation)";
  output Types.PerUnit y "FFC output dT_g or dV_i (pu on S_base)";
  Types.PerUnit x[nc](each start = 0.0, each fixed = true) "controllable-canonical states";
protected
  final parameter Types.PerUnit d = b[nc + 1] / a[nc] "feedthrough of the normalized filter";
  final parameter Types.PerUnit an[nc] = cat(1, {1.0 / a[nc]}, {a[c] / a[nc] for c in 1:nc - 1}) "monic denominator coefficients of s^0 .. s^(nc-1)";
  final parameter Types.PerUnit cc[nc] = {b[c] / a[nc] - d * an[c] for c in 1:nc} "output coefficients of the canonical form";
equation
  assert(a[nc] > 0.0, "FeedforwardFilter: the leading denominator coefficient a[nc] must be positive");
  for c in 1:nc - 1 loop
    der(x[c]) = x[c + 1];
  end for;
  der(x[nc]) = nr - sum(an[c] * x[c] for c in 1:nc);
  y = d * nr + sum(cc[c] * x[c] for c in 1:nc);
  annotation (Documentation(info = "<html><p>Twin of one FFC filter of fmus/Supervisor:
N(s)/D(s) with N(s) = sum b[c+1] s^c, D(s) = 1 + sum a[c] s^c, realized in the same
controllable canonical form with monic denominator (the FMU's realization), states zero at
the start. By (27), its step response is dT_g(s) = S_g(s)/s or dV_i(s) = H_i(s)/s.</p></html>"));
end FeedforwardFilter;
