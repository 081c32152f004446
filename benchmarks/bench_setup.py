"""Per-run set-up: from the command to the first co-simulation step.

Usage::

    MGCOSIM_FMU_DIR=<dir with the FMUs> PYTHONPATH=<repo> python benchmarks/bench_setup.py \
        [--repeat 3] [--sweep-workers 2]

Three measurements, each in fresh processes:

1. ``mgcosim run scenarios/single_event.toml --case 1`` as a new process (the same
   ``orchestrator.cli.main`` the ``mgcosim`` script calls), with an empty set-up cache
   (a new ``MGCOSIM_CACHE_DIR``) and again with the cache that run left (warm);
2. the same with the disk cache switched off (``MGCOSIM_CACHE=off``), the reference of
   what the cache saves, and the floor: a process that only imports the master (numpy,
   pandas, fmpy);
3. a sweep (``run_sweep``, local pool) of the single-event study cut to one operation,
   over the FFC model error ``e`` and the delay ``dT_d``, with an empty cache, a warm one,
   and an empty one that the sweep's parent fills first (``ffc.prepare``, timed): the
   set-up of every run in its worker, from the call of the run to its first step,
   the first run on each worker included (a worker imports its runner's module,
   ``benchmarks/bench_setup_runner.py``, which imports what the default runner does, before
   its first run: that start-up is printed per worker).

The times come from ``orchestrator.cosim.timeline`` marks (``MGCOSIM_TIMELINE``): the parent
takes the clock just before it starts the process; the child marks each set-up stage; the
first step is marked where the master starts stepping (:func:`install_first_step_marks`:
after the compiled engine's ``CoreSystem.start``, or when the Python engine creates its
progress bar just before the first ``doStep``; a ``"first step"`` mark of the master itself
counts too).  A cold run is stopped once it has taken its first step.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
HERE = Path(__file__).resolve().parent
#: what each mark of a run (orchestrator.cosim.timeline) ends: the stage since the mark before
STAGES = {
    "cli": "interpreter start-up",
    "modules imported": "imports (orchestrator, numpy, pandas, fmpy, ...)",
    "operating point": "operating point (power flow)",
    "ffc designed": "FFC designs (linearization, p(s), (28)-(29))",
    "system built": "system assembly (Norton admittances, events)",
    "master start": "system built -> master called",
    "first step": "master: FMU instantiation and initialization",
}


# ---------------------------------------------------------------- in the child processes


def _mark_core(core) -> None:
    """The compiled engine: its ``CoreSystem.start`` instantiates and initializes every FMU;
    the next call steps, so its return is the first step."""
    from orchestrator.cosim import timeline

    start = core.CoreSystem.start
    if getattr(start, "_mgcosim_marks", False):
        return

    def marked(self, *args, **kwargs):
        rc = start(self, *args, **kwargs)
        timeline.mark("first step")
        return rc

    marked._mgcosim_marks = True
    core.CoreSystem.start = marked


class _CoreHook:
    """A meta-path finder that marks the compiled engine's first step when its module loads
    (so the hook imports nothing before the command does)."""

    name = "orchestrator.cosim.core"

    def find_spec(self, fullname, path=None, target=None):
        if fullname != self.name:
            return None
        import importlib.machinery

        spec = importlib.machinery.PathFinder.find_spec(fullname, path)
        if spec is None or spec.loader is None:
            return None
        exec_module = spec.loader.exec_module

        def exec_and_mark(module):
            exec_module(module)
            _mark_core(module)

        spec.loader.exec_module = exec_and_mark
        return spec


def install_first_step_marks() -> None:
    """Mark "first step" where the master starts stepping: after the compiled engine's
    ``CoreSystem.start``, or when the Python engine creates its progress bar (just before
    its first ``doStep``).  A ``"first step"`` mark of the master itself counts too."""
    if "orchestrator.cosim.core" in sys.modules:
        _mark_core(sys.modules["orchestrator.cosim.core"])
    elif not any(isinstance(f, _CoreHook) for f in sys.meta_path):
        sys.meta_path.insert(0, _CoreHook())
    import tqdm

    if getattr(tqdm.tqdm, "_mgcosim_marks", False):
        return

    class _Marked(tqdm.tqdm):
        _mgcosim_marks = True

        def __init__(self, *args, **kwargs):
            from orchestrator.cosim import timeline

            timeline.mark("first step")
            super().__init__(*args, **kwargs)

    tqdm.tqdm = _Marked


def _child(argv: list[str]) -> int:
    from orchestrator.cosim import timeline

    timeline.mark("cli")
    install_first_step_marks()
    from orchestrator.cli import main

    return main(argv)


# ---------------------------------------------------------------- in the parent


def _env(**extra: str) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    env.pop("MGCOSIM_CACHE", None)
    env.update(extra)
    return env


def _read(path: Path) -> list[tuple[float, int, float, str]]:
    from orchestrator.cosim import timeline

    return timeline.read(path) if path.exists() else []


Marks = dict[str, tuple[float, float]]  # event -> (wall time, process CPU time)


def cold_run(cache_dir: Path | None, work: Path, tag: str) -> Marks:
    """One ``mgcosim run`` process, stopped after its first step: each mark's wall time
    since the parent started the process, and the child's CPU time then."""
    log = work / f"{tag}.timeline"
    env = _env(MGCOSIM_TIMELINE=str(log))
    if cache_dir is None:
        env["MGCOSIM_CACHE"] = "off"
    else:
        env["MGCOSIM_CACHE_DIR"] = str(cache_dir)
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", "run"]
    cmd += [str(ROOT / "scenarios" / "single_event.toml"), "--case", "1"]
    cmd += ["--out", str(work / f"{tag}.out")]
    if (ROOT / "orchestrator" / "cosim" / "core.py").exists():
        cmd.append("--no-progress")  # the compiled engine's first step is marked without it
    t0 = time.time()
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        while proc.poll() is None:
            if any(e == "first step" for *_, e in _read(log)):
                break
            time.sleep(0.005)
        else:
            err = proc.stderr.read().decode() if proc.stderr else ""
            raise RuntimeError(f"the run ended before its first step:\n{err}")
    finally:
        if proc.poll() is None:
            proc.terminate()
        proc.wait(timeout=60)
    marks: Marks = {}
    for t, _, cpu, e in _read(log):
        if "first step" not in marks:
            marks[e] = (t - t0, cpu)
    return marks


