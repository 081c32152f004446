"""InverterGenerator FMU against closed forms and the paper's transfer function (20).

References (independent of the FMU): v_i(s) = 1/(sT_E + 1) of paper (20) with Table II T_E,
evaluated with numpy and simulated with python-control; the per-unit filter impedance and
bridge-voltage limit computed here from the physical Table II values (R_f, L_f, V_DC) and the
stated converter assumptions (m_max, V_LV); the closed forms of a first-order filter driven by
a frequency ramp (f_meas = 1 + r (t - T_f (1 - e^{-t/T_f}))); fmpy against libcosim.
"""

from __future__ import annotations

import ctypes
import json
import math
from pathlib import Path

import control
import numpy as np
import pytest
from conftest import need_libcosim
from fmi_abuse import abuse
from fmi_driver import (
    OK,
    Driver,
    check_voltage_feedthrough,
)
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu
from sanitize import run_sanitized, sanitized_fmu

from orchestrator.cosim import fmus
from orchestrator.cosim.linearize import linearize
from orchestrator.microgrid import checks

KIND = "InverterGenerator"
WB = 2 * math.pi * 60.0


def params() -> dict:
    return fmus.start_values(KIND, "parameter")


def k_rating() -> float:
    p = params()
    return p["S_rated"] / p["S_base"]


def run_source(start, stop, h=1e-3, phase=None, vmag=None, dfr=None, out=()):
    """Step the FMU (CS) against an ideal voltage source given as functions of time.

    Over each step the inputs are held at their mid-step value (midpoint rule, so a moving
    phase is followed to O(h^2)); outputs are read at the step's end after the inputs are set
    to their value at that instant, so that outputs with feedthrough from V are consistent.

    Returns
    -------
    ndarray
        Rows ``[t, *out]`` at t = 0, h, 2h, ...
    """
    phase = phase or (lambda t: start.get("theta0", 0.0))
    vmag = vmag or (lambda t: start.get("V0", 1.0))
    dfr = dfr or (lambda t: 0.0)
    d = Driver(fmus.fmu_path(KIND))
    assert d.init(start) == OK, d.last_error()
    in_vr = (ctypes.c_uint * 3)(d.vr["V_re"], d.vr["V_im"], d.vr["dFR"])
    out_vr = (ctypes.c_uint * len(out))(*[d.vr[o] for o in out])
    buf = (ctypes.c_double * len(out))()
    set_real, get_real = d.raw["fmi2SetReal"], d.raw["fmi2GetReal"]

    def set_inputs(t):
        th, vm = phase(t), vmag(t)
        vals = (ctypes.c_double * 3)(vm * math.cos(th), vm * math.sin(th), dfr(t))
        assert set_real(d.c, in_vr, 3, vals) == OK, d.last_error()

    def read(t):
        set_inputs(t)
        assert get_real(d.c, out_vr, len(out), buf) == OK, d.last_error()
        return [t, *buf]

    n = int(round(stop / h))
    rows = [read(0.0)]
    for j in range(n):
        t = j * h
        set_inputs(t + 0.5 * h)
        assert d.step(t, h) == OK, d.last_error()
        rows.append(read((j + 1) * h))
    d.free()
    return np.array(rows)


# ------------------------------------------------------------------ FMI basics


def test_model_description_is_valid():
    assert validate_fmu(str(fmus.fmu_path(KIND))) == []


@pytest.mark.parametrize("interface", ["CoSimulation", "ModelExchange"])
def test_flat_run(interface):
    # 10 s against a fixed voltage source, |dP| < 1e-7 pu, f_meas within 1e-9 pu
    r = checks.flat_run_ig(interface, stop=10.0)
    print(interface, r.drift)
    assert r.drift["dP_IG [pu]"] < 1e-7, r.drift
    assert r.drift["f_meas deviation [pu]"] < 1e-9, r.drift


