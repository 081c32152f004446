"""The master algorithm on small systems of SynchronousGenerator FMUs.

References: exact arithmetic of the delay model (a value sent at t arrives at t + d), the
binomial and exponential laws of the seeded loss and jitter models, and the FMI calls' own
status for the failure report.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from orchestrator.cosim.delays import DelayLine, LinkModel
from orchestrator.cosim.fmus import fmu_path
from orchestrator.cosim.master import ENGINES, Component, Connection, Event, Master, Signal
from orchestrator.microgrid import checks

H = 1e-3


def two_generators(delay=0.0, ordering="feedthrough", record=None, engine="compiled", **link):
    """sg1 driven by a dFR ramp; its P_m feeds sg2's dFR over a link."""
    start = checks.sg_operating_point()
    comps = [
        Component("sg1", fmu_path("SynchronousGenerator"), dict(start)),
        Component("sg2", fmu_path("SynchronousGenerator"), dict(start)),
    ]
    conns = [Connection("sg1", "P_m", "sg2", "dFR", LinkModel(delay=delay, quantum=H, **link))]
    signals = [Signal("sg1", "dFR", lambda t: 0.01 * t)]
    rec = record or [("sg1", "P_m"), ("sg2", "dFR")]
    return Master(
        comps, conns, step=H, ordering=ordering, record=rec, signals=signals, engine=engine
    )


@pytest.mark.parametrize("ordering", ["feedthrough", "jacobi"])
@pytest.mark.parametrize("n_delay", [0, 1, 7, 50])
@pytest.mark.parametrize("engine", ENGINES)
def test_value_sent_at_t_arrives_at_t_plus_d(n_delay, ordering, engine):
    d = n_delay * H
    r = two_generators(delay=d, ordering=ordering, engine=engine).run(0.2)
    assert r.ok, r.error
    src = r.data["sg1.P_m"].to_numpy()
    dst = r.data["sg2.dFR"].to_numpy()
    # exact: the input at step k is the output sent at step k - n (the first n hold the
    # initial value)
    np.testing.assert_array_equal(dst[n_delay:], src[: len(src) - n_delay])
    np.testing.assert_array_equal(dst[:n_delay], np.full(n_delay, src[0]))
    assert np.ptp(src) > 1e-6  # the source moves, so the comparison means something


def test_jitter_and_loss_follow_the_seeded_model():
    n = 20000
    model = LinkModel(delay=0.01, jitter=0.003, loss=0.2, seed=42)
    arrivals = [model.arrival(0.0) for _ in range(n)]
    lost = sum(a is None for a in arrivals)
    # binomial(n, 0.2): 4 standard deviations
    assert abs(lost - 0.2 * n) < 4 * math.sqrt(n * 0.2 * 0.8)
    extra = np.array([a - 0.01 for a in arrivals if a is not None])
    # exponential(mean 3 ms): the sample mean within 4 standard errors, never negative
    assert extra.min() >= 0
    assert abs(extra.mean() - 0.003) < 4 * 0.003 / math.sqrt(len(extra))
    # the same seed gives the same sequence; another seed does not
    again = LinkModel(delay=0.01, jitter=0.003, loss=0.2, seed=42)
    assert [again.arrival(0.0) for _ in range(n)] == arrivals
    other = LinkModel(delay=0.01, jitter=0.003, loss=0.2, seed=43)
    assert [other.arrival(0.0) for _ in range(100)] != arrivals[:100]


def test_delay_line_holds_the_newest_value():
    line = DelayLine(LinkModel(delay=0.0, jitter=0.0), initial=0.0)
    line.queue.extend([(2.0, 1.0, 10.0), (1.5, 1.2, 12.0)])  # the newer packet arrives first
    assert line.receive(1.6) == 12.0
    assert line.receive(2.5) == 12.0  # the overtaken older packet is ignored


@pytest.mark.parametrize("engine", ENGINES)
def test_lossy_link_in_a_run_is_reproducible(engine):
    a = two_generators(delay=2 * H, loss=0.3, jitter=0.002, seed=7, engine=engine).run(0.1)
    b = two_generators(delay=2 * H, loss=0.3, jitter=0.002, seed=7, engine=engine).run(0.1)
    pd.testing.assert_frame_equal(a.data, b.data)
    src, dst = a.data["sg1.P_m"].to_numpy(), a.data["sg2.dFR"].to_numpy()
    # every received value is one that was sent at least d earlier
    for k, v in enumerate(dst[2:], start=2):
        assert v in src[: k - 1]


