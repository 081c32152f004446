"""Soak test of the sweep runner: many short runs on the local pool; memory, lost and double runs.

Usage::

    MGCOSIM_FMU_DIR=<dir with the FMUs> PYTHONPATH=<repo> python benchmarks/bench_soak.py \
        [--runs 300] [--workers 2] [--out DIR]

The sweep: the single-event scenario cut to 2 s of simulated time with TSW4 closing at 1 s,
case 1 (its FFCs designed for the run), decimation 50, ``communication__seed`` = 1..N: each
run a full co-simulation (set-up, 4000 steps of 0.5 ms, metrics, results written), all of
one sweep (:func:`run_sweep`) on ``--workers`` local worker processes.

Printed: runs per minute (the wall time of :func:`run_sweep`, worker start-up included) and
the CPU share; every worker process's resident memory (RSS) after the 10th run of the sweep
and after the last (from each run's record: ``rss_mb``, the RSS of the worker that ran it,
taken right after the run; a worker's value "after run k" is that of its last run among
the first k), with the RSS at a few points between and the growth; the runs lost (in the
sweep, not ok in its summary) and duplicated (started more than once, or more than one
summary row).  Exit status 1 if a worker's RSS grew by 20 MB or more, or a run was lost or
duplicated.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

from orchestrator.microgrid import scenario
from orchestrator.studies.sweep import SweepSpec, run_sweep

ROOT = Path(__file__).resolve().parents[1]

#: the largest RSS growth of a worker from run 10 to the last [MB]
MAX_GROWTH_MB = 20.0


def make_spec(n_runs: int) -> SweepSpec:
    base = scenario.load(ROOT / "scenarios" / "single_event.toml")
    base = base.with_changes(
        case=1,
        stop_time=2.0,
        operations=[{"time": 1.0, "switch": "TSW4", "action": "close"}],
        decimation=50,
    )
    return SweepSpec(base, grid={"seed": list(range(1, n_runs + 1))})


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=300, help="runs in the sweep")
    ap.add_argument("--workers", type=int, default=2, help="local worker processes")
    ap.add_argument("--out", default=None, help="output folder (default: a new temp folder)")
    args = ap.parse_args(argv)
    spec = make_spec(args.runs)
    runs = spec.expand()
    out = Path(args.out or tempfile.mkdtemp(prefix="bench_soak_"))
    print(
        f"{args.runs} runs of single-event 2 s (TSW4 closes at 1 s, case 1) on "
        f"{args.workers} local workers; CPUs: {os.cpu_count()}; output in {out}",
        flush=True,
    )
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    df = run_sweep(spec, out, workers=args.workers, progress=False)
    wall = time.perf_counter() - t0
    load1 = os.getloadavg()[0]
    ok = int((df["status"] == "ok").sum())
    cpu = float(df["cpu_time"].sum())
    print(
        f"wall {wall:.1f} s: {args.runs / wall * 60:.1f} runs/min; ok {ok}/{args.runs}; "
        f"run: {df['wall_time'].mean():.3f} s wall, {cpu / len(df):.3f} s CPU (mean); "
        f"CPU share {cpu / (wall * args.workers):.0%} (load avg {load0:.2f} -> {load1:.2f})"
    )

    # every record in the order the runs finished
    recs = [json.loads((out / "runs" / r.id / "metrics.json").read_text()) for r in runs]
    recs.sort(key=lambda rec: rec["end_time"])
    pids = sorted({rec["pid"] for rec in recs}, key=[rec["pid"] for rec in recs].index)

    def rss_after(pid: int, k: int) -> float | None:
        """The RSS of worker ``pid`` after the sweep's k-th run (its last among the first k)."""
        mine = [rec["rss_mb"] for rec in recs[:k] if rec["pid"] == pid]
        return mine[-1] if mine else None

    n = len(recs)
    marks = sorted({m for m in (10, 50, 100, 200, n) if m <= n})
    worst = 0.0
    for pid in pids:
        n_mine = sum(rec["pid"] == pid for rec in recs)
        first = next(rec["rss_mb"] for rec in recs if rec["pid"] == pid)
        at = {m: rss_after(pid, m) for m in marks}
        start = at[marks[0]] if at[marks[0]] is not None else first
        growth = at[n] - start
        worst = max(worst, growth)
        trail = ", ".join(f"run {m}: {v:.1f}" for m, v in at.items() if v is not None)
        print(
            f"worker pid {pid}: {n_mine} runs; RSS after run {marks[0]} {start:.1f} MB, "
            f"after run {n} {at[n]:.1f} MB, growth {growth:+.1f} MB  ({trail} MB)"
        )
    ids = [r.id for r in runs]
    lost = [r.name for r in runs if (df.set_index("id").loc[r.id, "status"] != "ok")]
    starts = {
        r.id: len((out / "runs" / r.id / "attempts.log").read_text().splitlines()) for r in runs
    }
    duplicated = [r.name for r in runs if starts[r.id] != 1]
    duplicated += [i for i in ids if list(df["id"]).count(i) != 1]
    print(f"lost runs: {len(lost)}  duplicated runs: {len(duplicated)}  (of {len(runs)})")
    if lost or duplicated:
        print(f"  lost: {lost[:10]}  duplicated: {duplicated[:10]}")
    good = worst < MAX_GROWTH_MB and not lost and not duplicated
    print(
        f"largest RSS growth of a worker {worst:+.1f} MB (limit < {MAX_GROWTH_MB:g} MB): "
        f"{'PASS' if good else 'FAIL'}"
    )
    return 0 if good else 1


if __name__ == "__main__":
    raise SystemExit(main())
