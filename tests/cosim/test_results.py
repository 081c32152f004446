"""Results written as they come (orchestrator/cosim/results.py): both engines hand their rows
to one writer in bounded chunks.

References: the run of the same system held in memory in one piece (the compiled core's row
buffer unbounded, the Python engine's buffer as long as the run: the two engines as they
recorded before results were streamed), compared bit for bit; the rows of a failed run as
the in-memory run gives them; the min and max of each bin of rows computed here with numpy.
The runs are short and the chunks small (a few dozen rows), so every run writes many row
groups and a chunk boundary falls inside every interval that matters (an operation, the
failure, the settling after an operation).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from orchestrator.analysis import ffc
from orchestrator.cosim import results
from orchestrator.cosim.core import CoreSystem, describe
from orchestrator.cosim.delays import LinkModel
from orchestrator.cosim.fmus import fmu_path
from orchestrator.cosim.master import ENGINES, Component, Connection, Event, Master, Signal
from orchestrator.cosim.system import Result, write_result
from orchestrator.microgrid import builder as microgrid
from orchestrator.microgrid import checks, metrics, scenario

H = 1e-3
BIG = 10**9  # chunk rows: the whole run in one chunk (the in-memory reference)


def bits_equal(a: np.ndarray, b: np.ndarray) -> bool:
    """Same shape and the same 64 bits in every element (NaN payloads included)."""
    a, b = np.ascontiguousarray(a, np.float64), np.ascontiguousarray(b, np.float64)
    return a.shape == b.shape and np.array_equal(a.view(np.int64), b.view(np.int64))


def assert_same_frame(got: pd.DataFrame, want: pd.DataFrame) -> None:
    assert list(got.columns) == list(want.columns)
    assert got.index.name == want.index.name == "time"
    assert bits_equal(got.index.to_numpy(), want.index.to_numpy())
    assert bits_equal(got.to_numpy(), want.to_numpy())


def short_single_event(case: int, **changes) -> scenario.Scenario:
    """The single-event study cut to 6 s: TSW4 closes at 5 s (FFC deliveries in case 1)."""
    base = scenario.shipped("single_event")
    cut = {"stop_time": 6.0, "operations": base.operations[:1], **changes}
    return base.with_changes(case=case, **cut)


@pytest.mark.parametrize("engine", ENGINES)
def test_the_streamed_parquet_is_the_in_memory_frame_bit_for_bit(tmp_path, engine):
    # case 1: the deliveries add off-grid communication points, decimation 3 leaves them out
    scn = short_single_event(1, decimation=3, engine=engine)
    system = microgrid.build(scn, ffc.sets_for(scn))
    m = microgrid.make_master(system, scn)
    whole = m.run(scn.stop_time, system.events, chunk_rows=BIG)
    assert not whole.streamed and whole.ok
    streamed = m.run(scn.stop_time, system.events, out=tmp_path, chunk_rows=97)
    assert streamed.streamed and streamed.ok
    n = len(whole.data)
    assert n == round(scn.stop_time / scn.step) // 3 + 1
    assert streamed.rows == n and streamed.steps == whole.steps
    # the file: row groups of the chunk size, the last one the rest
    f = pq.ParquetFile(tmp_path / "results.parquet")
    sizes = [f.metadata.row_group(g).num_rows for g in range(f.num_row_groups)]
    assert sizes == [97] * (n // 97) + [n % 97]
    # read back as pandas reads any results.parquet: the frame, bit for bit
    saved = pd.read_parquet(tmp_path / "results.parquet")
    assert list(saved.columns) == ["time", *whole.data.columns]
    assert_same_frame(saved.set_index("time"), whole.data)
    assert_same_frame(streamed.data, whole.data)  # read back lazily
    assert streamed.write_time > 0
    # the deliveries moved the run (the comparison is about a transient, not a flat line)
    assert np.ptp(whole.data["sup.df"]) > 1e-4


def test_both_engines_write_the_same_file(tmp_path):
    scn = short_single_event(2, stop_time=1.0, operations=(), decimation=7)
    system = microgrid.build(scn, None)
    for engine in ENGINES:
        m = microgrid.make_master(system, scn.with_changes(engine=engine))
        assert m.run(scn.stop_time, system.events, out=tmp_path / engine, chunk_rows=10).ok
    a, b = ((tmp_path / e / "results.parquet").read_bytes() for e in ENGINES)
    assert a == b


def two_generators(engine: str) -> Master:
    """sg1 driven by a dFR ramp and a V_im signal; its P_e feeds sg2's dFR."""
    start = checks.sg_operating_point()
    comps = [
        Component("sg1", fmu_path("SynchronousGenerator"), dict(start)),
        Component("sg2", fmu_path("SynchronousGenerator"), dict(start)),
    ]
    conns = [Connection("sg1", "P_e", "sg2", "dFR", LinkModel(delay=2 * H))]
    v_im = start["V_im"]
    signals = [Signal("sg1", "V_im", lambda t: v_im + 0.05 * math.sin(40 * t))]
    rec = [("sg1", "P_e"), ("sg2", "dFR"), ("sg2", "omega")]
    return Master(comps, conns, step=H, record=rec, signals=signals, engine=engine)


