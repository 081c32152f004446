within MGCosim.Controls;
model SecondaryFrequencyControl "Central SFC of (22)-(23): PI (P_f, I_f) with low-pass T_L, shared by alpha_g, beta_i and gamma_i (T_H path), sampled and held every T_s"
  import MGCosim.Types;
  parameter Integer G = 4 "number of synchronous generators";
  parameter Integer I = 4 "number of inverter-interfaced generators";
  parameter Types.PerUnit P_f = 1.0 "SFC proportional gain P_f of (22)-(23) (pu power per pu frequency)";
  parameter Types.Rate I_f = 2.0 "SFC integral gain I_f of (22)-(23) (pu power per pu frequency and second)";
  parameter Types.Time T_L = 0.58 "SFC low-pass time constant T_L of (22)-(23)";
  parameter Types.Time T_H = 0.01 "time constant T_H of the IG high-frequency share s T_L gamma_i / (s T_H + 1) of (23)";
  parameter Types.Time T_s = 0.5 "sampling period of the SFC outputs (sample and hold at k T_s)";
  parameter Boolean sampled = true "true: the SFC outputs are sampled and held every T_s; false: continuous";
  parameter Types.PerUnit alpha[G] = fill(0.15, G) "SFC participation factor alpha_g of SG g; sum(alpha) + sum(beta) = 1";
  parameter Types.PerUnit beta[I] = fill(0.10, I) "SFC participation factor beta_i of IG i (low frequencies); sum(alpha) + sum(beta) = 1";
  parameter Types.PerUnit gamma[I] = {0.30, 0.30, 0.20, 0.20} "SFC participation factor gamma_i of IG i (high frequencies, T_H path); sum(gamma) = 1";
  input Types.PerUnit df "centre-of-inertia frequency deviation (pu of f0)";
  output Types.PerUnit sfc_sg[G] "SFC share of SG g: -alpha_g SFC(df), sampled and held when sampled = true (pu on S_base)";
  output Types.PerUnit sfc_ig[I] "SFC share of IG i: -(beta_i + s T_L gamma_i / (s T_H + 1)) SFC(df), sampled and held when sampled = true (pu on S_base)";
  Real x_I(unit = "s", start = 0.0, fixed = true) "SFC integrator: time integral of df (pu s)";
  Types.PerUnit z(start = 0.0, fixed = true) "SFC(df) = (s P_f + I_f) / (s (s T_L + 1)) df, output of the T_L low-pass";
  Types.PerUnit h(start = 0.0, fixed = true) "s T_L z / (s T_H + 1): the T_H-filtered high-frequency SFC share";
  discrete Types.PerUnit z_held(start = 0.0, fixed = true) "SFC(df) sampled at the last sample time";
  discrete Types.PerUnit h_held(start = 0.0, fixed = true) "high-frequency SFC share sampled at the last sample time";
protected
  Types.PerUnit w_PI "(s P_f + I_f)/s df";
  Types.PerUnit z_s "SFC output used: held or continuous";
  Types.PerUnit h_s "high-frequency share used: held or continuous";
equation
  assert(abs(sum(alpha) + sum(beta) - 1.0) <= 1e-9, "SecondaryFrequencyControl: sum(alpha) + sum(beta) must be 1");
  assert(abs(sum(gamma) - 1.0) <= 1e-9, "SecondaryFrequencyControl: sum(gamma) must be 1");
  w_PI = P_f * df + I_f * x_I;
  der(x_I) = df;
  T_L * der(z) = w_PI - z;
  T_H * der(h) = (w_PI - z) - h;
  when sample(T_s, T_s) then
    z_held = z;
    h_held = h;
  end when;
  z_s = if sampled then z_held else z;
  h_s = if sampled then h_held else h;
  for g in 1:G loop
    sfc_sg[g] = -alpha[g] * z_s;
  end for;
  for i in 1:I loop
    sfc_ig[i] = -(beta[i] * z_s + gamma[i] * h_s);
  end for;
  annotation (Documentation(info = "<html><p>Twin of the SFC part of fmus/Supervisor:
SFC(df) = (s P_f + I_f)/(s (s T_L + 1)) df realized by x_I (integral of df) and z (the T_L
low-pass); h = s T_L z/(s T_H + 1). The shares -alpha_g z and -(beta_i z + gamma_i h) are
the feedback parts of (22)-(23) that the Supervisor adds to the FFC outputs in (21). The
first sample is taken at the start (the held values start at zero, the states' initial
values) and then every T_s.</p></html>"));
end SecondaryFrequencyControl;
