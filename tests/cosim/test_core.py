"""The compiled core (fmus/core/) on its own: its grid, its checks of a system description,
its FMU floor, and a build under AddressSanitizer/UBSan with leak detection.

References: :func:`orchestrator.cosim.system.time_grid` (the Python engine's grid) for the
core's communication points; the description format (fmus/core/README.md) for the checks;
the in-process compiled engine for the sanitized standalone build (same sources, same
results to the last bit).
"""

from __future__ import annotations

import math
import time as _time
from pathlib import Path

import numpy as np
import pytest
from core_build import run_sanitized, sanitized_driver
from spy_fmu import FAIL, build_spy, calls, violations

from orchestrator.cosim import core
from orchestrator.cosim.delays import LinkModel
from orchestrator.cosim.fmus import fmu_path
from orchestrator.cosim.master import Component, Connection, Event, Master
from orchestrator.cosim.system import time_grid
from orchestrator.microgrid import builder as microgrid
from orchestrator.microgrid import checks, scenario

SG = "SynchronousGenerator"


def one_unit(step=1e-3, start=0.0, stop=0.01, events=()):
    comps = [Component("sg", fmu_path(SG), checks.sg_operating_point())]
    return core.describe(
        comps, [], step, record=[("sg", "omega")], events=events, start_time=start,
        stop_time=stop,
    )[0]  # fmt: skip


@pytest.mark.parametrize(
    "t0, t1, h, extra",
    [
        (0.0, 1.0, 5e-4, []),
        (0.0, 0.0123, 1e-3, [0.0005, 0.003, 0.0030000000001, 0.0069999999999]),
        (0.3, 1.7, 1e-3 / 3, [0.5, 0.9000000000001]),  # not whole nanoseconds
        (1.25, 2.0, 0.01, [1.2500000001, 1.99999999999, 1.9999, 1.30]),
        (0.0, 110.0, 5e-4, [10.123, 20.116, 55.0]),
    ],
)
def test_the_core_grid_is_the_python_grid(t0, t1, h, extra):
    events = [Event(t, "sg", "dFR", 0.0) for t in extra]
    with core.CoreSystem(one_unit(h, t0, t1, events)) as cs:
        got = cs.grid()
    want = time_grid(t0, t1, h, extra)
    np.testing.assert_array_equal(got, want)


def test_the_fmu_floor_is_measured():
    scn = scenario.shipped("flat").with_changes(stop_time=1.0, record=("sup.df",), step=5e-4)
    system = microgrid.build(scn, None)
    m = microgrid.make_master(system, scn)
    m.profile = True
    r = m.run(scn.stop_time, system.events)
    assert r.ok, r.error
    p = r.profile
    steps = r.steps
    assert steps == 2000
    print(f"1 s flat run: wall {r.wall_time:.3f} s, FMU floor {p['floor_s']:.3f} s")
    assert 0 < p["floor_s"] < r.wall_time
    for name in ("sg1", "ig1", "net", "sup"):
        seconds, calls = p["units"][name]["doStep"]
        assert calls == steps and seconds > 0
    # the Network solves in its GetReal: most of its time is there
    assert p["units"]["net"]["get"][0] > 0


BAD = [
    # (what to change in a good description, the message)
    (lambda t: t.replace("mgcosim-system 1", "mgcosim-system 2"), "must start with"),
    (lambda t: t + "frobnicate 1\n", "unknown keyword"),
    (lambda t: t.replace("step 0.001", "step -0.001"), "step = -0.001 must be > 0"),
    (lambda t: t.replace("step 0.001", "step nan"), "step = nan must be finite"),
    (lambda t: t + "connect a P_m zz dFR 0.0 0.0\n", "unknown component 'zz'"),
    (lambda t: t + "connect a P_m b dFRX 0.0 0.0\n", "component b has no variable 'dFRX'"),
    (lambda t: t + "connect a P_m b dFR -0.1 0.0\n", "delay = -0.1 must be >= 0"),
    (lambda t: t + "connect a P_m b dFR 0.0015 0.0\n", "not a multiple of step"),
    (lambda t: t + "connect a P_m b P_e 0.0 0.0\n", "b.P_e is not an input"),
    (lambda t: t + "connect a P_m b dFR 0.0 0.0\nconnect a P_e b dFR 0.0 0.0\n", "fed twice"),
    (lambda t: t + "connect a P_e b V_im 0.0 0.0\nconnect b P_e a V_im 0.0 0.0\n",
     "algebraic loop of zero-delay direct feedthrough through a.P_e, b.P_e"),
    (lambda t: t + "event 0.005 a Boolean 1 V_re 1\n", "a.V_re is a Real, the event sets Boolean"),
    (lambda t: t + "event 0.005 a Real 2 V_re 1.0\n", "n = 2 values need 4 fields"),
    (lambda t: t + "event 99.0 a Real 1 V_re 1.0\n", "is outside"),
    (lambda t: t + "signal a dFR 10 0\n", "do not fit"),
    (lambda t: t + "devent a Real 1 V_re 0.0\n", "devent without a delivery"),
    (lambda t: t + "delivery 0.0 0.0 0.0 2\ndevent a Real 1 V_re 0.0\n", "misses 1 devent"),
    (lambda t: t + "record a sw\n", "component a has no variable 'sw'"),
    (lambda t: t + 'unit "a b\n', "unterminated string"),
    (lambda t: t + "var a zz 99999999999 Real output continuous -1\n", "valueReference"),
    (lambda t: t + "rotate a V_re V_im a omega 377\n", "must be fed by zero-delay"),
    (lambda t: t + "start a V_re true\n", "is not a number"),
    (lambda t: t.replace("ordering feedthrough", "ordering gauss"), "ordering = 'gauss'"),
]  # fmt: skip


