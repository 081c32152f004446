"""The master on FMUs that no code of the project's FMU pipeline produced, FMI 2.0 and 3.0,
with both engines.

The units (tests/third_party_fmus/: a two-channel lag, a gain with Int32 and Boolean
outputs, a bouncing ball with state events) are checked against closed forms written here
from their equations (the lag's exponential, the gain's formula, the ball's parabolas and
bounce times), not against the code under test; the criterion is a relative difference
<= 1e-9 (max |a - b| over the column's max |b|).  The compiled engine against the Python
engine (the reference loop): the same FMI calls with the same values, so every recorded
value, the error and the FMI 3.0 counts are expected to be equal to the last bit (the
criterion asked for is <= 1e-12 relative).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from fmpy.validation import validate_fmu

from orchestrator.cosim.fmi import open_unit
from orchestrator.cosim.master import (
    ENGINES,
    Component,
    Connection,
    Event,
    Master,
    RotatingInput,
)

VERSIONS = (2, 3)


def rel(a, b) -> float:
    """max |a - b| / max |b| (columns of one quantity)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    scale = np.max(np.abs(b))
    return float(np.max(np.abs(a - b)) / (scale if scale > 0 else 1.0))


def engine_difference(a: pd.DataFrame, b: pd.DataFrame) -> float:
    """max |a - b| / max(|a|, |b|) over every recorded value (0 where both are 0)."""
    assert list(a.columns) == list(b.columns)
    np.testing.assert_array_equal(a.index.to_numpy(), b.index.to_numpy())
    x, y = a.to_numpy(dtype=float), b.to_numpy(dtype=float)
    scale = np.maximum(np.abs(x), np.abs(y))
    rel = np.where(scale > 0, np.abs(x - y) / np.where(scale > 0, scale, 1.0), 0.0)
    return float(rel.max()) if rel.size else 0.0


def both_engines(comps, conns, stop, events=(), label="", **kw):
    """Run with both engines; check that the compiled run is the Python engine's to the last
    bit (values, steps, error, FMI 3.0 counts) and return the Python engine's."""
    runs = {e: Master(comps, conns, engine=e, **kw).run(stop, list(events)) for e in ENGINES}
    py, co = runs["python"], runs["compiled"]
    diff = engine_difference(py.data, co.data)
    print(f"{label}: compiled vs python engine, {py.data.shape}, max relative difference {diff}")
    pd.testing.assert_frame_equal(py.data, co.data, check_exact=True)
    assert py.steps == co.steps
    assert (py.error is None) == (co.error is None)
    if py.error is not None:
        a, b = py.error.to_dict(), co.error.to_dict()
        # an FMI 2.0 logger's message is a printf format: fmpy's ctypes callback cannot
        # expand its arguments ("%s"), the core does (vsnprintf)
        if "%" in a["message"]:
            a.pop("message"), b.pop("message")
        assert a == b
    assert py.counts == co.counts
    return py


def test_the_test_units_validate(tp_fmus):
    for (name, version), path in tp_fmus.items():
        assert validate_fmu(str(path)) == [], (name, version)


@pytest.mark.parametrize("version", VERSIONS)
def test_lag_follows_its_exponential_and_an_array_element_set_by_an_event(tp_fmus, version):
    """y_i(t) = u_i + (x0_i - u_i) exp(-t / T); u[2] set to 2 at t = 0.5 by an event while
    u[1] is fed by a connection (FMI 3.0: one array, the element the event did not set
    keeps its value)."""
    T, h = 0.25, 0.01
    comps = [
        Component("lag", tp_fmus[("Lag", version)], {"T": T, "x0[2]": 0.5}),
        Component("src", tp_fmus[("Gain", version)], {"k": 1.0, "u": 0.75}),
    ]
    conns = [Connection("src", "y", "lag", "u[1]")]
    rec = [("lag", "y[1]"), ("lag", "y[2]"), ("lag", "u[2]")]
    r = both_engines(comps, conns, 1.0, [Event(0.5, "lag", "u[2]", 2.0)], f"lag FMI {version}",
                     step=h, record=rec)  # fmt: skip
    assert r.ok, r.error
    t = r.data.index.to_numpy()
    y1 = 0.75 + (0.0 - 0.75) * np.exp(-t / T)
    y2 = np.where(t <= 0.5, 0.5 * np.exp(-t / T), 0.0)
    x_05 = 0.5 * math.exp(-0.5 / T)
    y2 = np.where(t > 0.5, 2.0 + (x_05 - 2.0) * np.exp(-(t - 0.5) / T), y2)
    # the event at 0.5 sets u[2] before the step from 0.5: y[2] at 0.5 is still the old state
    e1, e2 = rel(r.data["lag.y[1]"], y1), rel(r.data["lag.y[2]"], y2)
    print(f"lag FMI {version}: max relative difference y[1] {e1:.3g}, y[2] {e2:.3g}")
    assert e1 <= 1e-9 and e2 <= 1e-9
    assert (r.data["lag.u[2]"][t >= 0.5] == 2.0).all() and (r.data["lag.u[2]"][t < 0.5] == 0).all()


