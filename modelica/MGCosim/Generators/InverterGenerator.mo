within MGCosim.Generators;
model InverterGenerator "Grid-following inverter-interfaced generator: SRF-PLL with frequency filter T_f, outer PQ control (P_i, I_i) around a current loop with P_IG/P_ref = 1/(sT_E+1) of (20), filter R_f, L_f with bridge-voltage limit from V_DC, current limit, PFC droop 1/n and IRE sK/(sT_f+1); Norton current output"
  extends MGCosim.Interfaces.PartialDG(
    S_rated = 0.31,
    P0 = 0.0636986301369863,
    Q0 = 0.02123287671232877);
  import MGCosim.Types;
  constant Types.PerUnit V_MIN = 0.1 "below this terminal voltage the power-to-current inversion uses V_MIN";
  parameter Types.Voltage V_base = 4.8 "line-to-line voltage of the terminal and of the filter (base of the filter impedance)";
  parameter Types.Voltage V_DC = 0.38 "DC-link voltage V_DC";
  parameter Types.Voltage V_LV = 0.19 "line-to-line rated voltage of the bridge-side (LV) winding of the step-up transformer; sets the bridge-voltage limit E_max";
  parameter Types.PerUnit m_max = 1.0 "largest modulation index (peak phase voltage / (V_DC/2)); 1 = linear sinusoidal PWM";
  parameter Types.Resistance R_f = 1.22 "filter resistance R_f (referred to V_base)";
  parameter Types.Inductance L_f = 0.05 "filter inductance L_f (referred to V_base)";
  parameter Types.PerUnit I_max = 1.2 "current limit (pu of S_rated at 1 pu voltage)";
  parameter Types.Time T_E = 0.03 "closed-loop time constant of the current control: P_IG/P_ref = 1/(sT_E + 1), (20)";
  parameter Types.PerUnit P_i = 20.0 "proportional gain of the outer PQ control (pu current reference per pu power error)";
  parameter Types.Rate I_i = 30.0 "integral gain of the outer PQ control (per second)";
  parameter Types.Time T_f = 0.05 "frequency-measurement filter time constant T_f";
  parameter Types.PerUnit n = 0.1 "PFC droop n (pu frequency per pu power, machine base); the PFC gain is 1/n";
  parameter Types.Time K = 5.0 "IRE gain K of sK/(sT_f + 1) (pu power per pu/s of frequency, machine base)";
  parameter Types.PerUnit Kp_pll = 0.1876 "SRF-PLL proportional gain (pu frequency per pu q-voltage)";
  parameter Types.Rate Ki_pll = 6.631 "SRF-PLL integral gain (pu frequency per pu q-voltage per second)";
  parameter Types.PerUnit K_pV = 1.0 "terminal-voltage control, proportional gain (pu reactive power per pu voltage)";
  parameter Types.Rate K_iV = 10.0 "terminal-voltage control, integral gain (pu reactive power per pu voltage per second)";
  // ---- calculated parameters
  final parameter Types.PerUnit G_N = 0.0 "Norton conductance (pu on S_base): 0, the IG is an ideal current source at its terminal";
  final parameter Types.PerUnit B_N = 0.0 "Norton susceptance (pu on S_base): 0";
  final parameter Types.PerUnit X_fpu = 2 * pi * f0 * L_f / (V_base ^ 2 / S_rated) "filter reactance 2 pi f0 L_f / (V_base^2 / S_rated) (pu on S_rated)";
  final parameter Types.PerUnit R_fpu = R_f / (V_base ^ 2 / S_rated) "filter resistance R_f / (V_base^2 / S_rated) (pu on S_rated)";
  final parameter Types.PerUnit E_max = m_max * V_DC * sqrt(3.0) / (2.0 * sqrt(2.0)) / V_LV "bridge-voltage limit m_max V_DC sqrt(3)/(2 sqrt(2)) / V_LV (pu of V_base)";
  final parameter Types.PerUnit kE = X_fpu / (w_b * T_E) "current-control gain L/T_E (pu)";
  parameter Types.PerUnit P_set(fixed = false) "active-power set-point fixed at initialization; absorbs the initial dFR (pu on S_base)";
  // ---- states
  Types.Angle theta(start = theta0) "PLL angle against the network frame";
  Types.PerUnit x_pll "PLL PI integrator (pu frequency)";
  Types.PerUnit f_m(start = 1.0) "filtered PLL frequency (pu), the measured frequency";
  Types.PerUnit i_d(start = P0 / k / V0) "converter current, d axis of the PLL frame (pu on S_rated)";
  Types.PerUnit i_q(start = -Q0 / k / V0) "converter current, q axis of the PLL frame (pu on S_rated)";
  Types.PerUnit p_m(start = P0 / k) "reference model v_i(s) = 1/(sT_E + 1) of the active power (pu on S_rated)";
  Types.PerUnit q_m(start = Q0 / k) "reference model 1/(sT_E + 1) of the reactive power (pu on S_rated)";
  Types.PerUnit x_P "outer PQ control: integrator of the active-power loop (pu on S_rated)";
  Types.PerUnit x_Q "outer PQ control: integrator of the reactive-power loop (pu on S_rated)";
  Types.PerUnit x_V "terminal-voltage control integrator (pu reactive power on S_rated)";
  // ---- outputs
  output Types.PerUnit P_IG "active power delivered at the terminal (pu on S_base)";
  output Types.PerUnit Q_IG "reactive power delivered at the terminal (pu on S_base)";
  output Types.PerUnit f_meas "measured frequency: PLL frequency filtered by 1/(sT_f + 1) (pu)";
  // ---- locals (as the FMU's)
  Types.PerUnit P_droop "PFC droop contribution -(f_meas - 1)/n, converted to pu on S_base";
  Types.PerUnit P_ire "IRE contribution -K s/(sT_f + 1) (w_pll - 1) = -K df_meas/dt, converted to pu on S_base";
  Types.PerUnit P_ref "total active-power reference P_set + dFR + P_droop + P_ire (pu on S_base)";
  Types.PerUnit Q_ref "total reactive-power reference Q0 + voltage control (pu on S_base)";
  Types.PerUnit w_pll "PLL frequency (pu)";
  Types.PerUnit V_t "terminal voltage magnitude (pu)";
  Types.PerUnit i_dref "d-axis current reference in the PLL frame after the limit (pu on S_rated)";
  Types.PerUnit i_qref "q-axis current reference in the PLL frame after the limit (pu on S_rated)";
  Types.PerUnit E_br "bridge-voltage magnitude |E| (pu of V_base)";
  Boolean lim_I "true while the current limit holds the reference";
  Boolean lim_E "true while the bridge voltage is held at E_max";
