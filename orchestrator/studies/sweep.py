"""Parameter sweeps: many co-simulation runs of one base scenario, resumable, in parallel.

A sweep is a base :class:`~orchestrator.microgrid.scenario.Scenario` and a list of changes, one per
run: either a *grid* (the cartesian product of value lists) or an explicit list of *runs*.
Each run is one co-simulation (:func:`orchestrator.analysis.ffc.simulate`) in a worker process: a
local process pool by default, or the workers of a Dask cluster when a scheduler address
is given.  Every finished run is stored at once; a sweep that is stopped and started again
skips what is done; a failing run is recorded with its error and does not stop the sweep.

Fields
------
A field is any :class:`~orchestrator.microgrid.scenario.Scenario` field (``case``, ``stop_time``,
``start_topology``, ``operations``, ...); the fields of the nested sections are written
with a double underscore (``communication__delay``, ``ffc__error``,
``disturbance__regd_scale``).  Three shorthand names of the paper's study are accepted:

======== ========================
``e``    ``ffc__error``
``dT_d`` ``communication__delay``
``seed`` ``communication__seed``
======== ========================

Everything is checked before any run starts: an unknown field, an empty grid or a value
the scenario refuses raises :class:`~orchestrator.microgrid.scenario.ScenarioError` (a field) or
:class:`SweepError` (the sweep) naming it.

Sweep file (TOML)
-----------------
::

    # sweep.toml: Fig. 12, the FFC's sensitivity to e and dT_d
    scenario = "../scenarios/single_event.toml"  # the base; relative to this file
    # (or an inline table: [scenario] name = "x" ... with the scenario format)
    run_timeout = 300     # optional: wall seconds per run (default 60 + 20 x stop_time)

    [set]                 # optional: changes applied to every run (not part of the run id)
    case = 1
    stop_time = 6.5
    operations = [{ time = 5.0, switch = "TSW4", action = "close" }]

    [grid]                # the cartesian product, the first field outermost
    e = [-0.8, -0.4, 0.0, 0.4, 0.8]
    dT_d = [0.0, 0.1, 0.2, 0.5]

Instead of ``[grid]``, a list of runs (one ``[[run]]`` table each, the fields it changes)::

    [[run]]
    case = 1
    e = 0.2

    [[run]]
    case = 2

Output
------
::

    OUT/summary.csv, OUT/summary.parquet    one row per run: id, name, status, fields,
                                            metrics, wall time, error (rewritten as runs
                                            finish; "pending" for runs not finished yet)
    OUT/runs/<id>/results.parquet           the recorded signals (partial if the run failed)
    OUT/runs/<id>/metrics.json              status ("ok" or "failed"), the metrics of
                                            orchestrator.microgrid.metrics.compute, the
                                            run's fields, wall and CPU time, attempt
                                            number, host, pid and worker, resident memory
                                            after the run (rss_mb); written LAST
    OUT/runs/<id>/error.json                only for a failed run: what failed
    OUT/runs/<id>/attempts.log              one line per start of the run (host, pid,
                                            worker)

``<id>`` is a short hash of the run's field values (as the scenario reads them, so
``e = 0`` and ``ffc__error = 0.0`` are the same run); ``name`` is readable
(``"e=-0.4,dT_d=0.1"``).  ``metrics.json`` is written atomically after everything else: a
run killed half-way has none and is simply redone when the sweep is started again, and an
ok run is never run again.  A failed run is run again on a restart if it failed for the
environment (a timeout or a lost worker) and is final if it failed for itself (its own
error); ``--retry-failed`` reruns every failed run, ``--no-retry-failed`` none.
``metrics.json`` also holds a fingerprint of the whole scenario of the run: restarting into
an OUT whose runs were made from another base scenario is refused.

Timeouts and lost workers
-------------------------
A run may take ``run_timeout`` wall seconds from its start in its worker (``--run-timeout``,
else the sweep file's ``run_timeout``, else 60 s + 20 x the run's ``stop_time``); past it,
the process running it is ended (SIGKILL; no partial results), the run is recorded failed
with the error ``"timeout after N s"`` and the worker takes the next run in a new process.
A run whose worker process dies (a segfault, the out-of-memory killer, a Dask worker that
is lost) is started again once, on another worker when there is one; if that one dies too
it is recorded failed (``WorkerDied``) with both causes.  The sweep goes on either way, and
its last line says how many runs lost their worker and how many timed out.

Workers
-------
Each run executes in a worker process of its own kind (:class:`_Worker`): a
``python -c`` child started by the sweep process (local pool) or by the Dask worker (one
per Dask worker thread), fed one run at a time over a socket pair, kept from run to run
(its in-process caches too), with one BLAS/OpenMP thread and gone when its parent dies
(``PR_SET_PDEATHSIG`` and a watch of its parent pid).  The standard pools were checked for
this (Python 3.11, distributed 2026.11):

* ``concurrent.futures.ProcessPoolExecutor``: a worker that dies breaks the whole pool
  (every run in flight fails with ``BrokenProcessPool``, without saying which run killed
  it); a running task cannot be stopped (``Future.cancel`` only cancels pending ones);
  there is no parent watch (a worker busy with a run outlives a sweep killed with
  SIGKILL, finishes the run behind the restarted sweep's back, and then stays).
* ``distributed.LocalCluster``: does detect a dead worker (the nanny restarts it and the
  scheduler reschedules its runs, up to ``distributed.scheduler.allowed-failures``), has a
  parent watch (a pipe from the parent) and one BLAS thread
  (``distributed.nanny.pre-spawn-environ``); but a task is a thread of a worker and
  cannot be stopped: a per-run timeout needs the run in a process of its own anyway (or
  a restart of the whole worker, ending its other tasks too).  With that process the
  cluster would only add a scheduler, a nanny and a worker process per lane.

So the local pool is ``workers`` worker processes fed by the sweep process itself, and
on Dask each run goes through :func:`dask_run` into a worker process of its Dask worker.
(Dask's memory monitor does not see that process's memory; the record's ``rss_mb`` does.)

Examples
--------
>>> from orchestrator.microgrid.scenario import Scenario
>>> spec = SweepSpec(Scenario(stop_time=2.0), grid={"e": [0.0, 0.5], "dT_d": [0.0, 0.1]})
>>> runs = spec.expand()
>>> [r.name for r in runs]
['e=0,dT_d=0', 'e=0,dT_d=0.1', 'e=0.5,dT_d=0', 'e=0.5,dT_d=0.1']
>>> runs[3].scenario.ffc.error, runs[3].scenario.communication.delay
(0.5, 0.1)
>>> SweepSpec(Scenario(), grid={"dTd": [0.1]}).expand()  # doctest: +ELLIPSIS
Traceback (most recent call last):
...
orchestrator.microgrid.scenario.ScenarioError: sweep field 'dTd': unknown scenario field ...

Running it (each run a co-simulation, so not run here)::

    summary = run_sweep("sweep.toml", "out/fig12", workers=2)
    summary = run_sweep(spec, "out/fig12", scheduler="tcp://10.0.0.5:8786")
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import dataclasses
import hashlib
import importlib
import itertools
import json
import math
import os
import queue
import re
import signal
import socket
import subprocess
import sys
import threading
import time
import traceback
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tomllib

from orchestrator.microgrid.scenario import Scenario, ScenarioError
from orchestrator.microgrid.scenario import load as load_scenario

__all__ = [
    "SHORTHANDS",
    "FINAL_STATUSES",
    "METRIC_NAMES",
    "SweepError",
    "Run",
    "SweepSpec",
    "load_spec",
    "run_one",
    "dask_run",
    "default_run_timeout",
    "run_sweep",
    "summary_line",
    "read_summary",
    "add_arguments",
    "main",
    "cli_sweep",
]

#: shorthand field names -> Scenario fields
SHORTHANDS = {
    "e": "ffc__error",
    "dT_d": "communication__delay",
    "seed": "communication__seed",
}

#: statuses of a finished run (a run with one of these in metrics.json is not run again)
FINAL_STATUSES = ("ok", "failed")

#: the metrics of :func:`orchestrator.microgrid.metrics.compute`, in summary order
METRIC_NAMES = ("df_pk", "df_rms", "dT_set", "dPM_rms", "dPIG_rms")

#: the default runner: ``run(scn, out=run_dir) -> Result``
DEFAULT_RUNNER = "orchestrator.analysis.ffc:simulate"

#: seconds allowed for connecting to a Dask scheduler
DEFAULT_CONNECT_TIMEOUT = 10.0

#: the default per-run timeout: this many wall seconds (set-up) ...
TIMEOUT_BASE = 60.0
#: ... plus this many wall seconds per simulated second of the run
TIMEOUT_PER_SIM_SECOND = 20.0

#: error types of failures of the environment, not of the run (retried on resume by default)
TRANSIENT_ERRORS = ("RunTimeout", "WorkerDied")

_NESTED = ("communication", "disturbance", "ffc")

#: the ``--help`` text of ``mgcosim sweep``: the module docstring up to its examples
DESCRIPTION = __doc__.split("\nExamples\n")[0]


class SweepError(ValueError):
    """A sweep that cannot run: a bad spec, an unreachable scheduler, a foreign output folder."""


def default_run_timeout(scn: Scenario) -> float:
    """The wall-time limit of a run when none is given: 60 s + 20 x its ``stop_time``.

    Examples
    --------
    >>> default_run_timeout(Scenario(stop_time=20.0))
    460.0
    """
    return TIMEOUT_BASE + TIMEOUT_PER_SIM_SECOND * float(scn.stop_time)


def _check_timeout(value: Any, where: str = "run_timeout") -> float | None:
    """``value`` as a timeout in seconds (None: the default); SweepError if it is not one."""
    if value is None:
        return None
    ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    if not ok or not value > 0:  # refuses NaN too
        raise SweepError(
            f"{where} = {value!r} must be a positive number of seconds (inf: no limit)"
        )
    return float(value)


# ----------------------------------------------------------------------------- the spec
@dataclass(frozen=True)
class Run:
    """One run of a sweep.

    Attributes
    ----------
    id : str
        Short hash of the run's field values (the name of its folder under ``OUT/runs``).
    name : str
        Readable: ``"e=0.2,dT_d=0.1"`` (fields as the spec spells them).
    fields : dict
        Field (as the spec spells it) -> value (as the scenario reads it; JSON-able).
    changes : dict
        Canonical field (``ffc__error``) -> value; what the id hashes.
    scenario : Scenario
        The checked scenario of the run.
    fingerprint : str
        Hash of the whole scenario (base and fixed changes included; not its name and
        description).
    """

    id: str
    name: str
    fields: dict
    changes: dict
    scenario: Scenario
    fingerprint: str


def _plain(value: Any) -> Any:
    """A value as TOML/JSON would hold it: dataclasses -> dicts, tuples -> lists."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {k: _plain(v) for k, v in dataclasses.asdict(value).items()}
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if hasattr(value, "item") and callable(value.item):  # numpy scalars
        return value.item()
    return value


