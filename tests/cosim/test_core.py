"""The compiled core (fmus/core/) on its own: its grid, its checks of a system description,
its FMU floor, and a build under AddressSanitizer/UBSan with leak detection.

References: :func:`orchestrator.cosim.system.time_grid` (the Python engine's grid) for the
core's communication points; the description format (fmus/core/README.md) for the checks;
the in-process compiled engine for the sanitized standalone build (same sources, same
results to the last bit).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from core_build import run_sanitized, sanitized_driver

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
    scn = scenario.shipped("flat").with_changes(stop_time=1.0, record=("sup.df",))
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
    """A short microgrid run as the engine describes it, and its in-process result."""
    base = scenario.shipped("restoration")
    scn = base.with_changes(stop_time=0.3, operations=(), decimation=4)
    system = microgrid.build(scn, None)
    events = list(system.events)
    if bad_at is not None:
        events.append(Event(bad_at, "sg2", "V_re", math.nan))
    m = microgrid.make_master(system, scn)
    result = m.run(scn.stop_time, events)
    grid = time_grid(0.0, scn.stop_time, scn.step, [e.time for e in events])
    tables = [(s, grid, core._signal_values(s, grid)) for s in system.signals]
    text, blob = core.describe(
        system.components, system.connections, scn.step, scn.ordering, system.record,
        scn.decimation, tables, microgrid.rotating_inputs(system), events, 0.0, scn.stop_time,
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
    np.testing.assert_array_equal(got[:, 0], want.data.index.to_numpy())
    np.testing.assert_array_equal(got[:, 1:], want.data.to_numpy())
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