protected
  Types.PerUnit v_d "terminal voltage, d axis of the PLL frame";
  Types.PerUnit v_q "terminal voltage, q axis of the PLL frame";
  Types.PerUnit p "terminal active power (pu on S_rated)";
  Types.PerUnit q "terminal reactive power (pu on S_rated)";
  Types.PerUnit e_P "active-power error p_m - p";
  Types.PerUnit e_Q "reactive-power error q_m - q";
  Types.PerUnit e_V "voltage error V0 - V_t";
  Types.PerUnit u_P "active-power command (pu on S_rated)";
  Types.PerUnit u_Q "reactive-power command (pu on S_rated)";
  Types.PerUnit i_p0 "active current command before the limit";
  Types.PerUnit i_r0 "reactive current command before the limit";
  Types.PerUnit i_p "active current command after the limit";
  Types.PerUnit i_r "reactive current command after the limit";
  Types.PerUnit i_rmax "reactive current limit left by the active current";
  Types.PerUnit E_d0 "commanded bridge voltage, d axis";
  Types.PerUnit E_q0 "commanded bridge voltage, q axis";
  Types.PerUnit E_d "bridge voltage after the limit, d axis";
  Types.PerUnit E_q "bridge voltage after the limit, q axis";
  Types.PerUnit E_m "commanded bridge-voltage magnitude";
  Boolean clip_p_hi "active current clipped at +I_max";
  Boolean clip_p_lo "active current clipped at -I_max";
  Boolean clip_q_hi "reactive current clipped at +i_rmax";
  Boolean clip_q_lo "reactive current clipped at -i_rmax";
initial equation
  theta = theta0;
  x_pll = 0.0;
  f_m = 1.0;
  i_d = P0 / k / V0;
  i_q = -Q0 / k / V0;
  p_m = P0 / k;
  q_m = Q0 / k;
  x_P = 0.0;
  x_Q = 0.0;
  x_V = 0.0;
  P_set = P0 - dFR;
