"""Throughput of the sweep runner: one 40-run sweep on 1 and 2 local workers and on Dask.

Usage::

    MGCOSIM_FMU_DIR=<dir with the FMUs> PYTHONPATH=<repo> python benchmarks/bench_sweep.py \
        [--runs 40] [--stop S] [--out DIR]

The sweep: the single-event study (``scenarios/single_event.toml``: 25 s, TSW4 closes at
5 s, SSW1 opens at 15 s; decimation 50), case 2, with ``communication__seed`` = 1..N (each
run a full co-simulation: set-up, FMU start-up, the steps, metrics, results written);
``--stop 6.5`` cuts it to 6.5 s (the operations before it only), the figure of earlier
versions of this benchmark.  The same sweep runs, each time into
a fresh output folder, on the local process pool with 1 worker, with 2 workers, and on a
``dask.distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True)``, in
this one process.  Each figure is wall time from the call of :func:`run_sweep` to its
return (worker start-up included; cluster start-up not), as runs per minute; the speed-up
is 2 workers over 1.  Beside it: the mean wall and CPU time of a run (in its worker) and
the CPU share the workers got (the runs' CPU time over wall time x workers; 100% = each
worker had a core to itself), with the load average before and after each sweep: on a
machine that other jobs also load, the share says how much of a shortfall they cause.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from orchestrator.microgrid import scenario
from orchestrator.studies.sweep import SweepSpec, run_sweep

ROOT = Path(__file__).resolve().parents[1]


def make_spec(n_runs: int, stop: float | None = None) -> SweepSpec:
    base = scenario.load(ROOT / "scenarios" / "single_event.toml")
    base = base.with_changes(decimation=50)
    if stop is not None:
        ops = [op for op in base.operations if op.time < stop]
        base = base.with_changes(stop_time=stop, operations=ops)
    return SweepSpec(base, grid={"seed": list(range(1, n_runs + 1))})


def timed(spec: SweepSpec, out: Path, **kw):
    t0 = time.perf_counter()
    df = run_sweep(spec, out, progress=False, **kw)
    return time.perf_counter() - t0, df


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=40, help="runs in the sweep")
    ap.add_argument("--stop", type=float, default=None, help="cut the runs to S s")
    ap.add_argument("--out", default=None, help="folder for the sweeps' outputs (default: temp)")
    args = ap.parse_args(argv)
    spec = make_spec(args.runs, args.stop)
    base = spec.base_scenario()
    root = Path(args.out or tempfile.mkdtemp(prefix="bench_sweep_"))
    print(
        f"{args.runs} runs of single-event {base.stop_time:g} s "
        f"({len(base.operations)} operations); CPUs: {os.cpu_count()}; outputs in {root}"
    )

    def report(label: str, n_workers: int, run) -> float:
        load_before = os.getloadavg()[0]
        wall, df = run()
        load = os.getloadavg()[0]
        rate = args.runs / wall * 60
        ok = int((df["status"] == "ok").sum())
        cpu = float(df["cpu_time"].sum())
        print(
            f"{label:<28} {wall:6.1f} s {rate:6.1f} runs/min  ok {ok}/{args.runs}  "
            f"run: {df['wall_time'].mean():.2f} s wall, {cpu / len(df):.2f} s CPU  "
            f"CPU share: {cpu / (wall * n_workers):.0%}  "
            f"(load avg {load_before:.2f} -> {load:.2f})",
            flush=True,
        )
        return rate

    r1 = report("local pool, 1 worker", 1, lambda: timed(spec, root / "local1", workers=1))
    r2 = report("local pool, 2 workers", 2, lambda: timed(spec, root / "local2", workers=2))

    from distributed import LocalCluster

    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        address = cluster.scheduler_address
        report(
            "Dask LocalCluster, 2 workers",
            2,
            lambda: timed(spec, root / "dask2", scheduler=address),
        )
    print(f"speed-up, 2 local workers over 1: {r2 / r1:.2f}x (aim: >= 1.8x on an idle machine)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