def two_units() -> str:
    start = checks.sg_operating_point()
    comps = [Component(n, fmu_path(SG), dict(start)) for n in ("a", "b")]
    return core.describe(comps, [], 1e-3, record=[("a", "omega")], stop_time=0.01)[0]


@pytest.mark.parametrize("change, message", BAD)
def test_a_bad_description_is_refused_naming_the_field(change, message):
    good = two_units()
    with core.CoreSystem(good):
        pass
    with pytest.raises(core.CoreError, match=message.replace("(", r"\(").replace("[", r"\[")):
        core.CoreSystem(change(good))


def test_a_unit_that_cannot_be_loaded_is_named(tmp_path):
    text = two_units()
    unzip = text.split("\nunit b ", 1)[1].split(" ", 1)[0]
    text = text.replace(f"unit b {unzip}", f"unit b {tmp_path}")
    with core.CoreSystem(text) as cs, pytest.raises(core.CoreError, match="unit b: cannot load"):
        cs.start()


# ------------------------------------------------------------------ sanitizers


def engine_case(tmp_path: Path, name: str, bad_at: float | None):
    """A short microgrid run as the engine describes it, and its in-process result (at
    0.5 ms, with the scenario's coupling)."""
    base = scenario.shipped("restoration")
    scn = base.with_changes(stop_time=0.3, operations=(), decimation=4, step=5e-4)
    system = microgrid.build(scn, None)
    events = list(system.events)
    if bad_at is not None:
        events.append(Event(bad_at, "sg2", "V_re", math.nan))
    m = microgrid.make_master(system, scn)
    result = m.run(scn.stop_time, events)
    grid = time_grid(0.0, scn.stop_time, scn.step, [e.time for e in events])
    tables = [(s, grid, core._signal_values(s, grid)) for s in system.signals]
    c = microgrid.coupling(system, scn)
    text, blob = core.describe(
        system.components, system.connections, scn.step, scn.ordering, system.record,
        scn.decimation, tables, c["rotating_inputs"], events, 0.0, scn.stop_time,
        extrapolation=c["extrapolation"], extrapolated_inputs=c["extrapolated_inputs"],
    )  # fmt: skip
    (tmp_path / f"{name}.txt").write_text(text)
    (tmp_path / f"{name}.bin").write_bytes(blob)
    return result


@pytest.mark.parametrize("bad_at", [None, 0.1])
def test_the_core_is_clean_under_sanitizers_with_leak_detection(tmp_path, bad_at):
    exe = sanitized_driver(tmp_path)
    want = engine_case(tmp_path, "case", bad_at)
    res = run_sanitized([str(exe), "engine", "case.txt", "case.bin", "out.csv"], cwd=tmp_path)
    assert res.returncode == (0 if bad_at is None else 1), res.stderr[-3000:]
    got = np.loadtxt(tmp_path / "out.csv", delimiter=",", ndmin=2)
    # the core's rows are the recorded columns (the run's results add sup.f_coi_Hz)
    recorded = want.data.drop(columns=[microgrid.F_COI_HZ])
    np.testing.assert_array_equal(got[:, 0], recorded.index.to_numpy())
    np.testing.assert_array_equal(got[:, 1:], recorded.to_numpy())
    if bad_at is not None:
        assert not want.ok
        assert "failed: sg2 fmi2SetReal(V_re) t=0.10000000000000001 status=3" in res.stderr
        assert len(got) == 50  # t = 0 .. 0.098 at 4 h: what was recorded before the failure