def _canonical(name: str) -> str:
    """The Scenario field a sweep field names; raises ScenarioError for an unknown one."""
    if not isinstance(name, str):
        raise ScenarioError(f"sweep field {name!r} must be a string")
    canon = SHORTHANDS.get(name, name)
    top = {f.name: f for f in dataclasses.fields(Scenario)}
    known = ", ".join(list(top) + [f"{s}__*" for s in _NESTED] + list(SHORTHANDS))
    if "__" in canon:
        outer, inner = canon.split("__", 1)
        if outer not in _NESTED:
            raise ScenarioError(
                f"sweep field {name!r}: {outer!r} is not a scenario section "
                f"(sections: {', '.join(_NESTED)})"
            )
        sub = [f.name for f in dataclasses.fields(type(getattr(Scenario(), outer)))]
        if inner not in sub:
            raise ScenarioError(
                f"sweep field {name!r}: unknown field {inner!r} of [{outer}] "
                f"(known: {', '.join(sub)})"
            )
    elif canon == "operation":
        canon = "operations"
    elif canon not in top:
        raise ScenarioError(f"sweep field {name!r}: unknown scenario field (known: {known})")
    return canon


def _apply(base: dict, changes: Mapping[str, Any]) -> dict:
    """``base`` (a plain scenario dict) with canonical ``changes`` applied."""
    data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in base.items()}
    for key, value in changes.items():
        if "__" in key:
            outer, inner = key.split("__", 1)
            data[outer][inner] = _plain(value)
        else:
            data[key] = _plain(value)
    return data