@pytest.mark.parametrize("interface", ["CS", "ME"])
def test_norton_current_has_no_feedthrough_in_the_c_code(interface):
    """Change V between two fmi2GetReal calls without a step: the current injection and the
    measured frequency (states only) read the same; P_IG and Q_IG (which depend on V)
    change.  Every output whose declared dependencies leave V out keeps its value."""
    d = Driver(fmus.fmu_path(KIND), interface)
    assert d.init(checks.ig_operating_point(0.6, 0.2)) == OK, d.last_error()
    check_voltage_feedthrough(d, ("I_re", "I_im", "f_meas"), ("P_IG", "Q_IG"))
    d.free()


def test_norton_current_depends_on_states_only():
    md = read_model_description(str(fmus.fmu_path(KIND)))
    seen = set()
    for unknown in md.outputs:
        name = unknown.variable.name
        if name in {"I_re", "I_im", "f_meas"}:
            seen.add(name)
            deps = unknown.dependencies
            assert deps, name
            assert all(d.causality == "local" for d in deps), name
    assert seen == {"I_re", "I_im", "f_meas"}


def test_initial_point_and_per_unit_conversion():
    """Operating point reproduced exactly; filter impedance and E_max from the physical
    Table II values: Z_b = V_base^2 / S_rated, X_f = 2 pi f0 L_f / Z_b, R_f / Z_b, and
    E_max = m_max V_DC sqrt(3) / (2 sqrt(2)) / V_LV (line-to-line rms of a sinusoidal-PWM
    bridge, referred to the terminal by the transformer V_base / V_LV)."""
    start = checks.ig_operating_point(0.6, 0.2, 1.02, 0.3)
    d = Driver(fmus.fmu_path(KIND))
    assert d.init(start) == OK, d.last_error()
    zb = 4.8**2 / 0.31
    assert d.get("X_fpu") == pytest.approx(2 * math.pi * 60 * 0.05 / zb, rel=1e-12)
    assert d.get("R_fpu") == pytest.approx(1.22 / zb, rel=1e-12)
    assert d.get("E_max") == pytest.approx(1.0 * 0.38 * math.sqrt(3 / 8) / 0.19, rel=1e-12)
    assert d.get("G_N") == 0.0 and d.get("B_N") == 0.0
    assert d.get("P_IG") == pytest.approx(start["P0"], abs=1e-14)
    assert d.get("Q_IG") == pytest.approx(start["Q0"], abs=1e-14)
    assert d.get("f_meas") == 1.0
    # the Norton current is the terminal current: |I| = |S| / V on the system base
    i = complex(d.get("I_re"), d.get("I_im"))
    v = complex(start["V_re"], start["V_im"])
    assert v * i.conjugate() == pytest.approx(complex(start["P0"], start["Q0"]), abs=1e-14)
    # converter current on its own rating
    assert d.get("I_mag") == pytest.approx(math.hypot(0.6, 0.2) / 1.02, rel=1e-12)
    d.free()


def test_rating_conversion():
    """Doubling S_rated at the same system-pu operating point halves the converter current
    on its own rating; the interface (P_IG, I) stays in system pu."""
    start = checks.ig_operating_point(0.6, 0.2)
    d1, d2 = Driver(fmus.fmu_path(KIND)), Driver(fmus.fmu_path(KIND))
    assert d1.init(start) == OK
    assert d2.init({**start, "S_rated": 0.62}) == OK
    for name in ("P_IG", "Q_IG", "I_re", "I_im"):
        assert d2.get(name) == pytest.approx(d1.get(name), abs=1e-14), name
    assert d2.get("I_mag") == pytest.approx(0.5 * d1.get("I_mag"), rel=1e-12)
    d1.free()
    d2.free()


# ------------------------------------------------------------ v_i(s) of (20)


