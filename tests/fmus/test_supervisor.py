"""Supervisor FMU against python-control simulations of the same transfer functions.

References (independent of the FMU's C code):

* SFC shares, paper (21)-(23) without the local PFC/IRE terms, built as python-control
  transfer functions from Table II: ``-alpha_g SFC(s)`` and
  ``-(beta_i + s T_L gamma_i / (s T_H + 1)) SFC(s)`` with
  ``SFC(s) = (s P_f + I_f) / (s (s T_L + 1))``, driven by the centre-of-inertia deviation (13)
  computed here from the SG speeds with weights ``M_g S_rated_g``.  Co-Simulation holds the
  inputs over each communication step, so the reference is the exact zero-order-hold
  discretization (``control.sample_system(..., "zoh")``) simulated by
  ``control.forced_response``.
* FFC step responses: ``control.forced_response`` of the continuous transfer functions S_g(s)
  and H_i(s) (built after (28)-(29) with Table II time constants and a made-up p(s)) to the
  NR-initiating step.
* Stability: ``numpy.roots`` of the denominator against the FMU's Routh test.

Tolerances are relative to the peak of each reference signal (1e-6).
"""

from __future__ import annotations

import ctypes
import math
from pathlib import Path

import control
import numpy as np
import pytest
from conftest import need_libcosim
from fmi_driver import ERROR, OK, Driver
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi2 import fmi2EventInfo
from fmpy.validation import validate_fmu
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from orchestrator.cosim import fmus
from orchestrator.microgrid import supervisor as sup

KIND = "Supervisor"
REL_TOL = 1e-6  # relative to the peak of the reference

# Table II
P_F, I_F, T_L, T_H, T_S = 1.0, 2.0, 0.58, 0.01, 0.5
ALPHA = [0.15] * 4
BETA = [0.10] * 4
GAMMA = [0.30, 0.30, 0.20, 0.20]
TG = dict(T1=0.16, T2=0.03, T3=0.017, T4=0.13, T5=0.08, T6=0.031)
T_E = 0.03
s = control.tf("s")


@pytest.fixture(scope="module")
def unzip():
    return extract(str(fmus.fmu_path(KIND)))


@pytest.fixture(scope="module")
def md():
    return read_model_description(str(fmus.fmu_path(KIND)))


def driver(unzip, interface="CS") -> Driver:
    return Driver(fmus.fmu_path(KIND), interface, unzip=unzip)


def get_reals(d: Driver, names: list[str]) -> np.ndarray:
    refs = (ctypes.c_uint * len(names))(*[d.vr[n] for n in names])
    out = (ctypes.c_double * len(names))()
    st_ = d.raw["fmi2GetReal"](d.c, refs, len(names), out)
    assert st_ == OK, d.last_error()
    return np.array(out[:])


class RawSetter:
    """fmpy-style setReal/setInteger on a Driver's raw instance (for sup.apply_delivery)."""

    def __init__(self, d: Driver):
        self.d = d

    def _set(self, fname, ctype, refs, values):
        st_ = self.d.raw[fname](
            self.d.c, (ctypes.c_uint * len(refs))(*refs), len(refs), (ctype * len(refs))(*values)
        )
        if st_ != OK:
            raise RuntimeError(f"{fname}: status {st_}: {self.d.last_error()}")

    def setReal(self, refs, values):  # noqa: N802 (fmpy's name)
        self._set("fmi2SetReal", ctypes.c_double, refs, values)

    def setInteger(self, refs, values):  # noqa: N802
        self._set("fmi2SetInteger", ctypes.c_int, refs, values)


def sfc_tf():
    return (P_F * s + I_F) / (s * (T_L * s + 1))


def t_g(T1, T2, T3, T4, T5, T6):
    """Prime mover (19)."""
    return (
        (T3 * s + 1) / (T1 * T2 * s**2 + T1 * s + 1) * (T4 * s + 1) / ((T5 * s + 1) * (T6 * s + 1))
    )


def p_model(k=0.2, tz=0.5, tp=0.3, tz2=0.05, tp2=0.02):
    """A made-up load-demand response p(s) (biproper, second order) standing in for (16)."""
    return k * (tz * s + 1) * (tz2 * s + 1) / ((tp * s + 1) * (tp2 * s + 1))


def ffc_sg_tf(g: int, p) -> control.TransferFunction:
    """S_g(s) of (28) with an extra (0.01 s + 1)^-2 to make it proper (order 7)."""
    tg = dict(TG, T1=TG["T1"] * (1 + 0.2 * g))
    return control.minreal(
        ALPHA[g] * p / ((T_L * s + 1) * t_g(**tg) * (0.01 * s + 1) ** 2), verbose=False
    )


def ffc_ig_tf(i: int, p) -> control.TransferFunction:
    """H_i(s) of (29) (biproper, order 4)."""
    te = T_E * (1 + 0.1 * i)
    return control.minreal(
        (BETA[i] + s * T_L * GAMMA[i] / (s * T_H + 1)) * p * (te * s + 1) / (T_L * s + 1),
        verbose=False,
    )


SG_OUT = [f"{n}[{g}]" for n in ("dFR_sg", "sfc_sg", "ffc_sg") for g in range(1, 5)]
IG_OUT = [f"{n}[{i}]" for n in ("dFR_ig", "sfc_ig", "ffc_ig") for i in range(1, 5)]


def rel_err(y, ref) -> float:
    peak = np.max(np.abs(ref))
    assert peak > 0
    return float(np.max(np.abs(y - ref)) / peak)


# ------------------------------------------------------------------ interfaces


