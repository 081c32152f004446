"""The master's engines against libcosim on the same FMUs and step, in one run.

The 110 s restoration scenario (case 2, no delays, the scenario's step), without the
RegD/PV signals (an SSP cannot carry them; libcosim gets the switch operations as overrides).
Prints the wall times of:

- the compiled engine (the default: feedthrough ordering with the scenario's input
  extrapolation), and the
  same in Jacobi ordering without extrapolation (the algorithm libcosim runs);
- the Python engine (the reference loop);
- libcosim with ``numWorkerThreads="0"`` (inline) and with its default thread pool;

and libcosim inline at the step it needs for the 1 mHz criterion (``jacobi.jacobi_step``:
its Jacobi algorithm holds the inputs over the step; README.md has the table) on the first
``--window`` seconds, against the compiled engine per simulated second at its default step;
then the "FMU floor" (the time spent inside the unit FMUs' calls, measured by the core in a
profiled run of the compiled engine), the core's own overhead per FMU per communication step
(compiled wall minus floor), the real-time factors, and the issue's targets (compiled <= 0.6 x
libcosim inline; overhead <= 0.3 us per FMU per step).  When a target is missed it prints
where the time goes (per kind of FMI call and per unit).

The compiled engine is timed three times (the machine is shared: the spread is printed);
its figures use the fastest.

Last: the restoration scenario as shipped (RegD and PV, its default step and coupling),
case 1 with the FFC link's delay dT_d = 0.2 s, on one core (the process pinned to one CPU),
the compiled engine's real-time factor (target >= 200 x on an idle machine) with the set-up
apart; ``--one-core`` runs only this part.  Before it, the units' FMI 2.0 and FMI 3.0 builds
side by side (wall, floor, the core's overhead per FMU per step).

Run: ``python benchmarks/bench_master.py [--stop 110] [--window 0.5] [--one-core]``.
"""

from __future__ import annotations

import argparse
import re
import sys
import tempfile
import time
from pathlib import Path

from orchestrator.analysis import ffc
from orchestrator.cosim import core, interop
from orchestrator.microgrid import builder as microgrid
from orchestrator.microgrid import scenario
from orchestrator.studies import export
from orchestrator.studies.jacobi import jacobi_step


def timed(system, scn, engine: str, profile: bool = False):
    m = microgrid.make_master(system, scn.with_changes(engine=engine))
    m.profile = profile
    t0 = time.perf_counter()
    r = m.run(scn.stop_time, system.events)
    wall = time.perf_counter() - t0
    assert r.ok, r.error
    return wall, r


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--stop", type=float, default=110.0)
    ap.add_argument("--one-core", action="store_true", help="only the one-core study")
    ap.add_argument(
        "--window",
        type=float,
        default=0.5,
        help="simulated seconds of libcosim at its own 1 mHz step (default 0.5)",
    )
    args = ap.parse_args()
    if args.one_core:
        study_on_one_core(args.stop)
        return 0
    base = scenario.shipped("restoration")
    scn = base.with_changes(
        case=2,
        disturbance__regd_scale=0.0,
        disturbance__pv_scale=0.0,
        stop_time=args.stop,
        operations=tuple(o for o in base.operations if o.time < args.stop),
        decimation=1,
        record=("sup.f_coi",),
    )
    system = microgrid.build(scn, ffc.sets_for(scn))
    n_fmu = len(system.components)
    steps = int(round(scn.stop_time / scn.step))
    print(
        f"restoration scenario, case 2, {args.stop:g} s, h = {scn.step * 1e3:g} ms "
        f"({steps} steps), {len(scn.operations)} switch operations, no RegD/PV, {n_fmu} FMUs"
    )
    jacobi = scn.with_changes(ordering="jacobi", extrapolation="none")
    walls: dict[str, float] = {}
    compiled = [timed(system, scn, "compiled")[0] for _ in range(3)]
    walls["compiled engine (feedthrough + extrapolation)"] = min(compiled)
    walls["compiled engine, jacobi, no extrapolation"] = timed(system, jacobi, "compiled")[0]
    walls["python engine (feedthrough + extrapolation)"] = timed(system, scn, "python")[0]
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
            # sampled at the end only: libcosim steps in C++ between the events
            interop.run_libcosim(
                out, scn.stop_time, scn.step, system.events, sample_every=scn.stop_time
            )
            walls[label] = time.perf_counter() - t0
        h_1mhz = jacobi_step()
        window = h_1mhz * round(args.window / h_1mhz)
        fine = Path(tmp) / "ssp-1mHz"
        export.export_ssp(scn.with_changes(ordering="jacobi", step=h_1mhz), fine, system=system)
        t0 = time.perf_counter()
        interop.run_libcosim(
            fine, window, h_1mhz, [e for e in system.events if e.time < window],
            sample_every=window,
        )  # fmt: skip
        own_wall = time.perf_counter() - t0
    # the floor: three profiled runs, the one that ran fastest
    profiled = min(
        (timed(system, scn, "compiled", profile=True) for _ in range(3)), key=lambda x: x[0]
    )
    prof_wall, prof = profiled
    p = prof.profile
    floor = p["floor_s"]
    setup_calls = sum(d["set-up"][0] for d in p["units"].values())
    floor_loop = floor - setup_calls
    base_wall = walls["libcosim, numWorkerThreads=0"]
    print(f"  compiled engine, 3 runs: {', '.join(f'{w:.2f} s' for w in compiled)}")
    print(f"  {'run':<46} {'wall':>8} {'steps/s':>9} {'x libcosim inline':>18} {'x real time':>12}")
    for label, w in walls.items():
        print(
            f"  {label:<46} {w:7.2f}s {steps / w:9.0f} {w / base_wall:18.2f} "
            f"{scn.stop_time / w:12.1f}"
        )
    wall = walls["compiled engine (feedthrough + extrapolation)"]
    per_s, own_per_s = wall / scn.stop_time, own_wall / window
    print(
        f"  libcosim inline at its own 1 mHz step h = {h_1mhz * 1e6:g} us (README.md), "
        f"{window:g} s: {own_wall:.2f} s = {own_per_s:.2f} s per simulated second; the "
        f"compiled engine at h = {scn.step * 1e3:g} ms: {per_s * 1e3:.2f} ms per simulated "
        f"second: {per_s / own_per_s:.2e} x libcosim at the same accuracy"
    )
    print(
        f"  profiled compiled run: {prof_wall:.2f} s, of it set-up {p['setup_wall_s']:.2f} s "
        f"(description, loading, initialization) and steps {p['loop_wall_s']:.2f} s"
    )
    print(
        f"  FMU floor ({p['calls']} FMU calls): {floor:.2f} s = {floor / steps * 1e6:.2f} us per "
        f"step (timed {p['raw_s']:.2f} s less the clock's {p['timer_s'] * 1e9:.0f} ns per call)"
    )
    overhead = (p["loop_wall_s"] - floor_loop) / (steps * n_fmu) * 1e6
    print(
        f"  core overhead in the steps: {p['loop_wall_s']:.2f} s - floor {floor_loop:.2f} s = "
        f"{overhead:.3f} us per FMU per step (the clock reads of the profile included)"
    )
    ratio = wall / base_wall
    ok_ratio, ok_overhead = ratio <= 0.6, overhead <= 0.3
    print(
        f"  targets: compiled <= 0.6 x libcosim inline: {ratio:.2f} "
        f"({'met' if ok_ratio else 'NOT met'}); overhead <= 0.3 us per FMU per step: "
        f"{overhead:.3f} ({'met' if ok_overhead else 'NOT met'})"
    )
    # where the time goes (the issue asks for it when a target is missed; always useful)
    print("  where the time goes (profiled run, us per step):")
    kinds = {k: 0.0 for k in core.PROFILE_KINDS}
    for d in p["units"].values():
        for k, (sec, _) in d.items():
            kinds[k] += sec
    print("    by call: " + ", ".join(f"{k} {v / steps * 1e6:.2f}" for k, v in kinds.items()))
    per_unit = {u: sum(s for s, _ in d.values()) for u, d in p["units"].items()}
    print(
        "    by unit: "
        + ", ".join(f"{u} {s / steps * 1e6:.2f}" for u, s in sorted(per_unit.items()))
    )
    print(f"    outside the FMUs: {(p['loop_wall_s'] - floor_loop) / steps * 1e6:.2f}")
    fmi_versions(scn, steps, n_fmu)
    study_on_one_core(args.stop)
    return 0


