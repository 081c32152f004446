within MGCosim.Generators;
model SynchronousGenerator "Synchronous generator: subtransient 6th-order machine, swing equation, first-order AVR, prime mover t_g(s) of (19) with ramp-rate limit, PFC droop; Norton current output"
  extends MGCosim.Interfaces.PartialDG(
    S_rated = 0.42,
    P0 = 0.0863013698630137,
    Q0 = 0.028767123287671233);
  import MGCosim.Types;
  // ---- swing equation (Table II, machine base)
  parameter Types.Time M = 2.0 "inertia constant M = 2H (machine base)";
  parameter Types.PerUnit D = 0.1 "damping coefficient (pu power per pu speed, machine base)";
  // ---- machine reactances and time constants (Table II)
  parameter Types.PerUnit Xd = 2.24 "d-axis synchronous reactance X_d (pu)";
  parameter Types.PerUnit Xpd = 0.17 "d-axis transient reactance X'_d (pu)";
  parameter Types.PerUnit Xppd = 0.12 "d-axis subtransient reactance X''_d (pu); also the Norton reactance";
  parameter Types.PerUnit Xq = 1.02 "q-axis synchronous reactance X_q (pu)";
  parameter Types.PerUnit Xpq = 0.15 "q-axis transient reactance X'_q (pu)";
  parameter Types.PerUnit Xppq = 0.13 "q-axis subtransient reactance X''_q (pu)";
  parameter Types.PerUnit Rs = 0.04 "stator resistance R_s (pu)";
  parameter Types.Time Tpdo = 0.85 "d-axis transient open-circuit time constant T'_do";
  parameter Types.Time Tppdo = 0.034 "d-axis subtransient open-circuit time constant T''_do";
  parameter Types.Time Tpqo = 4.49 "q-axis transient open-circuit time constant T'_qo";
  parameter Types.Time Tppqo = 0.0681 "q-axis subtransient open-circuit time constant T''_qo";
  parameter Types.Time T_dc = 1e-3 "dummy-coil time constant that carries the subtransient saliency (X''_q - X''_d) i_q as a state";
  // ---- AVR
  parameter Types.PerUnit Ka = 200.0 "exciter/AVR gain K_a";
  parameter Types.Time Ta = 0.02 "exciter/AVR time constant T_a";
  parameter Types.Time T_C = 1.0 "AVR transient gain reduction, lead time constant (Kundur Ex. 12.4: 1 s); T_C = T_B gives the plain first-order AVR";
  parameter Types.Time T_B = 10.0 "AVR transient gain reduction, lag time constant (Kundur Ex. 12.4: 10 s); the transient gain is K_a T_C / T_B";
  // ---- prime mover (19) and PFC
  parameter Types.Time T1 = 0.16 "prime-mover time constant T_1 of (19)";
  parameter Types.Time T2 = 0.03 "prime-mover time constant T_2 of (19)";
  parameter Types.Time T3 = 0.017 "prime-mover lead time constant T_3 of (19)";
  parameter Types.Time T4 = 0.13 "prime-mover lead time constant T_4 of (19)";
  parameter Types.Time T5 = 0.08 "prime-mover lag time constant T_5 of (19)";
  parameter Types.Time T6 = 0.031 "prime-mover lag time constant T_6 of (19)";
  parameter Types.Rate r_l = 0.05 "ramp-rate limit of the mechanical power P_m (pu of S_rated per second)";
  parameter Types.PerUnit m = 0.40 "PFC droop m (pu speed per pu power, machine base); the PFC gain is 1/m";
  // ---- Norton equivalent (calculated parameters)
  final parameter Types.PerUnit z2 = Rs ^ 2 + Xppd ^ 2 "|R_s + jX''_d|^2";
  final parameter Types.PerUnit G_N = k * Rs / z2 "Norton conductance Re(S_rated/S_base / (R_s + jX''_d)) (pu on S_base)";
  final parameter Types.PerUnit B_N = -k * Xppd / z2 "Norton susceptance Im(S_rated/S_base / (R_s + jX''_d)) (pu on S_base)";
  // ---- initialization from P0, Q0, V0, theta0 (closed form, as the FMU)
