"""Sweeps under faults: a run that hangs (the per-run timeout), a worker that dies, on the local
pool and on a real Dask cluster (``dask scheduler`` + two ``dask worker`` processes on
127.0.0.1, ephemeral ports, torn down at the end even when a test fails).

Most runs here are instant stand-ins (``fault_run`` below, resolved by the worker processes
as ``test_sweep_faults:fault_run``); the worker-kill test runs real co-simulations.
"""

from __future__ import annotations

import contextlib
import ctypes
import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from orchestrator.cosim.master import Result, write_result
from orchestrator.microgrid import scenario as scenario_mod
from orchestrator.studies import sweep
from orchestrator.studies.sweep import SweepError, SweepSpec, run_sweep

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
SINGLE_EVENT = ROOT / "scenarios" / "single_event.toml"
RESTORATION = ROOT / "scenarios" / "restoration.toml"

#: the run that hangs (on its first attempt) and the run that kills its worker (every time)
HANGS, KILLS = 3, 13
GRID = [1, 2, HANGS, 4, KILLS, 6, 7, 8, 9, 10]
#: the stand-in runner below, as the worker processes resolve it
FAULT_RUN = "test_sweep_faults:fault_run"


def short_single_event() -> scenario_mod.Scenario:
    scn = scenario_mod.load(SINGLE_EVENT)
    return scn.with_changes(stop_time=6.5, operations=scn.operations[:1], decimation=50)


def attempts(run_dir: Path) -> list[str]:
    try:
        return (Path(run_dir) / "attempts.log").read_text().splitlines()
    except FileNotFoundError:
        return []


def fault_run(scn, out=None, progress=False):
    """A stand-in runner: 1 s of sleep, except seed 3 sleeps for ever on its first attempt
    and seed 13 kills the process it runs in (an FMU that segfaults)."""
    seed = scn.communication.seed
    if seed == KILLS:
        os.kill(os.getpid(), signal.SIGKILL)
    if seed == HANGS and out is not None and len(attempts(out)) == 1:
        while True:  # a run that never returns
            time.sleep(3600)
    time.sleep(1.0)  # long enough that runs are left when the hung run's worker is free
    t = np.linspace(0.0, scn.stop_time, 101)
    df = pd.DataFrame({"sup.df": 1e-4 * seed * np.exp(-t), "sg1.P_m": 0.1 + 0 * t}, index=t)
    df.index.name = "time"
    result = Result(df, None, 100, 0.0)
    if out is not None:
        write_result(result, out)
    return result


def _gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    # a zombie is gone too (not reaped yet by a parent that is itself gone)
    with contextlib.suppress(OSError):
        return Path(f"/proc/{pid}/stat").read_text().split(")")[1].split()[0] == "Z"
    return False


def check_faults(df: pd.DataFrame, out: Path, wall: float, label: str) -> dict:
    """The checks shared by the local pool and Dask: the hung run is failed with the
    timeout, the killing run failed after one retry, the others ok; the wall time bound."""
    by = {n: row for n, row in zip(df["name"], df.itertuples(), strict=True)}
    rec = {n: json.loads((out / "runs" / by[n].id / "metrics.json").read_text()) for n in by}
    hung, killer = f"seed={HANGS}", f"seed={KILLS}"
    assert by[hung].status == "failed"
    assert by[hung].error == "RunTimeout: timeout after 2 s"
    assert rec[hung]["error"]["message"] == "timeout after 2 s"
    assert by[hung].attempt == 1
    assert by[killer].status == "failed"
    assert by[killer].error.startswith("WorkerDied: the worker process died running it")
    assert by[killer].attempt == 2  # retried once, then recorded
    others = [n for n in by if n not in (hung, killer)]
    assert all(by[n].status == "ok" for n in others)
    assert all(by[n].attempt == 1 for n in others)
    others_time = sum(rec[n]["wall_time"] for n in others)
    print(
        f"{label}: sweep wall {wall:.2f} s; bound 2 s + others' {others_time:.2f} s + 10 s "
        f"= {2 + others_time + 10:.2f} s; {by[hung].error}; {by[killer].error}"
    )
    assert wall < 2.0 + others_time + 10.0
    # the hung run's process was ended, and its worker went on to other runs
    assert _gone(rec[hung]["pid"])
    later = [
        n
        for n in others
        if rec[n]["worker"] == rec[hung]["worker"] and rec[n]["end_time"] > rec[hung]["end_time"]
    ]
    assert later, f"{rec[hung]['worker']} ran nothing after the timeout"
    return rec


