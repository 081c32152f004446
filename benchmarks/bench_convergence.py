"""Step-size convergence of the master and the DG sub-step: single-event study, both orderings.

Usage::

    MGCOSIM_FMU_DIR=<dir with the FMUs> PYTHONPATH=. python benchmarks/bench_convergence.py \
        [--stop 25] [--cases 2 1] [--steps 0.5 1 2 5 10] [--ref-step 0.1] [--ref-engine python]
        [--substeps 0.1 0.25 0.5 1] [--substep-steps 0.5 1] [--grid 10] [--tol 1] [--out DIR]

For each case, the single-event scenario (``scenarios/single_event.toml``: TSW4 closes at
5 s, SSW1 opens at 15 s) runs with the orderings ``"feedthrough"`` and ``"jacobi"`` at every
communication step h.  The COI frequency ``sup.f_coi`` (pu, times 60 Hz) is recorded on a
common 10 ms grid (decimation = 10 ms / h, so every h samples the same instants).

References, independent of the ordering under test: each ordering runs at ``--ref-step``
(0.1 ms) and at half of it with ``--ref-engine`` (the Python engine, the reference loop of
the master); the master's coupling error is first order in h, so the Richardson
extrapolation ``2 f(h_ref / 2) - f(h_ref)`` of each ordering estimates the exact (h -> 0)
solution.  The two orderings reach it from very different errors (Jacobi's one-step lag is
about 100 times larger), so the agreement of their two extrapolations measures the
references' own error; it is printed per case.  Every run of an ordering is compared with
the reference of the **other** ordering (column "max |f - f_ref|"), and also with its own
(column "max vs own ref.").

The DG sub-step (``h_int`` of the SynchronousGenerator and InverterGenerator FMUs: their
RK4 step inside a doStep) is studied at the steps ``--substep-steps``: feedthrough runs with
every ``--substeps`` value not above the step (the FMUs' default sub-step is in the other
rows, column "h_int").  The references do not depend on it (at h_ref the sub-step is h_ref).

For every run the table gives the largest and the rms frequency error over the whole run, the
time of the largest error, the frequency nadir, the master's wall time (``Result.wall_time``:
instantiation to the last step, without building the scenario) and communication steps per
second.  The recommended default h is the largest step whose maximum error is below
``--tol`` (1 mHz) for both orderings (and, separately, per ordering); from the smallest step
of each ordering, ``error ~ C h`` gives the step that the criterion needs.

Case 1 needs the FFC design (``orchestrator.analysis.ffc``); when that module does not exist,
or case 1 fails to build or run, the output says so and the study goes on with the other
cases.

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
from orchestrator.cosim import fmus
from orchestrator.microgrid import builder, scenario

ROOT = Path(__file__).resolve().parents[1]
F0 = 60.0  # Hz
ORDERINGS = ("feedthrough", "jacobi")
DG_KINDS = ("SynchronousGenerator", "InverterGenerator")


def other(ordering: str) -> str:
    """The other ordering of :data:`ORDERINGS`.

    Parameters
    ----------
    ordering : str

    Returns
    -------
    str
    """
    return ORDERINGS[1 - ORDERINGS.index(ordering)]


@dataclass
class Run:
    """One co-simulation of the study and its errors against the references."""

    case: int
    ordering: str
    step: float  # s
    h_int: float  # s: the DG sub-step
    freq: pd.Series  # Hz, indexed by the grid sample number
    steps: int
    wall: float  # s
    engine: str = ""
    max_err: float = math.nan  # Hz, against the other ordering's reference
    t_max_err: float = math.nan  # s
    rms_err: float = math.nan  # Hz
    own_err: float = math.nan  # Hz, largest error against the own ordering's reference
    role: str = ""  # "ref. run" or ""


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


def default_substep() -> float:
    """The DG FMUs' default sub-step ``h_int`` in seconds (they must agree).

    Returns
    -------
    float
    """
    values = {kind: float(fmus.start_values(kind)["h_int"]) for kind in DG_KINDS}
    if len(set(values.values())) != 1:
        raise RuntimeError(f"the DG kinds have different default sub-steps: {values}")
    return next(iter(values.values()))


def run_one(
    scn: scenario.Scenario,
    ordering: str,
    step: float,
    grid: float,
    h_int: float | None = None,
    engine: str | None = None,
) -> Run:
    """Run the scenario at one step and ordering; the COI frequency on the common grid.

    Parameters
    ----------
    scn : Scenario
    ordering : {"feedthrough", "jacobi"}
    step : float
        Communication step h in seconds.
    grid : float
        Sampling interval of the recorded frequency in seconds.
    h_int : float, optional
        The DG FMUs' sub-step in seconds (default: the FMUs' own).
    engine : {"compiled", "python"}, optional
        The master's engine (default: the scenario's).

    Returns
    -------
    Run
    """
    s = scn.with_changes(
        step=step,
        ordering=ordering,
        decimation=decimation_for(step, grid),
        record=("sup.f_coi",),
        engine=engine or scn.engine,
    )
    system = builder.build(s, ffc.sets_for(s))
    if h_int is not None:
        dg = set(system.sg + system.ig)
        for comp in system.components:
            if comp.name in dg:
                comp.start = {**comp.start, "h_int": h_int}
    res = builder.make_master(system, s).run(s.stop_time, system.events)
    if not res.ok:
        raise RuntimeError(f"case {scn.case}, {ordering}, h = {step * 1e3:g} ms: {res.error}")
    t = res.data.index.to_numpy()
    k = np.rint(t / grid).astype(np.int64)
    if np.max(np.abs(k * grid - t)) > 1e-6 * grid:
        raise RuntimeError(f"h = {step} s: recorded times are off the {grid} s grid")
    freq = pd.Series(res.data["sup.f_coi"].to_numpy() * F0, index=k)
    hi = h_int if h_int is not None else default_substep()
    return Run(scn.case, ordering, step, hi, freq, res.steps, res.wall_time, s.engine)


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


def extrapolated(fine: pd.Series, coarse: pd.Series) -> pd.Series:
    """First-order Richardson extrapolation ``2 f(h / 2) - f(h)`` of two runs.

    Parameters
    ----------
    fine, coarse : pandas.Series
        The runs at h / 2 and h, on the same grid.

    Returns
    -------
    pandas.Series
    """
    if not fine.index.equals(coarse.index):
        raise RuntimeError("the two reference runs are on different grids")
    return 2.0 * fine - coarse


def compare(run: Run, refs: dict[str, pd.Series], grid: float) -> None:
    """Fill in the run's errors: against the other ordering's reference, and its own.

    Parameters
    ----------
    run : Run
    refs : dict of str to pandas.Series
        The extrapolated reference of each ordering.
    grid : float
        Sampling interval in seconds.
    """
    run.max_err, run.t_max_err, run.rms_err = errors(run.freq, refs[other(run.ordering)], grid)
    run.own_err = errors(run.freq, refs[run.ordering], grid)[0]


def recommend(
    runs: list[Run], tol: float, orderings=ORDERINGS, attr: str = "max_err"
) -> float | None:
    """The largest step whose maximum error is below ``tol`` for every given ordering.

    Steps are taken in increasing order and the search stops at the first step that fails
    (a larger step that passes by chance after a failing one is not recommended).

    Parameters
    ----------
    runs : list of Run
        The compared runs of one case (reference runs and sub-step variants excluded).
    tol : float
        Error criterion in Hz.
    orderings : sequence of str
    attr : str
        The error compared: ``"max_err"`` (against the other ordering's reference) or
        ``"own_err"`` (against the ordering's own reference).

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
                "h_int_ms": round(r.h_int * 1e3, 6),
                "role": r.role,
                "max_err_mHz": r.max_err * 1e3,
                "t_max_err_s": r.t_max_err,
                "rms_err_mHz": r.rms_err * 1e3,
                "own_err_mHz": r.own_err * 1e3,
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
    "h_int_ms": "h_int [ms]",
    "role": "role",
    "max_err_mHz": "max |f - f_ref| [mHz]",
    "t_max_err_s": "at t [s]",
    "rms_err_mHz": "rms [mHz]",
    "own_err_mHz": "max vs own ref. [mHz]",
    "f_min_Hz": "f_min [Hz]",
    "wall_s": "wall [s]",
    "steps_per_s": "steps/s",
}
FORMATS = {
    "case": "{:d}",
    "ordering": "{}",
    "h_ms": "{:g}",
    "h_int_ms": "{:g}",
    "role": "{}",
    "max_err_mHz": "{:.4g}",
    "t_max_err_s": "{:.2f}",
    "rms_err_mHz": "{:.4g}",
    "own_err_mHz": "{:.4g}",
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
        help="steps h compared with the references, in ms",
    )
    ap.add_argument("--ref-step", type=float, default=0.1, help="reference step in ms (0.1)")
    ap.add_argument(
        "--ref-engine",
        choices=("python", "compiled"),
        default="python",
        help="engine of the reference runs (default python; the others use the scenario's)",
    )
    ap.add_argument(
        "--substeps",
        type=float,
        nargs="*",
        default=[0.1, 0.25, 0.5, 1.0],
        help="DG sub-steps h_int studied, in ms",
    )
    ap.add_argument(
        "--substep-steps",
        type=float,
        nargs="*",
        default=[0.5, 1.0],
        help="steps h at which the DG sub-steps are studied, in ms",
    )
    ap.add_argument("--grid", type=float, default=10.0, help="common sampling grid in ms (10)")
    ap.add_argument("--tol", type=float, default=1.0, help="error criterion in mHz (1)")
    ap.add_argument("--scenario", type=Path, default=ROOT / "scenarios" / "single_event.toml")
    ap.add_argument("--out", type=Path, default=None, help="folder for the CSV and Markdown")
    args = ap.parse_args(argv)

    grid = args.grid * 1e-3
    tol = args.tol * 1e-3
    h_ref = args.ref_step * 1e-3
    steps = sorted({h * 1e-3 for h in args.steps})
    sub_default = default_substep()
    base = scenario.load(args.scenario)
    ops = ", ".join(
        f"{o.switch} {o.action}s at {o.time:g} s" for o in base.operations if o.time < args.stop
    )
    print(f"scenario {base.name} ({args.scenario.name}): {ops}; stop {args.stop:g} s")
    print(
        f"references: each ordering at h = {args.ref_step:g} and {args.ref_step / 2:g} ms "
        f"({args.ref_engine} engine), extrapolated 2 f(h/2) - f(h); every run against the "
        f"other ordering's reference; sup.f_coi x {F0:g} Hz every {args.grid:g} ms; criterion "
        f"{args.tol:g} mHz; DG sub-step h_int = {sub_default * 1e3:g} ms unless the row says "
        f"otherwise; runs under test: {base.engine} engine"
    )
    all_runs: list[Run] = []
    lines: list[str] = []

    def ms(h):
        return "none of the steps" if h is None else f"{h * 1e3:g} ms"

    for case in args.cases:
        why = case_available(case)
        # operations after the stop time are left out (a shortened study)
        ops_in = tuple(o for o in base.operations if o.time < args.stop)
        scn = base.with_changes(case=case, stop_time=args.stop, operations=ops_in)
        ref_runs: dict[tuple[str, float], Run] = {}
        if why is None:
            try:
                for o in ORDERINGS:
                    for h in (h_ref, h_ref / 2):
                        t0 = time.perf_counter()
                        ref_runs[(o, h)] = r = run_one(scn, o, h, grid, engine=args.ref_engine)
                        r.role = "ref. run"
                        print(
                            f"  case {case} reference {o:>11s} h = {h * 1e3:g} ms: "
                            f"{time.perf_counter() - t0:.1f} s",
                            file=sys.stderr,
                        )
            except Exception as exc:  # noqa: BLE001 - report and go on with other cases
                why = f"it does not run: {type(exc).__name__}: {exc}"
        if why is not None:
            print(f"\ncase {case}: not available yet: {why}")
            continue
        refs = {
            o: extrapolated(ref_runs[(o, h_ref / 2)].freq, ref_runs[(o, h_ref)].freq)
            for o in ORDERINGS
        }
        agree, t_agree, rms_agree = errors(refs["feedthrough"], refs["jacobi"], grid)
        raw = errors(
            ref_runs[("feedthrough", h_ref / 2)].freq, ref_runs[("jacobi", h_ref / 2)].freq, grid
        )[0]
        plan = [(o, h, None) for o in ORDERINGS for h in steps]
        for h in sorted({x * 1e-3 for x in args.substep_steps}):
            for hi in sorted({x * 1e-3 for x in args.substeps}):
                if hi <= h * (1 + 1e-9) and abs(hi - sub_default) > 1e-12:
                    plan.append(("feedthrough", h, hi))
        runs = []
        for ordering, h, hi in plan:
            r = run_one(scn, ordering, h, grid, h_int=hi)
            compare(r, refs, grid)
            runs.append(r)
            print(
                f"  case {case} {ordering:>11s} h = {h * 1e3:g} ms, h_int = {r.h_int * 1e3:g} "
                f"ms: max {r.max_err * 1e3:.4g} mHz, {r.wall:.1f} s",
                file=sys.stderr,
            )
        for r in ref_runs.values():
            compare(r, refs, grid)
        main_runs = [r for r in runs if r.h_int == sub_default]
        rec = {"both": recommend(main_runs, tol)}
        for o in ORDERINGS:
            rec[o] = recommend(main_runs, tol, (o,))
        lines.append(
            f"case {case}: the two references (feedthrough and jacobi, each extrapolated from "
            f"{args.ref_step:g} and {args.ref_step / 2:g} ms) differ by {agree * 1e3:.3g} mHz at "
            f"most (at t = {t_agree:.2f} s, rms {rms_agree * 1e3:.2g} mHz); the raw "
            f"{args.ref_step / 2:g} ms runs differ by {raw * 1e3:.3g} mHz"
        )
        lines.append(
            f"case {case}: recommended default h = {ms(rec['both'])} (the largest h with "
            f"max |f - f_ref| < {args.tol:g} mHz for both orderings); feedthrough alone: "
            f"{ms(rec['feedthrough'])}, jacobi alone: {ms(rec['jacobi'])}"
        )
        h_tol = {}
        for o in ORDERINGS:
            r0 = min((r for r in main_runs if r.ordering == o), key=lambda r: r.step)
            h_tol[o] = tol / (r0.max_err / r0.step) if r0.max_err > 0 else math.inf
        lines.append(
            f"case {case}: with error ~ C h (from the smallest step) the criterion needs "
            f"h < {h_tol['feedthrough'] * 1e3:.2g} ms (feedthrough), "
            f"h < {h_tol['jacobi'] * 1e3:.2g} ms (jacobi)"
        )
        for h in sorted({r.step for r in runs if r.h_int != sub_default}):
            at = sorted(
                (r for r in runs if r.ordering == "feedthrough" and r.step == h),
                key=lambda r: r.h_int,
            )
            errs = ", ".join(f"{r.h_int * 1e3:g} ms: {r.max_err * 1e3:.4g}" for r in at)
            lines.append(
                f"case {case}: DG sub-step at h = {h * 1e3:g} ms (feedthrough), max |f - f_ref| "
                f"[mHz] by h_int: {errs}"
            )
        case_runs = [*ref_runs.values(), *runs]
        all_runs += sorted(
            case_runs,
            key=lambda r: (r.role != "ref. run", ORDERINGS.index(r.ordering), r.step, r.h_int),
        )

    if not all_runs:
        print("no case ran")
        return 1
    df = table(all_runs)
    print()
    print(format_text(df))
    print()
    print("\n".join(lines))
    out = args.out if args.out is not None else default_out()
    out.mkdir(parents=True, exist_ok=True)
    df.to_csv(out / "convergence.csv", index=False)
    (out / "convergence.md").write_text(format_markdown(df) + "\n\n" + "\n\n".join(lines) + "\n")
    print(f"\nwritten: {out / 'convergence.csv'}, {out / 'convergence.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
