"""The two engines of the master give the same results.

Reference: the Python engine (``engine="python"``, the loop in orchestrator/cosim/master.py)
for the compiled core (``engine="compiled"``, fmus/core/).  Both make the same FMI calls with
the same values in the same order, so the recorded columns are expected to agree to the last
bit; the criterion asked for is a relative difference <= 1e-12 on every recorded column.
The microgrid runs are shortened (16 s and 32 s of simulated time) to keep the suite fast;
each still holds every event of its study that matters here (see each test).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from orchestrator.analysis import ffc
from orchestrator.cosim.delays import LinkModel
from orchestrator.cosim.fmus import fmu_path
from orchestrator.cosim.master import ENGINES, Component, Connection, Event, Master, Signal
from orchestrator.microgrid import builder as microgrid
from orchestrator.microgrid import checks, scenario

H = 1e-3


def max_rel_diff(a: pd.DataFrame, b: pd.DataFrame) -> float:
    """Largest |a - b| / max(|a|, |b|) over every recorded value (0 where both are 0)."""
    assert list(a.columns) == list(b.columns)
    np.testing.assert_array_equal(a.index.to_numpy(), b.index.to_numpy())
    x, y = a.to_numpy(), b.to_numpy()
    assert np.array_equal(np.isnan(x), np.isnan(y))
    scale = np.maximum(np.abs(x), np.abs(y))
    diff = np.abs(x - y)
    rel = np.where(scale > 0, diff / np.where(scale > 0, scale, 1.0), 0.0)
    return float(np.nanmax(rel)) if rel.size else 0.0


def run_both(system, scn, events=None):
    out = {}
    for engine in ENGINES:
        m = microgrid.make_master(system, scn.with_changes(engine=engine))
        out[engine] = m.run(scn.stop_time, system.events if events is None else events)
    return out["python"], out["compiled"]


def test_single_event_case1_with_delay():
    # TSW4 closes at 5 s, SSW1 opens at 15 s; their FFCs arrive dT_d = 0.2 s later (5.2 s,
    # 15.2 s): 16 s hold both deliveries
    scn = scenario.shipped("single_event").with_changes(
        case=1, communication__delay=0.2, stop_time=16.0, step=5e-4
    )
    system = microgrid.build(scn, ffc.sets_for(scn))
    assert sorted({round(e.time, 6) for e in system.events}) == [5.0, 5.2, 15.0, 15.2]
    py, co = run_both(system, scn)
    assert py.ok and co.ok, (py.error, co.error)
    # 32000 steps of the grid, and one more after each of the four event points (the step
    # that starts there is taken in two halves: builder.EVENT_SUBSTEPS)
    assert microgrid.EVENT_SUBSTEPS == 2
    assert py.steps == co.steps == 32000 + 4
    assert len(co.data) == 16.0 / 5e-4 / scn.decimation + 1  # the halves record nothing
    rel = max_rel_diff(py.data, co.data)
    print(f"single event, case 1, dT_d = 0.2 s: {py.data.shape}, max relative difference {rel}")
    assert rel <= 1e-12
    # the FFCs act: the run is not trivially flat
    assert np.ptp(co.data["sup.ffc_sg[1]"]) > 1e-4


@pytest.mark.parametrize("engine", ENGINES)
def test_the_fmi3_units_give_the_fmi2_run_of_the_single_event_study(engine):
    """scenario single_event, case 1, with the FMI 3.0 builds of the four kinds (arrays, the
    DGs' rotating terminal voltage through Intermediate Update, the FFC delivery setting whole
    arrays of the Supervisor) against the FMI 2.0 builds: COI frequency within 1e-9 Hz.  The
    compiled engine runs the whole study (25 s: TSW4 closes at 5 s, SSW1 opens at 15 s, each
    with its FFC); the Python engine, 3x slower on the FMI 3.0 units, its first 6 s."""
    # the phasor coupling: only the DGs' voltages through Intermediate Update (the default
    # coupling's FMI 3.0 runs: tests/studies/test_coupling.py)
    base = scenario.shipped("single_event").with_changes(
        case=1, engine=engine, extrapolation="phasor"
    )
    scn = base if engine == "compiled" else base.with_changes(
        stop_time=6.0, operations=base.operations[:1]
    )  # fmt: skip
    runs = {}
    for v in (2, 3):
        s = scn.with_changes(fmi_version=v)
        system = microgrid.build(s, ffc.sets_for(s))
        assert all(("/fmi3/" in str(c.fmu)) == (v == 3) for c in system.components)
        runs[v] = microgrid.make_master(system, s).run(s.stop_time, system.events)
        assert runs[v].ok, runs[v].error
    f2, f3 = (60.0 * runs[v].data["sup.f_coi"].to_numpy() for v in (2, 3))
    err = float(np.max(np.abs(f3 - f2)))
    rel = max_rel_diff(runs[2].data, runs[3].data)
    print(f"single event case 1, {engine} engine, {scn.stop_time:g} s: FMI 3.0 vs FMI 2.0 "
          f"units, max |df_coi| = {err:.3g} Hz, every column {rel:.3g} relative")  # fmt: skip
    assert err <= 1e-9
    assert np.ptp(f2) > 0.05  # the operations move the frequency
    counts = runs[3].counts
    assert counts["sg1"]["intermediate_updates"] > 0 and counts["sup"]["intermediate_updates"] == 0


def test_restoration_case1_with_jitter_and_loss():
    # the first three operations (10, 20, 30 s) with RegD and PV; the link drops 40 % of the
    # deliveries and adds exponential jitter (mean 30 ms) to the others (seed 5: one is lost)
    base = scenario.shipped("restoration")
    scn = base.with_changes(
        case=1,
        stop_time=32.0,
        operations=base.operations[:3],
        communication__delay=0.1,
        communication__jitter=0.03,
        communication__loss=0.4,
        communication__seed=5,
    )
    system = microgrid.build(scn, ffc.sets_for(scn))
    arrivals = [d.arrival for d in system.deliveries]
    print("deliveries arrive at", arrivals)
    assert len(arrivals) == 2  # one of the three is lost
    assert all(d.arrival > d.t_send + 0.1 for d in system.deliveries)
    assert system.signals and all(s.vectorized for s in system.signals)
    py, co = run_both(system, scn)
    assert py.ok and co.ok, (py.error, co.error)
    rel = max_rel_diff(py.data, co.data)
    print(f"restoration, case 1, jitter and loss: {py.data.shape}, max relative difference {rel}")
    assert rel <= 1e-12
    assert np.ptp(co.data["net.P_load"]) > 1e-3  # RegD and the operations move the load


def test_a_run_that_fails_midway(tmp_path):
    # bad data from 5.25 s on (a NaN load scale): the Network refuses it in the plan's set
    base = scenario.shipped("single_event")
    scn = base.with_changes(
        case=2, stop_time=6.0, operations=base.operations[:1], step=5e-4, decimation=10
    )
    system = microgrid.build(scn, None)
    system.signals = [Signal("net", "load_scale", lambda t: 1.0 if t < 5.25 else math.nan)]
    results = {}
    for engine in ENGINES:
        m = microgrid.make_master(system, scn.with_changes(engine=engine))
        results[engine] = m.run(scn.stop_time, system.events, out=tmp_path / engine)
    py, co = results["python"], results["compiled"]
    assert not py.ok and not co.ok
    assert py.error.to_dict() == co.error.to_dict()
    assert str(py.error) == str(co.error)
    e = co.error
    assert (e.component, e.time, e.status) == ("net", 5.25, 3)
    assert e.call.startswith("fmi2SetReal(I_re[1], ") and e.call.endswith("load_scale)")
    assert "load_scale = nan" in e.message
    assert py.steps == co.steps == 10500 + 1  # the step after TSW4's 5 s is two halves
    pd.testing.assert_frame_equal(py.data, co.data, check_exact=True)
    assert co.data.index[-1] == pytest.approx(5.245)
    for name in ("results.parquet", "error.json"):
        assert (tmp_path / "python" / name).read_bytes() == (
            tmp_path / "compiled" / name
        ).read_bytes()


def generators(engine, link, ordering="feedthrough", parts=1):
    start = checks.sg_operating_point()
    comps = [
        Component("sg1", fmu_path("SynchronousGenerator"), dict(start)),
        Component("sg2", fmu_path("SynchronousGenerator"), dict(start)),
    ]
    conns = [
        Connection("sg1", "P_e", "sg2", "dFR", link),
        Connection("sg2", "P_m", "sg1", "dFR", LinkModel(delay=2 * H)),
    ]
    v_im = start["V_im"]
    signals = [Signal("sg1", "V_im", lambda t: v_im + 0.05 * math.sin(40 * t))]
    rec = [("sg1", "P_e"), ("sg1", "dFR"), ("sg2", "dFR"), ("sg2", "omega")]
    return Master(
        comps, conns, step=H, ordering=ordering, record=rec, signals=signals, engine=engine,
        event_substeps=parts,
    )  # fmt: skip


@pytest.mark.parametrize("ordering", ["feedthrough", "jacobi"])
@pytest.mark.parametrize(
    "link",
    [
        {},
        {"delay": 7 * H, "quantum": H},
        {"delay": 3.4e-3},  # not a multiple of h: per-packet arrivals
        {"delay": H, "jitter": 2e-3, "loss": 0.3, "seed": 11, "quantum": H},
        {"jitter": 1e-3, "loss": 0.1, "seed": 2},  # zero delay, off-grid arrivals
    ],
)
@pytest.mark.parametrize("parts", [1, 3])
def test_small_systems_agree_bit_for_bit(link, ordering, parts):
    """parts: the steps after the two event points in three (inner points between a delay
    line's sends and a time signal's knots)."""
    events = [Event(0.0123456, "sg2", "V_im", 0.01), Event(0.05, "sg1", {"dFR": 0.0}, None)]
    runs = [
        generators(e, LinkModel(**link), ordering, parts).run(0.1, events=events) for e in ENGINES
    ]
    assert all(r.ok for r in runs), [r.error for r in runs]
    assert runs[0].steps == runs[1].steps == 101 + 2 * (parts - 1)
    pd.testing.assert_frame_equal(runs[0].data, runs[1].data, check_exact=True)


@pytest.mark.parametrize("ordering", ["feedthrough", "jacobi"])
@pytest.mark.parametrize("extrapolation", ["phasor", "none"])
def test_the_core_plans_the_microgrid_as_the_python_engine(ordering, extrapolation):
    scn = scenario.shipped("restoration").with_changes(
        ordering=ordering, extrapolation=extrapolation
    )
    system = microgrid.build(scn, None)
    plans = {
        e: microgrid.make_master(system, scn.with_changes(engine=e)).plan_text() for e in ENGINES
    }
    assert plans["python"] == plans["compiled"]
    lines = plans["compiled"].splitlines()
    assert ("der sg1 V_re,V_im" in lines) == (extrapolation == "phasor")
    # feedthrough: the Network's voltages are read after its currents are set
    net_set = lines.index(next(x for x in lines if x.startswith("set net ")))
    net_get = lines.index(next(x for x in lines if x.startswith("get net V_re[1]")))
    assert (net_get > net_set) == (ordering == "feedthrough")


def test_the_progress_bar_does_not_change_a_compiled_run():
    """With the progress bar on (the CLI's default) the compiled run is the same run: the
    bar's step count is read before the core starts (walking the grid after the start put
    the core back at t = 0, a doStep of size 0)."""
    events = [Event(0.0123456, "sg2", "V_im", 0.01)]
    runs = []
    for progress in (False, True):
        m = generators("compiled", LinkModel(delay=2 * H, quantum=H))
        m.progress = progress
        runs.append(m.run(0.1, events=events))
    assert all(r.ok for r in runs), [r.error for r in runs]
    pd.testing.assert_frame_equal(runs[0].data, runs[1].data, check_exact=True)


def test_a_simulation_error_survives_pickling():
    """A run's error crosses processes (a sweep's or a pool's worker): pickled by its
    fields, it comes back equal (it used to fail: __init__ called with the message alone)."""
    import pickle

    from orchestrator.cosim.system import SimulationError

    e = SimulationError("sg1", "fmi2DoStep", 1.25, 3, "communicationStepSize = 0")
    back = pickle.loads(pickle.dumps(e))
    assert type(back) is SimulationError and str(back) == str(e)
    assert back.to_dict() == e.to_dict()