def fmi_versions(scn, steps: int, n_fmu: int) -> None:
    """The compiled engine on the FMI 2.0 and on the FMI 3.0 builds of the units, the same
    scenario, profiled: wall, FMU floor and the core's overhead per FMU per step of each
    (FMI 3.0 carries the extrapolation through Intermediate Update callbacks)."""
    print("  FMI version of the units (compiled engine, profiled, fastest of 3):")
    print(f"    {'units':<8} {'wall':>8} {'floor us/step':>14} {'overhead us/FMU/step':>21}")
    for v in (2, 3):
        s = scn.with_changes(fmi_version=v)
        system = microgrid.build(s, ffc.sets_for(s))
        wall, r = min(
            (timed(system, s, "compiled", profile=True) for _ in range(3)), key=lambda x: x[0]
        )
        p = r.profile
        floor_loop = p["floor_s"] - sum(d["set-up"][0] for d in p["units"].values())
        overhead = (p["loop_wall_s"] - floor_loop) / (steps * n_fmu) * 1e6
        print(f"    FMI {v}.0  {wall:7.2f}s {floor_loop / steps * 1e6:14.2f} {overhead:21.3f}")


def study_on_one_core(stop: float) -> None:
    """The restoration scenario as shipped (RegD load variation and PV), case 1
    with the FFC link's delay dT_d = 0.2 s, the compiled engine, pinned to one core; the
    set-up (system build with the FFC designs, from the cache if it holds them) apart."""
    import os

    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    base = scenario.shipped("restoration")
    scn = base.with_changes(
        case=1,
        communication__delay=0.2,
        stop_time=stop,
        operations=tuple(o for o in base.operations if o.time < stop),
    )
    t0 = time.perf_counter()
    system = microgrid.build(scn, ffc.sets_for(scn))
    setup = time.perf_counter() - t0
    walls = [timed(system, scn, "compiled")[0] for _ in range(3)]
    w = min(walls)
    print(
        f"restoration as shipped (RegD, PV), case 1, dT_d = 0.2 s, {stop:g} s, one core "
        f"(cpu {sorted(os.sched_getaffinity(0))}), h = {scn.step * 1e3:g} ms, extrapolation "
        f"{scn.extrapolation}: set-up {setup:.2f} s; runs "
        f"{', '.join(f'{x:.2f} s' for x in walls)}; fastest {w:.2f} s = {stop / w:.1f} x real "
        f"time (target >= 200 x on an idle machine: {'met' if stop / w >= 200 else 'NOT met'})"
    )


if __name__ == "__main__":
    sys.exit(main())
