"""The sweep runner (orchestrator/studies/sweep/): spec, validation, failures, resume, kill, Dask.

The co-simulations are short (the single-event scenario cut to 6.5 s, one operation at 5 s,
decimation 50); a few tests use a fake runner (``fake_run`` below, resolved by the worker
processes as ``test_sweep:fake_run``) where only the sweep machinery is under test.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from orchestrator.cosim.master import Result
from orchestrator.cosim.system import SimulationError
from orchestrator.microgrid import scenario as scenario_mod
from orchestrator.microgrid.scenario import ScenarioError
from orchestrator.studies import sweep
from orchestrator.studies.sweep import SweepError, SweepSpec, run_sweep

ROOT = Path(__file__).resolve().parents[2]
SINGLE_EVENT = ROOT / "scenarios" / "single_event.toml"


def short_single_event() -> scenario_mod.Scenario:
    """The single-event scenario cut to 6.5 s: TSW4 closes at 5 s."""
    scn = scenario_mod.load(SINGLE_EVENT)
    return scn.with_changes(stop_time=6.5, operations=scn.operations[:1], decimation=50)


def fake_run(scn, out=None, progress=False):
    """A stand-in for ffc.run_with_ffcs: instant; seed 13 kills its worker, seed 7 fails, seed 5
    gives an FMU failure at 0.5 s after recording its rows up to it."""
    seed = scn.communication.seed
    if seed == 13:
        os.kill(os.getpid(), signal.SIGKILL)  # a worker that dies (an FMU that segfaults)
    t = np.linspace(0.0, scn.stop_time, 101)
    df = pd.DataFrame(
        {"sup.df": 1e-4 * seed * np.exp(-t), "sg1.P_m": 0.1 + 0 * t}, index=pd.Index(t)
    )
    df.index.name = "time"
    if seed == 7:
        raise RuntimeError("seed 7 is unlucky")
    error = None
    if seed == 5:
        df = df.loc[df.index < 0.5 * scn.stop_time]
        error = SimulationError("sg1", "fmi2DoStep", 0.5 * scn.stop_time, 3, "diverged")
    result = Result(df, error, 100, 0.0)
    if out is not None:
        from orchestrator.cosim.master import write_result

        write_result(result, out)
    return result


def records(out: Path) -> dict[str, dict]:
    return {p.parent.name: json.loads(p.read_text()) for p in (out / "runs").glob("*/metrics.json")}


def attempts(out: Path, run_id: str) -> int:
    return len((out / "runs" / run_id / "attempts.log").read_text().splitlines())


# ------------------------------------------------------------------------ spec and checks
def test_grid_expansion_and_shorthands():
    base = short_single_event()
    spec = SweepSpec(base, grid={"case": [1, 2], "e": [-0.4, 0.4], "dT_d": [0.0, 0.1, 0.2]})
    runs = spec.expand()
    assert len(runs) == 12
    assert len({r.id for r in runs}) == 12
    first, last = runs[0], runs[-1]
    assert first.name == "case=1,e=-0.4,dT_d=0"
    assert (first.scenario.case, first.scenario.ffc.error) == (1, -0.4)
    assert last.scenario.communication.delay == 0.2 and last.scenario.case == 2
    # the rest of the scenario is the base's
    assert last.scenario.operations == base.operations
    assert last.scenario.ffc.load_model == base.ffc.load_model
    # shorthand and long names, int and float: the same run, the same id
    a = SweepSpec(base, runs=[{"e": 0, "dT_d": 0, "seed": 4}]).expand()[0]
    b = SweepSpec(
        base,
        runs=[{"ffc__error": 0.0, "communication__delay": 0.0, "communication__seed": 4}],
    ).expand()[0]
    assert a.id == b.id and a.scenario == b.scenario
    assert a.scenario.communication.seed == 4
    # the id depends on the values only, not on the order of the grid
    c = SweepSpec(base, grid={"dT_d": [0.1], "case": [1]}).expand()[0]
    d = SweepSpec(base, grid={"case": [1], "dT_d": [0.1]}).expand()[0]
    assert c.id == d.id
    # a field with a list value
    r = SweepSpec(base, grid={"start_topology": [["TSW1"], ["TSW1", "SSW3"]]}).expand()
    assert [x.name for x in r] == ["start_topology=TSW1", "start_topology=TSW1+SSW3"]


def test_spec_from_toml(tmp_path):
    (tmp_path / "sweep.toml").write_text(
        f"""
