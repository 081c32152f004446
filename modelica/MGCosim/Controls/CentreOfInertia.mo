within MGCosim.Controls;
model CentreOfInertia "Centre-of-inertia frequency (13) of the synchronous generators"
  import MGCosim.Types;
  parameter Integer G = 4 "number of synchronous generators";
  parameter Types.Time M[G] = fill(2.0, G) "inertia constant M_g = 2H of SG g on its own rating S_rated[g]; the COI weight is M_g S_rated_g";
  parameter Types.ApparentPower S_rated[G] = fill(0.42, G) "rating of SG g (base of M[g])";
  input Types.PerUnit omega[G] "rotor speed of SG g (pu of f0)";
  output Types.PerUnit f_coi "centre-of-inertia frequency (13) (pu of f0)";
  output Types.PerUnit df "centre-of-inertia frequency deviation f_coi - 1 (pu of f0)";
equation
  df = sum(M[g] * S_rated[g] * (omega[g] - 1.0) for g in 1:G) / sum(M[g] * S_rated[g] for g in 1:G);
  f_coi = 1.0 + df;
end CentreOfInertia;