def test_model_description_is_valid_and_sizes_are_structural(md):
    assert validate_fmu(str(fmus.fmu_path(KIND))) == []
    assert sup.sizes() == {"G": 4, "I": 4, "NOP": 2, "NC": 8}
    names = {v.name for v in md.modelVariables}
    for n in (
        "alpha[4]",
        "beta[4]",
        "gamma[4]",
        "omega[4]",
        "nr[2]",
        "op_id[2]",
        "S_num[2,4,9]",
        "S_den[2,4,8]",
        "H_num[2,4,9]",
        "H_den[2,4,8]",
        "f_coi",
        "df",
        "dFR_sg[4]",
        "dFR_ig[4]",
        "sfc_sg[4]",
        "ffc_sg[4]",
        "sfc_ig[4]",
        "ffc_ig[4]",
    ):
        assert n in names, n
    assert "S_num[1,1,10]" not in names and "S_den[1,1,9]" not in names
    var = {v.name: v for v in md.modelVariables}
    assert var["S_num[1,1,1]"].variability == "tunable"
    assert var["op_id[1]"].type == "Integer" and var["op_id[1]"].variability == "tunable"


@pytest.mark.parametrize("interface", ["CoSimulation", "ModelExchange"])
def test_simulates_cs_and_me(interface):
    # a step of 0.01 pu in SG 1's speed, continuous SFC: both interfaces against the
    # python-control step response of -alpha_1 SFC(s) w_1 / sum(w)
    res = simulate_fmu(
        str(fmus.fmu_path(KIND)),
        fmi_type=interface,
        start_values={"omega[1]": 1.01, "sampled": False},
        stop_time=3.0,
        step_size=1e-3,
        output_interval=1e-2,
        output=["df", "sfc_sg[1]"],
        solver="CVode",
        relative_tolerance=1e-10,
    )
    t = res["time"]
    assert np.allclose(res["df"], 0.01 / 4, rtol=0, atol=1e-15)
    ref = control.forced_response(-ALPHA[0] * sfc_tf() * 0.01 / 4, t, np.ones_like(t)).outputs
    # measured: CS 1.9e-13, ME (CVode, rtol 1e-10) 6.0e-8
    assert rel_err(res["sfc_sg[1]"], ref) < REL_TOL


def test_libcosim_loads_and_steps_it(md):
    need_libcosim()
    from libcosimpy.CosimEnums import CosimExecutionState  # noqa: F401
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    ex = CosimExecution.from_step_size(step_size=int(1e-3 * 1e9))
    idx = ex.add_local_slave(
        CosimLocalSlave(fmu_path=str(fmus.fmu_path(KIND)), instance_name="sup")
    )
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    assert ex.real_initial_value(idx, vr["omega[2]"], 0.99)
    assert ex.boolean_initial_value(idx, vr["sampled"], False)
    assert ex.simulate_until(int(1.0 * 1e9))
    df, sfc = obs.last_real_values(idx, [vr["df"], vr["sfc_sg[2]"]])
    assert df == pytest.approx(-0.01 / 4, abs=1e-15)
    ref = control.forced_response(
        -ALPHA[1] * sfc_tf() * (-0.01 / 4), [0.0, 1.0], [1.0, 1.0]
    ).outputs[-1]
    assert sfc == pytest.approx(ref, rel=1e-6)


def test_flat_run_registered():
    from orchestrator.microgrid import checks

    for interface in ("CoSimulation", "ModelExchange"):
        r = checks.FLAT_RUNS[KIND](interface)
        assert r.ok, r.drift


def test_flat_run_can_fail():
    """The flat run's outputs are not zero by construction: every dFR holds its FFC gain,
    and speeds that only an unweighted mean calls nominal (the COI (13) weighs by M S_rated)
    move the SFC and fail the run."""
    from orchestrator.microgrid import checks

    start, expected = checks.supervisor_flat_case()
    assert min(abs(v) for k, v in expected.items() if k != "df") > 0.005
    w = [start[f"M[{k}]"] * start[f"S_rated[{k}]"] for k in range(1, 5)]
    assert len(set(w)) == 4  # unequal weights: the weighting matters
    omega = [1.0 + 0.01, 1.0 - 0.01, 1.0 + 0.01, 1.0 - 0.01]  # unweighted mean 1
    r = checks.flat_run_supervisor("CoSimulation", stop=2.0, omega=omega)
    assert not r.ok, r.drift
    assert r.drift["df [pu]"] > 1e-4, r.drift


# ------------------------------------------------------- frequency-deviation path