scenario = "{os.path.relpath(SINGLE_EVENT, tmp_path)}"
[set]
stop_time = 6.5
operations = [{{ time = 5.0, switch = "TSW4", action = "close" }}]
[grid]
e = [-0.8, 0.0, 0.8]
dT_d = [0.0, 0.5]
"""
    )
    spec = sweep.load_spec(tmp_path / "sweep.toml")
    runs = spec.expand()
    assert len(runs) == 6
    assert all(r.scenario.stop_time == 6.5 and len(r.scenario.operations) == 1 for r in runs)
    assert runs[-1].fields == {"e": 0.8, "dT_d": 0.5}
    (tmp_path / "runs.toml").write_text(
        f"""
scenario = "{SINGLE_EVENT}"
set = {{ stop_time = 6.5, operations = [] }}
[[run]]
case = 1
seed = 3
[[run]]
case = 3
"""
    )
    runs = sweep.load_spec(tmp_path / "runs.toml").expand()
    assert [(r.scenario.case, r.scenario.communication.seed) for r in runs] == [(1, 3), (3, 1)]


@pytest.mark.parametrize(
    ("kwargs", "error", "message"),
    [
        ({"grid": {"dTd": [0.1]}}, ScenarioError, "sweep field 'dTd': unknown scenario field"),
        ({"grid": {"ffc__eror": [0.1]}}, ScenarioError, "unknown field 'eror' of [ffc]"),
        ({"grid": {"comm__delay": [0.1]}}, ScenarioError, "'comm' is not a scenario section"),
        ({"runs": [{"case": 1}, {"cse": 2}]}, ScenarioError, "sweep field 'cse'"),
        ({"fixed": {"stoptime": 1.0}, "grid": {"e": [0]}}, ScenarioError, "'stoptime'"),
        ({"grid": {}}, SweepError, "the grid is empty"),
        ({"grid": {"e": [0.1], "dT_d": []}}, SweepError, "grid field 'dT_d' has no values"),
        ({"grid": {"e": 0.1}}, SweepError, "must be a list of values"),
        ({"runs": []}, SweepError, "the list of runs is empty"),
        ({}, SweepError, "nothing to run"),
        ({"grid": {"e": [0]}, "runs": [{"e": 0}]}, SweepError, "not both"),
        ({"grid": {"e": [0.1, 0.10]}}, SweepError, "are the same run"),
        ({"runs": [{"e": 0.1}, {"ffc__error": 0.1}]}, SweepError, "are the same run"),
        ({"runs": [{"e": 0.1, "ffc__error": 0.2}]}, SweepError, "both set ffc__error"),
        # bad values: the scenario's own message, naming the run
        ({"grid": {"case": [1, 7]}}, ScenarioError, "grid point case=7: case = 7 must be <= 4"),
        ({"runs": [{"e": 0.0}, {"e": 9.0}]}, ScenarioError, "run[1] e=9: ffc.error = 9.0"),
        ({"grid": {"dT_d": [-0.1]}}, ScenarioError, "communication.delay = -0.1 must be >= 0"),
        ({"grid": {"stop_time": [4.0]}}, ScenarioError, "is after stop_time = 4.0"),
        ({"grid": {"e": [0]}, "results": "all"}, SweepError, "results = 'all' must be one of"),
    ],
)
def test_bad_specs_are_refused_before_anything_runs(tmp_path, kwargs, error, message):
    spec = SweepSpec(short_single_event(), **kwargs)
    with pytest.raises(error) as info:
        run_sweep(spec, tmp_path / "out", workers=1, progress=False)
    assert message in str(info.value)
    assert not (tmp_path / "out").exists()


def test_bad_files_and_arguments(tmp_path):
    with pytest.raises(SweepError, match="does not exist"):
        sweep.load_spec(tmp_path / "missing.toml")
    (tmp_path / "a.toml").write_text('scenario = "nope.toml"\n[grid]\ne = [0]\n')
    with pytest.raises(ScenarioError, match="nope.toml does not exist"):
        sweep.load_spec(tmp_path / "a.toml")
    (tmp_path / "b.toml").write_text(f'scenario = "{SINGLE_EVENT}"\n[gird]\ne = [0]\n')
    with pytest.raises(SweepError, match="unknown key 'gird'"):
        sweep.load_spec(tmp_path / "b.toml")
    (tmp_path / "c.toml").write_text(f'scenario = "{SINGLE_EVENT}"\nresults = 1\n[grid]\ne = [0]\n')
    with pytest.raises(SweepError, match="c.toml: sweep: results = 1 must be one of 'metrics'"):
        sweep.load_spec(tmp_path / "c.toml")
    (tmp_path / "d.toml").write_text(
        f'scenario = "{SINGLE_EVENT}"\nresults = "full"\n[grid]\ne = [0]\n'
    )
    assert sweep.load_spec(tmp_path / "d.toml").results == "full"
    spec = SweepSpec(short_single_event(), grid={"e": [0.0]})
    with pytest.raises(SweepError, match="workers = 0 must be a positive integer"):
        run_sweep(spec, tmp_path / "out", workers=0, progress=False)


def test_unreachable_scheduler_is_a_clear_error_within_seconds(tmp_path):
    spec = SweepSpec(short_single_event(), grid={"e": [0.0]})
    t0 = time.monotonic()
    with pytest.raises(SweepError, match=r"cannot reach the Dask scheduler at 'tcp://127.0.0.1:1'"):
        run_sweep(spec, tmp_path / "out", scheduler="tcp://127.0.0.1:1", connect_timeout=2.0)
    assert time.monotonic() - t0 < 15.0
    assert not list((tmp_path / "out").glob("runs/*"))


# ------------------------------------------------------------------ real runs, local pool
@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory):
    """Two real runs and one failing at build time, on 2 local workers (keeping every row)."""
    out = tmp_path_factory.mktemp("sweep") / "out"
    spec = SweepSpec(
        short_single_event(),
        runs=[{"dT_d": 0.0}, {"start_topology": ["TSW1", "NOPE"]}, {"dT_d": 0.2, "seed": 2}],
        results="full",
    )
    t0 = time.time()
    df = run_sweep(spec, out, workers=2, progress=True)
    return spec, out, df, t0


def test_runs_are_stored_and_a_failing_run_does_not_stop_the_sweep(local_sweep):
    spec, out, df, _ = local_sweep
    runs = spec.expand()
    assert list(df["id"]) == [r.id for r in runs]
    assert list(df["status"]) == ["ok", "failed", "ok"]
    for r in runs:
        d = out / "runs" / r.id
        rec = json.loads((d / "metrics.json").read_text())
        assert rec["id"] == r.id and rec["name"] == r.name and rec["attempt"] == 1
        assert rec["fields"] == r.fields
    ok = out / "runs" / runs[0].id
    data = pd.read_parquet(ok / "results.parquet")
    assert data["time"].iloc[-1] == pytest.approx(6.5)
    rec = json.loads((ok / "metrics.json").read_text())
    assert rec["status"] == "ok" and rec["error"] is None
    # the grid's steps, and one more: the step after TSW4 closes (5 s) is taken in halves
    assert rec["steps"] == round(6.5 / runs[0].scenario.step) + 1
    # the metrics are the metrics module's on the stored results
    from orchestrator.microgrid import metrics

    m = metrics.compute(data.set_index("time"), operations=[5.0])
    for k in sweep.METRIC_NAMES:
        assert rec["metrics"][k] == pytest.approx(m[k], rel=1e-12)
        assert df.loc[0, k] == pytest.approx(m[k], rel=1e-12)
    assert rec["metrics"]["df_pk"] > 0.1  # TSW4 closing does move the frequency
    assert not (ok / "error.json").exists()
    # the failing run: recorded with its error
    bad = out / "runs" / runs[1].id
    rec = json.loads((bad / "metrics.json").read_text())
    assert rec["status"] == "failed"
    assert rec["error"]["type"] == "ScenarioError"
    assert "unknown switch 'NOPE'" in rec["error"]["message"]
    err = json.loads((bad / "error.json").read_text())
    assert "unknown switch 'NOPE'" in err["message"] and "Traceback" in err["traceback"]
    assert "unknown switch 'NOPE'" in df.loc[1, "error"]
    # the summary files hold the same table
    for s in (pd.read_csv(out / "summary.csv"), sweep.read_summary(out)):
        assert list(s["status"]) == ["ok", "failed", "ok"]
        assert list(s.columns[:5]) == ["id", "name", "status", "dT_d", "start_topology"]


def test_what_a_run_keeps_is_the_sweep_files_choice(tmp_path):
    # decimation 1: n = 6.5 s / h + 1 rows (2601 at 2.5 ms), more than the envelope's 2 x 1000
    base = short_single_event().with_changes(decimation=1)
    n = round(base.stop_time / base.step) + 1
    b = -(-n // 1000)  # rows per bin: ceil(n / 1000)
    nb = -(-n // b)  # bins, the last one the rest
    runs, kept, sizes = [{"dT_d": 0.0}], {}, {}
    for keep in ("metrics", "decimated", "full"):
        out = tmp_path / keep
        df = run_sweep(SweepSpec(base, runs=runs, results=keep), out, workers=1, progress=False)
        assert list(df["status"]) == ["ok"]
        d = out / "runs" / df.loc[0, "id"]
        kept[keep] = sorted(p.name for p in d.iterdir() if p.name.startswith("results"))
        sizes[keep] = df.attrs["sweep"]["disk_bytes"]
        line = sweep.summary_line(df, out)
        assert f'on disk (results = "{keep}")' in line, line
        if keep == "full":
            full = pd.read_parquet(d / "results.parquet").set_index("time")
        if keep == "decimated":
            env = pd.read_parquet(d / "results_decimated.parquet").set_index("time")
        m = json.loads((d / "metrics.json").read_text())["metrics"]
        if keep == "metrics":
            first = m
        assert m == first  # the metrics come from the whole run, whatever is kept
    assert kept == {
        "metrics": [],
        "decimated": ["results_decimated.parquet"],
        "full": ["results.parquet"],
    }
    assert sizes["metrics"] < sizes["decimated"] < sizes["full"]
    # the envelope: bins of b rows, nb of them (the last one the rest), each its min and max
    assert len(full) == n and len(env) == 2 * nb and list(env.columns) == list(full.columns)
    x, e = full["sup.df"].to_numpy(), env["sup.df"].to_numpy()
    lo, hi = np.minimum(e[0::2], e[1::2]), np.maximum(e[0::2], e[1::2])
    m = nb - 1
    assert np.array_equal(lo[:-1], x[: m * b].reshape(m, b).min(axis=1))
    assert np.array_equal(hi[:-1], x[: m * b].reshape(m, b).max(axis=1))
    assert (lo[-1], hi[-1]) == (x[m * b :].min(), x[m * b :].max())
    assert np.ptp(x) > 1e-4  # TSW4 closing moves the frequency


def test_a_failed_run_keeps_its_rows_whatever_the_sweep_keeps(tmp_path):
    spec = SweepSpec(short_single_event(), grid={"seed": [1, 5]})  # results = "metrics"
    assert spec.results == "metrics"
    df = run_sweep(spec, tmp_path / "out", workers=1, progress=False, runner="test_sweep:fake_run")
    ids = dict(zip(df["name"], df["id"], strict=True))
    assert dict(zip(df["name"], df["status"], strict=True)) == {"seed=1": "ok", "seed=5": "failed"}
    run = tmp_path / "out" / "runs"
    assert not (run / ids["seed=1"] / "results.parquet").exists()
    kept = pd.read_parquet(run / ids["seed=5"] / "results.parquet")
    assert len(kept) == 50 and kept["time"].iloc[-1] < 3.25  # the rows up to the failure


def test_resume_skips_finished_runs(local_sweep):
    spec, out, _, _ = local_sweep
    before = {p: p.stat().st_mtime_ns for p in (out / "runs").glob("*/metrics.json")}
    # the same runs and one more: only the new one runs
    more = SweepSpec(spec.base, runs=[*spec.runs, {"dT_d": 0.1}])
    df = run_sweep(more, out, workers=2, progress=False)
    assert list(df["status"]) == ["ok", "failed", "ok", "ok"]
    assert {p: p.stat().st_mtime_ns for p in before} == before
    assert all(attempts(out, r) == 1 for r in df["id"])
    # a failed run is final unless asked: --retry-failed reruns it (and only it)
    df = run_sweep(more, out, workers=1, progress=False, retry_failed=True)
    assert attempts(out, df["id"][1]) == 2 and df["attempt"][1] == 2
    assert [attempts(out, r) for r in df["id"]] == [1, 2, 1, 1]
    # the runs of another base scenario in the same folder are refused
    other = SweepSpec(spec.base.with_changes(decimation=10), runs=spec.runs)
    with pytest.raises(SweepError, match="of another scenario"):
        run_sweep(other, out, workers=1, progress=False)


def test_kill_and_restart_loses_no_run_and_runs_none_twice(tmp_path):
    (tmp_path / "sweep.toml").write_text(
        f"""