def test_dfr_to_pig_matches_vi_of_eq20():
    """Small-signal dFR -> P_IG from the ME interface's linearization
    (orchestrator.cosim.linearize: central finite differences of fmi2GetDerivatives / fmi2GetReal)
    against v_i(s) = 1/(sT_E + 1) of (20), 0.01 to 100 rad/s: 2 % in magnitude, 2 degrees."""
    start = checks.ig_operating_point(0.6, 0.2)
    lin = linearize(fmus.fmu_path(KIND), inputs=["dFR"], outputs=["P_IG"], start=start)
    s = 1j * np.logspace(-2, 2, 41)
    A, B, C, D = lin.A, lin.B, lin.C, lin.D
    g = np.array([(C @ np.linalg.solve(si * np.eye(len(A)) - A, B) + D)[0, 0] for si in s])
    ref = 1.0 / (s * params()["T_E"] + 1.0)  # (20); dFR and P_IG are both system pu
    mag_err = np.abs(np.abs(g) / np.abs(ref) - 1)
    phase_err = np.degrees(np.abs(np.angle(g / ref)))
    print(f"v_i: max |mag err| {mag_err.max():.2e}, max phase err {phase_err.max():.2e} deg")
    assert mag_err.max() < 0.02
    assert phase_err.max() < 2.0


def test_dfr_step_response_matches_vi():
    """Time domain: a dFR step in CS against python-control's step response of (20)."""
    start = checks.ig_operating_point(0.6, 0.2)
    step = 0.01  # system pu: 0.094 pu of the rating, far from the limits
    res = run_source(start, 0.5, 1e-3, dfr=lambda t: step if t >= 0.1 else 0.0, out=["P_IG"])
    t, p = res[:, 0], res[:, 1] - start["P0"]
    sel = t >= 0.1
    _, ref = control.step_response(control.tf([1.0], [params()["T_E"], 1.0]), t[sel] - 0.1)
    err = np.max(np.abs(p[sel] - step * ref))
    print(f"dFR step: max |P_IG - v_i step| = {err:.2e} (step {step})")
    assert err < 1e-3 * step
    assert np.max(np.abs(p[~sel])) < 1e-15


def test_cs_and_me_agree_on_a_transient():
    """The same dFR step in Co-Simulation (RK4) and Model Exchange (CVode)."""
    start = checks.ig_operating_point(0.6, 0.2)
    v = (start["V_re"], start["V_im"])
    sig = np.array(
        [(0.0, *v, 0.0), (0.1, *v, 0.0), (0.1, *v, 0.02), (0.5, *v, 0.02)],
        dtype=[("time", float), ("V_re", float), ("V_im", float), ("dFR", float)],
    )
    kw = dict(start_values=start, input=sig, stop_time=0.5, output_interval=1e-3, output=["P_IG"])
    cs = simulate_fmu(str(fmus.fmu_path(KIND)), fmi_type="CoSimulation", step_size=1e-3, **kw)
    me = simulate_fmu(
        str(fmus.fmu_path(KIND)),
        fmi_type="ModelExchange",
        solver="CVode",
        relative_tolerance=1e-8,
        **kw,
    )
    tail = cs["time"] > 0.11
    assert cs["P_IG"][-1] == pytest.approx(start["P0"] + 0.02, abs=1e-6)
    me_p = np.interp(cs["time"][tail], me["time"], me["P_IG"])
    err = np.max(np.abs(cs["P_IG"][tail] - me_p))
    print(f"CS vs ME after the step: max |diff| {err:.2e}")
    assert err < 1e-6


# ------------------------------------------------------- PLL, droop and IRE