def floor() -> tuple[float, float]:
    """Wall and CPU time of a process that only imports the master (python, numpy,
    pandas, fmpy)."""
    import resource

    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(
        [sys.executable, "-c", "import orchestrator.cosim.master"], env=_env(), check=True
    )
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def _stages(marks: Marks, origin: tuple[float, float] = (0.0, 0.0)):
    """(stage, wall, CPU) in time order; each mark's last time (an event marked twice, such
    as one FFC design per operation, ends when its last one does)."""
    out, (last_t, last_c) = [], origin
    for key, (t, c) in sorted(marks.items(), key=lambda kv: kv[1][0]):
        if key in STAGES:
            out.append((STAGES[key], t - last_t, c - last_c))
            last_t, last_c = t, c
    return out


def print_cold(label: str, runs: list[Marks]) -> float:
    import statistics

    wall = [r["first step"][0] for r in runs]
    cpu = [r["first step"][1] for r in runs]
    print(
        f"\n{label}: set-up {statistics.median(wall):.3f} s wall, "
        f"{statistics.median(cpu):.3f} s CPU (medians of {len(runs)}; wall "
        f"{', '.join(f'{x:.3f}' for x in wall)})"
    )
    print("       wall       CPU  stage")
    for stage, _, _ in _stages(runs[0]):
        rows = [{s: (w, c) for s, w, c in _stages(r)}.get(stage) for r in runs]
        w = statistics.median(x[0] for x in rows if x)
        c = statistics.median(x[1] for x in rows if x)
        print(f"    {w:7.3f}   {c:7.3f}  {stage}")
    return statistics.median(wall)