def test_the_default_engine_is_compiled():
    assert Master([], [], step=1e-3).engine == "compiled"
    assert scenario.Scenario().engine == "compiled"
    with pytest.raises(ValueError, match="engine"):
        Master([], [], step=1e-3, engine="fortran")
    with pytest.raises(scenario.ScenarioError, match="engine = 'fortran'"):
        scenario.Scenario.from_dict({"engine": "fortran"})


def test_link_arrivals_are_the_seeded_draws():
    link = LinkModel(delay=2e-3, jitter=1e-3, loss=0.2, seed=9, quantum=1e-3)
    grid = time_grid(0.0, 0.1, 1e-3, [])
    a = core._arrivals(link, grid)
    again = core._arrivals(link, grid)  # a fresh stream each run
    np.testing.assert_array_equal(a, again)
    lost = np.isnan(a)
    assert 0 < lost.sum() < len(a)
    assert np.all(a[~lost] >= grid[~lost] + 2e-3 - 1e-12)
    assert Connection("a", "x", "b", "y", link).link is link


# ------------------------------------------------------- edge cases (spy units)


@pytest.fixture(scope="module")
def spy(tmp_path_factory):
    return build_spy(tmp_path_factory.mktemp("spy"))


@pytest.fixture
def spy_log(tmp_path, monkeypatch):
    """The file the spies append their calls to."""
    log = tmp_path / "spy_calls.txt"
    monkeypatch.setenv("MGC_SPY_LOG", str(log))
    return log


def spies(spy, b_start=None, link=None):
    """Two spies, a's clock feeding b's input."""
    comps = [Component("a", spy), Component("b", spy, dict(b_start or {}))]
    return comps, [Connection("a", "clock", "b", "u", link or LinkModel())]


@pytest.mark.parametrize(
    "start, stop, step",
    [(1e10, 1e10 + 0.005, 1e-3),  # the nanosecond count of t0 overflows 64 bits
     (0.0, 1e11, 1e9),  # t0 + k h overflows on the way
     (0.0, 1e7, 1e-3)],  # beyond 2^53 ns: the count is no longer exact in a double
)  # fmt: skip
def test_a_run_outside_the_grid_range_is_refused_alike_by_both_engines(spy, start, stop, step):
    comps, conns = spies(spy)
    messages = {}
    for engine in ("python", "compiled"):
        m = Master(comps, conns, step=step, engine=engine)
        with pytest.raises(ValueError, match="is outside the time grid's range") as exc:
            m.run(stop, start_time=start)
        messages[engine] = str(exc.value)
    print(messages["compiled"])
    assert messages["python"] == messages["compiled"]
    # the first time out of range, in the order start, stop
    what, far = ("start_time", start) if abs(start) > 2**53 * 1e-9 else ("stop_time", stop)
    assert messages["compiled"] == (
        f"{what} = {far:.17g} s is outside the time grid's range |t| <= 9007199.254740992 s "
        "(2^53 ns, where the grid's nanosecond clock is exact)"
    )


def test_the_grid_range_is_refused_under_sanitizers(tmp_path, spy):
    comps, conns = spies(spy)
    text, _ = core.describe(comps, conns, 1e-3, start_time=1e10, stop_time=1e10 + 0.005)
    (tmp_path / "far.txt").write_text(text)
    exe = sanitized_driver(tmp_path)
    res = run_sanitized([str(exe), "engine", "far.txt", "-", "out.csv"], cwd=tmp_path)
    assert res.returncode == 2, res.stderr[-3000:]
    assert "start_time = 10000000000 s is outside the time grid's range" in res.stderr


def test_an_exposed_input_fed_by_a_connection_is_refused():
    good = two_units()
    n = len(good.splitlines())
    fed = good + "connect a P_m b dFR 0.0 0.0\ninput 1 b.dFR b dFR 0.0\n"
    with pytest.raises(core.CoreError) as exc:
        core.CoreSystem(fed)
    print(exc.value)
    assert str(exc.value) == (
        f"line {n + 2} (input): b.dFR is fed by the connection on line {n + 1} (a.P_m -> "
        "b.dFR): an exposed input takes its value from the importer only"
    )
    signal = good + "signal b dFR 1 0\ninput 1 b.dFR b dFR 0.0\n"
    with pytest.raises(core.CoreError, match=f"line {n + 2} \\(input\\): b.dFR is fed by the "
                       f"signal on line {n + 1}: an exposed input"):  # fmt: skip
        core.CoreSystem(signal, np.zeros(2).tobytes())
    twice = good + "input 1 x b dFR 0.0\ninput 2 y b dFR 0.0\n"
    with pytest.raises(core.CoreError, match=f"line {n + 2} \\(input\\): b.dFR is exposed "
                       f"already, as x on line {n + 1}"):  # fmt: skip
        core.CoreSystem(twice)