# ----------------------------------------------------------------------------- local pool
def test_a_hung_run_times_out_on_the_local_pool(tmp_path):
    out = tmp_path / "out"
    spec = SweepSpec(short_single_event(), grid={"seed": GRID})
    t0 = time.monotonic()
    df = run_sweep(spec, out, workers=2, progress=False, run_timeout=2, runner=FAULT_RUN)
    wall = time.monotonic() - t0
    rec = check_faults(df, out, wall, "local pool")
    # the two attempts of the killing run ran in two different worker processes
    pids = [re.search(r"pid=(\d+)", line)[1] for line in attempts(out / "runs" / df["id"][4])]
    assert len(pids) == 2 and pids[0] != pids[1]
    # the summary line says what happened
    assert "1 timed out" in sweep.summary_line(df, out)
    assert "1 run lost its worker and was retried (0 ok, 1 failed)" in sweep.summary_line(df, out)
    # resuming: --no-retry-failed leaves the timed-out run alone; the default retries it
    # (attempt 2; fault_run hangs on a first attempt only) and the killing run too
    hung = df["id"][2]
    df2 = run_sweep(
        spec,
        out,
        workers=2,
        progress=False,
        runner=FAULT_RUN,
        run_timeout=2,
        retry_failed=False,
    )
    assert df2["status"][2] == "failed" and len(attempts(out / "runs" / hung)) == 1
    df3 = run_sweep(spec, out, workers=2, progress=False, runner=FAULT_RUN, run_timeout=2)
    assert df3["status"][2] == "ok" and df3["attempt"][2] == 2
    assert len(attempts(out / "runs" / hung)) == 2
    assert df3["status"][4] == "failed" and df3["attempt"][4] == 4  # two more, both died
    # the runs that were ok are not run again
    for k in (0, 1, 3, 5, 6, 7, 8, 9):
        assert len(attempts(out / "runs" / df["id"][k])) == 1
        assert (
            json.loads((out / "runs" / df["id"][k] / "metrics.json").read_text())
            == rec[df["name"][k]]
        )


def test_run_timeout_from_the_command_line_ends_a_real_run(tmp_path):
    """`--run-timeout 1` on the 110 s restoration scenario at a step of 0.1 ms (1.1 million
    steps: ten seconds and more of wall time; at the default step it can end within 1 s):
    the real run is ended and recorded, exit status 1."""
    (tmp_path / "s.toml").write_text(
        f'scenario = "{RESTORATION}"\nrun_timeout = 600\n[set]\nstep = 0.0001\n[grid]\ncase = [2]\n'
    )
    assert sweep.load_spec(tmp_path / "s.toml").run_timeout == 600
    cmd = [sys.executable, "-m", "orchestrator.studies.sweep", str(tmp_path / "s.toml")]
    cmd += ["--out", str(tmp_path / "out"), "--workers", "1", "--no-progress"]
    t0 = time.monotonic()
    proc = subprocess.run(
        cmd + ["--run-timeout", "1"], capture_output=True, text=True, cwd=tmp_path, timeout=120
    )
    wall = time.monotonic() - t0
    assert proc.returncode == 1, proc.stderr
    assert "1 runs: 0 ok, 1 failed; 1 timed out" in proc.stdout
    assert "RunTimeout: timeout after 1 s" in proc.stdout
    assert wall < 1.0 + 30.0  # start-up of the sweep and its worker included
    (path,) = (tmp_path / "out").glob("runs/*/metrics.json")
    rec = json.loads(path.read_text())
    assert _gone(rec["pid"])


@pytest.mark.parametrize(
    ("value", "toml", "message"),
    [
        (0, "0", "run_timeout = 0 must be"),
        (-2.5, "-2.5", "run_timeout = -2.5 must be"),
        ("10", '"10"', "run_timeout = '10' must be"),
        (math.nan, "nan", "run_timeout = nan must be"),
    ],
)
def test_bad_run_timeout_is_refused(tmp_path, value, toml, message):
    spec = SweepSpec(short_single_event(), grid={"seed": [1]})
    with pytest.raises(SweepError, match=re.escape(message)):
        run_sweep(spec, tmp_path / "out", workers=1, progress=False, run_timeout=value)
    with pytest.raises(SweepError, match=re.escape(message)):
        run_sweep(
            SweepSpec(spec.base, grid=spec.grid, run_timeout=value), tmp_path / "out", workers=1
        )
    (tmp_path / "s.toml").write_text(
        f'scenario = "{SINGLE_EVENT}"\nrun_timeout = {toml}\n[grid]\nseed = [1]\n'
    )
    with pytest.raises(SweepError, match=re.escape(message)):
        sweep.load_spec(tmp_path / "s.toml")
    assert not (tmp_path / "out").exists()