def sweep_setup(
    cache_dir: Path, work: Path, tag: str, workers: int, prepare: bool = False
) -> list[dict]:
    """A sweep on the local pool; per run: its worker, and its set-up stages.  With
    ``prepare``, the parent computes the runs' set-up first (``ffc.prepare``)."""
    os.environ.pop("MGCOSIM_CACHE", None)
    os.environ["MGCOSIM_CACHE_DIR"] = str(cache_dir)
    log = work / f"{tag}.timeline"
    os.environ["MGCOSIM_TIMELINE"] = str(log)
    if str(HERE) not in sys.path:
        sys.path.insert(0, str(HERE))
    from orchestrator.microgrid import scenario
    from orchestrator.studies.sweep import SweepSpec, run_sweep

    base = scenario.load(ROOT / "scenarios" / "single_event.toml")
    base = base.with_changes(case=1, stop_time=5.2, operations=base.operations[:1], decimation=50)
    spec = SweepSpec(base, grid={"e": [-0.4, 0.0, 0.4], "dT_d": [0.0, 0.1]})
    if prepare:
        t0, c0 = time.perf_counter(), time.process_time()
        from orchestrator.analysis import ffc

        n = ffc.prepare(r.scenario for r in spec.expand())
        print(
            f"\nffc.prepare in the sweep's parent ({n['scenarios']} runs, "
            f"{len({r.scenario.ffc.error for r in spec.expand()})} FFC designs per operation, "
            f"imports included): {time.perf_counter() - t0:.3f} s wall, "
            f"{time.process_time() - c0:.3f} s CPU"
        )
    try:
        df = run_sweep(
            spec,
            work / f"{tag}.sweep",
            workers=workers,
            progress=False,
            runner="bench_setup_runner:timed_simulate",
        )
    finally:
        del os.environ["MGCOSIM_TIMELINE"]
    bad = df[df["status"] != "ok"]
    if len(bad):
        raise RuntimeError(f"sweep runs failed: {bad[['name', 'error']].to_dict('records')}")
    by_pid: dict[int, list[tuple[float, float, str]]] = {}
    for t, pid, cpu, e in _read(log):
        by_pid.setdefault(pid, []).append((t, cpu, e))
    runs = []
    for pid, evs in by_pid.items():
        marks = {e: (t, c) for t, c, e in evs}
        if "runner import start" in marks and "runner imported" in marks:
            (t0, c0), (t1, c1) = marks["runner import start"], marks["runner imported"]
            print(
                f"    worker {pid}: start-up import of the runner module (before its first "
                f"run): {t1 - t0:.3f} s wall, {c1 - c0:.3f} s CPU"
            )
        current: dict | None = None
        for t, c, e in evs:
            if e == "run start":
                first = all(r["pid"] != pid for r in runs)
                current = {"pid": pid, "first_on_worker": first, "start": (t, c), "marks": {}}
            elif current is not None:
                current["marks"][e] = (t, c)
                if e == "first step":
                    runs.append(current)
                    current = None
    return runs


#: short column heads of the sweep table, in the order of the stages of a run
_COLUMNS = {
    "modules imported": "imports",
    "operating point": "op. point",
    "ffc designed": "FFC design",
    "system built": "assembly",
    "master start": "to master",
    "first step": "master init",
}