def rotating_system(tp_fmus, version_lag, version_src=2):
    """A lag whose inputs (1, 0) turn at w = omega_b * rate inside each step."""
    g = tp_fmus[("Gain", version_src)]
    comps = [
        Component("lag", tp_fmus[("Lag", version_lag)], {"T": 0.2, "n_sub": 4}),
        Component("re", g, {"k": 1.0, "u": 1.0}),
        Component("im", g, {"k": 1.0, "u": 0.0}),
        Component("rate", g, {"k": 1.0, "u": 0.01}),
    ]
    conns = [Connection("re", "y", "lag", "u[1]"), Connection("im", "y", "lag", "u[2]")]
    rot = [RotatingInput("lag", "u[1]", "u[2]", ("rate", "y"), omega_b=10.0)]
    return comps, conns, rot


def lag_with_ramped_input(h: float, n: int, T: float, n_sub: int, u, du) -> np.ndarray:
    """The lag's documented substep rule, with its input u + du (t_s - t_k) on every
    substep: x(t_k) for k = 0..n."""
    x = np.zeros(2)
    out = [x.copy()]
    for k in range(n):
        t_k = k * h
        h_s = (h * (k + 1) - t_k) / n_sub
        a = math.exp(-h_s / T)
        for j in range(n_sub):
            t_s = t_k + j * h_s
            v = u + du * (t_s - t_k)
            x = v + (x - v) * a
        out.append(x.copy())
    return np.array(out)


def test_rotating_input_reaches_fmi3_through_intermediate_update_as_fmi2_derivatives(tp_fmus):
    """FMI 2.0: fmi2SetRealInputDerivatives (du = (-w im, w re) = (0, 0.1)); FMI 3.0: the
    callback sets u_k + du_k (t_s - t_k) at the unit's 3 internal points of each step."""
    h, stop = 0.01, 0.5
    runs = {}
    for v in VERSIONS:
        comps, conns, rot = rotating_system(tp_fmus, v)
        rec = [("lag", "y[1]"), ("lag", "y[2]")]
        runs[v] = both_engines(comps, conns, stop, (), f"rotating input FMI {v}", step=h,
                               record=rec, rotating_inputs=rot)  # fmt: skip
        assert runs[v].ok, runs[v].error
    n = len(runs[2].data) - 1
    ref = lag_with_ramped_input(h, n, 0.2, 4, np.array([1.0, 0.0]), np.array([0.0, 0.1]))
    for v in VERSIONS:
        e = rel(runs[v].data["lag.y[2]"], ref[:, 1])
        print(f"rotating input, FMI {v}: max relative difference of y[2] to the reference {e:.3g}")
        assert e <= 1e-9
        assert rel(runs[v].data["lag.y[1]"], ref[:, 0]) <= 1e-9
    assert runs[3].counts["lag"]["intermediate_updates"] == 3 * n
    # without the extrapolation y[2] stays 0: the reference exercises the term
    assert ref[-1, 1] > 1e-4


@pytest.mark.parametrize("versions", [(2, 2), (3, 3), (2, 3), (3, 2)])
def test_integer_and_boolean_connections(tp_fmus, versions):
    """lag.y[1] -> g.u; g.n (Int32) -> g2.offset, g.pos (Boolean) -> g2.invert, g.y -> g2.u:
    g.y = k u, g2.y = -(k2 g.y + floor(g.y)) while g.y > 0 (mixed FMI versions too)."""
    va, vb = versions
    k, k2, T = 3.0, 2.0, 0.25
    comps = [
        Component("lag", tp_fmus[("Lag", va)], {"T": T}),
        Component("g", tp_fmus[("Gain", vb)], {"k": k}),
        Component("g2", tp_fmus[("Gain", va)], {"k": k2}),
    ]
    conns = [
        Connection("lag", "y[1]", "g", "u"),
        Connection("g", "n", "g2", "offset"),
        Connection("g", "pos", "g2", "invert"),
        Connection("g", "y", "g2", "u"),
    ]
    rec = [("g", "y"), ("g", "n"), ("g", "pos"), ("g2", "y")]
    r = both_engines(comps, conns, 1.0, (), f"gain FMI {versions}", step=0.01, record=rec)
    assert r.ok, r.error
    t = r.data.index.to_numpy()
    y = k * (1.0 - np.exp(-t / T))
    n = np.floor(y)
    y2 = np.where(y > 0, -1.0, 1.0) * (k2 * y + n)
    e, e2 = rel(r.data["g.y"], y), rel(r.data["g2.y"], y2)
    print(f"gain FMI {versions}: max relative difference g.y {e:.3g}, g2.y {e2:.3g}")
    assert e <= 1e-9 and e2 <= 1e-9
    np.testing.assert_array_equal(r.data["g.n"], n)
    np.testing.assert_array_equal(r.data["g.pos"], (y > 0).astype(float))
    assert set(n) == {0.0, 1.0, 2.0}  # the Int32 link changes value during the run