protected
  final parameter Types.PerUnit vr0 = V0 * cos(theta0) "initial terminal voltage, real part";
  final parameter Types.PerUnit vi0 = V0 * sin(theta0) "initial terminal voltage, imaginary part";
  final parameter Types.PerUnit p0 = P0 / k "initial active power (machine base)";
  final parameter Types.PerUnit q0 = Q0 / k "initial reactive power (machine base)";
  final parameter Types.PerUnit ir0 = (p0 * vr0 + q0 * vi0) / V0 ^ 2 "initial current, real part (machine base)";
  final parameter Types.PerUnit ii0 = (p0 * vi0 - q0 * vr0) / V0 ^ 2 "initial current, imaginary part (machine base)";
  final parameter Types.Angle delta0 = atan2(vi0 + Rs * ii0 + Xq * ir0, vr0 + Rs * ir0 - Xq * ii0) "initial rotor angle (q axis along V + (R_s + jX_q) I)";
  final parameter Types.PerUnit vd0 = vr0 * sin(delta0) - vi0 * cos(delta0) "initial d-axis voltage";
  final parameter Types.PerUnit vq0 = vr0 * cos(delta0) + vi0 * sin(delta0) "initial q-axis voltage";
  final parameter Types.PerUnit id0 = ir0 * sin(delta0) - ii0 * cos(delta0) "initial d-axis current";
  final parameter Types.PerUnit iq0 = ir0 * cos(delta0) + ii0 * sin(delta0) "initial q-axis current";
  final parameter Types.PerUnit Eppq0 = vq0 + Rs * iq0 + Xppd * id0 "initial e''_q";
  final parameter Types.PerUnit Epq0 = Eppq0 + (Xpd - Xppd) * id0 "initial e'_q";
  final parameter Types.PerUnit E_fd0 = Epq0 + (Xd - Xpd) * id0 "initial field voltage";
  final parameter Types.PerUnit T_e0 = (vd0 + Rs * id0) * id0 + (vq0 + Rs * iq0) * iq0 "initial air-gap power (machine base)";
public
  final parameter Types.PerUnit V_ref = V0 + E_fd0 / Ka "AVR voltage reference set at initialization (pu)";
  parameter Types.PerUnit P_ref(fixed = false) "governor power reference set at initialization; absorbs the initial dFR (pu on S_rated)";
  // ---- states
  Types.Angle delta(start = delta0) "rotor angle against the nominal-frequency frame";
  Types.PerUnit w(start = 1.0) "rotor speed (pu)";
  Types.PerUnit Epq(start = Epq0) "q-axis transient voltage e'_q";
  Types.PerUnit Epd "d-axis transient voltage e'_d";
  Types.PerUnit Eppq(start = Eppq0) "q-axis subtransient voltage e''_q";
  Types.PerUnit Eppd "d-axis subtransient voltage e''_d";
  Types.PerUnit psi_dc "dummy-coil voltage carrying (X''_q - X''_d) i_q";
  Types.PerUnit x_tgr(start = E_fd0 / Ka) "state of the AVR transient gain reduction (sT_C + 1)/(sT_B + 1) on the voltage error";
  Types.PerUnit E_fd(start = E_fd0) "field voltage (AVR output)";
  Types.PerUnit x_g1(start = T_e0) "prime mover: first state of (sT3+1)/(s^2 T1 T2 + s T1 + 1)";
  Real x_g2(unit = "1/s") "prime mover: second state (derivative of x_g1)";
  Types.PerUnit x_g3(start = T_e0) "prime mover: state of the lead-lag (sT4+1)/(sT5+1)";
  Types.PerUnit Pmech(start = T_e0) "mechanical power state (pu on S_rated), output of 1/(sT6+1) with ramp limit r_l";
  // ---- outputs and locals
  output Types.PerUnit omega "rotor speed (pu of nominal)";
  output Types.PerUnit P_m "mechanical power (pu on S_base)";
  output Types.PerUnit P_e "active power delivered at the terminal (pu on S_base)";
  output Types.PerUnit Q_e "reactive power delivered at the terminal (pu on S_base)";
  Types.PerUnit T_e "air-gap power (pu on S_rated)";
  Types.PerUnit i_d "d-axis stator current (pu on S_rated)";
  Types.PerUnit i_q "q-axis stator current (pu on S_rated)";
  Types.PerUnit V_t "terminal voltage magnitude (pu)";
  Types.PerUnit v_d "d-axis terminal voltage (pu)";
  Types.PerUnit v_q "q-axis terminal voltage (pu)";
  Types.PerUnit u "governor input P_ref + dFR/k - (w - 1)/m (pu on S_rated)";
  Types.PerUnit y_A "output of (sT3+1)/(s^2 T1 T2 + s T1 + 1)";
  Types.PerUnit y_B "output of the lead-lag (sT4+1)/(sT5+1)";