equation
  // SRF-PLL: terminal voltage in the PLL frame, PI on v_q
  v_d = V_re * cos(theta) + V_im * sin(theta);
  v_q = -V_re * sin(theta) + V_im * cos(theta);
  V_t = sqrt(v_d ^ 2 + v_q ^ 2);
  w_pll = 1.0 + Kp_pll * v_q + x_pll;
  der(theta) = w_b * (w_pll - 1.0);
  der(x_pll) = Ki_pll * v_q;
  T_f * der(f_m) = w_pll - f_m;
  // terminal power from the converter current
  p = v_d * i_d + v_q * i_q;
  q = v_q * i_d - v_d * i_q;
  // frequency response: droop on f_m, IRE = K d(f_m)/dt
  P_droop = k * (-(f_m - 1.0) / n);
  P_ire = k * (-K * (w_pll - f_m) / T_f);
  P_ref = P_set + dFR + P_droop + P_ire;
  e_V = V0 - V_t;
  Q_ref = Q0 + k * (K_pV * e_V + x_V);
  // reference models 1/(sT_E + 1) and outer PQ control (feedforward + PI)
  T_E * der(p_m) = P_ref / k - p_m;
  T_E * der(q_m) = Q_ref / k - q_m;
  e_P = p_m - p;
  e_Q = q_m - q;
  u_P = P_ref / k + P_i * e_P + x_P;
  u_Q = Q_ref / k + P_i * e_Q + x_Q;
  // power -> current, current limit with active-current priority
  i_p0 = u_P / max(V_t, V_MIN);
  i_r0 = u_Q / max(V_t, V_MIN);
  clip_p_hi = i_p0 > I_max;
  clip_p_lo = i_p0 < -I_max;
  i_p = if clip_p_hi then I_max elseif clip_p_lo then -I_max else i_p0;
  i_rmax = sqrt(max(I_max ^ 2 - i_p ^ 2, 0.0));
  clip_q_hi = i_r0 > i_rmax;
  clip_q_lo = i_r0 < -i_rmax;
  i_r = if clip_q_hi then i_rmax elseif clip_q_lo then -i_rmax else i_r0;
  lim_I = clip_p_hi or clip_p_lo or clip_q_hi or clip_q_lo;
  i_dref = if V_t > 1e-9 then (i_p * v_d + i_r * v_q) / V_t else i_p;
  i_qref = if V_t > 1e-9 then (i_p * v_q - i_r * v_d) / V_t else -i_r;
  // current control through the filter R_f, L_f; bridge voltage limited to E_max
  E_d0 = v_d + R_fpu * i_d - w_pll * X_fpu * i_q + kE * (i_dref - i_d);
  E_q0 = v_q + R_fpu * i_q + w_pll * X_fpu * i_d + kE * (i_qref - i_q);
  E_m = sqrt(E_d0 ^ 2 + E_q0 ^ 2);
  lim_E = E_m > E_max;
  E_d = if lim_E then E_d0 * E_max / E_m else E_d0;
  E_q = if lim_E then E_q0 * E_max / E_m else E_q0;
  E_br = if lim_E then E_max else E_m;
  der(i_d) = if lim_E then w_b / X_fpu * (E_d - v_d - R_fpu * i_d + w_pll * X_fpu * i_q) else (i_dref - i_d) / T_E;
  der(i_q) = if lim_E then w_b / X_fpu * (E_q - v_q - R_fpu * i_q - w_pll * X_fpu * i_d) else (i_qref - i_q) / T_E;
  // anti-windup: an integrator stops while its reference is clipped in the direction it
  // pushes, or while the bridge voltage is at its limit
  der(x_P) = if lim_E or (clip_p_hi and noEvent(e_P > 0)) or (clip_p_lo and noEvent(e_P < 0)) then 0.0 else I_i * e_P;
  der(x_Q) = if lim_E or (clip_q_hi and noEvent(e_Q > 0)) or (clip_q_lo and noEvent(e_Q < 0)) then 0.0 else I_i * e_Q;
  der(x_V) = if lim_E or (clip_q_hi and noEvent(e_V > 0)) or (clip_q_lo and noEvent(e_V < 0)) then 0.0 else K_iV * e_V;
  // Norton current (no shunt: the converter current itself), terminal power
  I_re = k * (i_d * cos(theta) - i_q * sin(theta));
  I_im = k * (i_d * sin(theta) + i_q * cos(theta));
  P_IG = V_re * I_re + V_im * I_im;
  Q_IG = V_im * I_re - V_re * I_im;
  f_meas = f_m;
  annotation (Documentation(info = "<html><p>Twin of fmus/InverterGenerator (model.c there).
Converter quantities on S_rated, interface on S_base (k = S_rated/S_base); the PLL frame is
(v_d + j v_q) = V e^{-j theta}. P_ref = P_set + dFR + droop + IRE drives the
reference model p_m = P_ref/(sT_E + 1); the outer PI (P_i, I_i) acts on p_m - p with feedforward of
P_ref; the current control E = V + (R + j w X) i + (X/(w_b T_E))(i_ref - i) closes the loop
as 1/(sT_E + 1) unless the bridge voltage reaches E_max.</p></html>"));
end InverterGenerator;
