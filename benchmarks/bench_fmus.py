"""Cost of one doStep at the default communication step for each FMU kind (raw ctypes calls).

Run: ``python benchmarks/bench_fmus.py [--steps N] [--step H] [--baseline DIR]``
(``MGCOSIM_FMU_DIR`` for the FMUs measured; ``--baseline`` a folder with other builds of the
same kinds, measured in the same run, alternating, so that both see the same machine load).

Each kind runs in a state where its equations work as in a study, not at rest:

* SynchronousGenerator, InverterGenerator: from their default operating point with a dFR
  step of 0.001 pu first, so their states move;
* Network: the DG Norton currents change before every step (the start currents turning at
  0.3 Hz off f0 with a 1 % ripple, as during a frequency transient), so every doStep solves
  the network (its solve happens in the step's output update);
* Supervisor: the case-1 FFC sets of the single-event study's two operations delivered to
  its two slots with their NR signals at 1 (every FFC filter active), and the SG speeds
  changing before every step (the SFC and COI states move).

Only the ``fmi2DoStep`` call is timed (median and 90th percentile); setting the inputs
before it is not.  Every fmi2 status is checked.  "call overhead" is the median of an empty
fmi2 call from Python (``fmi2SetReal`` of no variables): the part of each figure that is the
ctypes call, not the FMU (a compiled master does not pay it); the last column subtracts it.
"""

from __future__ import annotations

import argparse
import ctypes
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from fmi_driver import OK, Driver  # noqa: E402

from orchestrator.analysis import ffc  # noqa: E402
from orchestrator.cosim import fmus  # noqa: E402
from orchestrator.microgrid import builder, checks, scenario  # noqa: E402
from orchestrator.microgrid.scenario import DEFAULT_STEP  # noqa: E402

KINDS = ("SynchronousGenerator", "InverterGenerator", "Network", "Supervisor")


def _check(d: Driver, status: int, call: str) -> None:
    if status != OK:
        raise RuntimeError(f"{call} returned status {status}: {d.last_error()}")


def _supervisor_deliveries() -> tuple[dict, list]:
    """Start values and FFC delivery events of the Supervisor in the case-1 single-event run."""
    scn = scenario.load(ROOT / "scenarios" / "single_event.toml").with_changes(case=1)
    system = builder.build(scn, ffc.sets_for(scn))
    start = next(c.start for c in system.components if c.name == "sup")
    return dict(start), [e for e in system.events if e.component == "sup"]


class Bench:
    """One instance of a kind, prepared as the module docstring says, stepped on demand."""

    def __init__(self, kind: str, path: Path, h: float, sup_setup):
        self.kind, self.h, self.t, self.k = kind, h, 0.0, 0
        self.d = d = Driver(path)
        if not d.ok:
            raise RuntimeError(f"{path}: fmi2Instantiate failed: {d.messages}")
        start = {}
        if kind == "SynchronousGenerator":
            start = checks.sg_operating_point()
        elif kind == "InverterGenerator":
            start = checks.ig_operating_point()
        elif kind == "Supervisor":
            start = dict(sup_setup[0])
        _check(d, d.init(start), f"{kind}: initialization")
        self.step_fn = d.raw["fmi2DoStep"]
        self.set_real = d.raw["fmi2SetReal"]
        self.before = None
        if "dFR" in d.vr:
            _check(d, d.set("dFR", 0.001), "fmi2SetReal(dFR)")
        if kind == "Network":
            n = sum(1 for v in d.md.modelVariables if v.name.startswith("I_re["))
            names = [f"I_{p}[{k + 1}]" for p in ("re", "im") for k in range(n)]
            i0 = np.array([float(d.var[f"I_re[{k + 1}]"].start) for k in range(n)]) + 1j * np.array(
                [float(d.var[f"I_im[{k + 1}]"].start) for k in range(n)]
            )
            self.vr = (ctypes.c_uint * len(names))(*[d.vr[x] for x in names])
            self.n_in = len(names)

            def network_inputs(t):
                i = i0 * np.exp(2j * np.pi * 0.3 * t) * (1 + 0.01 * np.sin(2 * np.pi * 2.0 * t))
                return (ctypes.c_double * self.n_in)(*np.concatenate([i.real, i.imag]))

            self.before = network_inputs
        if kind == "Supervisor":
            for e in sup_setup[1]:
                values = e.variable if isinstance(e.variable, dict) else {e.variable: e.value}
                for name, value in values.items():
                    _check(d, d.set(name, value), f"Supervisor: set {name}")
            names = [v.name for v in d.md.modelVariables if v.name.startswith("omega[")]
            self.vr = (ctypes.c_uint * len(names))(*[d.vr[x] for x in names])
            self.n_in = len(names)
            phases = np.linspace(0.0, 1.5, len(names))

            def speeds(t):
                w = 1.0 - 0.004 * np.sin(2 * np.pi * 0.8 * t + phases) * np.exp(-t / 5.0)
                return (ctypes.c_double * self.n_in)(*w)

            self.before = speeds

    def run(self, n: int) -> list[int]:
        """Take n steps; the time of each fmi2DoStep in ns."""
        times = []
        d, c, h = self.d, self.d.c, self.h
        for _ in range(n):
            if self.before is not None:
                _check(d, self.set_real(c, self.vr, self.n_in, self.before(self.t)), "fmi2SetReal")
            t0 = time.perf_counter_ns()
            st = self.step_fn(c, ctypes.c_double(self.t), ctypes.c_double(h), 1)
            times.append(time.perf_counter_ns() - t0)
            _check(d, st, f"{self.kind}: fmi2DoStep at t = {self.t:.6f}")
            self.k += 1
            self.t = self.k * h
        return times

    def empty_calls(self, n: int) -> list[int]:
        """Time n empty fmi2SetReal calls (the ctypes call overhead), in ns."""
        times = []
        d, c = self.d, self.d.c
        vr, buf = (ctypes.c_uint * 1)(), (ctypes.c_double * 1)()
        for _ in range(n):
            t0 = time.perf_counter_ns()
            st = self.set_real(c, vr, 0, buf)
            times.append(time.perf_counter_ns() - t0)
            _check(d, st, "fmi2SetReal of no variables")
        return times

    def free(self):
        self.d.free()