scenario = "{SINGLE_EVENT}"
[set]
stop_time = 6.5
decimation = 50
operations = [{{ time = 5.0, switch = "TSW4", action = "close" }}]
[grid]
dT_d = [0.0, 0.1, 0.2]
"""
    )
    out = tmp_path / "out"
    runs = sweep.load_spec(tmp_path / "sweep.toml").expand()
    cmd = [sys.executable, "-m", "orchestrator.studies.sweep", str(tmp_path / "sweep.toml")]
    cmd += ["--out", str(out), "--workers", "2", "--no-progress"]
    # run outside the source tree: "python -m" puts the working folder first on sys.path, and
    # the tests use the installed package (with its built FMUs)
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=tmp_path)
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        if records(out):
            break
        time.sleep(0.05)
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(signal.SIGKILL)  # the sweep process only: its workers must follow
    proc.wait()
    done = records(out)
    assert 1 <= len(done) < len(runs)
    mtimes = {k: (out / "runs" / k / "metrics.json").stat().st_mtime_ns for k in done}
    # the workers of the killed sweep are gone: nothing more gets finished behind our back
    time.sleep(1.5)
    assert records(out).keys() == done.keys()
    df = run_sweep(tmp_path / "sweep.toml", out, workers=2, progress=False)
    assert sorted(df["id"]) == sorted(r.id for r in runs)  # every run, once
    assert (df["status"] == "ok").all()
    final = records(out)
    assert final.keys() == {r.id for r in runs}
    for k in done:  # finished before the kill: not run again
        assert attempts(out, k) == 1
        assert (out / "runs" / k / "metrics.json").stat().st_mtime_ns == mtimes[k]
        assert final[k] == done[k]
    for k in final.keys() - done.keys():  # killed half-way or not started: done once now
        assert final[k]["attempt"] == attempts(out, k) <= 2
    summary = sweep.read_summary(out)
    assert summary["id"].is_unique and len(summary) == len(runs)


# --------------------------------------------------------------------- machinery (fake runs)
def test_a_worker_that_dies_is_recorded_and_the_sweep_continues(tmp_path):
    base = short_single_event()
    spec = SweepSpec(base, grid={"seed": [1, 13, 7, 2, 3, 4]})
    df = run_sweep(spec, tmp_path / "out", workers=2, progress=False, runner="test_sweep:fake_run")
    status = dict(zip(df["name"], df["status"], strict=True))
    assert status == {
        "seed=1": "ok",
        "seed=13": "failed",
        "seed=7": "failed",
        "seed=2": "ok",
        "seed=3": "ok",
        "seed=4": "ok",
    }
    err = dict(zip(df["name"], df["error"], strict=True))
    assert err["seed=13"].startswith("WorkerDied: the worker process died")
    assert err["seed=7"] == "RuntimeError: seed 7 is unlucky"
    assert df.loc[df["name"] == "seed=4", "df_pk"].item() == pytest.approx(60 * 4e-4, rel=1e-2)


def test_cli_main(tmp_path, capsys):
    import argparse

    (tmp_path / "s.toml").write_text(
        f'scenario = "{SINGLE_EVENT}"\n[grid]\nstart_topology = [["X1"], ["X2"]]\n'
    )
    parser = sweep.add_arguments(argparse.ArgumentParser(prog="mgcosim sweep"))
    args = parser.parse_args([str(tmp_path / "s.toml"), "--out", str(tmp_path / "o")])
    args.no_progress = True
    assert args.func(args) == 1  # both runs fail (unknown switches): exit status 1
    text = capsys.readouterr().out
    assert "2 runs: 0 ok, 2 failed" in text and "unknown switch 'X1'" in text
    assert sweep.cli_sweep([str(tmp_path / "missing.toml"), "--out", str(tmp_path)]) == 2
    assert "does not exist" in capsys.readouterr().err


# ----------------------------------------------------------------------------- Dask
def test_dask_local_cluster(local_sweep, tmp_path):
    distributed = pytest.importorskip("distributed")
    spec, local_out, local_df, _ = local_sweep
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        df = run_sweep(spec, tmp_path / "out", scheduler=cluster.scheduler_address)
        recs = records(tmp_path / "out").values()
        with distributed.Client(cluster) as client:
            worker_pids = client.run(os.getpid)
        # each run ran in a process of its Dask worker's (kept for the worker's next runs)
        parents = {
            r["pid"]: int(Path(f"/proc/{r['pid']}/stat").read_text().split()[3]) for r in recs
        }
    assert list(df["status"]) == ["ok", "failed", "ok"]
    for r in recs:
        assert parents[r["pid"]] == worker_pids[r["worker"]]
    # the same runs give the same results as on the local pool
    for k in sweep.METRIC_NAMES:
        np.testing.assert_allclose(df[k], local_df[k], rtol=1e-12)
    assert "unknown switch 'NOPE'" in df.loc[1, "error"]