def test_coi_and_sfc_response_to_speed_inputs_continuous(unzip):
    """Each SFC output against python-control with the sampling off."""
    h, n = 1e-3, 4000
    M = [2.0, 3.0, 1.5, 2.5]
    SR = [0.42, 0.30, 0.50, 0.46]
    w = np.array(M) * np.array(SR)
    t = np.arange(n) * h
    rng = np.random.default_rng(5)
    # smooth but distinct speed trajectories, held over each communication step
    omega = np.array(
        [
            1 + 0.004 * np.sin(2 * np.pi * f * t + ph) * (1 - np.exp(-t / 0.3))
            for f, ph in zip(rng.uniform(0.2, 3, 4), rng.uniform(0, 2 * np.pi, 4), strict=True)
        ]
    )
    d = driver(unzip)
    start = {"sampled": False}
    start.update({f"M[{g + 1}]": M[g] for g in range(4)})
    start.update({f"S_rated[{g + 1}]": SR[g] for g in range(4)})
    assert d.init(start) == OK, d.last_error()
    names = SG_OUT + IG_OUT + ["df", "f_coi"]
    out = np.zeros((n, len(names)))
    omega_names = [f"omega[{g + 1}]" for g in range(4)]
    for k in range(n):
        # u_k is held over [t_k, t_k + h]; the SFC outputs depend on the states only
        assert d.set_reals(dict(zip(omega_names, omega[:, k], strict=True))) == OK
        out[k] = get_reals(d, names)
        assert d.step(t[k], h) == OK, d.last_error()
    d.free()
    col = {nm: out[:, j] for j, nm in enumerate(names)}

    # (13), weights M_g S_rated_g
    df = (w @ (omega - 1.0)) / w.sum()
    assert np.max(np.abs(col["df"] - df)) < 1e-15
    assert np.max(np.abs(col["f_coi"] - 1.0 - df)) < 1e-15

    errs = {}
    for g in range(4):
        ref_tf = -ALPHA[g] * sfc_tf()
        ref = control.forced_response(control.sample_system(ref_tf, h, "zoh"), U=df).outputs
        errs[f"sfc_sg[{g + 1}]"] = rel_err(col[f"sfc_sg[{g + 1}]"], ref)
        errs[f"dFR_sg[{g + 1}]"] = rel_err(col[f"dFR_sg[{g + 1}]"], ref)
        assert np.all(col[f"ffc_sg[{g + 1}]"] == 0.0)
    for i in range(4):
        ref_tf = -(BETA[i] + s * T_L * GAMMA[i] / (s * T_H + 1)) * sfc_tf()
        ref = control.forced_response(control.sample_system(ref_tf, h, "zoh"), U=df).outputs
        errs[f"sfc_ig[{i + 1}]"] = rel_err(col[f"sfc_ig[{i + 1}]"], ref)
        errs[f"dFR_ig[{i + 1}]"] = rel_err(col[f"dFR_ig[{i + 1}]"], ref)
    print("relative errors (df path):", {k: f"{v:.2e}" for k, v in errs.items()})
    assert max(errs.values()) < REL_TOL, errs


# ------------------------------------------------------------------- FFC path


def nr_step_case():
    """Slot 1: S_g and H_i for every DG (orders 7 and 4); slot 2: other p(s)."""
    p1, p2 = p_model(), p_model(k=-0.15, tz=0.2, tp=0.6, tz2=0.1, tp2=0.04)
    slot1 = ([ffc_sg_tf(g, p1) for g in range(4)], [ffc_ig_tf(i, p1) for i in range(4)])
    slot2 = ([ffc_sg_tf(g, p2) for g in range(4)], [ffc_ig_tf(i, p2) for i in range(4)])
    return slot1, slot2


def run_cs(unzip, start, n, h, actions=None, names=SG_OUT + IG_OUT, interface="CS"):
    """Step a CS instance; actions[k](d) runs at t_k before the step."""
    d = driver(unzip, interface)
    assert d.init(start) == OK, d.last_error()
    out = np.zeros((n + 1, len(names)))
    for k in range(n):
        if actions and k in actions:
            actions[k](d)
        out[k] = get_reals(d, names)
        assert d.step(k * h, h) == OK, d.last_error()
    out[n] = get_reals(d, names)
    d.free()
    return {nm: out[:, j] for j, nm in enumerate(names)}


def step_ref(tf, t, t_on):
    """Response of tf to a unit step at t_on (exact shift of the continuous response)."""
    y = np.zeros_like(t)
    on = t >= t_on - 1e-12
    y[on] = control.forced_response(tf, t[on] - t[on][0], np.ones(on.sum())).outputs
    return y


def test_ffc_step_response_continuous(unzip):
    """Each FFC output's response to an NR step equals python-control's."""
    (sg1, ig1), _ = nr_step_case()
    assert max(len(control.poles(x)) for x in sg1) == 7
    h, n = 1e-3, 3000
    start = {"sampled": False, "nr[1]": 1.0}  # the step is at t = 0
    start.update(sup.slot_parameters(1, sg1, ig1))
    col = run_cs(unzip, start, n, h)
    t = np.arange(n + 1) * h
    errs = {}
    for g in range(4):
        ref = step_ref(sg1[g], t, 0.0)
        errs[f"ffc_sg[{g + 1}]"] = rel_err(col[f"ffc_sg[{g + 1}]"], ref)
        errs[f"dFR_sg[{g + 1}]"] = rel_err(col[f"dFR_sg[{g + 1}]"], ref)
    for i in range(4):
        ref = step_ref(ig1[i], t, 0.0)
        errs[f"ffc_ig[{i + 1}]"] = rel_err(col[f"ffc_ig[{i + 1}]"], ref)
        errs[f"dFR_ig[{i + 1}]"] = rel_err(col[f"dFR_ig[{i + 1}]"], ref)
    print("relative errors (NR path):", {k: f"{v:.2e}" for k, v in errs.items()})
    assert max(errs.values()) < REL_TOL, errs
    # the biproper H_i responds at once: y(0+) = H_i(inf)
    assert col["ffc_ig[1]"][0] == pytest.approx(float(ig1[0].num[0][0][0] / ig1[0].den[0][0][0]))