def test_frequency_offset_droop():
    """Source phase moving at a constant rate (frequency 1 + df): the PLL locks, f_meas
    settles within 1e-4 pu of 1 + df; the droop gives -(1/n) df (machine base), the IRE
    vanishes, and P_IG follows P0 + droop."""
    p = params()
    k = k_rating()
    start = checks.ig_operating_point(0.6, 0.2)
    df = 0.005  # 0.3 Hz
    out = ["f_meas", "P_droop", "P_ire", "P_IG"]
    res = run_source(start, 1.5, 1e-3, phase=lambda t: WB * df * t, out=out)
    t, f, pd, pire, pig = res.T
    settled = np.abs(f - (1 + df)) < 1e-4
    assert not settled[1:].all()  # the source frequency did differ from the initial 1 pu
    first = t[np.flatnonzero(~settled)[-1] + 1]
    print(f"offset: f_meas within 1e-4 pu of 1 + df from t = {first:.3f} s on")
    assert settled[t >= 0.5].all()
    assert abs(f[-1] - (1 + df)) < 1e-6
    droop = -k * df / p["n"]  # system pu
    assert pd[-1] == pytest.approx(droop, rel=0.02)
    assert abs(pire[-1]) < 0.02 * abs(droop)
    assert pig[-1] - start["P0"] == pytest.approx(droop, rel=0.02)


def test_frequency_ramp_ire_and_droop():
    """Source frequency ramping at r pu/s (phase WB r t^2 / 2): the type-2 PLL tracks the
    frequency with no steady error, so f_meas follows the filtered ramp
    1 + r (t - T_f (1 - e^{-t/T_f})) within 1e-4 pu; the IRE equals -K d(f_meas)/dt = -K r
    (machine base) within 2 %; the droop equals -(f_meas - 1)/n of the filtered ramp."""
    p = params()
    k = k_rating()
    start = checks.ig_operating_point(0.6, 0.2)
    r = 0.005  # pu/s = 0.3 Hz/s
    out = ["f_meas", "P_ire", "P_droop"]
    # h = 0.2 ms: the FMU holds V over a step, and the IRE (gain K/T_f on the PLL frequency)
    # amplifies the O(h^2) phase error of a held quadratic phase (1.3 % at h = 1 ms)
    res = run_source(start, 2.0, 2e-4, phase=lambda t: WB * r * t * t / 2, out=out)
    t, f, pire, pd = res.T
    f_ref = 1 + r * (t - p["T_f"] * (1 - np.exp(-t / p["T_f"])))
    late = t >= 0.5
    print(f"ramp: max |f_meas - filtered ramp| after 0.5 s {np.max(np.abs(f - f_ref)[late]):.2e}")
    assert np.max(np.abs(f - f_ref)[late]) < 1e-4
    ire = -k * p["K"] * r
    print(f"ramp: P_ire {pire[-1]:.6e}, -k K r {ire:.6e}")
    assert np.max(np.abs(pire[late] / ire - 1)) < 0.02
    droop_ref = -k * (f_ref - 1) / p["n"]
    assert np.max(np.abs(pd[late] / droop_ref[late] - 1)) < 0.02


def test_frequency_ramp_reaches_the_output_power():
    """The same ramp at the output: P_IG = v_i(s) [P0 + k (droop + IRE)] of (20), the droop
    -(f_meas - 1)/n and the IRE -K d(f_meas)/dt of the filtered ramp (closed forms above;
    d/dt of the filtered ramp is r (1 - e^{-t/T_f})), python-control simulating (20).

    Late in the ramp the IRE is a quarter of the deviation, so a sign error on either term
    where the reference adds them moves P_IG by far more than the tolerance (the test
    above reads P_ire and P_droop, not what the unit delivers)."""
    p = params()
    k = k_rating()
    start = checks.ig_operating_point(0.6, 0.2)
    r = 0.005
    res = run_source(start, 2.0, 2e-4, phase=lambda t: WB * r * t * t / 2, out=["P_IG"])
    t, pig = res.T
    f_ref = 1 + r * (t - p["T_f"] * (1 - np.exp(-t / p["T_f"])))
    droop = -k * (f_ref - 1) / p["n"]
    ire = -k * p["K"] * r * (1 - np.exp(-t / p["T_f"]))
    v_i = control.tf([1.0], [p["T_E"], 1.0])
    ref = np.asarray(control.forced_response(v_i, t, droop + ire).outputs)
    late = t >= 0.7  # the PLL's lock-in transient (t < 0.5 s) has died out through T_E
    err = np.max(np.abs(pig[late] - start["P0"] - ref[late]))
    dev = np.abs(ref[-1])
    print(f"ramp: max |P_IG - P0 - v_i (droop + IRE)| {err:.2e}, deviation {dev:.3e}")
    assert abs(ire[-1]) > 0.2 * dev  # the IRE is a large part of what is compared
    assert err < 1e-3 * dev