@pytest.mark.parametrize("engine", ENGINES)
def test_a_run_that_fails_midway_keeps_its_rows_up_to_the_failure(tmp_path, engine):
    # sg2's V_re becomes NaN at 0.0375 s, between the chunks of 5 rows
    events = [Event(0.0375, "sg2", "V_re", math.nan)]
    whole = two_generators(engine).run(0.1, events, chunk_rows=BIG)
    r = two_generators(engine).run(0.1, events, out=tmp_path, chunk_rows=5)
    for x in (whole, r):
        assert not x.ok and x.error.component == "sg2" and x.error.time == 0.0375
    # rows up to 0.037 s (the failed point records nothing): 38 rows in 8 row groups
    f = pq.ParquetFile(tmp_path / "results.parquet")
    assert f.metadata.num_rows == 38 and f.num_row_groups == 8
    saved = pd.read_parquet(tmp_path / "results.parquet").set_index("time")
    assert saved.index[-1] == pytest.approx(0.037)
    assert_same_frame(saved, whole.data)
    err = json.loads((tmp_path / "error.json").read_text())
    assert err == r.error.to_dict() and err["status"] == "fmi2Error"


@pytest.mark.parametrize("engine", ENGINES)
def test_a_run_that_raises_midway_leaves_a_readable_file(tmp_path, engine):
    # not an FMU failure: the signal's own Python raises at 0.05 s (the Python engine calls
    # it at each point, the compiled one before the run: then nothing is written)
    def fails(t):
        if np.any(np.asarray(t) >= 0.05):
            raise KeyError("no value after 0.05 s")
        return 0.0

    m = two_generators(engine)
    m.signals = [Signal("sg1", "dFR", fails)]
    with pytest.raises(KeyError):
        m.run(0.1, out=tmp_path, chunk_rows=7)
    path = tmp_path / "results.parquet"
    if engine == "python":
        saved = pd.read_parquet(path)
        assert len(saved) == 50 and saved["time"].iloc[-1] == pytest.approx(0.049)
    else:
        assert not path.exists()


def test_write_result_of_an_in_memory_run_is_the_streamed_file(tmp_path):
    m = two_generators("compiled")
    r = m.run(0.05, out=tmp_path / "a")
    write_result(m.run(0.05), tmp_path / "b")
    assert (tmp_path / "a" / "results.parquet").read_bytes() == (
        tmp_path / "b" / "results.parquet"
    ).read_bytes()
    # a streamed result written into its own folder is not rewritten
    before = (tmp_path / "a" / "results.parquet").stat().st_mtime_ns
    write_result(r, tmp_path / "a")
    assert (tmp_path / "a" / "results.parquet").stat().st_mtime_ns == before


def test_the_core_stops_at_a_full_row_buffer():
    start = checks.sg_operating_point()
    comps = [Component("sg", fmu_path("SynchronousGenerator"), dict(start))]
    text, blob = describe(comps, [], step=H, stop_time=0.02, record=[("sg", "omega")])
    with CoreSystem(text, blob) as cs:
        with pytest.raises(ValueError, match="row capacity -1 must be >= 0"):
            cs.set_row_capacity(-1)
        cs.set_row_capacity(4)
        cs.start()  # records t = 0
        rc, done = cs.advance(100)
        assert (rc, done, cs.n_rows) == (0, 3, 4)
        assert cs.advance(100) == (0, 0)  # full: no step until the rows are read
        t, _ = cs.rows()
        assert t.tolist() == pytest.approx([0.0, 0.001, 0.002, 0.003])
        cs.clear_rows()
        rc, done = cs.advance(100)
        assert (rc, done, cs.n_rows) == (0, 4, 4)
        assert cs.rows()[0][0] == pytest.approx(0.004)
        with pytest.raises(ValueError, match="row capacity 2 is below the 4 rows held"):
            cs.set_row_capacity(2)


def test_result_needs_data_or_a_file():
    with pytest.raises(ValueError, match="needs its data or the path"):
        Result(None, None, 0, 0.0)


# ------------------------------------------------------------------------- the envelope
def frame_with_peaks(n: int = 10007) -> pd.DataFrame:
    t = np.arange(n) * 0.005
    rng = np.random.default_rng(3)
    x = np.sin(t) + 0.01 * rng.standard_normal(n)
    x[4321] = 7.5  # one-sample peaks, far outside the rest
    x[8000] = -6.0
    y = np.cos(3 * t)
    y[100:400] = np.nan  # a column the run did not have for a while
    return pd.DataFrame({"a.x": x, "a.y": y}, index=pd.Index(t, name="time"))


