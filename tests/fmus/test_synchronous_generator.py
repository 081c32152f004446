"""SynchronousGenerator FMU against closed forms and the paper's transfer function (19).

References: t_g(s) of (19) with Table II time constants (evaluated directly, numpy), the
power balance of the machine (P_m = P_e + R_s |I|^2 at equilibrium), the Norton admittance
k / (R_s + jX''_d), and the ramp-rate limit r_l.
"""

from __future__ import annotations

import math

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
from sanitize import assert_abuse_clean

from orchestrator.cosim import fmus
from orchestrator.cosim.linearize import linearize
from orchestrator.microgrid import checks

KIND = "SynchronousGenerator"
PAR = None


def params():
    global PAR
    if PAR is None:
        PAR = fmus.start_values(KIND, "parameter")
    return PAR


def t_g(s, p):
    """Prime mover (19), evaluated at complex s."""
    return (
        (s * p["T3"] + 1)
        / (s**2 * p["T1"] * p["T2"] + s * p["T1"] + 1)
        * (s * p["T4"] + 1)
        / ((s * p["T5"] + 1) * (s * p["T6"] + 1))
    )


@pytest.mark.parametrize("interface", ["CoSimulation", "ModelExchange"])
def test_flat_run(interface):
    # P0 = 0.6, Q0 = 0.2 on the rating, V0 = 1.0, 10 s against a fixed source
    r = checks.flat_run_sg(interface, stop=10.0)
    assert r.drift["speed deviation [pu]"] < 1e-9, r.drift
    assert r.drift["dP_e [pu]"] < 1e-7, r.drift


def test_initial_power_balance_and_norton_admittance():
    start = checks.sg_operating_point(0.6, 0.2)
    d = Driver(fmus.fmu_path(KIND))
    assert d.init(start) == OK, d.last_error()
    p = params()
    k = p["S_rated"] / p["S_base"]
    # closed form: P_m = P_e + R_s |I|^2 (machine base), |I| = |S| / V
    i2 = 0.6**2 + 0.2**2
    assert d.get("P_m") / k == pytest.approx(0.6 + p["Rs"] * i2, abs=1e-12)
    assert d.get("P_e") == pytest.approx(start["P0"], abs=1e-12)
    assert d.get("Q_e") == pytest.approx(start["Q0"], abs=1e-12)
    y = k / complex(p["Rs"], p["Xppd"])
    assert d.get("G_N") == pytest.approx(y.real, abs=1e-14)
    assert d.get("B_N") == pytest.approx(y.imag, abs=1e-14)
    d.free()


@pytest.mark.parametrize("interface", ["CS", "ME"])
def test_norton_current_has_no_feedthrough_in_the_c_code(interface):
    """Change V between two fmi2GetReal calls without a step: the Norton current, speed and
    P_m (states only) read the same; P_e and Q_e (which depend on V) change.  Every output
    whose declared dependencies leave V out keeps its value: the XML tells the truth."""
    d = Driver(fmus.fmu_path(KIND), interface)
    assert d.init(checks.sg_operating_point(0.6, 0.2)) == OK, d.last_error()
    check_voltage_feedthrough(d, ("I_re", "I_im", "omega", "P_m"), ("P_e", "Q_e"))
    d.free()


def test_norton_current_depends_on_states_only():
    md = read_model_description(str(fmus.fmu_path(KIND)))
    index = {i + 1: v for i, v in enumerate(md.modelVariables)}
    for unknown in md.outputs:
        if unknown.variable.name in {"I_re", "I_im", "omega", "P_m"}:
            deps = unknown.dependencies
            assert deps, unknown.variable.name
            assert all(d.causality == "local" for d in deps), unknown.variable.name
            assert not any(d.name.startswith("V_") for d in deps)
    assert index  # the table is not empty


def test_governor_matches_tg_of_eq19():
    """Small-signal dFR -> P_m from the ME interface's linearization (central finite
    differences of fmi2GetDerivatives / fmi2GetReal) against t_g(s) of (19).

    The droop loop is opened (m = 1e9) so the response is the prime mover alone; dFR and
    P_m are both on the system base, so the base conversion cancels.
    """
    start = {**checks.sg_operating_point(0.6, 0.2), "m": 1e9}
    lin = linearize(fmus.fmu_path(KIND), inputs=["dFR"], outputs=["P_m"], start=start)
    p = params()
    w = np.logspace(-2, 2, 20)
    s = 1j * w
    A, B, C, D = lin.A, lin.B, lin.C, lin.D
    g = np.array([(C @ np.linalg.solve(si * np.eye(len(A)) - A, B) + D)[0, 0] for si in s])
    ref = t_g(s, p)
    mag_err = np.abs(np.abs(g) / np.abs(ref) - 1)
    phase_err = np.degrees(np.abs(np.angle(g / ref)))
    print(f"governor: max |mag err| {mag_err.max():.2e}, max phase err {phase_err.max():.2e} deg")
    assert mag_err.max() < 0.01
    assert phase_err.max() < 1.0