def run_me(unzip, start, n, h, actions=None, names=SG_OUT + IG_OUT):
    """Model Exchange with a fixed-step RK4 written here; actions[k](d) run in event mode
    at t_k, after which the continuous states are read again (see the README protocol)."""
    d = driver(unzip, "ME")
    assert d.init(start) == OK, d.last_error()
    nx = sum(1 for v in d.md.modelVariables if v.name.startswith("der("))
    x = (ctypes.c_double * nx)()
    dx = (ctypes.c_double * nx)()
    info = fmi2EventInfo()
    raw = d.raw

    def event_update():
        assert raw["fmi2NewDiscreteStates"](d.c, ctypes.byref(info)) == OK, d.last_error()
        assert not info.nextEventTimeDefined  # sampling is off here
        assert raw["fmi2EnterContinuousTimeMode"](d.c) == OK
        assert raw["fmi2GetContinuousStates"](d.c, x, nx) == OK

    def f(t, xv):
        assert raw["fmi2SetTime"](d.c, t) == OK
        x[:] = xv
        assert raw["fmi2SetContinuousStates"](d.c, x, nx) == OK
        assert raw["fmi2GetDerivatives"](d.c, dx, nx) == OK, d.last_error()
        return np.array(dx[:])

    event_update()
    xv = np.array(x[:])
    out = np.zeros((n + 1, len(names)))
    for k in range(n + 1):
        t = k * h
        if actions and k in actions:
            assert raw["fmi2SetTime"](d.c, t) == OK
            x[:] = xv
            assert raw["fmi2SetContinuousStates"](d.c, x, nx) == OK
            assert raw["fmi2EnterEventMode"](d.c) == OK
            actions[k](d)
            event_update()
            xv = np.array(x[:])
        f(t, xv)
        out[k] = get_reals(d, names)
        if k == n:
            break
        k1 = f(t, xv)
        k2 = f(t + h / 2, xv + h / 2 * k1)
        k3 = f(t + h / 2, xv + h / 2 * k2)
        k4 = f(t + h, xv + h * k3)
        xv = xv + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    d.free()
    return {nm: out[:, j] for j, nm in enumerate(names)}


@pytest.mark.parametrize("interface", ["CS", "ME"])
def test_coefficient_delivery_takes_effect_at_event_and_slots_superpose(unzip, interface):
    """Slot 1: A from the start, NR at 0.2 s; a new set B delivered at 1.5 s (event), its
    NR at 2.0 s.  Slot 2: C delivered at 0.6 s, NR at 0.8 s, overlapping both."""
    (sgA, igA), (sgC, igC) = nr_step_case()
    p3 = p_model(k=0.1, tz=0.1, tp=0.25, tz2=0.02, tp2=0.05)
    sgB, igB = [ffc_sg_tf(g, p3) for g in range(4)], [ffc_ig_tf(i, p3) for i in range(4)]
    # CS: 1 ms communication steps, 0.1 ms RK4 sub-steps; ME: RK4 of this file at 0.25 ms
    h, t_end = (1e-3, 3.0) if interface == "CS" else (2.5e-4, 2.5)
    n = round(t_end / h)
    start = {"sampled": False}
    start.update(sup.slot_parameters(1, sgA, igA))

    def deliver(slot, op, sg, ig):
        def act(d):
            before = get_reals(d, SG_OUT + IG_OUT)
            sup.apply_delivery(RawSetter(d), d.vr, sup.delivery_steps(slot, op, sg, ig))
            after = get_reals(d, SG_OUT + IG_OUT)
            # bumpless: the delivery alone does not move any output
            assert np.max(np.abs(after - before)) < 1e-15, np.max(np.abs(after - before))

        return act

    def nr(slot, v):
        return lambda d: d.set(f"nr[{slot}]", v)

    schedule = {
        0.2: nr(1, 1.0),
        0.6: deliver(2, 1, sgC, igC),
        0.8: nr(2, 1.0),
        1.5: deliver(1, 7, sgB, igB),
        2.0: nr(1, 1.0),
    }
    actions = {round(tk / h): act for tk, act in schedule.items()}
    run = run_cs if interface == "CS" else run_me
    col = run(unzip, start, n, h, actions)
    t = np.arange(n + 1) * h
    k15 = round(1.5 / h)
    errs = {}
    for kind, tfs_a, tfs_b, tfs_c in (("sg", sgA, sgB, sgC), ("ig", igA, igB, igC)):
        for k in range(4):
            yA = step_ref(tfs_a[k], t, 0.2)
            # slot 1 holds A's output at 1.5 s from then on, B starts at 2.0 s
            y1 = np.where(t < 1.5 - 1e-12, yA, yA[k15]) + step_ref(tfs_b[k], t, 2.0)
            y2 = step_ref(tfs_c[k], t, 0.8)
            ref = y1 + y2
            got = col[f"ffc_{kind}[{k + 1}]"]
            errs[f"ffc_{kind}[{k + 1}]"] = rel_err(got, ref)
            # the new set takes effect from the delivery on, not before
            early = np.max(np.abs(got[:k15] - (yA + y2)[:k15])) / np.max(np.abs(ref))
            assert early < REL_TOL
    print(
        f"relative errors (delivery + superposition, {interface}):",
        {k: f"{v:.2e}" for k, v in errs.items()},
    )
    assert max(errs.values()) < REL_TOL, errs


def test_coefficients_without_commit_stay_pending(unzip):
    (sg1, ig1), _ = nr_step_case()
    d = driver(unzip)
    assert d.init({"sampled": False, "nr[1]": 1.0}) == OK
    assert d.step(0.0, 0.1) == OK
    assert d.set_reals(sup.slot_parameters(1, sg1, ig1)) == OK
    assert d.step(0.1, 0.1) == OK
    assert get_reals(d, ["ffc_sg[1]", "ffc_ig[1]"]).tolist() == [0.0, 0.0]
    assert d.set("op_id[1]", 3) == OK, d.last_error()
    assert d.step(0.2, 0.1) == OK
    assert abs(get_reals(d, ["ffc_ig[1]"])[0]) > 1e-3
    d.free()


# ------------------------------------------------------------------- sampling