def _read_back(scn: Scenario, key: str) -> Any:
    """The value of canonical field ``key`` in ``scn``, as plain data."""
    if "__" in key:
        outer, inner = key.split("__", 1)
        return _plain(getattr(getattr(scn, outer), inner))
    return _plain(getattr(scn, key))


def _hash(obj: Any, n: int = 10) -> str:
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha1(text.encode()).hexdigest()[:n]


def _fingerprint(scn: Scenario) -> str:
    """Hash of what a scenario computes (its name and description left out)."""
    plain = _plain(scn)
    plain.pop("name", None)
    plain.pop("description", None)
    return _hash(plain, 16)


def _label(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, list) and all(isinstance(v, str) for v in value):
        return "+".join(value) if value else "[]"
    if isinstance(value, (list, dict)):
        return _hash(value, 6)
    return str(value)


@dataclass
class SweepSpec:
    """What a sweep runs: a base scenario and a grid or a list of runs.

    Parameters
    ----------
    base : Scenario or path
        The base scenario (a TOML scenario file is loaded).
    grid : dict, optional
        ``{field: [values, ...]}``: one run per combination (first field outermost).
    runs : list of dict, optional
        ``[{field: value, ...}, ...]``: one run each.  Exactly one of ``grid`` and ``runs``.
    fixed : dict, optional
        Changes applied to every run (``{"stop_time": 6.5}``); not part of the run ids.
    run_timeout : float, optional
        Wall seconds a run may take before its process is ended (default
        :func:`default_run_timeout` of each run); not part of the run ids.
    source : Path, optional
        The sweep file it was read from (for messages).

    Examples
    --------
    >>> from orchestrator.microgrid.scenario import Scenario
    >>> spec = SweepSpec(Scenario(), runs=[{"case": 1, "seed": 3}, {"case": 2}])
    >>> [(r.name, r.scenario.case, r.scenario.communication.seed) for r in spec.expand()]
    [('case=1,seed=3', 1, 3), ('case=2', 2, 1)]
    >>> SweepSpec(Scenario(), grid={"e": []}).expand()  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    orchestrator.studies.sweep.SweepError: sweep: grid field 'e' has no values: the grid is empty
    """

    base: Scenario | str | Path
    grid: dict[str, Sequence[Any]] | None = None
    runs: list[dict[str, Any]] | None = None
    fixed: dict[str, Any] = field(default_factory=dict)
    run_timeout: float | None = None
    source: Path | None = None

    def _where(self) -> str:
        return f"sweep {self.source}" if self.source else "sweep"

    def base_scenario(self) -> Scenario:
        """The base scenario with the fixed changes, checked."""
        base = self.base
        if isinstance(base, (str, Path)):
            base = load_scenario(base)
        if not isinstance(base, Scenario):
            raise SweepError(f"{self._where()}: base must be a Scenario or a scenario file path")
        if not isinstance(self.fixed, Mapping):
            raise SweepError(f"{self._where()}: 'set' must be a table of field = value")
        fixed = {_canonical(k): v for k, v in self.fixed.items()}
        try:
            return Scenario.from_dict(_apply(_plain(base), fixed))
        except ScenarioError as exc:
            raise ScenarioError(
                f"{self._where()}: fixed changes {dict(self.fixed)}: {exc}"
            ) from exc

    def _combinations(self) -> list[dict[str, Any]]:
        where = self._where()
        if self.grid is not None and self.runs is not None:
            raise SweepError(f"{where}: give either a grid or a list of runs, not both")
        if self.grid is None and self.runs is None:
            raise SweepError(f"{where}: no grid and no runs: nothing to run")
        if self.grid is not None:
            if not isinstance(self.grid, Mapping):
                raise SweepError(f"{where}: grid must be a table of field = [values]")
            if not self.grid:
                raise SweepError(f"{where}: the grid has no fields: the grid is empty")
            names = list(self.grid)
            values = []
            for name in names:
                v = self.grid[name]
                if isinstance(v, (str, bytes, Mapping)) or not isinstance(v, Iterable):
                    raise SweepError(
                        f"{where}: grid field {name!r} = {v!r} must be a list of values"
                    )
                v = list(v)
                if not v:
                    raise SweepError(
                        f"{where}: grid field {name!r} has no values: the grid is empty"
                    )
                values.append(v)
            return [dict(zip(names, combo, strict=True)) for combo in itertools.product(*values)]
        if isinstance(self.runs, (str, bytes, Mapping)) or not isinstance(self.runs, Iterable):
            raise SweepError(f"{where}: runs must be a list of tables")
        runs = list(self.runs)
        if not runs:
            raise SweepError(f"{where}: the list of runs is empty")
        for k, r in enumerate(runs):
            if not isinstance(r, Mapping):
                raise SweepError(f"{where}: run[{k}] = {r!r} must be a table of field = value")
        return [dict(r) for r in runs]

    def expand(self) -> list[Run]:
        """Every run, checked (nothing runs).

        Returns
        -------
        list of Run

        Raises
        ------
        ScenarioError
            An unknown field, or a value the scenario refuses (the message names the run).
        SweepError
            An empty grid or list, both or neither of grid and runs, two runs that are the
            same.
        """
        _check_timeout(self.run_timeout, f"{self._where()}: run_timeout")
        combos = self._combinations()
        base = self.base_scenario()
        base_plain = _plain(base)
        canon_of: dict[str, str] = {}
        for combo in combos:
            seen: dict[str, str] = {}
            for name in combo:
                canon = canon_of.setdefault(name, _canonical(name))
                if canon in seen:
                    raise SweepError(
                        f"{self._where()}: fields {seen[canon]!r} and {name!r} both set {canon}"
                    )
                seen[canon] = name
        out: list[Run] = []
        by_id: dict[str, str] = {}
        for k, combo in enumerate(combos):
            raw_name = ",".join(f"{n}={_label(_plain(v))}" for n, v in combo.items()) or "base"
            changes = {canon_of[n]: v for n, v in combo.items()}
            try:
                scn = Scenario.from_dict(_apply(base_plain, changes))
            except ScenarioError as exc:
                what = "grid point" if self.grid is not None else f"run[{k}]"
                raise ScenarioError(f"{self._where()}: {what} {raw_name}: {exc}") from exc
            read = {c: _read_back(scn, c) for c in changes}
            fields_ = {n: read[canon_of[n]] for n in combo}
            name = ",".join(f"{n}={_label(v)}" for n, v in fields_.items()) or "base"
            run_id = _hash(read)
            if run_id in by_id:
                raise SweepError(
                    f"{self._where()}: runs {by_id[run_id]!r} and {name!r} are the same run "
                    f"(id {run_id}); each run is done once"
                )
            by_id[run_id] = name
            out.append(Run(run_id, name, fields_, read, scn, _fingerprint(scn)))
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], base_dir: str | Path = ".") -> SweepSpec:
        """A spec from a parsed sweep file (see the module docstring for the format).

        Parameters
        ----------
        data : dict
            Keys ``scenario`` (path, relative to ``base_dir``, or a scenario table), ``set``,
            ``run_timeout``, and ``grid`` or ``run``/``runs``.
        base_dir : path
            Folder the scenario path is relative to.
        """
        known = ("scenario", "set", "grid", "run", "runs", "run_timeout")
        for key in data:
            if key not in known:
                raise SweepError(f"sweep: unknown key {key!r} (known: {', '.join(known)})")
        if "scenario" not in data:
            raise SweepError("sweep: missing 'scenario' (the base scenario file or table)")
        scn = data["scenario"]
        if isinstance(scn, str):
            path = Path(scn)
            if not path.is_absolute():
                path = Path(base_dir) / path
            base: Scenario = load_scenario(path)
        elif isinstance(scn, Mapping):
            base = Scenario.from_dict(scn)
        else:
            raise SweepError(f"sweep: scenario = {scn!r} must be a file path or a table")
        if "run" in data and "runs" in data:
            raise SweepError("sweep: give [[run]] tables or runs = [...], not both")
        runs = data.get("run", data.get("runs"))
        timeout = _check_timeout(data.get("run_timeout"), "sweep: run_timeout")
        return cls(
            base,
            grid=data.get("grid"),
            runs=runs,
            fixed=dict(data.get("set", {})),
            run_timeout=timeout,
        )