def _dfr_step(t_step, value, stop):
    """An fmpy input signal: dFR jumps from 0 to value at t_step."""
    sig = np.array(
        [(0.0, 0.0), (t_step, 0.0), (t_step, value), (stop, value)],
        dtype=[("time", float), ("dFR", float)],
    )
    return sig


def test_initial_dfr_is_an_equilibrium():
    """A non-zero dFR at initialization is absorbed by the reference: still flat."""
    start = {**checks.sg_operating_point(0.6, 0.2), "dFR": 0.01}
    res = simulate_fmu(
        str(fmus.fmu_path(KIND)),
        start_values=start,
        stop_time=2.0,
        output_interval=1e-2,
        output=["P_m", "omega"],
    )
    assert np.ptp(res["P_m"]) < 1e-12 and np.max(np.abs(res["omega"] - 1)) < 1e-12


def test_droop_closed_loop_steady_state():
    """With the droop on, a dFR step raises P_m by dFR at the end against a fixed source
    (infinite bus: the speed returns to 1, so the droop term vanishes in steady state)."""
    start = checks.sg_operating_point(0.6, 0.2)
    dfr = 0.001  # small: the ramp limit stays inactive
    res = simulate_fmu(
        str(fmus.fmu_path(KIND)),
        start_values=start,
        input=_dfr_step(1.0, dfr, 30.0),
        stop_time=30.0,
        step_size=1e-3,
        output_interval=0.1,
        output=["P_m", "omega"],
    )
    assert res["P_m"][-1] - res["P_m"][0] == pytest.approx(dfr, rel=1e-4)
    assert abs(res["omega"][-1] - 1.0) < 1e-8
    assert np.max(np.abs(res["omega"] - 1.0)) > 1e-7  # the rotor did move


def test_ramp_rate_limit_holds():
    """A large dFR step: dP_m/dt never exceeds r_l (pu of S_rated per second), and P_m ends
    at the new reference."""
    start = checks.sg_operating_point(0.3, 0.1)
    p = params()
    k = p["S_rated"] / p["S_base"]
    step_machine = 0.3  # pu of the rating
    res = simulate_fmu(
        str(fmus.fmu_path(KIND)),
        start_values={**start, "m": 1e9},
        input=_dfr_step(0.5, step_machine * k, 12.0),
        stop_time=12.0,
        step_size=1e-3,
        output_interval=1e-3,
        output=["P_m"],
    )
    pm = res["P_m"] / k
    slope = np.diff(pm) / np.diff(res["time"])
    print(f"ramp: max slope {slope.max():.6f} pu/s (r_l = {p['r_l']})")
    assert slope.max() <= p["r_l"] * (1 + 1e-9)
    assert slope.max() > 0.99 * p["r_l"]  # the limit is reached: the test exercises it
    pm0 = 0.3 + p["Rs"] * (0.3**2 + 0.1**2)
    assert pm[-1] == pytest.approx(pm0 + step_machine, abs=1e-3)


def test_rating_conversion():
    """Doubling S_rated at the same system-pu operating point halves the machine loading;
    the interface stays in system pu (P_e unchanged, Norton admittance doubled)."""
    start = checks.sg_operating_point(0.6, 0.2)
    p = params()
    d1, d2 = Driver(fmus.fmu_path(KIND)), Driver(fmus.fmu_path(KIND))
    assert d1.init(start) == OK
    assert d2.init({**start, "S_rated": 2 * p["S_rated"]}) == OK
    assert d2.get("P_e") == pytest.approx(d1.get("P_e"), abs=1e-12)
    assert d2.get("G_N") == pytest.approx(2 * d1.get("G_N"), rel=1e-12)
    k2 = 2 * p["S_rated"] / p["S_base"]
    i2 = (start["P0"] ** 2 + start["Q0"] ** 2) / k2**2
    assert d2.get("P_m") / k2 == pytest.approx(start["P0"] / k2 + p["Rs"] * i2, abs=1e-12)
    d1.free()
    d2.free()


BAD = {
    "T1": -0.16,
    "T6": 0.0,
    "M": math.nan,
    "Ta": math.inf,
    "r_l": 0.0,
    "Xppd": 0.5,  # > X'_d: cross-check in model_validate
    "Tppqo": 10.0,  # > T'_qo
    "S_rated": -1.0,
    "V0": 0.0,
}