# ---------------------------------------------------------------- limits


def _large_step(start, value=0.5, on=0.5, off=1.5, stop=3.0):
    out = ["P_IG", "Q_IG", "I_mag", "E_br", "lim_I", "lim_E"]
    return run_source(start, stop, 1e-3, dfr=lambda t: value if on <= t < off else 0.0, out=out)


def test_current_limit_holds_and_unit_recovers():
    """dFR = +0.5 system pu (4.7 pu of the rating) for 1 s: |i| stays at I_max = 1.2 pu,
    P_IG = k V I_max while limited, and the unit returns to P0 after the step."""
    p = params()
    k = k_rating()
    start = checks.ig_operating_point(0.6, 0.0)
    res = _large_step(start)
    t, pig, qig, imag, ebr, lim_i, lim_e = res.T
    print(f"current limit: max |i| {imag.max():.12f}, max |E| {ebr.max():.4f}")
    assert imag.max() <= p["I_max"] * (1 + 1e-9)
    assert imag.max() >= p["I_max"] * (1 - 1e-9)  # the limit is exercised
    assert lim_i.max() == 1.0 and lim_e.max() == 0.0
    # closed form while limited: the reference is clipped to I_max on the d axis from the
    # first instant, so i_d = I_max - (I_max - 0.6) e^{-(t - 0.5)/T_E} and P_IG = k V i_d
    held = (t >= 0.5) & (t < 1.5)
    p_ref = k * (p["I_max"] - (p["I_max"] - 0.6) * np.exp(-(t[held] - 0.5) / p["T_E"]))
    print(f"current limit: max |P_IG - closed form| {np.max(np.abs(pig[held] - p_ref)):.2e}")
    assert np.max(np.abs(pig[held] - p_ref)) < 1e-9
    after = t >= 2.5
    dev = np.max(np.abs(pig[after] - start["P0"]))
    print(f"current limit: |P_IG - P0| from 1 s after the step on {dev:.2e}")
    assert np.max(np.abs(pig[after] - start["P0"])) < 1e-5
    assert np.max(np.abs(qig[after] - start["Q0"])) < 1e-5
    assert lim_i[after].max() == 0.0


def test_bridge_voltage_limit_holds_and_unit_recovers():
    """With a smaller modulation limit (E_max = 1.05 pu) the same step drives the bridge
    voltage to its limit before the current limit: |E| <= E_max, |i| <= I_max, recovery."""
    p = params()
    m_max = 1.05 / (0.38 * math.sqrt(3 / 8) / 0.19)
    start = {**checks.ig_operating_point(0.6, 0.0), "m_max": m_max}
    res = _large_step(start)
    t, pig, qig, imag, ebr, lim_i, lim_e = res.T
    print(f"bridge limit: max |E| {ebr.max():.12f}, max |i| {imag.max():.4f}")
    assert ebr.max() <= 1.05 * (1 + 1e-12)
    assert lim_e.max() == 1.0
    assert imag.max() <= p["I_max"] * (1 + 1e-9)
    after = t >= 2.5
    assert np.max(np.abs(pig[after] - start["P0"])) < 1e-5
    assert np.max(np.abs(qig[after] - start["Q0"])) < 1e-5
    assert lim_e[after].max() == 0.0


# ------------------------------------------------------------ libcosim