def test_an_input_fed_thousands_of_times_is_refused_quickly():
    text = two_units() + "connect a P_m b dFR 0.0 0.0\n" * 4000
    t = _time.perf_counter()
    with pytest.raises(core.CoreError, match=r"component b: input\(s\) \['dFR'\] are fed twice"):
        core.CoreSystem(text)
    print(f"4000 connections into one input: refused after {_time.perf_counter() - t:.3f} s")


@pytest.mark.parametrize(
    "fails, status",
    [("fmi2EnterInitializationMode", 3), ("fmi2ExitInitializationMode", 3),
     ("fmi2DoStep", 3), ("fmi2DoStep", 2)],
)  # fmt: skip
def test_the_engine_calls_the_units_in_fmi_order_after_a_failure(spy, spy_log, fails, status):
    """The clean-up of a run whose unit b failed calls each unit only what its FMI state
    allows (no fmi2Terminate before initialization or after an error)."""
    b = {"fail_call": FAIL[fails], "fail_at": 0.005, "fail_status": status}
    comps, conns = spies(spy, b)
    r = Master(comps, conns, step=1e-3).run(0.01)
    assert r.error is not None and r.error.component == "b" and r.error.call == fails
    assert r.error.status == status
    assert violations(spy_log) == []
    names = [(c[0], c[1]) for c in calls(spy_log)]
    assert ("a", "fmi2FreeInstance") in names and ("b", "fmi2FreeInstance") in names


def test_a_fatal_unit_is_never_called_again(spy, spy_log):
    """fmi2Fatal: no further call on any instance of that FMU (here a and b share it)."""
    b = {"fail_call": FAIL["fmi2DoStep"], "fail_at": 0.005, "fail_status": 4}
    comps, conns = spies(spy, b)
    r = Master(comps, conns, step=1e-3).run(0.01)
    assert r.error is not None and r.error.status == 4  # fmi2Fatal
    log = calls(spy_log)
    fatal = max(i for i, c in enumerate(log) if c[:2] == ("b", "fmi2DoStep"))
    assert log[fatal + 1 :] == [], log[fatal + 1 :]


def test_the_engine_does_not_advance_after_a_failure(spy, spy_log):
    b = {"fail_call": FAIL["fmi2DoStep"], "fail_at": 0.005, "fail_status": 3}
    comps, conns = spies(spy, b)
    text, _ = core.describe(comps, conns, 1e-3, stop_time=0.01)
    with core.CoreSystem(text) as cs:
        assert cs.start() == 0
        rc, done = cs.advance(100)
        assert rc == 1 and done == 5  # fmi2DoStep from t = 0.005 failed
        steps = cs.steps
        with pytest.raises(core.CoreError, match="the run failed at t = 0.005"):
            cs.advance(100)
        assert cs.steps == steps
    assert violations(spy_log) == []


def test_arrival_times_are_freed_under_sanitizers(tmp_path, spy):
    """A link with jitter and loss: its arrival times (mgc_set_arrivals) are freed."""
    link = LinkModel(delay=2e-3, jitter=1e-3, loss=0.2, seed=9, quantum=1e-3)
    comps, conns = spies(spy, link=link)
    want = Master(comps, conns, step=1e-3).run(0.05)
    assert want.ok, want.error
    text, _ = core.describe(comps, conns, 1e-3, stop_time=0.05)
    grid = time_grid(0.0, 0.05, 1e-3, [])
    (tmp_path / "jitter.txt").write_text(text)
    (tmp_path / "arrivals.bin").write_bytes(core._arrivals(link, grid).astype("<f8").tobytes())
    exe = sanitized_driver(tmp_path)
    args = [str(exe), "engine", "jitter.txt", "-", "out.csv", "arrivals.bin"]
    res = run_sanitized(args, cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-3000:]
    got = np.loadtxt(tmp_path / "out.csv", delimiter=",", ndmin=2)
    np.testing.assert_array_equal(got[:, 1:], want.data.to_numpy())