def test_bad_parameters_and_misuse():
    assert abuse(KIND, BAD) == []


def test_bad_input_is_sanitizer_clean(tmp_path):
    assert_abuse_clean(KIND, tmp_path, BAD)


def test_nan_voltage_during_run_is_an_error():
    d = Driver(fmus.fmu_path(KIND))
    assert d.init(checks.sg_operating_point()) == OK
    assert d.step(0.0, 1e-3) == OK
    assert d.set("V_re", math.nan) >= 3
    assert "V_re" in d.last_error()
    d.free()


def test_swing_initial_acceleration():
    """A step in mechanical power: d(speed)/dt = dP/M at once (ME derivatives; dP on the
    machine base, M = 2H)."""
    import ctypes

    d = Driver(fmus.fmu_path(KIND), interface="ME")
    assert d.init(checks.sg_operating_point()) == OK
    assert d.raw["fmi2EnterContinuousTimeMode"](d.c) == OK
    n = len(d.md.derivatives)
    names = [u.variable.derivative.name for u in d.md.derivatives]
    x = (ctypes.c_double * n)()
    assert d.raw["fmi2GetContinuousStates"](d.c, x, n) == OK
    dx0 = (ctypes.c_double * n)()
    assert d.raw["fmi2GetDerivatives"](d.c, dx0, n) == OK
    dp = 0.05  # pu of the rating
    x[names.index("Pmech")] += dp
    assert d.raw["fmi2SetContinuousStates"](d.c, x, n) == OK
    dx = (ctypes.c_double * n)()
    assert d.raw["fmi2GetDerivatives"](d.c, dx, n) == OK
    accel = dx[names.index("w")] - dx0[names.index("w")]
    assert accel == pytest.approx(dp / params()["M"], rel=0.01)
    d.free()


def test_four_instances_in_one_process_are_independent():
    """Four instances with different parameters stepped together give the results of four
    runs each alone (no shared state)."""
    cases = [{"M": 2.0}, {"M": 3.0, "D": 0.5}, {"m": 0.2}, {"T1": 0.3}]
    dfr = 0.002

    def run(instances):
        out = {}
        for k, d in instances:
            assert d.init({**checks.sg_operating_point(), **cases[k]}) == OK
        for j in range(400):
            for _, d in instances:
                if j == 50:
                    assert d.set("dFR", dfr) == OK
                assert d.step(j * 1e-3, 1e-3) == OK
        for k, d in instances:
            out[k] = (d.get("omega"), d.get("P_m"), d.get("P_e"))
            d.free()
        return out

    together = run([(k, Driver(fmus.fmu_path(KIND))) for k in range(4)])
    alone = {}
    for k in range(4):
        alone.update(run([(k, Driver(fmus.fmu_path(KIND)))]))
    assert together == alone
    assert len({v for v in together.values()}) == 4  # the parameters do matter


def test_libcosim_steps_it_like_fmpy():
    """libcosim (libcosimpy) loads the FMU and steps it for 1 s: same outputs as fmpy's
    Co-Simulation run with the same step to 1e-12."""
    need_libcosim()
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    start = {**checks.sg_operating_point(), "dFR": 0.01}  # absorbed: a step at t = 0.2 s
    path = str(fmus.fmu_path(KIND))
    md = read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    outs = ["omega", "P_m", "P_e", "Q_e", "I_re", "I_im"]
    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_step_size(step_size=int(1e6))
    idx = ex.add_local_slave(CosimLocalSlave(fmu_path=path, instance_name="sg"))
    for name, value in start.items():
        ex.real_initial_value(idx, vr[name], value)
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    from libcosimpy.CosimManipulator import CosimManipulator

    man = CosimManipulator.create_override()
    ex.add_manipulator(man)
    lc = []
    for k in range(1000):
        if k == 200:
            man.slave_real_values(idx, [vr["dFR"]], [0.02])
        ex.step()
        lc.append(obs.last_real_values(idx, [vr[o] for o in outs]))
    ex.stop()
    d = Driver(fmus.fmu_path(KIND))
    assert d.init(start) == OK
    ours = []
    for k in range(1000):
        if k == 200:
            assert d.set("dFR", 0.02) == OK
        assert d.step(k * 1e-3, 1e-3) == OK
        ours.append([d.get(o) for o in outs])
    d.free()
    np.testing.assert_allclose(np.array(lc), np.array(ours), rtol=0, atol=1e-12)
    assert np.ptp(np.array(ours)[:, 1]) > 1e-3  # P_m moved: the comparison is not trivial
