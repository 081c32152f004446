"""The order of the master's coupling on a system with a closed-form solution.

Two complex first-order lags a and b (``T x' = u - x``, state-only outputs) coupled through
an algebraic unit (``ua = s g yb``, ``ub = s g ya``, direct feedthrough): the test units of
``tests/fmus_test_units/`` (``units.c``, built here with the project's compiler flags),
which integrate their lag exactly for an input that is linear in a step, so the only error
of a run is the master's coupling.  The coupled system is linear, ``z' = M(s) z`` with
``z = (x_a, x_b)``, and its exact solution is ``expm(M t) z0``, piecewise when an event
switches ``s`` (evaluated by the eigen-decomposition of M, checked against scipy's
expm).  Its slow mode turns at 2.79 rad/s and decays at 1.39 1/s, so the inputs change in
angle and in magnitude within a step; the rotating inputs turn at the slow mode's rate.

Checked: ``"rotation"`` is first order in h, ``"difference"`` and ``"derotated"`` second
order; across a switching the differences restart (without the restart the extrapolated
jump makes them first order, ten times off); the Jacobi ordering sees an event one step
late and, with the coupling unit's inputs extrapolated too, is otherwise second order; the
step after a switching taken in parts (``event_substeps``) is closer to the closed form; the
two engines agree (to 1e-12, in fact bit for bit) on every method and ordering, through a
switching; bad extrapolation settings are refused alike by both.
"""

from __future__ import annotations

import dataclasses
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

from orchestrator.cosim.master import (
    Component,
    Connection,
    Event,
    ExtrapolatedInput,
    Master,
    RotatingInput,
)

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "fmus_test_units"))
import build as test_units  # noqa: E402

T_A, T_B = 0.1, 0.15  # s
G = 0.9 * np.exp(0.4j)
OMEGA_B = 2 * np.pi * 60
Z0 = np.array([1.0 + 0j, 0.5j])
STEPS = (0.01, 0.005, 0.0025)
T_EVENT, S_AFTER = 0.5, 0.3  # the switching: s goes from 1 to 0.3 at 0.5 s
STOP = 1.0
RECORD = [(u, f"x_{p}") for u in "ab" for p in ("re", "im")]


def matrix(s: float) -> np.ndarray:
    return np.array([[-1 / T_A, s * G / T_A], [s * G / T_B, -1 / T_B]])


SLOW = max(np.linalg.eigvals(matrix(1.0)), key=lambda lam: lam.real)
RATE = SLOW.imag / OMEGA_B  # pu: the rotating inputs turn with the slow mode


def modes(s: float, z_start: np.ndarray, t: np.ndarray) -> np.ndarray:
    """expm(M(s) t) z_start for every t (rows), by the eigen-decomposition of M(s)."""
    lam, vec = np.linalg.eig(matrix(s))
    c = np.linalg.solve(vec, z_start)
    return (np.exp(np.outer(t, lam)) * c) @ vec.T


def exact(t: np.ndarray, t_event: float | None) -> np.ndarray:
    """z(t) of the coupled lags, s switching from 1 to S_AFTER at t_event (None: never)."""
    z = modes(1.0, Z0, t)
    if t_event is not None:
        after = t > t_event
        z_event = modes(1.0, Z0, np.array([t_event]))[0]
        z[after] = modes(S_AFTER, z_event, t[after] - t_event)
    return z