def load_spec(path: str | Path) -> SweepSpec:
    """Read a sweep file (TOML; format in the module docstring).

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    SweepSpec
    """
    path = Path(path)
    if not path.is_file():
        raise SweepError(f"sweep file {path} does not exist")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"{path}: not valid TOML: {exc}") from exc
    try:
        spec = SweepSpec.from_dict(data, base_dir=path.parent)
    except SweepError as exc:
        raise SweepError(f"{path}: {exc}") from exc
    spec.source = path
    return spec


def _as_spec(spec: SweepSpec | str | Path | Mapping) -> SweepSpec:
    if isinstance(spec, SweepSpec):
        return spec
    if isinstance(spec, (str, Path)):
        return load_spec(spec)
    if isinstance(spec, Mapping):
        return SweepSpec.from_dict(spec)
    raise SweepError(f"a sweep spec must be a SweepSpec, a sweep file or a dict, not {spec!r}")


# ----------------------------------------------------------------------------- one run
def _finite(x: Any) -> Any:
    """JSON-safe: NaN and inf -> None, recursively."""
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    return x


def _write_json_atomic(path: Path, data: dict) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "w") as f:
        json.dump(_finite(data), f, indent=2, allow_nan=False)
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
        ``orchestrator.analysis.ffc:simulate``) and ``worker`` (a label for the logs).

    Returns
    -------
    dict
        What ``metrics.json`` holds (never the results); besides the run's status, metrics
        and times: ``host``, ``pid`` and ``worker`` that ran it, ``rss_mb`` (the process's
        resident memory after the run) and ``end_time`` (seconds since the epoch).
    """
    from orchestrator.microgrid import builder
    from orchestrator.microgrid import metrics as _metrics

    t0, cpu0 = time.perf_counter(), time.process_time()
    run_dir = Path(task["run_dir"])
    run_dir.mkdir(parents=True, exist_ok=True)
    for stale in ("results.parquet", "error.json"):  # of an attempt killed half-way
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
        if result.error is not None:
            err = result.error
            info = err.to_dict() if hasattr(err, "to_dict") else {}
            record["error"] = {"type": type(err).__name__, "message": str(err), **info}
        else:
            ops = [op.time for op in scn.operations]
            f0 = builder.microgrid_of(scn).f_hz
            m = _metrics.compute(result.data, f0=f0, operations=ops)
            record["metrics"] = {k: float(m[k]) for k in m}
            record["status"] = "ok"
    except Exception as exc:  # a failing run is recorded, never raised
        record["error"] = {
            "type": type(exc).__name__,
            "message": str(exc),
            "traceback": traceback.format_exc(),
        }
        _write_json_atomic(run_dir / "error.json", _finite(record["error"]))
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


# ----------------------------------------------------------------------------- executors
#: environment variables that give each worker one BLAS/OpenMP thread (unless already set)
_ONE_THREAD = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")

#: starts of a run within one sweep whose worker died before it is recorded failed
MAX_STARTS = 2

#: seconds a new worker process may take to start its first run (imports included)
WORKER_START_TIMEOUT = 120.0

#: what starts a worker process: reads the parent's sys.path, then serves runs
_BOOT = (
    "import sys\n"
    "from multiprocessing.connection import Connection\n"
    "conn = Connection(int(sys.argv[1]))\n"
    "init = conn.recv()\n"
    "sys.path[:] = init['path']\n"
    "from orchestrator.studies.sweep import _worker_main\n"
    "_worker_main(conn, init)\n"
)


def _watch_parent(ppid: int) -> None:
    """In a worker process: end it when the process that started it dies.

    A sweep killed with SIGKILL (or a Dask worker that dies) must not leave runs finishing
    behind it (a restarted sweep would then do those runs a second time, concurrently).
    Linux: ``PR_SET_PDEATHSIG``; everywhere: a thread that watches the parent pid.
    """
    if sys.platform.startswith("linux"):
        with contextlib.suppress(Exception):
            import ctypes

            ctypes.CDLL(None).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    if os.getppid() != ppid:
        os._exit(1)

    def watch():
        while True:
            if os.getppid() != ppid:
                os._exit(1)
            time.sleep(0.25)

    threading.Thread(target=watch, daemon=True, name="mgcosim-parent-watch").start()


def _worker_main(conn, init: dict) -> None:
    """The loop of a worker process: receive a run, say it started, run it, send its record."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the sweep's to handle
    _watch_parent(init["ppid"])
    while True:
        try:
            _, task = conn.recv()
        except (EOFError, OSError):  # the sweep closed the connection: done
            os._exit(0)
        with contextlib.suppress(Exception):  # importing the runner is start-up, not the run
            _resolve(task.get("runner") or DEFAULT_RUNNER)  # (run_one records a failure)
        conn.send(("start", os.getpid()))
        conn.send(("done", run_one(task)))


