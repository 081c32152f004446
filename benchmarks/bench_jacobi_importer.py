"""What a Jacobi SSP importer gets: libcosim on the exported single-event study, per step.

Usage::

    MGCOSIM_FMU_DIR=<dir with the FMUs> PYTHONPATH=. python benchmarks/bench_jacobi_importer.py \
        [--cases 2 1] [--steps 0.5 0.1 0.05] [--stop 25] [--ref-step 0.1] [--grid 10] [--tol 1]

For each case, the single-event study (``scenarios/single_event.toml``: TSW4 closes at 5 s,
SSW1 opens at 15 s) is exported as an SSP at every step h (``export_ssp(..., step=h)``) and
run by libcosim (libcosimpy) with its fixed-step Jacobi algorithm and no input
extrapolation, as an SSP importer runs it; the switch operations are applied from
``events.json`` at their exact times.  libcosim's COI frequency ``sup.f_coi`` x 60 Hz, sampled
every ``--grid`` ms as libcosim labels it, is compared with the reference of
``docs/convergence.md`` that does not come from the ordering under test: our master's
feedthrough ordering with phasor extrapolation at ``--ref-step`` (0.1 ms) and half of it,
and the first-order Richardson extrapolation ``2 f(h_ref / 2) - f(h_ref)`` of the two, on
the same grid.  The criterion is that of docs/convergence.md: max |f - f_ref| over the
whole run below ``--tol`` (1 mHz).

Prints one row per (case, h): the largest and rms error, its time, libcosim's wall time;
then, per case and for all cases together, the largest step of ``--steps`` that meets the
criterion, and C = max error / h of the smallest step (the coupling error is first order
in h, so h < tol / C is the step the criterion needs).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from orchestrator.analysis import ffc
from orchestrator.cosim import interop
from orchestrator.microgrid import builder, scenario
from orchestrator.studies import export

ROOT = Path(__file__).resolve().parents[1]
F0 = 60.0  # Hz


def feedthrough_run(scn: scenario.Scenario, step: float, grid: float) -> np.ndarray:
    """COI frequency [Hz] of our master (feedthrough, phasor extrapolation) on the grid.

    Parameters
    ----------
    scn : Scenario
    step, grid : float
        Seconds.

    Returns
    -------
    numpy.ndarray
        At 0, grid, ..., stop.
    """
    res = ffc.run_with_ffcs(
        scn.with_changes(
            step=step,
            ordering="feedthrough",
            extrapolation="phasor",
            decimation=round(grid / step),
            record=("sup.f_coi",),
        )
    )
    if not res.ok:
        raise RuntimeError(f"reference run at {step} s failed: {res.error}")
    return res.data["sup.f_coi"].to_numpy() * F0


def reference(scn: scenario.Scenario, ref_step: float, grid: float) -> np.ndarray:
    """The reference [Hz]: 2 f(ref_step / 2) - f(ref_step) of the feedthrough runs.

    Parameters
    ----------
    scn : Scenario
    ref_step, grid : float
        Seconds.

    Returns
    -------
    numpy.ndarray
    """
    coarse = feedthrough_run(scn, ref_step, grid)
    fine = feedthrough_run(scn, ref_step / 2, grid)
    print(
        f"case {scn.case}: reference 2 f({ref_step * 5e2:g} ms) - f({ref_step * 1e3:g} ms); "
        f"the two runs differ by up to {np.max(np.abs(fine - coarse)) * 1e3:.4g} mHz",
        flush=True,
    )
    return 2 * fine - coarse


def libcosim_run(scn, system, step: float, grid: float, folder: Path) -> tuple[np.ndarray, float]:
    """libcosim on the SSP exported at ``step``; COI frequency [Hz] on the grid, wall [s].

    Parameters
    ----------
    scn : Scenario
    system : microgrid System
    step, grid : float
        Seconds.
    folder : Path
        Where the SSP is written.

    Returns
    -------
    f : numpy.ndarray
    wall : float
    """
    export.export_ssp(scn, folder, system=system, step=step)
    events = interop.read_events(folder)
    wall = time.perf_counter()
    lc = interop.run_libcosim(
        folder, scn.stop_time, step, events, observe=[("sup", "f_coi")], sample_every=grid
    )
    return lc["sup.f_coi"].to_numpy() * F0, time.perf_counter() - wall


def main(argv: list[str] | None = None) -> int:
    """Run the study and print its table; 0 on success.

    Parameters
    ----------
    argv : list of str, optional

    Returns
    -------
    int
    """
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", type=int, nargs="+", default=[2, 1])
    ap.add_argument("--steps", type=float, nargs="+", default=[0.5, 0.1, 0.05], help="ms")
    ap.add_argument("--stop", type=float, default=25.0, help="s")
    ap.add_argument("--ref-step", type=float, default=0.1, help="ms")
    ap.add_argument("--grid", type=float, default=10.0, help="ms")
    ap.add_argument("--tol", type=float, default=1.0, help="mHz")
    a = ap.parse_args(argv)
    grid, ref_step = a.grid * 1e-3, a.ref_step * 1e-3
    steps = sorted(a.steps, reverse=True)
    base = scenario.load(ROOT / "scenarios" / "single_event.toml")
    base = base.with_changes(
        stop_time=a.stop, operations=tuple(o for o in base.operations if o.time < a.stop)
    )
    print(
        f"{'case':>4} {'h [ms]':>8} {'max |f - f_ref| [mHz]':>22} {'at t [s]':>9} "
        f"{'rms [mHz]':>10} {'libcosim wall [s]':>18}",
        flush=True,
    )
    passing: dict[int, list[float]] = {}
    slope: dict[int, float] = {}
    with tempfile.TemporaryDirectory(prefix="mgcosim_jacobi_") as tmp:
        for case in a.cases:
            scn = base.with_changes(case=case)
            system = builder.build(scn, ffc.sets_for(scn))
            f_ref = reference(scn, ref_step, grid)
            t = np.arange(len(f_ref)) * grid
            passing[case] = []
            for h_ms in steps:
                f, wall = libcosim_run(scn, system, h_ms * 1e-3, grid, Path(tmp) / f"c{case}")
                if len(f) != len(f_ref):
                    raise RuntimeError(f"{len(f)} samples against {len(f_ref)} of the reference")
                err = np.abs(f - f_ref) * 1e3
                j = int(np.argmax(err))
                print(
                    f"{case:>4} {h_ms:>8g} {err[j]:>22.4g} {t[j]:>9.2f} "
                    f"{np.sqrt(np.mean(err**2)):>10.4g} {wall:>18.1f}",
                    flush=True,
                )
                if err[j] < a.tol:
                    passing[case].append(h_ms)
                slope[case] = err[j] / h_ms
    for case in a.cases:
        best = max(passing[case], default=None)
        print(
            f"case {case}: largest h below {a.tol:g} mHz: "
            + (f"{best:g} ms" if best else "none of the steps")
            + f"; C = {slope[case]:.4g} mHz/ms at the smallest step, "
            f"h < {a.tol / slope[case] * 1e3:.3g} us"
        )
    both = [h for h in steps if all(h in passing[c] for c in a.cases)]
    print(
        f"all cases: largest h below {a.tol:g} mHz: "
        + (f"{max(both):g} ms" if both else "none of the steps")
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
