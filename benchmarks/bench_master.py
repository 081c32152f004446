"""Our master against libcosim on the same FMUs and step, in one run.

The 110 s restoration scenario (case 2, no delays, the default step), without the RegD/PV
signals (an SSP cannot carry them; libcosim gets the switch operations as overrides). Prints
the wall times of: our master (feedthrough with phasor extrapolation, the default), our
master in Jacobi ordering without extrapolation (the algorithm libcosim runs), and libcosim
with ``numWorkerThreads="0"`` (inline) and with its default thread pool, and the ratios.

Run: ``python benchmarks/bench_master.py [--stop 110]``.
"""

from __future__ import annotations

import argparse
import re
import sys
import tempfile
import time
from pathlib import Path

from orchestrator.analysis import ffc
from orchestrator.cosim import interop
from orchestrator.microgrid import builder as microgrid
from orchestrator.microgrid import scenario
from orchestrator.studies import export


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--stop", type=float, default=110.0)
    args = ap.parse_args()
    scn = scenario.shipped("restoration").with_changes(
        case=2,
        disturbance__regd_scale=0.0,
        disturbance__pv_scale=0.0,
        stop_time=args.stop,
        operations=tuple(
            o for o in scenario.shipped("restoration").operations if o.time < args.stop
        ),
        decimation=1,
        record=("sup.f_coi",),
    )
    print(
        f"restoration scenario, case 2, {args.stop:g} s, h = {scn.step * 1e3:g} ms, "
        f"{len(scn.operations)} switch operations, no RegD/PV"
    )
    system = microgrid.build(scn, ffc.sets_for(scn))
    walls = {}
    for label, s in (
        ("ours, feedthrough + extrapolation", scn),
        (
            "ours, jacobi, no extrapolation",
            scn.with_changes(ordering="jacobi", extrapolation="none"),
        ),
    ):
        m = microgrid.make_master(system, s)
        t0 = time.perf_counter()
        r = m.run(s.stop_time, system.events)
        walls[label] = time.perf_counter() - t0
        assert r.ok, r.error
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "ssp"
        export.export_ssp(scn.with_changes(ordering="jacobi"), out, system=system)
        ssd = out / "SystemStructure.ssd"
        inline = ssd.read_text()
        for label, threads in (
            ("libcosim, numWorkerThreads=0", True),
            ("libcosim, default threads", False),
        ):
            text = inline if threads else re.sub(r'\s*numWorkerThreads="0"', "", inline)
            ssd.write_text(text)
            t0 = time.perf_counter()
            interop.run_libcosim(out, scn.stop_time, scn.step, system.events)
            walls[label] = time.perf_counter() - t0
    base = walls["libcosim, numWorkerThreads=0"]
    steps = int(round(scn.stop_time / scn.step))
    for label, w in walls.items():
        print(
            f"  {label:<36} {w:7.2f} s  {steps / w:9.0f} steps/s  {w / base:5.2f} x libcosim inline"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