def test_sampled_outputs_change_only_at_multiples_of_ts(unzip):
    """With sampling on, the SFC outputs are the continuous ones taken at k T_s and held."""
    h, n = 1e-2, 300
    t = np.arange(n + 1) * h
    omega1 = 1 + 0.003 * np.sin(2 * np.pi * 0.7 * t)

    def actions():
        return {k: (lambda d, k=k: d.set("omega[1]", omega1[k])) for k in range(n)}

    names = SG_OUT + IG_OUT
    held = run_cs(unzip, {}, n, h, actions(), names)
    cont = run_cs(unzip, {"sampled": False}, n, h, actions(), names)
    samples = np.round(t / T_S, 9) == np.round(t / T_S)  # 0, 0.5, 1.0, ...
    k_of = np.floor(t / T_S + 1e-9).astype(int)
    idx_sample = np.flatnonzero(samples)
    for nm in names:
        if nm.startswith("ffc"):
            assert np.all(held[nm] == 0.0)
            continue
        y = held[nm]
        changes = np.flatnonzero(np.diff(y) != 0.0) + 1
        assert set(changes) <= set(idx_sample), (nm, t[changes])
        assert len(changes) >= 5, nm
        # the held value is the continuous output at the last sample instant
        expect = cont[nm][idx_sample[k_of]]
        assert np.max(np.abs(y - expect)) <= 1e-13 * np.max(np.abs(cont[nm])), nm


def test_sample_instant_inside_a_communication_step(unzip):
    """Step 0.03 s does not divide T_s: the sample at 0.5 s is taken inside a step."""
    d = driver(unzip)
    c = driver(unzip)
    assert d.init({"omega[1]": 0.99}) == OK and c.init({"omega[1]": 0.99, "sampled": False}) == OK
    tt = 0.0
    while tt < 0.48 - 1e-12:
        assert d.step(tt, 0.03) == OK and c.step(tt, 0.03) == OK
        assert get_reals(d, ["sfc_sg[1]"])[0] == 0.0
        tt += 0.03
    assert c.step(tt, 0.5 - tt) == OK
    z05 = get_reals(c, ["sfc_sg[1]", "sfc_ig[1]"])
    assert d.step(tt, 0.03) == OK  # 0.48 -> 0.51
    got = get_reals(d, ["sfc_sg[1]", "sfc_ig[1]"])
    assert np.allclose(got, z05, rtol=1e-10, atol=0), (got, z05)
    d.free()
    c.free()


def test_sampling_in_model_exchange():
    """ME reports the sample instants as time events; the held values match CS."""
    kw = dict(start_values={"omega[1]": 0.99}, stop_time=2.0, output=["sfc_sg[1]", "sfc_ig[2]"])
    me = simulate_fmu(
        str(fmus.fmu_path(KIND)),
        fmi_type="ModelExchange",
        solver="CVode",
        relative_tolerance=1e-10,
        output_interval=0.01,
        **kw,
    )
    cs = simulate_fmu(
        str(fmus.fmu_path(KIND)),
        fmi_type="CoSimulation",
        step_size=0.01,
        output_interval=0.01,
        **kw,
    )
    for res in (me, cs):
        t, y = res["time"], res["sfc_sg[1]"]
        jumps = t[1:][np.diff(y) != 0.0]
        assert len(jumps) >= 3
        assert np.allclose(jumps / T_S, np.round(jumps / T_S), atol=1e-9), jumps
    for k in (1, 2, 3):
        ym = me["sfc_ig[2]"][np.searchsorted(me["time"], k * T_S + 0.005)]
        yc = cs["sfc_ig[2]"][np.searchsorted(cs["time"], k * T_S + 0.005)]
        assert ym == pytest.approx(yc, rel=1e-6)


# ------------------------------------------------------------------- bad input


def init_error(unzip, start) -> str:
    d = driver(unzip)
    st_ = d.init(start)
    msg = d.last_error()
    # the instance stays usable for the calls allowed in the error state
    if st_ >= ERROR:
        assert d.step(0.0, 1e-3) >= ERROR
    d.free()
    assert st_ >= ERROR, f"accepted {start}"
    return msg


def coeffs(num_desc, den_desc, dg="sg", index=2, slot=1):
    """Raw coefficient parameters (bypassing the helper's own checks)."""
    nn, dn = ("S_num", "S_den") if dg == "sg" else ("H_num", "H_den")
    num = list(num_desc[::-1])
    den = list(den_desc[::-1])
    assert den[0] == 1.0
    out = {f"{nn}[{slot},{index},{c + 1}]": v for c, v in enumerate(num)}
    out.update({f"{dn}[{slot},{index},{c}]": v for c, v in enumerate(den) if c >= 1})
    return out


@pytest.mark.parametrize(
    "num,den,dg,expect",
    [
        ([1.0], [-0.5, 1.0], "sg", ["SG 2, slot 1", "S_den[1,2,1]", "not stable"]),
        ([1.0], [3.0, 1.0, 1.0, 1.0], "ig", ["IG 2, slot 1", "H_den[1,2,1..3]", "Routh"]),
        ([1.0], [1.0, 0.0, 1.0], "sg", ["SG 2, slot 1", "S_den[1,2,1]", "not stable"]),
        ([1.0, 0.0, 0.0], [0.2, 1.0], "ig", ["IG 2, slot 1", "improper", "H_num[1,2,3]"]),
        ([1.0], [1e-320, 1.0, 1.0], "sg", ["SG 2, slot 1", "S_den[1,2,2]", "not finite"]),
    ],
)
def test_bad_coefficient_sets_at_initialization(unzip, num, den, dg, expect):
    msg = init_error(unzip, coeffs(num, den, dg))
    for e in expect:
        assert e in msg, (e, msg)


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_non_finite_coefficient_is_rejected(unzip, value):
    d = driver(unzip)
    assert d.set("H_num[2,3,4]", value) >= ERROR
    assert "H_num[2,3,4]" in d.last_error() and "finite" in d.last_error()
    d.free()
    d = driver(unzip)
    assert d.init({}) == OK
    assert d.set("S_den[1,1,1]", value) >= ERROR
    assert "S_den[1,1,1]" in d.last_error()
    d.free()