@pytest.mark.parametrize("engine", ENGINES)
def test_events_are_hit_exactly(engine):
    t_ev = 0.0123456
    runs = []
    for t in (t_ev, t_ev + 1e-7, 0.013):
        m = two_generators(record=[("sg2", "omega"), ("sg2", "P_e")], engine=engine)
        runs.append(m.run(0.03, events=[Event(t, "sg2", "V_im", 0.0)]))
    assert all(r.ok for r in runs)
    # the off-grid event adds one communication point to the 30 steps
    assert [r.steps for r in runs] == [31, 31, 30]
    # the event time counts to well below the step: 0.1 us later is another trajectory,
    # and neither is the run with the event on the next grid point
    a, b, c = (r.data.to_numpy() for r in runs)
    assert np.all(a[:13] == b[:13]) and np.all(a[:13] == c[:13])
    assert np.any(a[13:] != b[13:]) and np.any(b[13:] != c[13:])


@pytest.mark.parametrize("engine", ENGINES)
def test_failure_is_reported_and_partial_results_kept(tmp_path, engine):
    m = two_generators(engine=engine)
    r = m.run(0.05, events=[Event(0.02, "sg2", "V_re", math.nan)], out=tmp_path)
    assert not r.ok
    e = r.error
    assert (e.component, e.call) == ("sg2", "fmi2SetReal(V_re)")
    assert e.time == pytest.approx(0.02) and "V_re" in e.message
    assert "fmi2Error" in str(e)
    saved = pd.read_parquet(tmp_path / "results.parquet")
    assert len(saved) == 20 and saved["time"].iloc[-1] == pytest.approx(0.019)
    err = json.loads((tmp_path / "error.json").read_text())
    assert err["component"] == "sg2" and err["status"] == "fmi2Error"