def test_libcosim_matches_fmpy():
    """libcosim (libcosimpy 0.0.6) loads and steps the FMU with the same result as an fmpy
    CS run with the same fixed step, to 1e-12.  The run starts off equilibrium (terminal
    voltage 1.02 pu at 0.1 rad while the unit was initialized at 1 pu, 0 rad) so the PLL,
    the PQ and the voltage control all move."""
    need_libcosim()
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    path = str(fmus.fmu_path(KIND))
    start = {**checks.ig_operating_point(0.6, 0.2), "V_re": 1.02 * math.cos(0.1)}
    start["V_im"] = 1.02 * math.sin(0.1)
    h, n = 1e-3, 500
    names = ["P_IG", "Q_IG", "f_meas", "I_re", "I_im"]
    ref = simulate_fmu(
        path,
        fmi_type="CoSimulation",
        start_values=start,
        stop_time=n * h,
        step_size=h,
        output_interval=h,
        output=names,
    )
    md = read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    ex = CosimExecution.from_step_size(step_size=int(round(h * 1e9)))
    idx = ex.add_local_slave(CosimLocalSlave(fmu_path=path, instance_name="ig"))
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    for name, value in start.items():
        ex.real_initial_value(idx, vr[name], float(value))
    rows = []
    for _ in range(n):
        assert ex.step()
        rows.append(obs.last_real_values(idx, [vr[x] for x in names]))
    got = np.array(rows)
    want = np.column_stack([ref[x][1 : n + 1] for x in names])
    err = np.max(np.abs(got - want))
    print(f"libcosim vs fmpy: max |diff| {err:.2e}; P_IG moved {np.ptp(want[:, 0]):.2e}")
    assert np.ptp(want[:, 0]) > 1e-3  # a real transient
    assert err < 1e-12


# ------------------------------------------------------------ bad input

BAD = {
    "T_E": 0.0,
    "T_f": -0.05,
    "n": 0.0,
    "L_f": 0.0,
    "I_max": math.nan,
    "Kp_pll": math.inf,
    "Ki_pll": -1.0,
    "S_rated": -1.0,
    "V_DC": 0.0,
    "V0": 0.0,
    "P_i": 1e6,  # cross-check: the PQ loop pole (1 + P_i)/T_E is too fast for h_int
    "P0": 1.0,  # operating point above the current limit (9.4 pu of the rating)
    "m_max": 0.5,  # the operating point needs more bridge voltage than E_max
}


def test_bad_parameters_and_misuse():
    assert abuse(KIND, BAD) == []


def test_bad_input_is_sanitizer_clean(tmp_path):
    fmu_dir = sanitized_fmu(KIND, tmp_path)
    here = str(Path(__file__).parents[1])
    script = (
        f"import sys, json; sys.path.insert(0, {here!r})\n"
        "from fmi_abuse import abuse\n"
        "from fmi_driver import Driver\n"
        "from orchestrator.cosim.fmus import fmu_path\n"
        f"p = abuse({KIND!r}, json.loads({json.dumps(BAD)!r}))\n"
        "assert p == [], p\n"
        # a run through both limits and a NaN input, under the sanitizers
        "d = Driver(fmu_path('InverterGenerator'))\n"
        "assert d.init({'m_max': 0.9}) == 0, d.last_error()\n"
        "for j in range(300):\n"
        "    assert d.set('dFR', 0.5 if j < 150 else 0.0) == 0\n"
        "    assert d.step(j * 1e-3, 1e-3) == 0, d.last_error()\n"
        "assert d.set('V_im', float('nan')) == 3 and 'V_im' in d.last_error()\n"
        "d.free()\n"
    )
    run_sanitized(script, fmu_dir)


def test_nan_voltage_during_run_is_an_error():
    d = Driver(fmus.fmu_path(KIND))
    assert d.init(checks.ig_operating_point()) == OK
    assert d.step(0.0, 1e-3) == OK
    assert d.set("V_re", math.nan) >= 3
    assert "V_re" in d.last_error()
    d.free()