def main(argv: list[str] | None = None) -> int:
    """Measure and print the doStep cost per kind.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        0 on success.
    """
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=20000, help="steps per kind and build")
    ap.add_argument("--step", type=float, default=DEFAULT_STEP, help="communication step in s")
    ap.add_argument("--baseline", type=Path, default=None, help="folder of baseline FMUs")
    args = ap.parse_args(argv)
    builds = {"measured": fmus.fmu_dir()}
    if args.baseline is not None:
        builds = {"baseline": args.baseline, "measured": fmus.fmu_dir()}
    sup_setup = _supervisor_deliveries()
    print(
        f"doStep at h = {args.step * 1e3:g} ms, {args.steps} steps per kind and build "
        f"(median and 90th percentile of the fmi2DoStep call)"
    )
    for name, folder in builds.items():
        print(f"  {name}: {folder}")
    rows = []
    overhead = []
    for kind in KINDS:
        benches = {
            b: Bench(kind, Path(f) / f"{kind}.fmu", args.step, sup_setup) for b, f in builds.items()
        }
        times = {b: [] for b in builds}
        chunk = max(1, args.steps // 10)
        for _ in range(10):  # alternate the builds in chunks: the same load for both
            for b, bench in benches.items():
                times[b] += bench.run(chunk)
        subs = {}
        for b, bench in benches.items():
            overhead += bench.empty_calls(2000)
            subs[b] = float(bench.d.get("h_int"))
            bench.free()
        for b in builds:
            ts = times[b]
            rows.append(
                (
                    kind,
                    b,
                    statistics.median(ts) / 1e3,
                    statistics.quantiles(ts, n=10)[-1] / 1e3,
                    subs[b],
                )
            )
    oh = statistics.median(overhead) / 1e3
    print(f"  call overhead (empty fmi2 call from Python): median {oh:.2f} us")
    print(f"  {'kind':<22} {'build':<9} {'median':>9} {'p90':>9} {'- overhead':>11}   h_int")
    for kind, b, med, p90, sub in rows:
        n_sub = max(1, int(np.ceil(args.step / sub - 1e-9)))
        print(
            f"  {kind:<22} {b:<9} {med:6.2f} us {p90:6.2f} us {med - oh:8.2f} us   "
            f"{sub * 1e3:g} ms ({n_sub} sub-step{'s' if n_sub > 1 else ''} per step)"
        )
    if args.baseline is not None:
        print("  ratio baseline / measured (median; and without the call overhead):")
        for kind in KINDS:
            med = {b: m for k, b, m, _, _ in rows if k == kind}
            print(
                f"    {kind:<22} {med['baseline'] / med['measured']:6.2f}x   "
                f"{(med['baseline'] - oh) / (med['measured'] - oh):6.2f}x"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
