within MGCosim.Tests.Controls;
model FeedforwardFilterStep "FFC filters S_g(s) (28) and H_i(s) (29) answering an NR-initiating step"
  import MGCosim.Types;
  parameter Types.Time t_nr = 0.5 "time of the NR-initiating step 0 -> 1";
  // S_g(s) = alpha_g p(s) / ((s T_L + 1) t_g(s)) with p(s) = 0.2/(0.2 s + 1), alpha_g = 0.15 and
  // the Table II t_g(s) of (19), T_L = 0.58 s (coefficients in ascending powers of s)
  MGCosim.Controls.FeedforwardFilter ffc_S(
    nc = 4,
    b = {0.03, 0.00813, 0.0007512, 2.7888e-05, 3.5712e-07},
    a = {0.927, 0.23287, 0.0187758, 0.00025636}) "FFC of SG 1";
  // H_i(s) = (beta_i + s T_L gamma_i/(s T_H + 1)) p(s) / ((s T_L + 1) v_i(s)) with beta_i = 0.10,
  // gamma_i = 0.30, T_H = 0.01 s, v_i(s) = 1/(s T_E + 1), T_E = 0.03 s
  MGCosim.Controls.FeedforwardFilter ffc_H(
    nc = 3,
    b = {0.02, 0.0356, 0.00105, 0.0},
    a = {0.79, 0.1238, 0.00116}) "FFC of IG 1";
equation
  ffc_S.nr = if time >= t_nr then 1.0 else 0.0;
  ffc_H.nr = if time >= t_nr then 1.0 else 0.0;
end FeedforwardFilterStep;
