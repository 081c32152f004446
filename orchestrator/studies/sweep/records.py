"""The records of a sweep's runs: ``metrics.json``, ``error.json`` and ``attempts.log``.

:func:`run_one` runs one run and stores it (``metrics.json`` last), in whichever worker
process; the failures a worker cannot record itself are recorded here too.
"""

from __future__ import annotations

import contextlib
import importlib
import json
import os
import socket
import sys
import time
import traceback
from pathlib import Path
from typing import Any

from orchestrator.cosim import results
from orchestrator.cosim.files import json_ready
from orchestrator.microgrid.metrics import METRIC_NAMES
from orchestrator.microgrid.scenario import Scenario

__all__ = [
    "FINAL_STATUSES",
    "METRIC_NAMES",
    "DEFAULT_RUNNER",
    "TRANSIENT_ERRORS",
    "DECIMATED_FILE",
    "run_one",
]

#: statuses of a finished run (a run with one of these in metrics.json is not run again)
FINAL_STATUSES = ("ok", "failed")

#: the default runner: ``run(scn, out=run_dir) -> Result``
DEFAULT_RUNNER = "orchestrator.analysis.ffc:run_with_ffcs"

#: what a run of a sweep with ``results = "decimated"`` keeps: the min/max envelope of every
#: recorded column (:func:`orchestrator.cosim.results.envelope`, ``ENVELOPE_BINS`` bins)
DECIMATED_FILE = "results_decimated.parquet"

#: error types of failures of the environment, not of the run (retried on resume by default)
TRANSIENT_ERRORS = ("RunTimeout", "WorkerDied")


def _write_json_atomic(path: Path, data: dict) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "w") as f:
        json.dump(json_ready(data), f, indent=2, allow_nan=False)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _attempt_lines(run_dir: Path) -> list[str]:
    """The lines of ``attempts.log``: one per start of the run."""
    try:
        return (Path(run_dir) / "attempts.log").read_text().splitlines()
    except FileNotFoundError:
        return []


def _attempts(run_dir: Path) -> int:
    return len(_attempt_lines(run_dir))


def _rss_mb() -> float | None:
    """This process's resident memory now [MB] (Linux), else its peak, else None."""
    try:
        pages = int(Path("/proc/self/statm").read_text().split()[1])
        return pages * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        pass
    try:
        import resource

        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        return peak / (2**20 if sys.platform == "darwin" else 2**10)
    except (ImportError, OSError):
        return None


def _keep(run_dir: Path, result, keep: str) -> None:
    """Leave in ``run_dir`` what the sweep keeps of an ok run's rows (``keep``:
    ``"metrics"``, ``"decimated"`` or ``"full"``; see
    :data:`orchestrator.studies.sweep.spec.RESULTS`)."""
    full = run_dir / results.RESULTS_FILE
    if keep == "decimated":
        view = result.decimated()
        tmp = run_dir / f".{DECIMATED_FILE}.{os.getpid()}.tmp"
        view.reset_index().to_parquet(tmp, index=False)
        os.replace(tmp, run_dir / DECIMATED_FILE)
    if keep != "full":
        with contextlib.suppress(FileNotFoundError):
            full.unlink()


def _resolve(runner: str):
    module, _, func = runner.partition(":")
    return getattr(importlib.import_module(module), func or "run")