_spawner: tuple[threading.Thread, queue.Queue] | None = None
_spawner_lock = threading.Lock()


def _spawner_loop(requests: queue.Queue) -> None:
    while True:
        args, kwargs, box = requests.get()
        try:
            box.put((True, subprocess.Popen(args, **kwargs)))
        except BaseException as exc:  # handed to the caller
            box.put((False, exc))


def _spawn(args: list[str], **kwargs) -> subprocess.Popen:
    """``subprocess.Popen`` from one thread that lives as long as this process.

    ``PR_SET_PDEATHSIG`` fires when the *thread* that started a child ends; a Dask worker
    runs tasks in pool threads that may end before the process does.
    """
    global _spawner
    with _spawner_lock:
        if _spawner is None or not _spawner[0].is_alive():
            requests: queue.Queue = queue.Queue()
            t = threading.Thread(
                target=_spawner_loop, args=(requests,), daemon=True, name="mgcosim-spawner"
            )
            t.start()
            _spawner = (t, requests)
        requests = _spawner[1]
    box: queue.Queue = queue.Queue(maxsize=1)
    requests.put((args, kwargs, box))
    ok, value = box.get()
    if not ok:
        raise value
    return value


class _Worker:
    """One worker process that runs one run at a time and can be ended at any moment.

    The process is ``python -c _BOOT`` with a socket pair to this one (the runs' own
    output goes to the inherited stdout/stderr); it is started on the first run and again
    after it was ended or died.  Messages: ``("run", task)`` in; ``("start", pid)`` when the
    run starts, ``("done", record)`` when it is stored.
    """

    def __init__(self, label: str):
        self.label = label
        self.proc: subprocess.Popen | None = None
        self.conn = None
        self.task: dict | None = None
        self.sent = 0.0
        self.started: float | None = None
        self.pid: int | None = None

    def _start(self) -> None:
        from multiprocessing.connection import Connection

        ours, theirs = socket.socketpair()
        env = dict(os.environ)
        for var in _ONE_THREAD:
            env.setdefault(var, "1")
        try:
            self.proc = _spawn(
                [sys.executable, "-c", _BOOT, str(theirs.fileno())],
                pass_fds=(theirs.fileno(),),
                env=env,
            )
        finally:
            theirs.close()
        self.conn = Connection(ours.detach())
        self.pid = self.proc.pid
        self.conn.send({"path": [p or os.getcwd() for p in sys.path], "ppid": os.getpid()})

    def send(self, task: dict) -> None:
        """Start ``task`` (a new process if there is none)."""
        for again in (False, True):
            if self.proc is None:
                self._start()
            try:
                self.conn.send(("run", task))
                break
            except OSError:  # it died while idle: a new one
                self.kill()
                if again:
                    raise
        self.task, self.sent, self.started = task, time.monotonic(), None

    def deadline(self, timeout: float) -> float:
        """When the current run is over time (or the process failed to start it)."""
        if self.started is None:
            return self.sent + WORKER_START_TIMEOUT
        return self.started + timeout

    def receive(self) -> tuple[str, Any]:
        """The next message: ``("start", pid)``, ``("done", record)`` or ``("died", cause)``."""
        try:
            kind, payload = self.conn.recv()
        except (EOFError, OSError):
            return "died", self._death()
        if kind == "start":
            self.started, self.pid = time.monotonic(), payload
        return kind, payload

    def _death(self) -> str:
        try:
            code = self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:  # closed its end but lives on: end it
            self.kill()
            return "it stopped answering"
        self._discard()
        if code < 0:
            with contextlib.suppress(ValueError):
                return f"killed by signal {signal.Signals(-code).name}"
        return f"exit status {code}"

    def _discard(self) -> None:
        with contextlib.suppress(Exception):
            self.conn.close()
        self.proc = self.conn = None

    def kill(self) -> None:
        """End the process now (SIGKILL); a new one starts with the next run."""
        if self.proc is not None:
            with contextlib.suppress(ProcessLookupError):
                self.proc.kill()
            self.proc.wait()
            self._discard()

    def close(self) -> None:
        """Let an idle process exit (it reads end-of-file), or end it."""
        if self.proc is None:
            return
        if self.task is not None:
            self.kill()
            return
        proc = self.proc
        self._discard()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()

    def run(self, task: dict, timeout: float) -> tuple[str, Any]:
        """Run ``task`` to the end (blocking): ``("done", record)``, ``("timeout", elapsed)``
        (the process was ended) or ``("died", cause)``."""
        self.send(task)
        try:
            while True:
                if not _wait([self.conn], self.deadline(timeout)):
                    if time.monotonic() >= self.deadline(timeout):
                        return self._over_time(timeout)
                    continue
                kind, payload = self.receive()
                if kind != "start":
                    return kind, payload
        finally:
            self.task = None

    def _over_time(self, timeout: float) -> tuple[str, Any]:
        started = self.started
        self.kill()
        if started is None:
            return "died", f"it did not start the run within {WORKER_START_TIMEOUT:g} s"
        return "timeout", time.monotonic() - started