def test_unstable_set_committed_during_a_run_is_an_error(unzip):
    d = driver(unzip)
    assert d.init({"nr[2]": 1.0}) == OK
    assert d.step(0.0, 0.01) == OK
    assert d.set_reals(coeffs([1.0], [2.0, -0.1, 1.0], "ig", index=4, slot=2)) == OK  # pending
    assert d.set("op_id[2]", 1) >= ERROR
    msg = d.last_error()
    assert "IG 4, slot 2" in msg and "H_den[2,4,1]" in msg, msg
    assert "commit of op_id[2] = 1 at t = 0.01 rejected" in msg, msg
    assert d.step(0.01, 0.01) >= ERROR  # error state: no more steps, no crash
    d.free()


def test_wrong_number_of_coefficients(unzip, md):
    """The representation is fixed-size (NC = 8): a 9th-order set cannot be expressed.

    It is refused three ways: the Python helper raises for an order above NC; names like
    ``S_den[1,1,9]`` or ``S_num[1,1,10]`` do not exist in the model description; and a value
    reference past the last variable is refused by fmi2SetReal (and one that lands on an
    output, e.g. right after the coefficient blocks' neighbours, cannot be set)."""
    too_long = control.tf([1.0], np.poly(-np.arange(1.0, 10.0)))
    with pytest.raises(ValueError, match="order 9"):
        sup.tf_coefficients(too_long)
    with pytest.raises(ValueError, match="improper"):
        sup.tf_coefficients(([1.0, 0.0, 0.0], [1.0, 1.0]))
    with pytest.raises(ValueError, match="not stable"):
        sup.tf_coefficients(([1.0], [1.0, -1.0]))
    names = {v.name for v in md.modelVariables}
    assert "S_den[1,1,9]" not in names and "S_num[1,1,10]" not in names
    d = driver(unzip)
    n_vars = len(md.modelVariables)
    refs = (ctypes.c_uint * 1)(n_vars)
    assert d.raw["fmi2SetReal"](d.c, refs, 1, (ctypes.c_double * 1)(1.0)) >= ERROR
    assert "unknown value reference" in d.last_error()
    d.free()
    d = driver(unzip)
    last_h = max(v.valueReference for v in md.modelVariables if v.name.startswith("H_den"))
    nxt = next(v for v in md.modelVariables if v.valueReference == last_h + 1)
    assert nxt.name == "op_id[1]"  # an Integer: a Real set on it is refused
    refs = (ctypes.c_uint * 1)(last_h + 1)
    assert d.raw["fmi2SetReal"](d.c, refs, 1, (ctypes.c_double * 1)(1.0)) >= ERROR
    assert "not of type Real" in d.last_error()
    d.free()


@pytest.mark.parametrize(
    "start,expect",
    [
        ({"alpha[1]": 0.2}, ["sum(alpha) + sum(beta) = 1", "1.05"]),
        ({"beta[3]": 0.05}, ["sum(alpha) + sum(beta) = 1", "0.95"]),
        ({"gamma[2]": 0.25}, ["sum(gamma) = 1", "0.95"]),
        ({"alpha[1]": 0.15 + 2e-9}, ["sum(alpha) + sum(beta) = 1"]),
    ],
)
def test_participation_factor_sums(unzip, start, expect):
    msg = init_error(unzip, start)
    for e in expect:
        assert e in msg, (e, msg)


def test_participation_sums_within_tolerance_are_accepted(unzip):
    d = driver(unzip)
    assert d.init({"alpha[1]": 0.15 + 5e-10, "gamma[4]": 0.2 - 5e-10}) == OK, d.last_error()
    d.free()


@pytest.mark.parametrize(
    "name,value",
    [
        ("T_L", 0.0),
        ("T_H", -0.01),
        ("T_s", 0.0),
        ("M[3]", 0.0),
        ("S_rated[2]", -1.0),
        ("P_f", -1.0),
        ("I_f", -0.5),
        ("alpha[1]", -0.1),
        ("gamma[1]", 1.5),
        ("h_int", 0.0),
    ],
)
def test_scalar_parameters_are_checked(unzip, name, value):
    d = driver(unzip)
    assert d.set(name, value) >= ERROR
    assert name in d.last_error()
    d.free()


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    st.lists(st.floats(0.01, 3.0), min_size=1, max_size=8),
    st.lists(st.floats(-1.0, 1.0), min_size=8, max_size=8),
)
def test_routh_test_agrees_with_numpy_roots(unzip, coef, perturb):
    """Random positive denominators: the FMU accepts exactly those numpy finds stable."""
    den_asc = [1.0] + [c * (1 + 0.9 * p) for c, p in zip(coef, perturb, strict=False)]
    roots = np.roots(den_asc[::-1])
    margin = np.max(roots.real)
    if abs(margin) < 1e-6:  # too close to the axis to call
        return
    d = driver(unzip)
    start = {f"H_den[1,1,{c}]": v for c, v in enumerate(den_asc) if c >= 1}
    start["H_num[1,1,1]"] = 1.0
    st_ = d.init(start)
    d.free()
    assert (st_ == OK) == (margin < 0), (den_asc, roots, st_)