protected
  Types.PerUnit e_re "E''_eff in the network frame, real part";
  Types.PerUnit e_im "E''_eff in the network frame, imaginary part";
  Types.PerUnit it_re "terminal current (system base), real part";
  Types.PerUnit it_im "terminal current (system base), imaginary part";
initial equation
  delta = delta0;
  w = 1.0;
  Epd = (Xq - Xpq) * iq0;
  Eppd = (Xq - Xppq) * iq0;
  psi_dc = (Xppq - Xppd) * iq0;
  x_tgr = E_fd0 / Ka;
  Eppq = Eppq0;
  Epq = Epq0;
  E_fd = E_fd0;
  P_ref = T_e0 - dFR / k;
  x_g1 = T_e0;
  x_g2 = 0.0;
  x_g3 = T_e0;
  Pmech = T_e0;
equation
  // stator: I = (E''_eff - V) / (R_s + jX''_d) in the rotor dq frame
  v_d = V_re * sin(delta) - V_im * cos(delta);
  v_q = V_re * cos(delta) + V_im * sin(delta);
  i_d = ((Eppd + psi_dc - v_d) * Rs + (Eppq - v_q) * Xppd) / z2;
  i_q = ((Eppq - v_q) * Rs - (Eppd + psi_dc - v_d) * Xppd) / z2;
  T_e = (v_d + Rs * i_d) * i_d + (v_q + Rs * i_q) * i_q;
  V_t = sqrt(v_d ^ 2 + v_q ^ 2);
  // swing equation and flux dynamics
  der(delta) = w_b * (w - 1.0);
  M * der(w) = Pmech - T_e - D * (w - 1.0);
  Tpdo * der(Epq) = E_fd - Epq - (Xd - Xpd) * i_d;
  Tpqo * der(Epd) = -Epd + (Xq - Xpq) * i_q;
  Tppdo * der(Eppq) = Epq - Eppq - (Xpd - Xppd) * i_d;
  Tppqo * der(Eppd) = Epd - Eppd + (Xpq - Xppq) * i_q;
  T_dc * der(psi_dc) = (Xppq - Xppd) * i_q - psi_dc;
  // AVR: transient gain reduction (sT_C + 1)/(sT_B + 1), then K_a/(sT_a + 1)
  T_B * der(x_tgr) = (V_ref - V_t) - x_tgr;
  Ta * der(E_fd) = Ka * (x_tgr + T_C * der(x_tgr)) - E_fd;
  // prime mover (19) in cascade, ramp limit on P_m
  u = P_ref + dFR / k - (w - 1.0) / m;
  der(x_g1) = x_g2;
  T1 * T2 * der(x_g2) = u - x_g1 - T1 * x_g2;
  y_A = x_g1 + T3 * x_g2;
  T5 * der(x_g3) = y_A - x_g3;
  y_B = x_g3 + T4 * der(x_g3);
  der(Pmech) = min(max((y_B - Pmech) / T6, -r_l), r_l);
  // Norton current from the states only
  e_re = (Eppd + psi_dc) * sin(delta) + Eppq * cos(delta);
  e_im = -(Eppd + psi_dc) * cos(delta) + Eppq * sin(delta);
  I_re = k * (e_re * Rs + e_im * Xppd) / z2;
  I_im = k * (e_im * Rs - e_re * Xppd) / z2;
  // terminal quantities (system base)
  it_re = I_re - (G_N * V_re - B_N * V_im);
  it_im = I_im - (G_N * V_im + B_N * V_re);
  P_e = V_re * it_re + V_im * it_im;
  Q_e = V_im * it_re - V_re * it_im;
  omega = w;
  P_m = k * Pmech;
  annotation (Documentation(info = "<html><p>Twin of fmus/SynchronousGenerator (README.md there
has the math). Machine quantities are on S_rated, interface quantities on S_base
(k = S_rated/S_base). Rotor frame (v_d + j v_q) = V e^{-j(delta - pi/2)} (Sauer-Pai).
The prime mover realizes t_g(s) of (19) from u = P_ref + dFR/k - (w - 1)/m to P_m with
the ramp-rate limit r_l on dP_m/dt. The AVR is K_a/(sT_a + 1) behind the transient gain
reduction (sT_C + 1)/(sT_B + 1) (V_ref = V0 + x_tgr at the start, x_tgr = E_fd/K_a). The initial states are the closed-form equilibrium of
the FMU for P0, Q0, V0, theta0; P_ref absorbs the initial dFR.</p></html>"));
end SynchronousGenerator;
