"""Long runs: wall time, co-simulation time, write time, peak memory and file sizes.

Usage::

    python benchmarks/bench_long.py [--stops 100 1000 10000] [--case 1] [--out DIR] [--keep]

Each stop time T is one ``mgcosim run scenarios/single_event.toml --case 1 --stop T`` in a
process of its own, under ``/usr/bin/time -v`` (its ``Maximum resident set size`` is the
process's peak RSS), with ``MGCOSIM_TIMELINE`` set (the ``master start`` mark ends the
set-up), after one untimed run of 20 s that fills the set-up's cache.  Printed per run, one
line each:

``setup``
    from the command's start to the master's start (imports, operating point, FFC design).
``cosim``
    the co-simulation: ``wall_time_s`` of ``metrics.json`` less ``write_time_s`` (the time
    the run spent handing its rows to the result writer).
``write``
    ``write_time_s`` (the streamed results, inside the run) plus the CSV when ``--csv``.
``metrics``, ``figure``
    the metrics from the results file, a chunk at a time, and ``run.png`` (its min/max
    envelope read a chunk at a time, then matplotlib, whose import and drawing take seconds
    whatever the stop time).
``wall``
    the process, from its start to its exit; ``target`` is ``1.2 x cosim + setup``.
``rss``
    the process's peak resident memory [MB].
``files``
    the sizes of the results files written [MB].

The last line compares the peak RSS of the longest run with that of the shortest (the
target: within 50 MB).  Timings are those of the machine it runs on (a loaded machine
stretches them).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "single_event.toml"
#: the RSS of the longest run may exceed that of the shortest by this much [MB]
RSS_SLACK_MB = 50.0


def _mgcosim() -> list[str]:
    exe = shutil.which("mgcosim")
    return [exe] if exe else [sys.executable, "-m", "orchestrator"]


def run_one(stop: float, case: int, out: Path, extra: list[str]) -> dict:
    """One ``mgcosim run`` in its own process; its figures."""
    out.mkdir(parents=True, exist_ok=True)
    tl = out / "timeline.log"
    env = dict(os.environ, MGCOSIM_TIMELINE=str(tl))
    cmd = ["/usr/bin/time", "-v", *_mgcosim(), "run", str(SCENARIO), "--case", str(case)]
    cmd += ["--stop", f"{stop:g}", "--out", str(out / "run"), "--no-progress", *extra]
    t0 = time.time()
    p = subprocess.run(cmd, env=env, capture_output=True, text=True)
    t1 = time.time()
    rss = re.search(r"Maximum resident set size \(kbytes\): (\d+)", p.stderr)
    if p.returncode != 0 or rss is None:
        raise RuntimeError(f"{' '.join(cmd)} failed ({p.returncode}):\n{p.stderr[-3000:]}")
    marks = {}
    for line in tl.read_text().splitlines():
        t, _pid, _cpu, event = line.split(" ", 3)
        marks.setdefault(event, float(t))
    m = json.loads((out / "run" / "metrics.json").read_text())
    write_in_run = float(m.get("write_time_s") or 0.0)
    cosim = float(m["wall_time_s"]) - write_in_run
    setup = marks["master start"] - t0
    csv = marks["csv written"] - marks["run end"] if "csv written" in marks else 0.0
    figure = marks["figure drawn"] - marks["metrics computed"]
    metrics = marks["metrics computed"] - marks.get("csv written", marks["run end"])
    files = {
        f.name: f.stat().st_size / 2**20
        for f in sorted((out / "run").iterdir())
        if f.name.startswith("results")
    }
    return {
        "stop": stop,
        "setup": setup,
        "cosim": cosim,
        "write": write_in_run + csv,
        "metrics": metrics,
        "figure": figure,
        "wall": t1 - t0,
        "rss": int(rss.group(1)) / 1024,
        "files": files,
        "ok": m["ok"],
        "steps": m["steps"],
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--stops", type=float, nargs="+", default=[100.0, 1000.0, 10000.0])
    ap.add_argument("--case", type=int, default=1)
    ap.add_argument("--out", default=None, help="output folder (default: a new temp folder)")
    ap.add_argument("--keep", action="store_true", help="keep the results files")
    ap.add_argument("--csv", action="store_true", help="also write results.csv (--csv)")
    args = ap.parse_args(argv)
    out = Path(args.out or tempfile.mkdtemp(prefix="bench_long_"))
    print(
        f"{SCENARIO.name}, case {args.case}, stop times {[f'{s:g}' for s in args.stops]} s; "
        f"CPUs {os.cpu_count()}, load avg {os.getloadavg()[0]:.2f}; output in {out}",
        flush=True,
    )
    # the set-up's cache (operating point, FFC designs) filled first, so that every run
    # measured finds it warm: a cold cache costs the first run's set-up time and memory.
    # 20 s: past both operations (a shorter run leaves them and their FFC designs out)
    run_one(20.0, args.case, out / "warm-up", [])
    shutil.rmtree(out / "warm-up", ignore_errors=True)
    rows = []
    for stop in args.stops:
        d = out / f"stop_{stop:g}"
        r = run_one(stop, args.case, d, ["--csv"] if args.csv else [])
        rows.append(r)
        files = ", ".join(f"{k} {v:.1f} MB" for k, v in r["files"].items())
        target = 1.2 * r["cosim"] + r["setup"]
        print(
            f"stop {stop:>7g} s: setup {r['setup']:6.1f} s, cosim {r['cosim']:7.1f} s, "
            f"write {r['write']:6.1f} s, metrics {r['metrics']:5.1f} s, "
            f"figure {r['figure']:5.1f} s, wall {r['wall']:7.1f} s (target <= {target:.1f} s: "
            f"{'met' if r['wall'] <= target else 'NOT met'}), rss {r['rss']:7.1f} MB, "
            f"steps {r['steps']}, ok {r['ok']}; {files}",
            flush=True,
        )
        if not args.keep:
            shutil.rmtree(d / "run", ignore_errors=True)
    if len(rows) > 1:
        first, last = rows[0], rows[-1]
        grow = last["rss"] - first["rss"]
        print(
            f"peak RSS at {last['stop']:g} s - at {first['stop']:g} s: {grow:+.1f} MB "
            f"(target <= {RSS_SLACK_MB:g} MB: {'met' if grow <= RSS_SLACK_MB else 'NOT met'})"
        )
    print(f"load avg at the end {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