def test_inf_is_no_time_limit(tmp_path):
    spec = SweepSpec(short_single_event(), grid={"seed": [1, 2]}, run_timeout=math.inf)
    df = run_sweep(spec, tmp_path / "out", workers=1, progress=False, runner=FAULT_RUN)
    assert list(df["status"]) == ["ok", "ok"]
    df = run_sweep(
        spec, tmp_path / "o2", workers=1, progress=False, runner=FAULT_RUN, run_timeout=1e9
    )
    assert list(df["status"]) == ["ok", "ok"]
    # the Dask task, here outside a Dask worker (its worker is then named by the host)
    run = spec.expand()[0]
    task = {
        "id": run.id,
        "name": run.name,
        "fields": run.fields,
        "scenario": run.scenario,
        "fingerprint": run.fingerprint,
        "run_dir": str(tmp_path / "o3" / run.id),
        "runner": FAULT_RUN,
        "timeout": math.inf,
        "started": 0,
    }
    rec = sweep.dask_run(task)
    assert rec["status"] == "ok" and rec["attempt"] == 1 and rec["pid"] != os.getpid()
    stored = json.loads((tmp_path / "o3" / run.id / "metrics.json").read_text())
    assert sweep.dask_run(task) == stored  # stored by this sweep: not run again
    assert len(attempts(tmp_path / "o3" / run.id)) == 1


def test_a_run_is_not_started_a_third_time_in_a_sweep(tmp_path):
    """Dask reschedules the runs of a lost worker (up to allowed-failures = 3 times): a
    run already started twice in this sweep is recorded failed instead, naming the workers."""
    run = SweepSpec(short_single_event(), grid={"seed": [1]}).expand()[0]
    run_dir = tmp_path / run.id
    run_dir.mkdir()
    (run_dir / "attempts.log").write_text(
        "2026-01-01T00:00:00 start host=h pid=1 worker=tcp://127.0.0.1:1\n" * 2
    )
    task = {
        "id": run.id,
        "name": run.name,
        "fields": run.fields,
        "scenario": run.scenario,
        "fingerprint": run.fingerprint,
        "run_dir": str(run_dir),
        "runner": FAULT_RUN,
        "timeout": 10.0,
        "started": 0,
    }
    rec = sweep.dask_run(task)
    assert rec["status"] == "failed" and rec["error"]["type"] == "WorkerDied"
    assert rec["error"]["message"] == (
        "the worker process died running it, twice "
        "(its worker tcp://127.0.0.1:1 was lost; its worker tcp://127.0.0.1:1 was lost)"
    )
    assert len(attempts(run_dir)) == 2 and rec["attempt"] == 2  # not started again
    # a run started twice before this sweep (started = 2) does run
    rec = sweep.dask_run(dict(task, started=2))
    assert rec["status"] == "ok" and rec["attempt"] == 3


def test_the_default_timeout_is_stated_and_scales_with_the_run():
    scn = short_single_event()
    assert sweep.default_run_timeout(scn) == 60.0 + 20.0 * 6.5
    import argparse

    text = sweep.add_arguments(argparse.ArgumentParser()).format_help()
    assert "60 s + 20 x the run's stop_time" in " ".join(text.split())


# ----------------------------------------------------------------------------- Dask
def _die_with_parent():  # pragma: no cover - runs in the child between fork and exec
    ctypes.CDLL(None).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG: gone if pytest dies


class Cluster:
    def __init__(self, root: Path):
        self.root = root
        self.procs: list[subprocess.Popen] = []
        self.env = dict(os.environ)
        # the test's runner module; the package is the installed one (not the source tree,
        # whose orchestrator/ has no built FMUs)
        path = [str(HERE), *filter(None, os.environ.get("PYTHONPATH", "").split(":"))]
        self.env["PYTHONPATH"] = os.pathsep.join(path)
        self.address: str | None = None
        self.client = None

    def _start(self, name: str, args: list[str]) -> subprocess.Popen:
        log = open(self.root / f"{name}.log", "w")  # noqa: SIM115 - closed with the process
        proc = subprocess.Popen(
            [sys.executable, "-m", "dask", *args],
            env=self.env,
            cwd=self.root,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,  # its own process group: nanny, worker, run processes
            preexec_fn=_die_with_parent,
        )
        log.close()
        self.procs.append(proc)
        return proc

    def start(self, n_workers: int = 2) -> None:
        import distributed

        sched_file = self.root / "scheduler.json"
        self._start(
            "scheduler",
            [
                "scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                "0",
                "--no-dashboard",
                "--scheduler-file",
                str(sched_file),
            ],
        )
        deadline = time.monotonic() + 60
        while not sched_file.is_file() and time.monotonic() < deadline:
            time.sleep(0.1)
        time.sleep(0.2)  # the file is written whole, but give it a moment
        self.address = json.loads(sched_file.read_text())["address"]
        assert self.address.startswith("tcp://127.0.0.1:")
        for k in range(n_workers):
            self._start(
                f"worker{k}",
                [
                    "worker",
                    self.address,
                    "--host",
                    "127.0.0.1",
                    "--nthreads",
                    "1",
                    "--no-dashboard",
                    "--name",
                    f"w{k}",
                    "--death-timeout",
                    "60",
                ],
            )
        self.client = distributed.Client(self.address, timeout=30, set_as_default=False)
        self.client.wait_for_workers(n_workers, timeout=90)

    def workers(self) -> dict[str, int]:
        """Worker address -> the worker process's pid."""
        return self.client.run(os.getpid)

    def stop(self) -> None:
        if self.client is not None:
            with contextlib.suppress(Exception):
                self.client.close(timeout=5)
        for proc in self.procs:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=30)


