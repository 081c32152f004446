"""Cost of the Network FMU: one network solve and one doStep at h = 1 ms (raw fmpy calls).

Usage::

    MGCOSIM_FMU_DIR=<dir with Network.fmu> python benchmarks/bench_network.py [--n 2000]

"Solve" = change the DG Norton currents (as a master does every step; a small change, so the
solver reuses its factorization) and read every output; "solve, new topology" = toggle a
switch and read the outputs (Y rebuilt and refactorized); "doStep" = one fmi2DoStep of
1 ms with the inputs changed before it, followed by reading the outputs (the full per-step
cost for a master); "doStep, inputs unchanged" = the step alone.  Each figure is the
median of n repetitions of the raw ctypes calls with preallocated buffers.
"""

from __future__ import annotations

import argparse
import ctypes
import statistics
import time

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from orchestrator.cosim import fmus


def _median_us(fn, n: int) -> float:
    times = []
    for k in range(n):
        t0 = time.perf_counter_ns()
        fn(k)
        times.append(time.perf_counter_ns() - t0)
    return statistics.median(times) / 1e3


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=2000, help="repetitions per figure")
    args = ap.parse_args(argv)

    path = fmus.fmu_path("Network")
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzip = extract(str(path))
    fmu = FMU2Slave(
        guid=md.guid, unzipDirectory=unzip, modelIdentifier="Network", instanceName="bench"
    )
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    f = fmu._functions  # the raw ctypes functions
    c = fmu.component

    n_dg = sum(1 for v in md.modelVariables if v.name.startswith("I_re["))
    in_names = [f"I_re[{k + 1}]" for k in range(n_dg)] + [f"I_im[{k + 1}]" for k in range(n_dg)]
    out_names = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    in_vr = (ctypes.c_uint * len(in_names))(*[vr[x] for x in in_names])
    out_vr = (ctypes.c_uint * len(out_names))(*[vr[x] for x in out_names])
    out = (ctypes.c_double * len(out_names))()
    start = [float(md.modelVariables[vr[x]].start) for x in in_names]
    vals = [
        (ctypes.c_double * len(in_names))(*[s * (1 + 1e-4 * ((k % 7) - 3)) for s in start])
        for k in range(7)
    ]
    sw_vr = (ctypes.c_uint * 1)(vr["sw[8]"])  # TSW1
    sw_val = [(ctypes.c_int * 1)(0), (ctypes.c_int * 1)(1)]
    it_vr = (ctypes.c_uint * 1)(vr["n_iter"])
    it = (ctypes.c_int * 1)()
    n_in, n_out = len(in_names), len(out_names)
    set_real, get_real, do_step = f["fmi2SetReal"], f["fmi2GetReal"], f["fmi2DoStep"]
    set_bool, get_int = f["fmi2SetBoolean"], f["fmi2GetInteger"]
    iters = []

    def solve(k):
        set_real(c, in_vr, n_in, vals[k % 7])
        get_real(c, out_vr, n_out, out)

    def solve_topology(k):
        set_bool(c, sw_vr, 1, sw_val[k % 2])
        get_real(c, out_vr, n_out, out)

    h = 1e-3
    t = [0.0]

    def step_changed(k):
        set_real(c, in_vr, n_in, vals[k % 7])
        do_step(c, t[0], h, 1)
        t[0] += h
        get_real(c, out_vr, n_out, out)

    def step_only(k):
        do_step(c, t[0], h, 1)
        t[0] += h

    for _ in range(50):  # warm up
        solve(_)
    res = {}
    res["solve (DG currents changed, read all outputs)"] = _median_us(solve, args.n)
    for k in range(20):
        solve(k)
        get_int(c, it_vr, 1, it)
        iters.append(it[0])
    res["solve, new topology (a switch toggled)"] = _median_us(solve_topology, args.n // 4)
    set_bool(c, sw_vr, 1, sw_val[0])
    res["doStep h = 1 ms with changed inputs + read outputs"] = _median_us(step_changed, args.n)
    res["doStep h = 1 ms, inputs unchanged"] = _median_us(step_only, args.n)
    n_out_real = n_out
    print(f"Network FMU {path}")
    print(
        f"{md.numberOfEventIndicators} event indicators, {n_out_real} real outputs, "
        f"median of {args.n} calls (raw ctypes, preallocated buffers)"
    )
    for k, v in res.items():
        print(f"  {k:52s} {v:8.1f} us")
    print(f"  linear solves per solve (DG currents changed): median {statistics.median(iters)}")
    fmu.terminate()
    fmu.freeInstance()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
