"""Parameter sweeps: many co-simulation runs of one base scenario, resumable, in parallel.

A sweep is a base :class:`~orchestrator.microgrid.scenario.Scenario` and a list of changes, one per
run: either a *grid* (the cartesian product of value lists) or an explicit list of *runs*.
Each run is one co-simulation (:func:`orchestrator.analysis.ffc.run_with_ffcs`) in a worker
process: a local process pool by default, or the workers of a Dask cluster when a scheduler address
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
    results = "metrics"   # optional: what each run keeps, "metrics" | "decimated" | "full"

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
    OUT/runs/<id>/results.parquet           the recorded signals: with results = "full",
                                            and for a failed run (up to its failure)
    OUT/runs/<id>/results_decimated.parquet with results = "decimated": the min/max
                                            envelope of every signal in 1000 bins of rows
                                            (2 rows a bin: every peak, for figures)
    OUT/runs/<id>/metrics.json              status ("ok" or "failed"), the metrics of
                                            orchestrator.microgrid.metrics.compute, the
                                            run's fields, wall and CPU time, attempt
                                            number, host, pid and worker, resident memory
                                            after the run (rss_mb); written LAST
    OUT/runs/<id>/error.json                only for a failed run: what failed
    OUT/runs/<id>/attempts.log              one line per start of the run (host, pid,
                                            worker)

What a run keeps of its recorded signals is the sweep file's ``results`` (not part of the
run ids): ``"metrics"`` (the default: a sweep's footprint does not grow with the length of
its runs) keeps only ``metrics.json``; ``"decimated"`` the envelope; ``"full"`` every row.
Each run streams its rows to ``results.parquet`` as it goes; its metrics are computed from
that file a chunk at a time, then the file is reduced to what ``results`` keeps.  A failed
run keeps its ``results.parquet`` whatever ``results`` says.  The sweep's last line gives
its disk footprint (every file under OUT).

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
import sys

from orchestrator.studies.sweep.command import DEFAULT_CONNECT_TIMEOUT, add_arguments, main
from orchestrator.studies.sweep.daskpool import dask_run
from orchestrator.studies.sweep.records import FINAL_STATUSES, METRIC_NAMES, run_one
from orchestrator.studies.sweep.run import run_sweep
from orchestrator.studies.sweep.spec import (
    SHORTHANDS,
    Run,
    SweepError,
    SweepSpec,
    default_run_timeout,
    load_spec,
)
from orchestrator.studies.sweep.summary import read_summary, summary_line

__all__ = [
    "SHORTHANDS",
    "FINAL_STATUSES",
    "METRIC_NAMES",
    "DESCRIPTION",
    "DEFAULT_CONNECT_TIMEOUT",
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

#: the ``--help`` text of ``mgcosim sweep``: this docstring up to its examples
DESCRIPTION = __doc__.split("\nExamples\n")[0]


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