def run_one(task: dict) -> dict:
    """Run one co-simulation of a sweep and store it; never raises for a failing run.

    The worker function (a top-level function: it runs in pool or Dask worker processes).
    It logs the start in ``attempts.log``, runs ``runner(scenario, out=run_dir)``, computes
    the metrics and writes ``metrics.json`` last (atomically).

    Parameters
    ----------
    task : dict
        ``id``, ``name``, ``fields``, ``scenario`` (a Scenario), ``fingerprint``,
        ``run_dir``, and optionally ``runner`` (``"module:function"``, default
        ``orchestrator.analysis.ffc:run_with_ffcs``), ``results`` (what the run keeps of its
        rows: ``"metrics"`` (default), ``"decimated"`` or ``"full"``) and ``worker`` (a
        label for the logs).

    Returns
    -------
    dict
        What ``metrics.json`` holds (never the results); besides the run's status, metrics
        and times: ``host``, ``pid`` and ``worker`` that ran it, ``rss_mb`` (the process's
        resident memory after the run) and ``end_time`` (seconds since the epoch).
    """
    from orchestrator.microgrid import metrics

    t0, cpu0 = time.perf_counter(), time.process_time()
    run_dir = Path(task["run_dir"])
    run_dir.mkdir(parents=True, exist_ok=True)
    # of an attempt killed half-way
    for stale in (results.RESULTS_FILE, DECIMATED_FILE, "error.json"):
        with contextlib.suppress(FileNotFoundError):
            (run_dir / stale).unlink()
    host, pid = socket.gethostname(), os.getpid()
    with open(run_dir / "attempts.log", "a") as f:
        line = f"{time.strftime('%Y-%m-%dT%H:%M:%S')} start host={host} pid={pid}"
        if task.get("worker"):
            line += f" worker={task['worker']}"
        f.write(line + "\n")
    attempt = _attempts(run_dir)
    scn: Scenario = task["scenario"]
    record = _failed_record(task, None, attempt, host, pid)
    try:
        runner = _resolve(task.get("runner") or DEFAULT_RUNNER)
        result = runner(scn, out=run_dir)
        record["steps"] = int(result.steps)
        record["sim_wall_time"] = float(result.wall_time)
        # from the run's rows a chunk at a time (its results file), before any is dropped
        record["metrics"] = metrics.of_run(scn, result)
        if result.error is not None:
            # a failed run keeps the rows it recorded up to the failure, to be looked at
            err = result.error
            info = err.to_dict() if hasattr(err, "to_dict") else {}
            record["error"] = {"type": type(err).__name__, "message": str(err), **info}
        else:
            _keep(run_dir, result, task.get("results") or "metrics")
            record["status"] = "ok"
    except Exception as exc:  # a failing run is recorded, never raised
        record["error"] = {
            "type": type(exc).__name__,
            "message": str(exc),
            "traceback": traceback.format_exc(),
        }
        _write_json_atomic(run_dir / "error.json", record["error"])
    record["wall_time"] = time.perf_counter() - t0
    record["cpu_time"] = time.process_time() - cpu0
    record["rss_mb"] = _rss_mb()
    record["finished"] = time.strftime("%Y-%m-%dT%H:%M:%S")
    record["end_time"] = time.time()
    _write_json_atomic(run_dir / "metrics.json", record)
    record["error"] = _short_error(record["error"])
    return record


def _short_error(err: dict | None) -> dict | None:
    if err is None:
        return None
    return {k: v for k, v in err.items() if k != "traceback"}


def _read_record(path: Path) -> dict | None:
    try:
        rec = json.loads(path.read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return None
    return rec if isinstance(rec, dict) else None


def _lost_message(causes: list[str]) -> str:
    times = "once" if len(causes) == 1 else "twice" if len(causes) == 2 else f"{len(causes)} times"
    return f"the worker process died running it, {times} ({'; '.join(causes)})"


def _finished_before(task: dict) -> dict | None:
    """The record of ``task`` if an attempt of this sweep stored it (its worker died after)."""
    done = _read_record(Path(task["run_dir"]) / "metrics.json")
    if (
        done is not None
        and done.get("status") in FINAL_STATUSES
        and (done.get("attempt") or 0) > task["started"]
    ):
        return done
    return None


def _failed_record(task: dict, error, attempt: int, host, pid) -> dict[str, Any]:
    """A run's record before (or instead of) its results: status failed, no metrics."""
    return {
        "id": task["id"],
        "name": task["name"],
        "status": "failed",
        "fields": task["fields"],
        "metrics": dict.fromkeys(METRIC_NAMES),
        "wall_time": None,
        "cpu_time": None,
        "sim_wall_time": None,
        "steps": None,
        "error": error,
        "attempt": attempt,
        "host": host,
        "pid": pid,
        "worker": task.get("worker"),
        "rss_mb": None,
        "fingerprint": task["fingerprint"],
    }


def _store_failure(task: dict, err: dict, host, pid, wall_time=None) -> dict:
    """Record a run that could not record itself (written by whoever saw it fail)."""
    run_dir = Path(task["run_dir"])
    run_dir.mkdir(parents=True, exist_ok=True)
    record = _failed_record(task, err, _attempts(run_dir), host, pid)
    record["wall_time"] = wall_time
    record["finished"] = time.strftime("%Y-%m-%dT%H:%M:%S")
    record["end_time"] = time.time()
    _write_json_atomic(run_dir / "error.json", err)
    _write_json_atomic(run_dir / "metrics.json", record)
    return record


def _crashed(task: dict, message: str) -> dict:
    """Record a run whose worker died."""
    return _store_failure(task, {"type": "WorkerDied", "message": message}, None, None)


def _timed_out(task: dict, timeout: float, elapsed: float, pid) -> dict:
    """Record a run whose process was ended after ``timeout`` seconds."""
    err = {"type": "RunTimeout", "message": f"timeout after {timeout:g} s"}
    return _store_failure(task, err, socket.gethostname(), pid, elapsed)