def test_zero_terminal_voltage_does_not_break_the_unit():
    """A collapsed terminal voltage (V = 0 for 0.2 s): the current stays limited, every
    output finite, and the unit comes back to its operating point."""
    p = params()
    start = checks.ig_operating_point(0.6, 0.2)
    res = run_source(
        start,
        3.0,
        1e-3,
        vmag=lambda t: 0.0 if 0.5 <= t < 0.7 else 1.0,
        out=["P_IG", "I_mag", "f_meas"],
    )
    assert np.isfinite(res).all()
    assert res[:, 2].max() <= p["I_max"] * (1 + 1e-9)
    assert res[-1, 1] == pytest.approx(start["P0"], abs=1e-4)


def test_voltage_control_closed_form():
    """A 0.02 pu drop of the source voltage: the terminal-voltage PI raises the reactive
    reference by K_pV dV at once and K_iV dV per second (closed form, rating base), and Q_IG
    follows the ramp through v_i(s) with the ramp lag T_E * slope; P_IG returns to P0."""
    p = params()
    k = k_rating()
    start = checks.ig_operating_point(0.6, 0.2)
    dv = 0.02
    res = run_source(
        start,
        1.0,
        1e-3,
        vmag=lambda t: 1.0 - dv if t >= 0.5 else 1.0,
        out=["Q_ref", "Q_IG", "P_IG"],
    )
    t, qref, qig, pig = res.T
    on = t >= 0.5
    q_cf = k * (0.2 + p["K_pV"] * dv + p["K_iV"] * dv * (t[on] - 0.5))
    print(f"voltage control: max |Q_ref - closed form| {np.max(np.abs(qref[on] - q_cf)):.2e}")
    assert np.max(np.abs(qref[on] - q_cf)) < 1e-12
    assert np.max(np.abs(qref[~on] - start["Q0"])) < 1e-15
    slope = k * p["K_iV"] * dv  # system pu per second
    lag = q_cf[-1] - qig[-1]
    print(f"voltage control: Q ramp lag {lag:.4e}, T_E * slope {p['T_E'] * slope:.4e}")
    assert lag == pytest.approx(p["T_E"] * slope, rel=0.02)
    assert pig[-1] == pytest.approx(start["P0"], abs=1e-5)


def test_weak_grid_thevenin_source_is_stable():
    """The unit behind a Thevenin source of short-circuit ratio 2 (X/R = 3, on its rating):
    V = E_s + Z I from the state-only Norton current, so the coupling has no algebraic loop.
    A dFR step settles to P0 + dFR (power balance) with no oscillation left."""
    k = k_rating()
    scr, xr, step, h = 2.0, 3.0, 0.01, 1e-3
    z = k / scr * complex(math.cos(math.atan(xr)), math.sin(math.atan(xr)))  # system pu
    op = checks.ig_operating_point(0.6, 0.2)
    v0 = complex(op["V_re"], op["V_im"])
    e_s = v0 - z * ((op["P0"] + 1j * op["Q0"]) / v0).conjugate()
    d = Driver(fmus.fmu_path(KIND))
    assert d.init(op) == OK
    rows = []
    for j in range(3000):
        t = j * h
        v = e_s + z * complex(d.get("I_re"), d.get("I_im"))
        assert d.set_reals({"V_re": v.real, "V_im": v.imag, "dFR": step if t >= 0.5 else 0.0}) == OK
        rows.append([t, d.get("P_IG"), d.get("f_meas")])
        assert d.step(t, h) == OK, d.last_error()
    d.free()
    t, pig, f = np.array(rows).T
    late = t >= 2.5
    miss = pig[-1] - op["P0"] - step
    print(f"weak grid: P_IG - (P0 + dFR) {miss:.2e}, ptp late {np.ptp(pig[late]):.2e}")
    assert pig[-1] == pytest.approx(op["P0"] + step, abs=1e-6)
    assert np.ptp(pig[late]) < 1e-7
    assert np.max(np.abs(f - 1)) < 1e-3