def _wait(conns: list, deadline: float) -> list:
    """The connections ready to read by ``deadline`` (monotonic; ``inf``: none) or within
    an hour, whichever comes first (an empty list before the deadline is no timeout)."""
    from multiprocessing.connection import wait

    return wait(conns, timeout=min(max(0.0, deadline - time.monotonic()), 3600.0))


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


class _LocalPool:
    """``workers`` worker processes (:class:`_Worker`) fed by the sweep process.

    A run past its timeout has its process ended and is recorded failed; a run whose
    process dies is retried once (on another worker if one is free, else in the new
    process of the same worker), then recorded failed with the causes; the worker is
    replaced either way.
    """

    def __init__(self, workers: int):
        self.workers = workers

    def run(self, tasks: list[dict], on_done) -> None:
        todo = collections.deque(tasks)
        pool = [_Worker(f"local:{k}") for k in range(max(1, min(self.workers, len(todo))))]
        causes: dict[str, list[str]] = {}

        def lost(w: _Worker, task: dict, cause: str) -> None:
            done = _finished_before(task)
            if done is not None:  # it finished just before its worker died
                on_done(task, done)
                return
            causes.setdefault(task["id"], []).append(f"{cause} on {w.label} (pid {w.pid})")
            if len(causes[task["id"]]) < MAX_STARTS:
                todo.appendleft(dict(task, avoid=w.label))
            else:
                on_done(task, _crashed(task, _lost_message(causes[task["id"]])))

        try:
            while todo or any(w.task is not None for w in pool):
                for w in pool:
                    if w.task is None and todo:
                        task = self._pick(todo, w, pool)
                        if task is not None:
                            w.send(dict(task, worker=w.label))
                busy = [w for w in pool if w.task is not None]
                first = min(w.deadline(w.task["timeout"]) for w in busy)
                ready = _wait([w.conn for w in busy], first)
                for w in busy:
                    if any(c is w.conn for c in ready):
                        kind, payload = w.receive()
                        if kind == "start":
                            continue
                        task, w.task = w.task, None
                        if kind == "done":
                            on_done(task, payload)
                        else:
                            lost(w, task, payload)
                    elif time.monotonic() >= w.deadline(w.task["timeout"]):
                        task, w.task = w.task, None
                        pid = w.pid
                        kind, payload = w._over_time(task["timeout"])
                        if kind == "timeout":
                            on_done(task, _timed_out(task, task["timeout"], payload, pid))
                        else:
                            lost(w, task, payload)
        finally:
            for w in pool:
                w.close()

    @staticmethod
    def _pick(todo: collections.deque, w: _Worker, pool: list[_Worker]) -> dict | None:
        """The next task for the idle worker ``w``: a run retried after its worker died goes
        to another worker if one is idle now, else to ``w`` (a new process by then)."""
        others_idle = any(o is not w and o.task is None for o in pool)
        for task in todo:
            if task.get("avoid") != w.label or not others_idle:
                todo.remove(task)
                return task
        return None


#: idle worker processes of this process (a Dask worker's runs), reused from run to run
_idle: list[_Worker] = []
_idle_lock = threading.Lock()


def dask_run(task: dict) -> dict:
    """Run one run of a sweep on a Dask worker: in a worker process of its own, so that a
    run past its timeout can be ended (a Dask task is a thread; it cannot be stopped).

    The worker process is kept for the worker's next run (and its in-process caches).  A
    run that a previous attempt of this sweep already stored is not run again; one whose
    worker died during :data:`MAX_STARTS` attempts of this sweep (Dask reschedules the runs
    of a lost worker) is recorded failed instead of being started again.

    Parameters
    ----------
    task : dict
        As for :func:`run_one`, with ``timeout`` (seconds) and ``started`` (the attempts
        before this sweep).

    Returns
    -------
    dict
        The run's record, or ``{"status": "lost", "cause": ...}`` if its worker process
        died (the sweep retries it once on another Dask worker).
    """
    done = _finished_before(task)
    if done is not None:
        return done
    run_dir = Path(task["run_dir"])
    earlier = _attempt_lines(run_dir)[task["started"] :]
    if len(earlier) >= MAX_STARTS:
        where = [m[1] for m in (re.search(r"worker=(\S+)", s) for s in earlier) if m]
        return _crashed(task, _lost_message([f"its worker {w} was lost" for w in where]))
    try:
        from distributed import get_worker

        address = get_worker().address
    except (ImportError, ValueError):  # not on a Dask worker
        address = socket.gethostname()
    task = dict(task, worker=address)
    with _idle_lock:
        w = _idle.pop() if _idle else _Worker(address)
    pid = w.pid
    try:
        kind, payload = w.run(task, task["timeout"])
    except BaseException:
        w.kill()
        raise
    finally:
        if w.proc is not None:
            with _idle_lock:
                _idle.append(w)
    if kind == "done":
        return payload
    if kind == "timeout":
        return _timed_out(task, task["timeout"], payload, w.pid or pid)
    return {
        "id": task["id"],
        "status": "lost",
        "cause": f"{payload} on {address}",
        "worker": address,
    }