def ball_closed_form(t: np.ndarray, h0=1.0, g=9.81, e=0.7, v_min=0.1):
    """h, v and the bounce count of the ball at the times t, from its flights' parabolas."""
    flights = [(0.0, h0, 0.0)]  # (start, height, upward speed) of each flight
    t_hit = math.sqrt(2 * h0 / g)
    speed = g * t_hit
    rest = None
    while True:
        speed *= e
        if speed < v_min:
            rest = t_hit
            break
        flights.append((t_hit, 0.0, speed))
        t_hit += 2 * speed / g
    h, v, n = np.zeros_like(t), np.zeros_like(t), np.zeros_like(t)
    for i, (t0, z0, s0) in enumerate(flights):
        on = t >= t0
        dt = t[on] - t0
        h[on] = z0 + s0 * dt - 0.5 * g * dt**2
        v[on] = s0 - g * dt
        n[on] = i
    on = t >= rest
    h[on], v[on], n[on] = 0.0, 0.0, len(flights)
    return h, v, n, rest


@pytest.mark.parametrize("version", VERSIONS)
def test_bouncing_ball_against_its_parabolas(tp_fmus, version):
    """FMI 2.0 handles each bounce inside its doStep; the FMI 3.0 unit returns early at the
    bounce, the master takes it through event mode and continues the step."""
    rec = [("ball", "h"), ("ball", "v"), ("ball", "bounces")]
    r = both_engines([Component("ball", tp_fmus[("Ball", version)])], [], 2.5, (),
                     f"ball FMI {version}", step=0.01, record=rec)  # fmt: skip
    assert r.ok, r.error
    t = r.data.index.to_numpy()
    h, v, n, rest = ball_closed_form(t)
    assert rest < 2.5 and n[-1] >= 5  # the run sees every bounce and the rest
    eh, ev = rel(r.data["ball.h"], h), rel(r.data["ball.v"], v)
    print(f"ball FMI {version}: max relative difference h {eh:.3g}, v {ev:.3g}")
    assert eh <= 1e-9 and ev <= 1e-9
    np.testing.assert_array_equal(r.data["ball.bounces"], n)
    if version == 3:  # one event mode after initialization, one per bounce
        assert r.counts["ball"]["event_mode"] == 1 + int(n[-1])


def test_fmu_state_get_and_set_in_the_unit_wrapper(tp_fmus):
    for version in VERSIONS:
        u = open_unit(Component("ball", tp_fmus[("Ball", version)]))
        try:
            u.setup(0.0, {})
            u.exit_initialization(0.0)
            u.step(0.0, 0.3)
            state = u.get_state()
            u.step(0.3, 0.4)
            after = (u.get_value("h"), u.get_value("v"), u.get_value("bounces"))
            u.set_state(state)
            assert u.get_value("h") != after[0]
            u.step(0.3, 0.4)
            assert (u.get_value("h"), u.get_value("v"), u.get_value("bounces")) == after
            assert after[2] == 1  # the replayed step holds the first bounce
            u.free_state(state)
        finally:
            u.free()


@pytest.mark.parametrize("version", VERSIONS)
def test_a_failing_unit_stops_both_engines_alike(tp_fmus, version):
    """lag -> gain with k = 3e9: the gain's Int32 output n = floor(y) overflows once y >= 2e9
    (1 - exp(-t / T) >= 2/3, t >= T ln 3 = 0.2747 s for T = 0.25 s) and its getter fails:
    the same call, time, status and rows in both engines."""
    comps = [
        Component("lag", tp_fmus[("Lag", version)], {"T": 0.25}),
        Component("g", tp_fmus[("Gain", version)], {"k": 3e9}),
        Component("src", tp_fmus[("Gain", version)], {"k": 1.0, "u": 1.0}),
    ]
    conns = [Connection("src", "y", "lag", "u[1]"), Connection("lag", "y[1]", "g", "u")]
    r = both_engines(comps, conns, 1.0, (), f"failure FMI {version}", step=0.01,
                     record=[("g", "y"), ("g", "n")])  # fmt: skip
    assert r.error is not None and r.error.component == "g" and r.error.status == 3
    assert r.error.time == pytest.approx(0.28) and r.error.call.startswith(
        "fmi3GetInt32(" if version == 3 else "fmi2GetInteger("
    )
    assert len(r.data) == 28  # t = 0 .. 0.27, recorded before the failing read at 0.28