def print_sweep(label: str, runs: list[dict]) -> float:
    print(f"\n{label}: {len(runs)} runs, set-up of each in its worker (s, from the call of the")
    print("run to its first step; each column the wall time of the stage that ends with that")
    print("mark; the total in wall and in CPU time):")
    heads = "".join(f"{h:>12}" for h in _COLUMNS.values())
    print("    worker  first" + heads + "  total wall   total CPU")
    worst = 0.0
    totals = []
    for r in sorted(runs, key=lambda r: r["start"][0]):
        durations = {s: w for s, w, _ in _stages(r["marks"], r["start"])}
        cells = [durations.get(STAGES[k]) for k in _COLUMNS]
        wall = r["marks"]["first step"][0] - r["start"][0]
        cpu = r["marks"]["first step"][1] - r["start"][1]
        totals.append((r["first_on_worker"], wall, cpu))
        worst = max(worst, wall)
        print(
            f"    {r['pid']:>6}  {'yes' if r['first_on_worker'] else 'no':>5}"
            + "".join(f"{c:12.3f}" if c is not None else f"{'-':>12}" for c in cells)
            + f"{wall:12.3f}{cpu:12.3f}"
        )
    for first, what in ((True, "first run on a worker"), (False, "the other runs")):
        sel = [(w, c) for f, w, c in totals if f == first]
        if sel:
            print(
                f"    largest, {what}: {max(w for w, _ in sel):.3f} s wall, "
                f"{max(c for _, c in sel):.3f} s CPU"
            )
    return worst


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=3, help="cold runs of each kind")
    ap.add_argument("--sweep-workers", type=int, default=2, help="workers of the sweep")
    ap.add_argument("--no-sweep", action="store_true", help="only the cold runs")
    ap.add_argument("--no-cold", action="store_true", help="only the sweeps")
    args = ap.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix="bench_setup_"))
    print(f"CPUs: {os.cpu_count()}; load average {os.getloadavg()[0]:.2f}; work folder {work}")
    # the processes keep their compiled bytecode (in the work folder, not the source tree),
    # as an installed package has it; one process compiles it before the measurements
    os.environ.pop("PYTHONDONTWRITEBYTECODE", None)
    os.environ["PYTHONPYCACHEPREFIX"] = str(work / "pycache")
    subprocess.run(
        [
            sys.executable,
            "-c",
            "import orchestrator.cli, orchestrator.studies.runner, "
            "orchestrator.studies.sweep, orchestrator.analysis.ffc",
        ],
        env=_env(),
        check=True,
    )
    fl = [floor() for _ in range(args.repeat)]
    walls, cpus = sorted(w for w, _ in fl), sorted(c for _, c in fl)
    print(
        f"floor (python + numpy + pandas + fmpy, import of the master): "
        f"{walls[len(fl) // 2]:.3f} s wall, {cpus[len(fl) // 2]:.3f} s CPU (medians of {len(fl)})"
    )
    empty, warm, off = [], [], []
    for k in range(0 if args.no_cold else args.repeat):
        cache = work / f"cache{k}"
        empty.append(cold_run(cache, work, f"empty{k}"))
        warm.append(cold_run(cache, work, f"warm{k}"))
        off.append(cold_run(None, work, f"off{k}"))
    if not args.no_cold:
        print_cold("cold `mgcosim run single_event --case 1`, disk cache off (reference)", off)
        print_cold("cold `mgcosim run single_event --case 1`, empty cache", empty)
        print_cold("cold `mgcosim run single_event --case 1`, warm cache", warm)
    if not args.no_sweep:
        cache = work / "sweep_cache"
        print_sweep(
            f"sweep on {args.sweep_workers} local workers, empty cache",
            sweep_setup(cache, work, "sweep_empty", args.sweep_workers),
        )
        print_sweep(
            f"sweep on {args.sweep_workers} local workers, warm cache",
            sweep_setup(cache, work, "sweep_warm", args.sweep_workers),
        )
        print_sweep(
            f"sweep on {args.sweep_workers} local workers, empty cache, set-up prepared by the "
            "parent",
            sweep_setup(
                work / "sweep_cache_prepared", work, "sweep_prep", args.sweep_workers, True
            ),
        )
    print(f"\nload average after: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        sys.exit(_child(sys.argv[2:]))
    sys.exit(main())