class _DaskPool:
    """The workers of a Dask cluster (``distributed.Client(address)``).

    Each run is :func:`dask_run` (a worker process per Dask worker thread, ended on a
    timeout).  A Dask worker that dies has its runs rescheduled by the scheduler; a run whose
    worker process dies is resubmitted here once, to another worker; either way a run is
    started at most :data:`MAX_STARTS` times in a sweep.
    """

    def __init__(self, address: str, timeout: float):
        try:
            from distributed import Client
        except ImportError as exc:  # pragma: no cover - distributed is a dependency
            raise SweepError(f"--scheduler needs dask.distributed: {exc}") from exc
        try:
            self.client = Client(address, timeout=timeout, set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise SweepError(
                f"cannot reach the Dask scheduler at {address!r} within {timeout:g} s: {exc}"
            ) from exc
        except (ValueError, TypeError) as exc:
            raise SweepError(f"bad Dask scheduler address {address!r}: {exc}") from exc
        self.address = address

    def run(self, tasks: list[dict], on_done) -> None:
        from distributed import KilledWorker, as_completed

        token = os.urandom(3).hex()
        futures: dict[Any, dict] = {}
        causes: dict[str, list[str]] = {}
        # by reference, from the importable module (under "python -m" this one is __main__)
        func = importlib.import_module("orchestrator.studies.sweep").dask_run

        def submit(task: dict, avoid: str | None = None):
            n = len(causes.get(task["id"], []))
            kw: dict[str, Any] = {}
            if avoid:
                info = self.client.scheduler_info(n_workers=-1).get("workers", {})
                others = [a for a in info if a != avoid]
                if others:
                    kw = {"workers": others, "allow_other_workers": True}
            key = f"mgcosim-run-{task['id']}-{token}-{n}"
            fut = self.client.submit(func, task, key=key, pure=False, **kw)
            futures[fut] = task
            return fut

        done = as_completed([submit(t) for t in tasks], loop=self.client.loop)
        try:
            for fut in done:
                task = futures.pop(fut)
                try:
                    rec = fut.result()
                except KilledWorker as exc:  # the scheduler's allowed-failures ran out
                    rec = {"status": "lost", "cause": f"Dask: {exc}", "worker": None}
                except Exception as exc:
                    rec = _crashed(task, f"Dask could not run it: {type(exc).__name__}: {exc}")
                if rec.get("status") == "lost":
                    causes.setdefault(task["id"], []).append(rec["cause"])
                    starts = _attempts(Path(task["run_dir"])) - task["started"]
                    if len(causes[task["id"]]) < MAX_STARTS and starts < MAX_STARTS:
                        done.add(submit(task, avoid=rec.get("worker")))
                        continue
                    rec = _crashed(task, _lost_message(causes[task["id"]]))
                on_done(task, rec)
        finally:
            for fut in futures:
                fut.cancel()

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.client.close(timeout=5)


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


# ----------------------------------------------------------------------------- summary
def _summary_frame(runs: list[Run], records: dict[str, dict]):
    import pandas as pd

    field_names: list[str] = []
    for r in runs:
        for n in r.fields:
            if n not in field_names:
                field_names.append(n)
    # a field named like a summary column (the scenario's "name") gets a prefix
    taken = {
        "id",
        "name",
        "status",
        "steps",
        "attempt",
        "error",
        "wall_time",
        "cpu_time",
        "sim_wall_time",
    }
    column = {n: (f"field.{n}" if n in taken or n in METRIC_NAMES else n) for n in field_names}
    rows = []
    for r in runs:
        rec = records.get(r.id)
        row: dict[str, Any] = {"id": r.id, "name": r.name}
        row["status"] = rec["status"] if rec else "pending"
        for n in field_names:
            v = r.fields.get(n)
            row[column[n]] = json.dumps(v) if isinstance(v, (list, dict)) else v
        m = (rec or {}).get("metrics") or {}
        for k in METRIC_NAMES:
            v = m.get(k)
            row[k] = float("nan") if v is None else float(v)
        for k in ("wall_time", "cpu_time", "sim_wall_time"):
            v = (rec or {}).get(k)
            row[k] = float("nan") if v is None else float(v)
        row["steps"] = (rec or {}).get("steps")
        row["attempt"] = (rec or {}).get("attempt")
        err = (rec or {}).get("error")
        row["error"] = f"{err.get('type')}: {err.get('message')}" if err else None
        rows.append(row)
    df = pd.DataFrame(rows)
    for col in ("steps", "attempt"):
        df[col] = df[col].astype("Int64")
    df["error"] = df["error"].astype("string")
    return df


def _write_summary(out: Path, df) -> None:
    for name, write in (
        ("summary.csv", lambda p: df.to_csv(p, index=False)),
        ("summary.parquet", lambda p: df.to_parquet(p, index=False)),
    ):
        tmp = out / f".{name}.{os.getpid()}.tmp"
        write(tmp)
        os.replace(tmp, out / name)


def read_summary(out: str | Path):
    """The summary of a sweep folder (``OUT/summary.parquet``) as a DataFrame."""
    import pandas as pd

    return pd.read_parquet(Path(out) / "summary.parquet")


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
        (default ``orchestrator.analysis.ffc:simulate``).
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
        then ok or failed); :func:`summary_line` puts them into words.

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
    orchestrator.studies.sweep.SweepError: sweep: the grid has no fields: the grid is empty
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

            ffc.prepare(r.scenario for r in todo)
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
    return summary