def test_both_engines_refuse_alike(tp_fmus):
    """A rotating input of an FMI 3.0 unit that does not declare Intermediate Update for it
    (the gain's u), and a record of an element the unit does not have: one ValueError each,
    the same in both engines."""
    g3 = tp_fmus[("Gain", 3)]
    comps = [Component("a", g3, {"u": 1.0}), Component("b", g3), Component("r", g3)]
    conns = [Connection("a", "y", "b", "u")]
    rot = [RotatingInput("b", "u", "u", ("r", "y"), omega_b=1.0)]
    cases = [
        (dict(rotating_inputs=rot), r"rotating input b.u: an FMI 3.0 unit takes it through "
         r"Intermediate Update .* which this unit does not declare"),
        (dict(record=[("a", "label")]), r"component a has no variable 'label'"),
    ]  # fmt: skip
    for kw, message in cases:
        for engine in ENGINES:
            with pytest.raises(ValueError, match=message):
                Master(comps, conns, step=0.01, engine=engine, **kw).run(0.1)


@pytest.mark.parametrize("engine", ENGINES)
def test_bad_connections_are_named(tp_fmus, engine):
    ball, lag, gain = (tp_fmus[(n, 2)] for n in ("Ball", "Lag", "Gain"))
    comps = [Component("ball", ball), Component("lag", lag), Component("g", gain)]
    cases = [
        (
            Connection("ball", "v", "lag", "u[1]"),
            r"ball.v -> lag.u\[1\]: the units differ \(ball.v in 'm/s'",
        ),
        (Connection("g", "pos", "g", "u"), r"g.pos -> g.u: g.u is not a Boolean \(it is a Real\)"),
        (Connection("ball", "h", "lag", "y[1]"), r"lag.y\[1\] is not an input"),
        (Connection("ball", "h", "lag", "u"), r"no variable 'u'"),
    ]
    for conn, message in cases:
        with pytest.raises(ValueError, match=message):
            Master(comps, [conn], step=0.01, engine=engine).run(0.1)
    # FMI 3.0: the array's name alone is not an element, and the message says what is
    comps3 = [Component("ball", tp_fmus[("Ball", 3)]), Component("lag", tp_fmus[("Lag", 3)])]
    with pytest.raises(ValueError, match=r"no variable 'u' \(u is an array: u\[1\] ... u\[2\]\)"):
        Master(comps3, [Connection("ball", "h", "lag", "u")], step=0.01, engine=engine).run(0.1)


def test_an_algebraic_loop_of_feedthrough_units_is_named(tp_fmus):
    g = tp_fmus[("Gain", 3)]
    comps = [Component("a", g, {"k": 0.5}), Component("b", g, {"offset": 1})]
    conns = [Connection("a", "y", "b", "u"), Connection("b", "y", "a", "u")]
    for engine in ENGINES:
        with pytest.raises(ValueError, match=r"algebraic loop .*a\.y.*b\.y"):
            Master(comps, conns, step=0.01, engine=engine).run(0.1)
    # Jacobi has no loop: each output is one step behind (y_a(t_k) = 0.5 y_b(t_{k-1}),
    # y_b = y_a + 1): in each of the record points
    for point in ("mixed", "before-inputs", "after-inputs"):
        r = both_engines(comps, conns, 0.1, (), f"jacobi loop, {point}", step=0.01,
                         ordering="jacobi", record_point=point)  # fmt: skip
        assert r.ok and np.ptp(r.data["a.y"]) > 0.1


@pytest.mark.parametrize("engine", ["python", "compiled"])
def test_a_unit_log_message_reaches_the_error_formatted(tp_fmus, engine):
    """A unit that logs ``"%s", msg`` (printf arguments, as FMI 2.0 allows): the run's error
    carries the formatted text in both engines, never the bare format."""
    m = Master(
        [Component("lag", tp_fmus[("Lag", 2)], {"T": -1.0})],
        [],
        step=0.01,
        record=[("lag", "y[1]")],
        engine=engine,
    )
    r = m.run(0.1)
    assert not r.ok
    assert "T = -1 must be > 0" in str(r.error), str(r.error)