@pytest.mark.parametrize("engine", ENGINES)
def test_algebraic_loop_is_refused(engine):
    start = checks.sg_operating_point()
    comps = [Component(n, fmu_path("SynchronousGenerator"), dict(start)) for n in ("a", "b")]
    conns = [Connection("a", "P_e", "b", "V_im"), Connection("b", "P_e", "a", "V_im")]
    r = None
    with pytest.raises(ValueError, match="algebraic loop"):
        r = Master(comps, conns, step=H, engine=engine).run(0.01)
    assert r is None
    # Jacobi breaks the loop with its one-step lag
    assert Master(comps, conns, step=H, ordering="jacobi", engine=engine).run(0.01).ok


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"step": 0.0}, "step"),
        ({"step": H, "ordering": "gauss"}, "ordering"),
        ({"step": H, "decimation": 0}, "decimation"),
    ],
)
def test_bad_master_settings(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Master([], [], **kwargs)


def test_bad_link_settings():
    for kw, match in [
        ({"delay": -1.0}, "delay"),
        ({"loss": 2.0}, "loss"),
        ({"jitter": math.nan}, "jitter"),
    ]:
        with pytest.raises(ValueError, match=match):
            LinkModel(**kw)


def _ssd(tmp_path, text):
    (tmp_path / "SystemStructure.ssd").write_text(text)
    return tmp_path


def test_bad_ssp_files_name_the_file_and_the_field(tmp_path):
    from orchestrator.cosim import ssp

    comps = [
        Component("a", fmu_path("SynchronousGenerator")),
        Component("b", fmu_path("SynchronousGenerator")),
    ]
    good = ssp.to_ssd(comps, [Connection("a", "P_m", "b", "dFR", LinkModel(delay=0.1))], step=H)
    with pytest.raises(ValueError, match="SystemStructure.ssd.*not well-formed"):
        ssp.read_ssd(_ssd(tmp_path, good[:200]))
    bad = good.replace('endElement="b"', 'endElement="zz"')
    with pytest.raises(ValueError, match="no component named 'zz'"):
        ssp.read_ssd(_ssd(tmp_path, bad))
    bad = good.replace('endConnector="dFR"', 'endConnector="dFRX"')
    with pytest.raises(ValueError, match="has no connector 'dFRX'"):
        ssp.read_ssd(_ssd(tmp_path, bad))
    bad = good.replace('delay="0.1"', 'delay="-0.1"')
    with pytest.raises(ValueError, match=r"a.P_m -> b.dFR: link delay = -0.1"):
        ssp.read_ssd(_ssd(tmp_path, bad))


@pytest.mark.parametrize("engine", ENGINES)
def test_bad_systems_are_refused_with_the_name(tmp_path, engine):
    start = checks.sg_operating_point()
    sg = fmu_path("SynchronousGenerator")
    missing = Component("x", tmp_path / "Nope.fmu", start)
    with pytest.raises(ValueError, match=r"component x: FMU file .*Nope.fmu does not exist"):
        Master([missing], [], step=H, engine=engine).run(0.01)
    comps = [Component("a", sg, dict(start)), Component("b", sg, dict(start))]
    with pytest.raises(ValueError, match="no variable 'nope'"):
        Master(comps, [Connection("a", "nope", "b", "dFR")], step=H, engine=engine).run(0.01)
    with pytest.raises(ValueError, match="unknown component 'c'"):
        Master(comps, [Connection("a", "P_m", "c", "dFR")], step=H, engine=engine).run(0.01)
    net = Component("n", fmu_path("Network"))
    # a Real output into a Boolean input: mismatched types
    with pytest.raises(ValueError, match=r"n.sw\[1\] is not a Real"):
        Master([*comps, net], [Connection("a", "P_m", "n", "sw[1]")], step=H, engine=engine).run(
            0.01
        )


# ------------------------------------------------------- delays at t0, lossy links, decimation


def moved_source(delay=0.0, ordering="feedthrough", engine="python", **link):
    """sg1's P_e (direct feedthrough from V) feeds sg2's dFR; a signal moves sg1's V_im
    away from its start value, so the P_e read at t0 after the initial values propagate
    differs from the P_e read before."""
    start = checks.sg_operating_point()
    comps = [
        Component("sg1", fmu_path("SynchronousGenerator"), dict(start)),
        Component("sg2", fmu_path("SynchronousGenerator"), dict(start)),
    ]
    conns = [Connection("sg1", "P_e", "sg2", "dFR", LinkModel(delay=delay, quantum=H, **link))]
    v_im = start["V_im"] + 0.05
    signals = [Signal("sg1", "V_im", lambda t: v_im)]
    rec = [("sg1", "P_e"), ("sg2", "dFR")]
    return Master(
        comps, conns, step=H, ordering=ordering, record=rec, signals=signals, engine=engine
    )


@pytest.mark.parametrize("ordering", ["feedthrough", "jacobi"])
@pytest.mark.parametrize("n_delay", [1, 5])
@pytest.mark.parametrize("engine", ENGINES)
def test_value_sent_at_t0_arrives_at_t0_plus_d(n_delay, ordering, engine):
    r = moved_source(delay=n_delay * H, ordering=ordering, engine=engine).run(0.02)
    assert r.ok, r.error
    src = r.data["sg1.P_e"].to_numpy()
    dst = r.data["sg2.dFR"].to_numpy()
    # before t0 + d the receiver holds the value read before the initial values propagated
    assert np.all(dst[:n_delay] == dst[0]) and dst[0] != src[0]
    # the value sent at t0 arrives at t0 + d exactly, and so on
    np.testing.assert_array_equal(dst[n_delay:], src[: len(src) - n_delay])


@pytest.mark.parametrize("ordering", ["feedthrough", "jacobi"])
@pytest.mark.parametrize("link", [{"loss": 1e-12, "seed": 3}, {"jitter": 1e-15, "seed": 3}])
@pytest.mark.parametrize("engine", ENGINES)
def test_zero_delay_lossy_link_delivers_same_time_sends(link, ordering, engine):
    """A zero-delay link with (negligible) loss or jitter delivers what an ideal one does,
    also the value sent a second time at t0."""
    ideal = moved_source(ordering=ordering, engine=engine).run(0.01)
    lossy = moved_source(ordering=ordering, engine=engine, **link).run(0.01)
    assert ideal.ok and lossy.ok
    # (a jitter of 1 fs stays within the quantum's rounding tolerance: no extra step)
    np.testing.assert_array_equal(lossy.data["sg2.dFR"], ideal.data["sg2.dFR"])


@pytest.mark.parametrize("engine", ENGINES)
def test_decimation_samples_time_not_grid_points(engine):
    """Record on multiples of decimation x h, also after an event off the grid."""
    m = two_generators(engine=engine)
    m.decimation = 10
    r = m.run(0.05, events=[Event(0.0123456, "sg2", "V_im", 0.0)])
    assert r.ok, r.error
    t = r.data.index.to_numpy()
    np.testing.assert_allclose(t, np.arange(6) * 10 * H, rtol=0, atol=1e-15)