@pytest.mark.parametrize("chunk", [10007, 1000, 333, 7])
def test_the_envelope_keeps_every_bins_min_and_max(chunk):
    d = frame_with_peaks()
    n, bins = len(d), 50
    per = math.ceil(n / bins)  # 201 rows a bin, the last one 158
    env = results.envelope((d.iloc[k : k + chunk] for k in range(0, n, chunk)), n, bins)
    assert len(env) == 2 * bins and list(env.columns) == ["a.x", "a.y"]
    for b in range(bins):
        part = d.iloc[b * per : (b + 1) * per]
        assert env.index[2 * b] == part.index[0] and env.index[2 * b + 1] == part.index[-1]
        for col in d.columns:
            pair = env[col].iloc[2 * b : 2 * b + 2].to_numpy()
            v = part[col].to_numpy()
            if np.isnan(v).all():
                assert np.isnan(pair).all()
                continue
            lo, hi = np.nanmin(v), np.nanmax(v)
            # in the order they occur in the bin
            first = lo if np.nanargmin(v) <= np.nanargmax(v) else hi
            assert pair.tolist() == [first, hi if first == lo else lo]
    assert env["a.x"].max() == 7.5 and env["a.x"].min() == -6.0  # no peak is lost


def test_a_short_run_is_its_own_envelope():
    d = frame_with_peaks().iloc[:80]
    pd.testing.assert_frame_equal(results.envelope([d.iloc[:30], d.iloc[30:]], 80, 40), d)


# ---------------------------------------------------------------- metrics from the stream
def whole_frame_metrics(d: pd.DataFrame, f0: float, ops: list[float], band: float) -> dict:
    """The comparison factors of a whole frame, written out here from their definitions
    (orchestrator/microgrid/metrics.py's docstring), one numpy expression each."""
    t = d.index.to_numpy()
    x = d["sup.df"].to_numpy() * f0

    def rms(y):
        return math.sqrt(np.trapezoid(y**2, t) / (t[-1] - t[0]))

    settle = []
    for k, t_op in enumerate(ops):
        t_end = ops[k + 1] if k + 1 < len(ops) else t[-1]
        seg = (t >= t_op) & (t <= t_end)
        ts, outside = t[seg], np.flatnonzero(np.abs(x[seg]) > band)
        # until the sample after the last one outside the band (the segment's last at most)
        settle.append(ts[min(outside[-1] + 1, len(ts) - 1)] - t_op if outside.size else 0.0)
    pm = d[[c for c in d.columns if c.endswith(".P_m")]].sum(axis=1).to_numpy()
    pig = d[[c for c in d.columns if c.endswith(".P_IG")]].sum(axis=1).to_numpy()
    return {
        "df_pk": x.max() - x.min(),
        "df_rms": rms(x),
        "dT_set": float(np.mean(settle)),
        "dPM_rms": rms(pm - pm[0]),
        "dPIG_rms": rms(pig - pig[0]),
    }


@pytest.mark.parametrize("case", [1, 2])
def test_the_metrics_from_the_stream_are_those_of_the_whole_frame(tmp_path, case):
    # both operations: TSW4 closes at 5 s, SSW1 opens at 15 s; chunks of 97 rows cut the
    # settling after each (and the operations themselves fall inside chunks)
    scn = scenario.shipped("single_event").with_changes(case=case, stop_time=20.0)
    system = microgrid.build(scn, ffc.sets_for(scn))
    m = microgrid.make_master(system, scn)
    streamed = m.run(scn.stop_time, system.events, out=tmp_path, chunk_rows=97)
    n = round(scn.stop_time / scn.step) // scn.decimation + 1  # 4001 rows
    assert pq.ParquetFile(tmp_path / "results.parquet").num_row_groups == math.ceil(n / 97)
    got = metrics.of_run(scn, streamed)
    whole = pd.read_parquet(tmp_path / "results.parquet").set_index("time")
    want = whole_frame_metrics(whole, 60.0, [5.0, 15.0], metrics.SETTLING_BAND_HZ)
    print(got)
    assert got["df_pk"] == want["df_pk"] and got["dT_set"] == want["dT_set"]
    for k in ("df_rms", "dPM_rms", "dPIG_rms"):  # sums of chunks: rounding only
        assert got[k] == pytest.approx(want[k], rel=1e-12)
    # the settling lasts longer than a chunk (0.485 s), so it spans chunk boundaries
    assert want["dT_set"] > 97 * scn.step * scn.decimation
    assert all(math.isfinite(v) and v > 0 for v in want.values())


def test_the_settling_ends_at_a_chunk_boundary():
    # the last sample outside the band is the last row of a chunk: the settling ends at the
    # next chunk's first row; and when it is the segment's last row, at that row
    t = np.arange(20) * 0.1
    x = np.zeros(20)
    x[[3, 9]] = 1.0  # outside the band (in Hz, f0 = 1)
    d = pd.DataFrame({"sup.df": x}, index=pd.Index(t, name="time"))
    for ops, want in (([0.2], 1.0 - 0.2), ([0.2, 0.9], ((0.9 - 0.2) + (1.0 - 0.9)) / 2)):
        s = metrics.Stream(f0=1.0, operations=ops)
        s.add(d.iloc[:10]).add(d.iloc[10:])
        ref = whole_frame_metrics(d, 1.0, ops, metrics.SETTLING_BAND_HZ)
        assert s.values()["dT_set"] == pytest.approx(ref["dT_set"]) == pytest.approx(want)