@pytest.fixture
def dask_cluster(tmp_path):
    pytest.importorskip("distributed")
    cluster = Cluster(tmp_path)
    try:
        cluster.start(2)
        yield cluster
    finally:
        cluster.stop()


def test_a_dask_worker_killed_mid_run_loses_no_run_and_runs_none_twice(dask_cluster, tmp_path):
    (tmp_path / "sweep.toml").write_text(
        f"""
scenario = "{SINGLE_EVENT}"
[set]
stop_time = 6.5
decimation = 50
operations = [{{ time = 5.0, switch = "TSW4", action = "close" }}]
[grid]
seed = [1, 2, 3, 4, 5, 6]
"""
    )
    out = tmp_path / "out"
    runs = sweep.load_spec(tmp_path / "sweep.toml").expand()
    workers = dask_cluster.workers()
    assert len(workers) == 2
    cmd = [sys.executable, "-m", "orchestrator.studies.sweep", str(tmp_path / "sweep.toml")]
    cmd += ["--out", str(out), "--scheduler", dask_cluster.address, "--no-progress"]
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
        env=dask_cluster.env,
    )
    try:
        victim = None
        deadline = time.monotonic() + 120
        while victim is None and time.monotonic() < deadline and proc.poll() is None:
            for r in runs:
                lines = attempts(out / "runs" / r.id)
                if lines and "worker=" in lines[0]:
                    victim = (r, re.search(r"worker=(\S+)", lines[0])[1])
                    break
            time.sleep(0.02)
        assert victim is not None, proc.communicate()
        run, address = victim
        assert not (out / "runs" / run.id / "metrics.json").exists()  # it is running
        os.kill(workers[address], signal.SIGKILL)
        stdout, stderr = proc.communicate(timeout=240)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    print(stdout)
    assert proc.returncode == 0, stderr
    assert (
        "6 runs: 6 ok, 0 failed; 1 run lost its worker and was retried (1 ok, 0 failed)" in stdout
    )
    df = sweep.read_summary(out)
    assert sorted(df["id"]) == sorted(r.id for r in runs) and df["id"].is_unique
    assert (df["status"] == "ok").all()  # every run ok, once
    n = {r.id: len(attempts(out / "runs" / r.id)) for r in runs}
    assert n[run.id] == 2 and df.set_index("id").loc[run.id, "attempt"] == 2
    assert all(v == 1 for k, v in n.items() if k != run.id)
    rec = json.loads((out / "runs" / run.id / "metrics.json").read_text())
    assert rec["status"] == "ok" and rec["worker"] != address  # done on another worker
    # the same run gives the same figures as a run on the local pool
    base = sweep.load_spec(tmp_path / "sweep.toml").base_scenario()
    local = run_sweep(
        SweepSpec(base, runs=[run.fields]), tmp_path / "local", workers=1, progress=False
    )
    for k in sweep.METRIC_NAMES:
        np.testing.assert_allclose(rec["metrics"][k], local[k][0], rtol=1e-12)


def test_a_hung_run_times_out_on_a_dask_cluster(dask_cluster, tmp_path):
    out = tmp_path / "out"
    spec = SweepSpec(short_single_event(), grid={"seed": GRID})
    t0 = time.monotonic()
    df = run_sweep(
        spec,
        out,
        scheduler=dask_cluster.address,
        progress=False,
        run_timeout=2,
        runner=FAULT_RUN,
    )
    wall = time.monotonic() - t0
    rec = check_faults(df, out, wall, "Dask cluster")
    hung = rec[f"seed={HANGS}"]
    assert hung["worker"] in dask_cluster.workers()  # its Dask worker is still there
    # the killing run's two attempts went to two different workers
    lines = attempts(out / "runs" / df["id"][4])
    assert len({re.search(r"worker=(\S+)", line)[1] for line in lines}) == 2