def _retry(rec: dict, retry_failed: bool | None) -> bool:
    """Whether a run recorded as failed runs again (see ``run_sweep``)."""
    if retry_failed is None:
        return ((rec.get("error") or {}).get("type")) in TRANSIENT_ERRORS
    return bool(retry_failed)


def _events(tasks: list[dict], records: dict[str, dict]) -> dict[str, int]:
    """What happened to the runs started in one call of ``run_sweep``."""
    ev = {"ran": 0, "timed_out": 0, "lost_ok": 0, "lost_failed": 0}
    for t in tasks:
        rec = records.get(t["id"])
        if rec is None:
            continue
        ev["ran"] += 1
        if ((rec.get("error") or {}).get("type")) == "RunTimeout":
            ev["timed_out"] += 1
        if (rec.get("attempt") or 0) - t["started"] >= 2:  # started again after a loss
            ev["lost_ok" if rec.get("status") == "ok" else "lost_failed"] += 1
    return ev


def summary_line(df, out: str | Path) -> str:
    """The line a sweep ends with: runs ok and failed, lost workers, timeouts, the file.

    Parameters
    ----------
    df : pandas.DataFrame
        What :func:`run_sweep` returned.
    out : path
        The sweep's output folder.

    Examples
    --------
    >>> import pandas as pd
    >>> df = pd.DataFrame({"status": ["ok", "ok", "failed"]})
    >>> df.attrs["sweep"] = {"ran": 3, "timed_out": 1, "lost_ok": 1, "lost_failed": 0}
    >>> for part in summary_line(df, "out").split("; "):
    ...     print(part)
    3 runs: 2 ok, 1 failed
    1 run lost its worker and was retried (1 ok, 0 failed)
    1 timed out -> out/summary.csv
    """
    counts = df["status"].value_counts()
    n_ok, n_failed = int(counts.get("ok", 0)), int(counts.get("failed", 0))
    parts = [f"{len(df)} runs: {n_ok} ok, {n_failed} failed"]
    ev = df.attrs.get("sweep") or {}
    lost_ok, lost_failed = ev.get("lost_ok", 0), ev.get("lost_failed", 0)
    if lost_ok + lost_failed == 1:
        parts.append(f"1 run lost its worker and was retried ({lost_ok} ok, {lost_failed} failed)")
    elif lost_ok + lost_failed:
        parts.append(
            f"{lost_ok + lost_failed} runs lost their worker and were retried "
            f"({lost_ok} ok, {lost_failed} failed)"
        )
    if ev.get("timed_out"):
        parts.append(f"{ev['timed_out']} timed out")
    if len(df) - n_ok - n_failed:
        parts.append(f"{len(df) - n_ok - n_failed} not run")
    return "; ".join(parts) + f" -> {Path(out) / 'summary.csv'}"


# ----------------------------------------------------------------------------- command line
def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the ``sweep`` subcommand's arguments to ``parser``.

    Examples
    --------
    >>> p = add_arguments(argparse.ArgumentParser(prog="mgcosim sweep"))
    >>> a = p.parse_args(["fig12.toml", "--out", "o", "--workers", "2"])
    >>> a.spec, a.out, a.workers, a.scheduler
    ('fig12.toml', 'o', 2, None)
    """
    parser.add_argument(
        "spec",
        metavar="SPEC.toml",
        help="the sweep file (format: 'python -m pydoc orchestrator.studies.sweep')",
    )
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder (resumable)")
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="N",
        help="local worker processes (default: the number of CPUs)",
    )
    parser.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run on a Dask cluster: the scheduler address, e.g. tcp://host:8786",
    )
    parser.add_argument(
        "--connect-timeout",
        type=float,
        default=DEFAULT_CONNECT_TIMEOUT,
        metavar="S",
        help=f"seconds to wait for the scheduler (default {DEFAULT_CONNECT_TIMEOUT:g})",
    )
    retry = parser.add_mutually_exclusive_group()
    retry.add_argument(
        "--retry-failed",
        dest="retry_failed",
        action="store_const",
        const=True,
        default=None,
        help="run again every run recorded as failed (default: only those that timed out "
        "or lost their worker)",
    )
    retry.add_argument(
        "--no-retry-failed",
        dest="retry_failed",
        action="store_const",
        const=False,
        help="run none of the runs recorded as failed again",
    )
    parser.add_argument(
        "--run-timeout",
        type=float,
        default=None,
        metavar="S",
        help="wall seconds a run may take before its process is ended and it is recorded "
        "failed (default: the sweep file's run_timeout, else "
        f"{TIMEOUT_BASE:g} s + {TIMEOUT_PER_SIM_SECOND:g} x the run's stop_time; inf: none)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(func=main)
    return parser


def main(args: argparse.Namespace) -> int:
    """Run the sweep of parsed ``args``; 0 if every run is ok, 1 if some failed.

    Spec and scheduler errors are raised (:class:`SweepError`, :class:`ScenarioError`,
    both ``ValueError``), for the CLI to print.
    """
    df = run_sweep(
        args.spec,
        args.out,
        workers=args.workers,
        scheduler=args.scheduler,
        progress=not args.no_progress,
        retry_failed=args.retry_failed,
        connect_timeout=args.connect_timeout,
        run_timeout=getattr(args, "run_timeout", None),
    )
    print(summary_line(df, args.out))
    for _, row in df[df["status"] == "failed"].iterrows():
        print(f"  failed {row['id']} {row['name']}: {row['error']}")
    return 0 if (df["status"] == "ok").all() else 1


def cli_sweep(argv: list[str] | None = None) -> int:
    """``mgcosim sweep`` as a standalone command (``python -m orchestrator.studies.sweep``)."""
    parser = add_arguments(
        argparse.ArgumentParser(
            prog="mgcosim sweep",
            description=DESCRIPTION,
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
    )
    args = parser.parse_args(argv)
    try:
        return main(args)
    except ValueError as exc:
        print(f"mgcosim sweep: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(cli_sweep())
