"""A sweep from its spec to its summary (:func:`run_sweep`), resumable.

Each run is stored as it finishes and skipped when the sweep is started again."""

from __future__ import annotations

import contextlib
import os
import socket
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from orchestrator.studies.sweep.daskpool import _DaskPool
from orchestrator.studies.sweep.localpool import _LocalPool
from orchestrator.studies.sweep.records import (
    DEFAULT_RUNNER,
    FINAL_STATUSES,
    TRANSIENT_ERRORS,
    _attempts,
    _read_record,
)
from orchestrator.studies.sweep.spec import (
    Run,
    SweepError,
    SweepSpec,
    _as_spec,
    _check_timeout,
    default_run_timeout,
)
from orchestrator.studies.sweep.summary import _events, _summary_frame, _write_summary, footprint

__all__ = ["DEFAULT_CONNECT_TIMEOUT", "run_sweep"]

#: seconds allowed for connecting to a Dask scheduler
DEFAULT_CONNECT_TIMEOUT = 10.0


@contextlib.contextmanager
def _lock(out: Path):
    """Hold OUT/.sweep.lock: two sweeps writing one folder at once is refused."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX: no lock
        yield
        return
    f = open(out / ".sweep.lock", "a+")
    try:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.seek(0)
            raise SweepError(
                f"another sweep is writing to {out} ({f.read().strip() or 'lock held'}); "
                "wait for it or use another output folder"
            ) from None
        f.seek(0)
        f.truncate()
        f.write(f"pid {os.getpid()} on {socket.gethostname()}\n")
        f.flush()
        yield
    finally:
        f.close()


# ----------------------------------------------------------------------------- the sweep
def run_sweep(
    spec: SweepSpec | str | Path | Mapping,
    out: str | Path,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    *,
    retry_failed: bool | None = None,
    connect_timeout: float = DEFAULT_CONNECT_TIMEOUT,
    runner: str | None = None,
    run_timeout: float | None = None,
):
    """Run a sweep, storing each run as it finishes; skip the runs already done in ``out``.

    Parameters
    ----------
    spec : SweepSpec, path or dict
        The sweep (a sweep TOML file, see the module docstring).
    out : path
        Output folder (created); layout in the module docstring.
    workers : int, optional
        Worker processes of the local pool (default ``os.cpu_count()``, never more than the
        runs left).  Ignored with ``scheduler``.
    scheduler : str, optional
        Address of a Dask scheduler (``"tcp://host:8786"``): the runs go to its workers,
        which must see the same ``out`` folder and have mgcosim and the FMUs.
    progress : bool
        Show a progress bar on stderr (runs done, failed and left).
    retry_failed : bool, optional
        Which runs recorded as failed run again: ``None`` (default) those that failed for
        the environment (a timeout, a lost worker: :data:`TRANSIENT_ERRORS`), ``True``
        every failed run, ``False`` none.  Each start is counted (``attempt``).
    connect_timeout : float
        Seconds to wait for the Dask scheduler.
    runner : str, optional
        ``"module:function"`` called as ``function(scenario, out=run_dir) -> Result``
        (default ``orchestrator.analysis.ffc:run_with_ffcs``).
    run_timeout : float, optional
        Wall seconds a run may take (from its start in its worker) before its process is
        ended and it is recorded failed with the error ``"timeout after N s"``; default the
        spec's ``run_timeout``, else :func:`default_run_timeout` of each run.  ``inf``: no
        limit.

    Returns
    -------
    pandas.DataFrame
        The summary: one row per run (id, name, status, fields, metrics, wall time, error).
        ``attrs["sweep"]`` counts what happened in this call: ``ran`` (runs started),
        ``timed_out``, ``lost_ok`` and ``lost_failed`` (runs whose worker died, retried,
        then ok or failed), ``results`` (what the runs keep, the spec's) and
        ``disk_bytes`` (the sweep folder's size at the end, :func:`footprint`);
        :func:`summary_line` puts them into words.

    Raises
    ------
    ScenarioError, SweepError
        A bad spec, an unreachable scheduler, another sweep writing ``out`` or runs of
        another scenario in ``out``; raised before any run starts.

    Examples
    --------
    >>> from orchestrator.microgrid.scenario import Scenario
    >>> run_sweep(SweepSpec(Scenario(), grid={}), "/tmp/never")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    orchestrator.studies.sweep.spec.SweepError: sweep: the grid has no fields: the grid is empty
    """
    from tqdm import tqdm

    spec = _as_spec(spec)
    runs = spec.expand()  # every check before anything runs or is written
    timeout = _check_timeout(run_timeout)
    if timeout is None:
        timeout = spec.run_timeout
    if retry_failed not in (None, True, False):
        raise SweepError(f"retry_failed = {retry_failed!r} must be None, True or False")
    if scheduler is None:
        if workers is None:
            workers = os.cpu_count() or 1
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise SweepError(f"workers = {workers!r} must be a positive integer")
    elif not isinstance(scheduler, str) or not scheduler.strip():
        raise SweepError(f"scheduler = {scheduler!r} must be an address like tcp://host:8786")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with _lock(out):
        records: dict[str, dict] = {}
        todo: list[Run] = []
        for r in runs:
            rec = _read_record(out / "runs" / r.id / "metrics.json")
            if rec is not None and rec.get("status") in FINAL_STATUSES:
                if rec.get("fingerprint") != r.fingerprint:
                    raise SweepError(
                        f"{out / 'runs' / r.id} holds run {r.name!r} of another scenario "
                        "(the base scenario or the fixed changes differ): use another output "
                        "folder, or remove that run folder to redo it"
                    )
                if not (rec["status"] == "failed" and _retry(rec, retry_failed)):
                    records[r.id] = rec
                    continue
            todo.append(r)
        pool: Any = None
        if todo and (runner or DEFAULT_RUNNER) == DEFAULT_RUNNER:
            # the runs' set-up (operating points, FFC designs) computed once here; the
            # workers read it from the disk cache, so none of them designs an FFC
            from orchestrator.analysis import ffc

            ffc.prepare([r.scenario for r in todo], workers=1 if scheduler else workers)
        if todo:
            pool = _DaskPool(scheduler, connect_timeout) if scheduler else _LocalPool(workers)
        n_ok = sum(rec["status"] == "ok" for rec in records.values())
        n_failed = len(records) - n_ok
        bar = tqdm(
            total=len(runs),
            initial=len(records),
            desc="sweep",
            unit="run",
            file=sys.stderr,
            disable=not progress,
            dynamic_ncols=True,
        )
        state = {"ok": n_ok, "failed": n_failed, "last_write": 0.0}

        def postfix():
            left = len(runs) - state["ok"] - state["failed"]
            bar.set_postfix_str(f"done={state['ok']} failed={state['failed']} left={left}")

        def on_done(task: dict, rec: dict) -> None:
            records[task["id"]] = rec
            state["ok" if rec.get("status") == "ok" else "failed"] += 1
            postfix()
            bar.update(1)
            now = time.monotonic()
            if now - state["last_write"] > 1.0:
                _write_summary(out, _summary_frame(runs, records))
                state["last_write"] = now

        postfix()
        tasks = [
            {
                "id": r.id,
                "name": r.name,
                "fields": r.fields,
                "scenario": r.scenario,
                "fingerprint": r.fingerprint,
                "run_dir": str((out / "runs" / r.id).resolve()),
                "runner": runner,
                "results": spec.results,
                "timeout": default_run_timeout(r.scenario) if timeout is None else timeout,
                "started": _attempts(out / "runs" / r.id),
            }
            for r in todo
        ]
        try:
            _write_summary(out, _summary_frame(runs, records))
            if pool is not None:
                pool.run(tasks, on_done)
        finally:
            bar.close()
            if isinstance(pool, _DaskPool):
                pool.close()
            summary = _summary_frame(runs, records)
            _write_summary(out, summary)
    summary.attrs["sweep"] = _events(tasks, records)
    summary.attrs["sweep"].update(results=spec.results, disk_bytes=footprint(out))
    return summary


def _retry(rec: dict, retry_failed: bool | None) -> bool:
    """Whether a run recorded as failed runs again (see ``run_sweep``)."""
    if retry_failed is None:
        return ((rec.get("error") or {}).get("type")) in TRANSIENT_ERRORS
    return bool(retry_failed)