def test_bad_input_is_sanitizer_clean(tmp_path):
    from sanitize import run_sanitized, sanitized_fmu

    fmu_dir = sanitized_fmu(KIND, tmp_path)
    here = str(Path(__file__).parents[1])
    script = f"""
import sys, math, ctypes
sys.path.insert(0, {here!r})
from fmi_driver import Driver, OK, ERROR
from orchestrator.cosim import fmus
from orchestrator.microgrid import supervisor as sup
fmu = fmus.fmu_path("Supervisor")


class RawSetter:
    def __init__(self, d):
        self.d = d

    def setReal(self, refs, values):
        n = len(refs)
        st = self.d.raw["fmi2SetReal"](
            self.d.c, (ctypes.c_uint * n)(*refs), n, (ctypes.c_double * n)(*values))
        assert st == OK, self.d.last_error()

    def setInteger(self, refs, values):
        n = len(refs)
        st = self.d.raw["fmi2SetInteger"](
            self.d.c, (ctypes.c_uint * n)(*refs), n, (ctypes.c_int * n)(*values))
        assert st == OK, self.d.last_error()


# (num, den) pairs: python-control (scipy) cannot be loaded under the ASan preload
good = sup.slot_parameters(1, [([1.0], [0.1, 1.0])] * 4, [([0.5, 1.0], [0.04, 0.4, 1.0])] * 4)
bad = [
    {{"S_den[1,2,1]": -0.5}},
    {{"H_den[1,2,1]": 1.0, "H_den[1,2,2]": 1.0, "H_den[1,2,3]": 3.0}},
    {{"H_num[1,2,3]": 1.0, "H_den[1,2,1]": 0.2}},
    {{"S_den[1,2,2]": 1e-320, "S_den[1,2,1]": 1.0}},
    {{"alpha[1]": 0.3}},
    {{"gamma[1]": 0.9}},
]
for start in bad:
    d = Driver(fmu, "CS")
    assert d.init(start) >= ERROR, start
    assert d.last_error()
    assert d.step(0.0, 1e-3) >= ERROR
    d.free()
for v in (math.nan, math.inf):
    d = Driver(fmu, "CS")
    assert d.set("S_num[2,4,9]", v) >= ERROR
    d.free()
# a run with sampling, deliveries and a bad commit, CS and ME
for interface in ("CS", "ME"):
    d = Driver(fmu, interface)
    assert d.init(good) == OK, d.last_error()
    if interface == "CS":
        t = 0.0
        for k in range(300):
            d.set("omega[1]", 1.0 + 0.001 * math.sin(k * 0.01))
            if k == 10:
                d.set("nr[1]", 1.0)
            if k == 150:
                steps = sup.delivery_steps(1, 2, [([1.0], [1.0, 1.0])] * 4, [])
                sup.apply_delivery(RawSetter(d), d.vr, steps)
            assert d.step(t, 0.01) == OK, d.last_error()
            t += 0.01
    d.set_reals({{"S_den[2,1,1]": -1.0}})
    assert d.set("op_id[2]", 5) >= ERROR
    refs = (ctypes.c_uint * 1)(len(d.md.modelVariables) + 3)
    assert d.raw["fmi2SetReal"](d.c, refs, 1, (ctypes.c_double * 1)(1.0)) >= ERROR
    d.free()
print("done")
"""
    res = run_sanitized(script, fmu_dir)
    assert "done" in res.stdout


@st.composite
def stable_filter(draw):
    """A random proper, stable SISO filter of order 0..8: real poles and complex pairs in
    -0.5 .. -60 1/s (damping >= 0.1), zeros anywhere, biproper or strictly proper."""
    n = draw(st.integers(0, 8))
    poles: list[complex] = []
    while len(poles) < n:
        if n - len(poles) >= 2 and draw(st.booleans()):
            wn = draw(st.floats(0.5, 60.0))
            zeta = draw(st.floats(0.1, 0.99))
            wd = wn * math.sqrt(1 - zeta**2)
            poles += [complex(-zeta * wn, wd), complex(-zeta * wn, -wd)]
        else:
            poles.append(complex(-draw(st.floats(0.5, 60.0)), 0.0))
    m = draw(st.integers(0, n))
    zeros = [draw(st.floats(-40.0, 40.0)) for _ in range(m)]
    gain = draw(st.floats(0.05, 2.0)) * (1 if draw(st.booleans()) else -1)
    den = np.real(np.poly(poles)) if poles else np.array([1.0])
    num = gain * (np.poly(zeros) if zeros else np.array([1.0])) * den[-1]  # DC-ish scaling
    return control.tf(num, den)