@pytest.fixture(scope="module")
def units(tmp_path_factory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("test_units")
    return {kind: test_units.build(kind, out) for kind in test_units.KINDS}


def master(units, h, method, ordering="feedthrough", link_inputs=False, engine="python", parts=1):
    """The coupled lags with the given coupling (``link_inputs``: the coupling unit's inputs
    extrapolated as well; ``parts``: the step after an event point taken in that many)."""
    comps = [
        Component("a", units["Lag"], {"T": T_A, "x0_re": Z0[0].real, "x0_im": Z0[0].imag}),
        Component("b", units["Lag"], {"T": T_B, "x0_re": Z0[1].real, "x0_im": Z0[1].imag}),
        Component(
            "link",
            units["Link"],
            {"ga_re": G.real, "ga_im": G.imag, "gb_re": G.real, "gb_im": G.imag, "rate": RATE},
        ),
    ]
    conns = [Connection(u, f"x_{p}", "link", f"y{u}_{p}") for u in "ab" for p in ("re", "im")]
    conns += [Connection("link", f"u{u}_{p}", u, f"u_{p}") for u in "ab" for p in ("re", "im")]
    rot = [RotatingInput(u, "u_re", "u_im", ("link", "r"), OMEGA_B) for u in "ab"]
    ext = (
        [ExtrapolatedInput("link", f"y{u}_{p}") for u in "ab" for p in ("re", "im")]
        if link_inputs
        else []
    )
    return Master(
        comps, conns, step=h, ordering=ordering, record=RECORD, rotating_inputs=rot,
        engine=engine, extrapolation=method, extrapolated_inputs=ext, event_substeps=parts,
    )  # fmt: skip


def error(
    units, h, method, ordering="feedthrough", link_inputs=False, switching=False, parts=1,
    first=False,
):  # fmt: skip
    """Largest |z - z_exact| over the run (with a switching: after it; ``first``: at the
    first point after it)."""
    events = [Event(T_EVENT, "link", "s", S_AFTER)] if switching else []
    r = master(units, h, method, ordering, link_inputs, parts=parts).run(STOP, events)
    assert r.ok, r.error
    t = r.data.index.to_numpy()
    x = r.data.to_numpy()
    z = np.stack([x[:, 0] + 1j * x[:, 1], x[:, 2] + 1j * x[:, 3]], axis=1)
    # the Jacobi ordering reads the outputs before the events: the lags see it at t_e + h
    t_event = (T_EVENT + (h if ordering == "jacobi" else 0.0)) if switching else None
    ref = exact(t, t_event)
    keep = t >= T_EVENT if switching else np.ones(len(t), dtype=bool)
    if first:
        keep = t == t[t > T_EVENT][0]
    return float(np.max(np.abs(z - ref)[keep]))


def orders(errs: list[float]) -> np.ndarray:
    """log2 of the error ratios of successive halvings of h."""
    return np.log2(np.array(errs[:-1]) / np.array(errs[1:]))


def test_the_closed_form_is_the_matrix_exponential():
    t = np.array([0.0, 0.3, 0.5, 0.8])
    ref = [expm(matrix(1.0) * 0.3) @ Z0, expm(matrix(S_AFTER) * 0.3) @ expm(matrix(1.0) * 0.5) @ Z0]
    np.testing.assert_allclose(exact(t, T_EVENT)[[1, 3]], ref, rtol=1e-12)
    np.testing.assert_allclose(exact(t, None)[0], Z0, rtol=0, atol=1e-15)


def test_rotation_is_first_order_and_the_differences_second_order(units):
    errs = {m: [error(units, h, m) for h in STEPS] for m in ("rotation", "difference", "derotated")}
    print({m: [f"{e:.3g}" for e in v] for m, v in errs.items()})
    assert np.all(np.abs(orders(errs["rotation"]) - 1.0) < 0.1), errs["rotation"]
    for m in ("difference", "derotated"):
        assert np.all(orders(errs[m]) >= 1.8), (m, errs[m])
        assert errs[m][-1] < 0.1 * errs["rotation"][-1]


@pytest.mark.parametrize("method", ["difference", "derotated"])
def test_a_switching_restarts_the_difference(units, method):
    """s drops from 1 to 0.3 at 0.5 s: the coupling's outputs jump.  The difference that
    would span the jump is not taken (the first step after it uses the rotation alone), so
    the error after the switching stays second order; an extrapolated jump would overshoot
    by O(h) (it did: 7.5e-3, 3.9e-3, 2.0e-3 with the restart taken out)."""
    errs = [error(units, h, method, switching=True) for h in STEPS]
    print(method, [f"{e:.3g}" for e in errs])
    assert np.all(orders(errs) >= 1.8), errs
    assert errs[0] < 1e-3


@pytest.mark.parametrize("method", ["difference", "derotated"])
def test_the_step_after_a_switching_in_parts_is_closer_to_the_closed_form(units, method):
    """``event_substeps``: the step that starts at the switching is taken in parts, so the
    first part, whose line has no history (the restart), is shorter.  Against the closed
    form, the error at the first point after the switching falls (measured: derotated
    4.29e-4 -> 3.00e-4 with two parts, 2.76e-4 with three, at h = 10 ms), and the error
    after the switching stays second order."""
    whole = [error(units, h, method, switching=True, first=True) for h in STEPS]
    for parts in (2, 3):
        split = [error(units, h, method, switching=True, parts=parts, first=True) for h in STEPS]
        print(method, parts, [f"{e:.3g}" for e in whole], [f"{e:.3g}" for e in split])
        assert all(s < 0.85 * w for s, w in zip(split, whole, strict=True)), (split, whole)
        after = [error(units, h, method, switching=True, parts=parts) for h in STEPS]
        assert np.all(orders(after) >= 1.8), after


def test_the_parts_are_steps_that_record_nothing(units):
    events = [Event(T_EVENT, "link", "s", S_AFTER), Event(0.7123, "link", "s", 1.0)]
    for engine in ("python", "compiled"):
        whole = master(units, 0.01, "derotated", engine=engine).run(STOP, events)
        split = master(units, 0.01, "derotated", engine=engine, parts=3).run(STOP, events)
        assert whole.ok and split.ok, (whole.error, split.error)
        # 100 steps of the grid, one more for the off-grid event, two more after each event
        assert (whole.steps, split.steps) == (101, 105)
        assert split.data.index.equals(whole.data.index)  # the grid's points only
        assert len(split.data) == 101
        before = whole.data.index <= T_EVENT  # the same run up to the first event
        assert split.data[before].equals(whole.data[before])
        assert not np.allclose(split.data.to_numpy(), whole.data.to_numpy(), rtol=0, atol=1e-7)


@pytest.mark.parametrize("engine", ["python", "compiled"])
def test_a_unit_that_cannot_vary_its_step_is_not_split(units, tmp_path, engine):
    """canHandleVariableCommunicationStepSize = false: the master refuses to take a step of
    that unit in parts (naming it) and runs it with the steps whole."""
    fixed = tmp_path / "LagFixed.fmu"
    with zipfile.ZipFile(units["Lag"]) as src, zipfile.ZipFile(fixed, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                flag = b'canHandleVariableCommunicationStepSize="true"'
                assert flag in data
                data = data.replace(flag, b'canHandleVariableCommunicationStepSize="false"')
            dst.writestr(item, data)
    m = master(units, 0.01, "derotated", engine=engine, parts=2)
    m.components[0] = dataclasses.replace(m.components[0], fmu=fixed)
    events = [Event(T_EVENT, "link", "s", S_AFTER)]
    with pytest.raises(ValueError, match=r"event_substeps = 2: a declare\(s\) canHandleVariable"):
        m.run(STOP, events)
    m.event_substeps = 1
    r = m.run(STOP, events)
    assert r.ok and r.steps == 100, (r.error, r.steps)


@pytest.mark.parametrize("method", ["difference", "derotated"])
def test_jacobi_sees_an_event_one_step_late_and_is_otherwise_second_order(units, method):
    """Jacobi reads every output before it sets inputs and events: the lags get the
    switching's effect at t_e + h, and the coupling unit's outputs are those of its inputs
    one step back unless these are extrapolated too (then its outputs at t_k are those of
    the inputs extrapolated to t_k).  Against the closed form with the switching at
    t_e + h, that is second order; its restart comes one point after the event."""
    errs = [error(units, h, method, "jacobi", link_inputs=True, switching=True) for h in STEPS]
    lagging = [error(units, h, method, "jacobi", switching=True) for h in STEPS]
    print(method, [f"{e:.3g}" for e in errs], "without the link's inputs", lagging)
    assert np.all(orders(errs) >= 1.8), errs
    assert np.all(np.abs(orders(lagging) - 1.0) < 0.15), lagging


@pytest.mark.parametrize(
    ("method", "ordering", "link_inputs", "parts"),
    [
        ("rotation", "feedthrough", False, 1),
        ("difference", "feedthrough", True, 1),
        ("derotated", "feedthrough", True, 1),
        ("derotated", "jacobi", True, 1),
        ("derotated", "feedthrough", True, 3),
        ("difference", "jacobi", True, 2),
    ],
)
def test_the_engines_agree(units, method, ordering, link_inputs, parts):
    """The compiled core (fmus/core/mgcore_extrap.c) and the Python engine
    (orchestrator/cosim/extrapolation.py) compute the same lines, restart included, and
    split the steps after the events alike (fmus/core/mgcore_step.c)."""
    events = [Event(T_EVENT, "link", "s", S_AFTER), Event(0.7123, "link", "s", 0.6)]
    runs = [
        master(units, 0.005, method, ordering, link_inputs, engine=e, parts=parts).run(STOP, events)
        for e in ("python", "compiled")
    ]
    assert runs[0].steps == runs[1].steps == 201 + 2 * (parts - 1)
    assert all(r.ok for r in runs), [r.error for r in runs]
    diff = np.max(np.abs(runs[0].data.to_numpy() - runs[1].data.to_numpy()))
    print(method, ordering, "max |python - compiled| =", diff)
    assert diff <= 1e-12
    assert runs[0].data.index.equals(runs[1].data.index)
    # the run moves: the comparison is not of two constants
    assert np.ptp(runs[0].data.to_numpy(), axis=0).min() > 0.01


@pytest.mark.parametrize("engine", ["python", "compiled"])
def test_bad_extrapolation_settings_are_refused(units, engine):
    with pytest.raises(ValueError, match="extrapolation = 'spline' must be one of"):
        master(units, 0.01, "spline", engine=engine)
    with pytest.raises(ValueError, match="extrapolated_inputs need extrapolation"):
        master(units, 0.01, "rotation", link_inputs=True, engine=engine)
    m = master(units, 0.01, "difference", engine=engine)
    m.extrapolated_inputs = [ExtrapolatedInput("link", "s")]  # fed by no connection
    with pytest.raises(ValueError, match="extrapolated input link.s must be fed by zero-delay"):
        m.run(STOP)
    m.extrapolated_inputs = [ExtrapolatedInput("a", "u_re")]  # also in a rotating pair
    with pytest.raises(ValueError, match="a.u_re is extrapolated twice"):
        m.run(STOP)
    m.extrapolated_inputs = [ExtrapolatedInput("a", "x_re")]  # an output
    with pytest.raises(ValueError, match="must be fed by zero-delay"):
        m.run(STOP)
    for parts in (0, 65, 1.5, True, "2"):
        with pytest.raises(ValueError, match=f"event_substeps = {parts!r} must be an integer"):
            master(units, 0.01, "derotated", engine=engine, parts=parts)
