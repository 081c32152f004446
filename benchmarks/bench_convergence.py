"""Step-size convergence of the master: single-event study, both orderings, against h = 0.1 ms.

Usage::

    MGCOSIM_FMU_DIR=<dir with the FMUs> PYTHONPATH=. python benchmarks/bench_convergence.py \
        [--stop 25] [--cases 2 1] [--steps 0.5 1 2 5 10] [--ref-step 0.1] [--no-ref-check]
        [--grid 10] [--tol 1] [--out DIR]

For each case, the single-event scenario (``scenarios/single_event.toml``: TSW4 closes at
5 s, SSW1 opens at 15 s) runs with the orderings ``"feedthrough"`` and ``"jacobi"`` at every
communication step h.  The COI frequency ``sup.f_coi`` (pu, times 60 Hz) is recorded on a
common 10 ms grid (decimation = 10 ms / h, so every h samples the same instants).  The
reference is the feedthrough ordering at ``--ref-step`` (0.1 ms); the Jacobi ordering at the
reference step is compared against it too.  For every run the table gives the largest and the
rms frequency error over the whole run, the time of the largest error, the frequency nadir,
the master's wall time (``Result.wall_time``: instantiation to the last step, without building
the scenario) and communication steps per second.  The recommended default h is the largest
step above the reference's whose maximum error is below ``--tol`` (1 mHz) for both orderings
(and, separately, per ordering).

Unless ``--no-ref-check``, a feedthrough run at h_ref / 2 estimates the reference's own error
(the master's coupling error is first order in h, so ``f(h_ref) - f(h_ref / 2)`` is about the
error of ``f(h_ref / 2)`` and half that of ``f(h_ref)``), and every run is also compared with
the first-order Richardson extrapolation ``2 f(h_ref / 2) - f(h_ref)`` (column "max vs
extrap."); from the smallest step of each ordering, ``error ~ C h`` gives the step that the
criterion needs.

Case 1 needs the FFC design (``orchestrator.analysis.ffc``); when that module does not exist
yet, or case 1 fails to build or run, the output says so and the study goes on with the
other cases.

The table is written as ``convergence.csv`` and ``convergence.md`` to ``--out``; by default
``benchmarks/results/`` when git ignores it, otherwise ``/tmp/mgcosim_convergence``.
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from orchestrator.analysis import ffc
from orchestrator.microgrid import scenario

ROOT = Path(__file__).resolve().parents[1]
F0 = 60.0  # Hz
ORDERINGS = ("feedthrough", "jacobi")
REF_ORDERING = "feedthrough"


@dataclass
class Run:
    """One co-simulation of the study and its error against the reference."""

    case: int
    ordering: str
    step: float  # s
    freq: pd.Series  # Hz, indexed by the grid sample number
    steps: int
    wall: float  # s
    max_err: float = math.nan  # Hz
    t_max_err: float = math.nan  # s
    rms_err: float = math.nan  # Hz
    ext_err: float = math.nan  # Hz, largest error against the extrapolated solution
    role: str = ""  # "reference", "ref. check" or ""


def default_out() -> Path:
    """``benchmarks/results`` if git ignores it, else ``/tmp/mgcosim_convergence``.

    Returns
    -------
    Path
    """
    folder = ROOT / "benchmarks" / "results"
    try:
        ignored = (
            subprocess.run(
                ["git", "-C", str(ROOT), "check-ignore", "-q", str(folder / "convergence.csv")],
                capture_output=True,
                check=False,
            ).returncode
            == 0
        )
    except OSError:
        ignored = False
    return folder if ignored else Path("/tmp/mgcosim_convergence")


def decimation_for(step: float, grid: float) -> int:
    """The decimation that samples a run at step ``step`` every ``grid`` seconds.

    Parameters
    ----------
    step, grid : float
        Communication step and sampling interval in seconds; ``grid`` must be a whole
        multiple of ``step``.

    Returns
    -------
    int
    """
    n = round(grid / step)
    if n < 1 or abs(n * step - grid) > 1e-9 * grid:
        raise ValueError(f"the grid {grid} s is not a whole multiple of h = {step} s")
    return n


def run_one(scn: scenario.Scenario, ordering: str, step: float, grid: float) -> Run:
    """Run the scenario at one step and ordering; the COI frequency on the common grid.

    Parameters
    ----------
    scn : Scenario
    ordering : {"feedthrough", "jacobi"}
    step : float
        Communication step h in seconds.
    grid : float
        Sampling interval of the recorded frequency in seconds.

    Returns
    -------
    Run
    """
    s = scn.with_changes(
        step=step,
        ordering=ordering,
        decimation=decimation_for(step, grid),
        record=("sup.f_coi",),
    )
    res = ffc.simulate(s)
    if not res.ok:
        raise RuntimeError(f"case {scn.case}, {ordering}, h = {step * 1e3:g} ms: {res.error}")
    t = res.data.index.to_numpy()
    k = np.rint(t / grid).astype(np.int64)
    if np.max(np.abs(k * grid - t)) > 1e-6 * grid:
        raise RuntimeError(f"h = {step} s: recorded times are off the {grid} s grid")
    freq = pd.Series(res.data["sup.f_coi"].to_numpy() * F0, index=k)
    return Run(scn.case, ordering, step, freq, res.steps, res.wall_time)


def errors(freq: pd.Series, ref: pd.Series, grid: float) -> tuple[float, float, float]:
    """Largest absolute difference, its time, and rms difference of two frequency records.

    Parameters
    ----------
    freq, ref : pandas.Series
        Frequencies in Hz indexed by the grid sample number; the indexes must be equal.
    grid : float
        Sampling interval in seconds (to turn sample numbers into times).

    Returns
    -------
    max_err, t_max_err, rms_err : float
        In Hz, s and Hz.
    """
    if not freq.index.equals(ref.index):
        raise RuntimeError(
            f"{len(freq)} samples against {len(ref)} of the reference on a different grid"
        )
    err = np.abs(freq.to_numpy() - ref.to_numpy())
    if not np.all(np.isfinite(err)):
        raise RuntimeError("non-finite frequency")
    j = int(np.argmax(err))
    return float(err[j]), float(freq.index[j] * grid), float(np.sqrt(np.mean(err**2)))


def compare(run: Run, ref: Run, grid: float) -> None:
    """Fill in the run's largest and rms frequency error against the reference.

    Parameters
    ----------
    run, ref : Run
    grid : float
        Sampling interval in seconds.
    """
    run.max_err, run.t_max_err, run.rms_err = errors(run.freq, ref.freq, grid)


def recommend(
    runs: list[Run], tol: float, orderings=ORDERINGS, attr: str = "max_err"
) -> float | None:
    """The largest step whose maximum error is below ``tol`` for every given ordering.

    Steps are taken in increasing order and the search stops at the first step that fails
    (a larger step that passes by chance after a failing one is not recommended).

    Parameters
    ----------
    runs : list of Run
        The compared runs of one case (the reference itself excluded).
    tol : float
        Error criterion in Hz.
    orderings : sequence of str
    attr : str
        The error compared: ``"max_err"`` (against the reference) or ``"ext_err"``
        (against the extrapolated solution).

    Returns
    -------
    float or None
        The step in seconds, or None if even the smallest step fails.
    """
    best = None
    for h in sorted({r.step for r in runs}):
        at_h = [r for r in runs if r.step == h and r.ordering in orderings]
        if not at_h or any(not (getattr(r, attr) < tol) for r in at_h):
            break
        best = h
    return best


def case_available(case: int) -> str | None:
    """Why a case cannot run yet, or None if it can.

    Parameters
    ----------
    case : int

    Returns
    -------
    str or None
    """
    if case == 1 and importlib.util.find_spec("orchestrator.analysis.ffc") is None:
        return "orchestrator.analysis.ffc (the FFC design) does not exist yet"
    return None


def table(runs: list[Run]) -> pd.DataFrame:
    """The result table, one row per run (frequencies in mHz).

    Parameters
    ----------
    runs : list of Run

    Returns
    -------
    pandas.DataFrame
    """
    rows = []
    for r in runs:
        rows.append(
            {
                "case": r.case,
                "ordering": r.ordering,
                "h_ms": round(r.step * 1e3, 6),
                "role": r.role,
                "max_err_mHz": r.max_err * 1e3,
                "t_max_err_s": r.t_max_err,
                "rms_err_mHz": r.rms_err * 1e3,
                "max_err_ext_mHz": r.ext_err * 1e3,
                "f_min_Hz": float(r.freq.min()),
                "wall_s": r.wall,
                "steps_per_s": r.steps / r.wall if r.wall > 0 else math.nan,
            }
        )
    return pd.DataFrame(rows)


HEADERS = {
    "case": "case",
    "ordering": "ordering",
    "h_ms": "h [ms]",
    "role": "role",
    "max_err_mHz": "max |f - f_ref| [mHz]",
    "t_max_err_s": "at t [s]",
    "rms_err_mHz": "rms [mHz]",
    "max_err_ext_mHz": "max vs extrap. [mHz]",
    "f_min_Hz": "f_min [Hz]",
    "wall_s": "wall [s]",
    "steps_per_s": "steps/s",
}
FORMATS = {
    "case": "{:d}",
    "ordering": "{}",
    "h_ms": "{:g}",
    "role": "{}",
    "max_err_mHz": "{:.4g}",
    "t_max_err_s": "{:.2f}",
    "rms_err_mHz": "{:.4g}",
    "max_err_ext_mHz": "{:.4g}",
    "f_min_Hz": "{:.4f}",
    "wall_s": "{:.1f}",
    "steps_per_s": "{:.0f}",
}


def _cells(df: pd.DataFrame) -> list[list[str]]:
    def cell(c, x):
        return "" if isinstance(x, float) and math.isnan(x) else FORMATS[c].format(x)

    return [[cell(c, row[c]) for c in df.columns] for _, row in df.iterrows()]


def format_text(df: pd.DataFrame) -> str:
    """The table as aligned plain text.

    Parameters
    ----------
    df : pandas.DataFrame
        From :func:`table`.

    Returns
    -------
    str
    """
    head = [HEADERS[c] for c in df.columns]
    body = _cells(df)
    widths = [max(len(x) for x in col) for col in zip(head, *body, strict=True)]
    lines = ["  ".join(h.rjust(w) for h, w in zip(head, widths, strict=True))]
    lines += ["  ".join(x.rjust(w) for x, w in zip(row, widths, strict=True)) for row in body]
    return "\n".join(lines)


def format_markdown(df: pd.DataFrame) -> str:
    """The table as a GitHub Markdown table.

    Parameters
    ----------
    df : pandas.DataFrame
        From :func:`table`.

    Returns
    -------
    str
    """
    head = [HEADERS[c] for c in df.columns]
    align = ["---" if c in ("ordering", "role") else "---:" for c in df.columns]
    rows = [head, align, *_cells(df)]
    return "\n".join("| " + " | ".join(x.replace("|", "\\|") for x in r) + " |" for r in rows)


def main(argv: list[str] | None = None) -> int:
    """Run the study and print, and write, the table.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        0 when at least one case ran.
    """
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--stop", type=float, default=25.0, help="stop time in s (default 25)")
    ap.add_argument("--cases", type=int, nargs="+", default=[2, 1], help="cases (default 2 1)")
    ap.add_argument(
        "--steps",
        type=float,
        nargs="+",
        default=[0.5, 1.0, 2.0, 5.0, 10.0],
        help="steps h compared with the reference, in ms",
    )
    ap.add_argument("--ref-step", type=float, default=0.1, help="reference step in ms (0.1)")
    ap.add_argument(
        "--no-ref-check",
        dest="ref_check",
        action="store_false",
        help="skip the run at h_ref / 2 that estimates the reference's own error",
    )
    ap.add_argument("--grid", type=float, default=10.0, help="common sampling grid in ms (10)")
    ap.add_argument("--tol", type=float, default=1.0, help="error criterion in mHz (1)")
    ap.add_argument("--scenario", type=Path, default=ROOT / "scenarios" / "single_event.toml")
    ap.add_argument("--out", type=Path, default=None, help="folder for the CSV and Markdown")
    args = ap.parse_args(argv)

    grid = args.grid * 1e-3
    tol = args.tol * 1e-3
    h_ref = args.ref_step * 1e-3
    steps = sorted({h * 1e-3 for h in args.steps if abs(h - args.ref_step) > 1e-12})
    base = scenario.load(args.scenario)
    ops = ", ".join(
        f"{o.switch} {o.action}s at {o.time:g} s" for o in base.operations if o.time < args.stop
    )
    print(f"scenario {base.name} ({args.scenario.name}): {ops}; stop {args.stop:g} s")
    print(
        f"reference: {REF_ORDERING} ordering at h = {args.ref_step:g} ms; "
        f"sup.f_coi x {F0:g} Hz sampled every {args.grid:g} ms; criterion {args.tol:g} mHz"
    )
    all_runs: list[Run] = []
    recommended: dict[int, dict[str, float | None]] = {}
    for case in args.cases:
        why = case_available(case)
        # operations after the stop time are left out (a shortened study)
        ops_in = tuple(o for o in base.operations if o.time < args.stop)
        scn = base.with_changes(case=case, stop_time=args.stop, operations=ops_in)
        if why is None:
            try:
                t0 = time.perf_counter()
                ref = run_one(scn, REF_ORDERING, h_ref, grid)
            except Exception as exc:  # noqa: BLE001 - report and go on with other cases
                why = f"it does not run: {type(exc).__name__}: {exc}"
        if why is not None:
            print(f"\ncase {case}: not available yet: {why}")
            continue
        print(f"\ncase {case}: reference run {time.perf_counter() - t0:.1f} s", file=sys.stderr)
        runs = []
        plan = [(o, h) for o in ORDERINGS for h in ([h_ref] if o != REF_ORDERING else []) + steps]
        if args.ref_check:
            plan.insert(0, (REF_ORDERING, h_ref / 2))
        for ordering, h in plan:
            r = run_one(scn, ordering, h, grid)
            compare(r, ref, grid)
            runs.append(r)
            print(
                f"  case {case} {ordering:>11s} h = {h * 1e3:g} ms: "
                f"max {r.max_err * 1e3:.4g} mHz, {r.wall:.1f} s",
                file=sys.stderr,
            )
        ref.max_err = ref.rms_err = 0.0
        ref.t_max_err = math.nan
        ref.role = "reference"
        if args.ref_check:
            runs[0].role = "ref. check"
        compared = [r for r in runs if r.step > h_ref]
        rec: dict[str, object] = {"both": recommend(compared, tol)}
        for o in ORDERINGS:
            rec[o] = recommend(compared, tol, (o,))
        case_runs = [ref, *runs]
        if args.ref_check:
            # first-order Richardson extrapolation from h_ref and h_ref / 2
            half = runs[0]
            ext = 2.0 * half.freq - ref.freq
            for r in case_runs:
                r.ext_err = errors(r.freq, ext, grid)[0]
            rec["ref_own_error"] = 2.0 * half.max_err  # first order: e(h) = 2 e(h / 2)
            rec["ext_both"] = recommend(compared, tol, ORDERINGS, attr="ext_err")
            for o in ORDERINGS:
                # error ~ C h: C from the ordering's smallest step, then the h for tol
                r0 = min((r for r in case_runs if r.ordering == o), key=lambda r: r.step)
                rec[f"h_tol_{o}"] = tol / (r0.ext_err / r0.step) if r0.ext_err > 0 else math.inf
        recommended[case] = rec
        all_runs += sorted(case_runs, key=lambda r: (ORDERINGS.index(r.ordering), r.step))

    if not all_runs:
        print("no case ran")
        return 1
    df = table(all_runs)
    print()
    print(format_text(df))
    print()
    lines = []

    def ms(h):
        return "none of the steps" if h is None else f"{h * 1e3:g} ms"

    for case, rec in recommended.items():
        lines.append(
            f"case {case}: recommended default h = {ms(rec['both'])} (the largest h > "
            f"{args.ref_step:g} ms with max |f - f_ref| < {args.tol:g} mHz for both orderings); "
            f"feedthrough alone: {ms(rec['feedthrough'])}, jacobi alone: {ms(rec['jacobi'])}"
        )
        if "ref_own_error" in rec:
            lines.append(
                f"case {case}: the reference's own error (first order: 2 max |f(h_ref) - "
                f"f(h_ref / 2)|) is about {rec['ref_own_error'] * 1e3:.3g} mHz; against the "
                f"extrapolated solution 2 f(h_ref / 2) - f(h_ref) the largest h below "
                f"{args.tol:g} mHz for both orderings is {ms(rec['ext_both'])}; with error ~ C h "
                f"the criterion needs h < {rec['h_tol_feedthrough'] * 1e3:.2g} ms (feedthrough), "
                f"h < {rec['h_tol_jacobi'] * 1e3:.2g} ms (jacobi)"
            )
    print("\n".join(lines))
    out = args.out if args.out is not None else default_out()
    out.mkdir(parents=True, exist_ok=True)
    df.to_csv(out / "convergence.csv", index=False)
    (out / "convergence.md").write_text(format_markdown(df) + "\n\n" + "\n\n".join(lines) + "\n")
    print(f"\nwritten: {out / 'convergence.csv'}, {out / 'convergence.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
