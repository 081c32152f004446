"""Cost of one doStep at h = 1 ms for each FMU kind (median of many, raw ctypes calls).

Run: ``python benchmarks/bench_fmus.py [--steps N]`` (MGCOSIM_FMU_DIR to use another build).
Each kind starts from its default operating point; the DGs get a small dFR step first so
their states move (a doStep of a unit at rest is not representative).
"""

from __future__ import annotations

import argparse
import ctypes
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from fmi_driver import Driver  # noqa: E402

from orchestrator.cosim import fmus  # noqa: E402
from orchestrator.microgrid import checks

H = 1e-3


def bench(kind: str, steps: int) -> tuple[float, float]:
    d = Driver(fmus.fmu_path(kind))
    start = {}
    if kind == "SynchronousGenerator":
        start = checks.sg_operating_point()
    elif kind == "InverterGenerator":
        start = checks.ig_operating_point()
    assert d.init(start) == 0, d.last_error()
    if "dFR" in d.vr:
        d.set("dFR", 0.001)
    do_step = d.raw["fmi2DoStep"]
    c = d.c
    times = []
    t = 0.0
    for _ in range(steps):
        t0 = time.perf_counter_ns()
        st = do_step(c, ctypes.c_double(t), ctypes.c_double(H), 1)
        times.append(time.perf_counter_ns() - t0)
        assert st == 0, d.last_error()
        t += H
    d.free()
    return statistics.median(times) / 1e3, statistics.quantiles(times, n=10)[-1] / 1e3


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=20000)
    args = ap.parse_args()
    print(f"doStep at h = {H * 1e3:g} ms, {args.steps} steps each (median and 90th percentile)")
    for kind in fmus.available():
        sub = fmus.start_values(kind).get("h_int", H)
        med, p90 = bench(kind, args.steps)
        print(f"  {kind:<22} median {med:8.2f} us   p90 {p90:8.2f} us   (h_int = {sub:g} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