@settings(
    max_examples=6,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(st.lists(stable_filter(), min_size=16, max_size=16))
def test_random_stable_filters_match_python_control(unzip, filters):
    """16 random filters at once (2 slots x 8 DGs), NR steps at 0 s (slot 1) and 0.3 s
    (slot 2): every ffc output against control.forced_response."""
    sg = [filters[0:4], filters[8:12]]
    ig = [filters[4:8], filters[12:16]]
    start = {"sampled": False, "nr[1]": 1.0}
    start.update(sup.slot_parameters(1, sg[0], ig[0]))
    start.update(sup.slot_parameters(2, sg[1], ig[1]))
    h, n = 1e-3, 1500
    col = run_cs(unzip, start, n, h, {300: lambda d: d.set("nr[2]", 1.0)})
    t = np.arange(n + 1) * h
    for kind, tfs in (("sg", sg), ("ig", ig)):
        for k in range(4):
            ref = step_ref(tfs[0][k], t, 0.0) + step_ref(tfs[1][k], t, 0.3)
            err = rel_err(col[f"ffc_{kind}[{k + 1}]"], ref)
            assert err < REL_TOL, (kind, k, err, tfs[0][k], tfs[1][k])


def test_fmu_state_restores_committed_sets_and_offsets(unzip):
    """fmi2GetFMUstate/SetFMUstate take the active filters, offsets and op_id with them."""
    (sgA, igA), _ = nr_step_case()
    sgB = [1 / (0.2 * s + 1)] * 4
    d = driver(unzip)
    start = {"sampled": False, "nr[1]": 1.0}
    start.update(sup.slot_parameters(1, sgA, igA))
    assert d.init(start) == OK
    t = 0.0
    for _ in range(50):
        assert d.step(t, 0.01) == OK
        t += 0.01
    state = ctypes.c_void_p()
    assert d.raw["fmi2GetFMUstate"](d.c, ctypes.byref(state)) == OK

    def continue_run(deliver):
        if deliver:
            sup.apply_delivery(RawSetter(d), d.vr, sup.delivery_steps(1, 1, sgB, []))
            d.set("nr[1]", 1.0)
        tt = t
        for _ in range(30):
            assert d.step(tt, 0.01) == OK
            tt += 0.01
        return get_reals(d, SG_OUT + IG_OUT)

    y_plain = continue_run(False)
    assert d.raw["fmi2SetFMUstate"](d.c, state) == OK
    y_new = continue_run(True)
    assert d.raw["fmi2SetFMUstate"](d.c, state) == OK
    assert d.get("op_id[1]") == 0
    y_plain2 = continue_run(False)
    assert d.raw["fmi2SetFMUstate"](d.c, state) == OK
    y_new2 = continue_run(True)  # the same op number commits again after the restore
    assert np.array_equal(y_plain, y_plain2)
    assert np.array_equal(y_new, y_new2)
    assert np.max(np.abs(y_new - y_plain)) > 1e-3
    assert d.raw["fmi2FreeFMUstate"](d.c, ctypes.byref(state)) == OK
    d.free()


def build_variant(tmp_path: Path, dims: dict[str, int]) -> Path:
    """Build the Supervisor with other structural sizes from the repository's sources.

    The only size-specific line of model.toml is gamma's Table II start list (I = 4); it is
    replaced by the uniform 1/I here."""
    import subprocess
    import sys
    import zipfile

    from fmpy import platform

    root = Path(__file__).resolve().parents[2] / "fmus"
    src = tmp_path / "Supervisor"
    src.mkdir()
    toml = (root / "Supervisor" / "model.toml").read_text()
    assert toml.count("start = [0.30, 0.30, 0.20, 0.20]") == 1
    toml = toml.replace("start = [0.30, 0.30, 0.20, 0.20]", f"start = {1.0 / dims['I']!r}")
    (src / "model.toml").write_text(toml)
    for f in ("model.c", "model.h"):
        (src / f).write_text((root / "Supervisor" / f).read_text())
    gen = tmp_path / "gen"
    args = [f"--dim={k}={v}" for k, v in dims.items()]
    subprocess.run(
        [sys.executable, str(root / "codegen.py"), str(src / "model.toml"), str(gen), *args],
        check=True,
    )
    so = tmp_path / "Supervisor.so"
    common = root / "common"
    subprocess.run(
        ["gcc", "-shared", "-fPIC", "-fvisibility=hidden", "-O2", "-std=c99", "-Wall", "-Wextra",
         "-Wpedantic", "-Werror", f"-I{gen}", f"-I{src}", f"-I{common}", f"-I{common / 'fmi2'}",
         str(common / "runtime.c"), str(common / "fmi2Functions.c"), str(src / "model.c"),
         "-o", str(so), "-lm"],
        check=True,
    )  # fmt: skip
    fmu = tmp_path / "Supervisor.fmu"
    with zipfile.ZipFile(fmu, "w") as zf:
        zf.write(gen / "modelDescription.xml", "modelDescription.xml")
        zf.write(so, f"binaries/{platform}/Supervisor.so")
    return fmu


def test_structural_sizes_are_not_hard_wired(tmp_path):
    """G = 2, I = 3, NOP = 3, NC = 4: the same sources, checked against python-control."""
    dims = {"G": 2, "I": 3, "NOP": 3, "NC": 4, "NC1": 5}
    fmu = build_variant(tmp_path, dims)
    md_v = read_model_description(str(fmu))
    names = {v.name for v in md_v.modelVariables}
    assert {"omega[2]", "dFR_ig[3]", "nr[3]", "S_num[3,2,5]", "H_den[3,3,4]"} <= names
    assert not {"omega[3]", "dFR_ig[4]", "nr[4]", "S_num[1,1,6]", "H_den[1,1,5]"} & names
    h_filter = (0.3 * s + 1) / ((0.1 * s + 1) * (0.05 * s + 1))
    start = {"sampled": False, "alpha[1]": 0.2, "alpha[2]": 0.2}
    start.update({f"beta[{i}]": 0.2 for i in (1, 2, 3)})
    start.update(sup.ffc_parameters(h_filter, "ig", 3, 3, nc=4))
    d = Driver(fmu, "CS")
    assert d.init(start) == OK, d.last_error()
    assert d.set("omega[2]", 0.995) == OK and d.set("nr[3]", 1.0) == OK
    h, n = 1e-3, 1000
    out = []
    for k in range(n):
        out.append(get_reals(d, ["sfc_sg[1]", "ffc_ig[3]", "sfc_ig[2]"]))
        assert d.step(k * h, h) == OK
    out.append(get_reals(d, ["sfc_sg[1]", "ffc_ig[3]", "sfc_ig[2]"]))
    d.free()
    out = np.array(out)
    t = np.arange(n + 1) * h
    df = -0.005 / 2  # equal weights M S_rated for the two SGs
    one = np.ones_like(t)
    ref_sg = control.forced_response(-0.2 * sfc_tf() * df, t, one).outputs
    ref_ig = control.forced_response(
        -(0.2 + s * T_L * (1 / 3) / (s * T_H + 1)) * sfc_tf() * df, t, one
    ).outputs
    assert rel_err(out[:, 0], ref_sg) < REL_TOL
    assert rel_err(out[:, 1], step_ref(h_filter, t, 0.0)) < REL_TOL
    assert rel_err(out[:, 2], ref_ig) < REL_TOL
    # a 5th-order filter does not fit NC = 4
    with pytest.raises(ValueError, match="order 5"):
        sup.ffc_parameters(control.tf([1.0], np.poly(-np.arange(1.0, 6.0))), "sg", 1, 1, nc=4)
