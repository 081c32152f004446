"""Step-size convergence of the master: coupling methods, orderings and the DG sub-step.

Usage::

    PYTHONPATH=. python benchmarks/bench_convergence.py [--scenario FILE] [--stop 25]
        [--cases 2 1] [--steps 0.5 1 2 5 10] [--methods rotation derotated ...]
        [--orderings feedthrough jacobi] [--refs feedthrough:derotated:2 ...]
        [--ref-step 0.05] [--substeps 0.1 0.25 0.5 1] [--substep-steps 0.5 1] [--grid 0]
        [--tol 1] [--out DIR]

For each case the scenario (default ``scenarios/single_event.toml``: TSW4 closes at 5 s,
SSW1 opens at 15 s) runs with every coupling method (``--methods``) and ordering at every
communication step h.  The COI frequency ``sup.f_coi`` (pu, times 60 Hz) is compared with
the references at every communication point of the run (``--grid 0``, the default: every h
must be a whole multiple of the reference step), or on a common grid (``--grid 10``: every
10 ms, decimation = 10 ms / h, so every h samples the same instants; it can miss the peak
of an error that lives a few milliseconds after an event).

Methods (docs/convergence.md; ``orchestrator/cosim/extrapolation.py``), written
``METHOD[/INPUTS][@PARTS]``:

``rotation``
    The DG voltages turn with the COI frequency deviation within a step; everything else is
    held (the default of the master; the scenario's engine).
``difference``, ``derotated``
    The DG voltages from their last two communication points (the backward difference of
    the phasor; or of the de-rotated phasor plus the exact rotation), restarted at every
    event point; by default also the SG speeds into the Supervisor and the Supervisor's
    references dFR into the DGs (restarted at its sample instants t0 + j T_s).  The
    scenario's engine (both engines compute the same lines).  ``@PARTS``: the step that
    starts at an event point is taken in PARTS equal parts (``Master(event_substeps=...)``;
    default the microgrid's, ``builder.EVENT_SUBSTEPS``; ``@1``: not split).
``pc``
    A predictor-corrector step with rollback by FMU state (``benchmarks/predictor_corrector.py``)
    on top of ``derotated``.  Python engine.
``pc-events``
    ``derotated``, with the predictor-corrector step only on the steps that start at an
    event point (where the difference restarts).  Python engine.
``outder``
    ``derotated``, with the derivative of every ``dFR`` taken from the Supervisor itself
    (what its output derivatives would give, emulated by a 1 us probe step with rollback,
    ``benchmarks/predictor_corrector.py``): a measurement for a unit change.  Python engine.

``INPUTS`` (``+``-joined) chooses what is extrapolated: ``V`` (the DG voltages), ``omega``
(the speeds into the Supervisor), ``dFR`` (the references into the DGs), ``dFRcont`` (the
same without the restart at the Supervisor's sample instants, to measure it), ``I`` (the DG
currents into the Network, which removes the Network's lag in the Jacobi ordering); the
default is ``V`` for ``rotation`` and ``V+omega+dFR`` otherwise.

References (``--refs ORDERING:METHOD:ORDER``), independent of the runs they judge: each
runs at ``--ref-step`` and half of it, and the Richardson extrapolation of the given order
p, ``(2^p f(h/2) - f(h)) / (2^p - 1)``, estimates the exact (h -> 0) solution (p = 1 for
``rotation``, whose error is first order; p = 2 for a second-order method).  A run is
compared with the first reference whose ordering or method differs from its own (column
"max |f - f_ref|", with its time and the rms over the run, and the reference used) and
with a reference of its own ordering and method if there is one ("max vs own ref.").  The
agreement of the first two references measures the references' own error; it is printed
per case.  The fitted order of a method is the log-log slope of its error against h over
the steps whose error is above ten times the references' agreement.

The DG sub-step (``h_int`` of the SynchronousGenerator and InverterGenerator FMUs: their
RK4 step inside a doStep) is studied at the steps ``--substep-steps`` with the first method:
feedthrough runs with every ``--substeps`` value not above the step (the FMUs' default
sub-step is in the other rows, column "h_int").

For every run the table gives the largest and the rms frequency error, the time of the
largest error, the frequency nadir, the master's wall time (``Result.wall_time``:
instantiation to the last step, without building the scenario), the wall time per
communication step and the FMI calls per step.  The recommended h of a method is the
largest step whose maximum error is below ``--tol`` (1 mHz).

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
from orchestrator.cosim.master import ExtrapolatedInput, Master
from orchestrator.microgrid import builder, scenario

sys.path.insert(0, str(Path(__file__).resolve().parent))
from predictor_corrector import OutputDerivatives, PredictorCorrector  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
F0 = 60.0  # Hz
ORDERINGS = ("feedthrough", "jacobi")
DG_KINDS = ("SynchronousGenerator", "InverterGenerator")
METHODS = ("rotation", "difference", "derotated", "pc", "pc-events", "outder")
INPUT_GROUPS = ("V", "omega", "dFR", "dFRcont", "I")


@dataclass(frozen=True)
class Candidate:
    """A coupling method, the inputs it extrapolates and the parts of the steps that start
    at an event point (``METHOD[/INPUTS][@PARTS]``)."""

    method: str
    inputs: frozenset
    parts: int = 1

    @property
    def name(self) -> str:
        default = parse_candidate(self.method)
        name = self.method
        if self.inputs != default.inputs:
            name += "/" + "+".join(g for g in INPUT_GROUPS if g in self.inputs)
        if self.parts != default.parts:
            name += f"@{self.parts}"
        return name


def parse_candidate(spec: str) -> Candidate:
    """``rotation``, ``derotated/V+omega``, ... as a :class:`Candidate`.

    Parameters
    ----------
    spec : str

    Returns
    -------
    Candidate
    """
    spec_in = spec
    spec, _, parts_text = spec.partition("@")
    method, _, inputs = spec.partition("/")
    split_methods = ("difference", "derotated")
    parts = builder.EVENT_SUBSTEPS if method in split_methods else 1
    if parts_text:
        if method not in split_methods or not parts_text.isdigit() or int(parts_text) < 1:
            raise ValueError(
                f"{spec_in!r}: @PARTS (an integer >= 1) goes with {' or '.join(split_methods)}"
            )
        parts = int(parts_text)
    if method not in METHODS:
        raise ValueError(f"method {method!r} of {spec!r} must be one of {METHODS}")
    if inputs:
        groups = frozenset(inputs.split("+"))
        bad = groups - set(INPUT_GROUPS)
        if bad or "V" not in groups or {"dFR", "dFRcont"} <= groups:
            raise ValueError(
                f"inputs {inputs!r} of {spec!r}: '+'-joined groups of {INPUT_GROUPS}, with V "
                "(and one of dFR, dFRcont)"
            )
    else:
        groups = frozenset({"V"} if method == "rotation" else {"V", "omega", "dFR"})
    if method == "rotation" and groups != {"V"}:
        raise ValueError(f"{spec!r}: rotation extrapolates the DG voltages (V) only")
    return Candidate(method, groups, parts)


def extrapolated_inputs(system: builder.System, groups) -> list[ExtrapolatedInput]:
    """The scalar inputs of the test microgrid that a candidate extrapolates.

    Parameters
    ----------
    system : System
    groups : set of str
        Of :data:`INPUT_GROUPS` (``V`` is the rotating inputs, not listed here).

    Returns
    -------
    list of ExtrapolatedInput
    """
    out = []
    t_s = builder.supervisor_sample_period(system)
    for c in system.connections:
        if "omega" in groups and c.dst == "sup" and c.dst_var.startswith("omega["):
            out.append(ExtrapolatedInput(c.dst, c.dst_var))
        elif "dFR" in groups and c.src == "sup" and c.dst_var == "dFR":
            out.append(ExtrapolatedInput(c.dst, c.dst_var, sample_period=t_s))
        elif "dFRcont" in groups and c.src == "sup" and c.dst_var == "dFR":
            out.append(ExtrapolatedInput(c.dst, c.dst_var))
        elif "I" in groups and c.dst == "net" and c.dst_var.startswith(("I_re[", "I_im[")):
            out.append(ExtrapolatedInput(c.dst, c.dst_var))
    return out


def make_master(system: builder.System, s: scenario.Scenario, cand: Candidate) -> Master:
    """The master of one run: the scenario's (``rotation``) or the candidate's.

    Parameters
    ----------
    system : System
    s : Scenario
    cand : Candidate

    Returns
    -------
    Master
    """
    if cand.method == "rotation":
        return builder.make_master(system, s.with_changes(extrapolation="phasor"))
    pc = cand.method.startswith("pc")
    extra = {"at_events_only": cand.method == "pc-events"} if pc else {}
    cls = PredictorCorrector if pc else Master
    if cand.method == "outder":
        cls = OutputDerivatives
        feeds = {(c.dst, c.dst_var): c.src_var for c in system.connections if c.src == "sup"}
        extra = {
            "source_unit": "sup",
            "sources": {(x.component, x.variable): feeds[(x.component, x.variable)]
                        for x in extrapolated_inputs(system, cand.inputs)
                        if x.variable == "dFR"},
        }  # fmt: skip
    args = builder.master_arguments(system, s) | {
        "rotating_inputs": builder.rotating_inputs(system),
        "engine": "python" if pc or cand.method == "outder" else s.engine,
        "extrapolation": "derotated" if pc or cand.method == "outder" else cand.method,
        "extrapolated_inputs": extrapolated_inputs(system, cand.inputs),
        "event_substeps": cand.parts,
    }
    return cls(**args, **extra)


def calls_per_step(m: Master, steps: int) -> float:
    """FMI calls per communication step of a run's stepping loop (events excluded).

    Parameters
    ----------
    m : Master
        After its run.
    steps : int

    Returns
    -------
    float
    """
    if isinstance(m, PredictorCorrector):
        return m.calls / max(steps, 1)
    if isinstance(m, OutputDerivatives):
        return m.calls_per_step
    plan = m.plan_text().splitlines()
    return sum(1 for x in plan if x != "events") + len(m.components)  # + one doStep each


@dataclass(frozen=True)
class Reference:
    """A reference solution: an ordering and a method at h_ref and h_ref / 2, Richardson
    extrapolated with the method's order."""

    ordering: str
    cand: Candidate
    order: int

    @property
    def name(self) -> str:
        return f"{self.ordering}:{self.cand.name}:{self.order}"


def parse_reference(spec: str) -> Reference:
    """``feedthrough:derotated:2`` as a :class:`Reference`.

    Parameters
    ----------
    spec : str

    Returns
    -------
    Reference
    """
    parts = spec.split(":")
    if len(parts) != 3 or parts[0] not in ORDERINGS or parts[2] not in ("1", "2"):
        raise ValueError(f"reference {spec!r} must be ORDERING:METHOD:ORDER (order 1 or 2)")
    return Reference(parts[0], parse_candidate(parts[1]), int(parts[2]))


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
    method: str = "rotation"  # the candidate's name
    calls: float = math.nan  # FMI calls per step
    max_err: float = math.nan  # Hz, against the first reference of another ordering/method
    t_max_err: float = math.nan  # s
    rms_err: float = math.nan  # Hz
    ref: str = ""  # the reference of max_err
    own_err: float = math.nan  # Hz, against the reference of the own ordering and method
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
    """The DGs' sub-step ``h_int`` in a built microgrid in seconds (the builder's, else the
    FMUs' own default; the two kinds must agree).

    Returns
    -------
    float
    """
    values = {
        kind: float(
            builder.MICROGRID_PARAMETERS.get(kind, {}).get("h_int")
            or fmus.start_values(kind)["h_int"]
        )
        for kind in DG_KINDS
    }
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
    cand: Candidate | None = None,
    ffc_sets=None,
    unit: float | None = None,
) -> Run:
    """Run the scenario at one step, ordering and method; the COI frequency on the grid.

    Parameters
    ----------
    scn : Scenario
    ordering : {"feedthrough", "jacobi"}
    step : float
        Communication step h in seconds.
    grid : float
        Sampling interval of the recorded frequency in seconds; 0: every communication
        point.
    h_int : float, optional
        The DG FMUs' sub-step in seconds (default: the FMUs' own).
    engine : {"compiled", "python"}, optional
        The engine of a ``rotation``, ``difference`` or ``derotated`` run (default: the
        scenario's; the predictor-corrector candidates run in the Python engine).
    cand : Candidate, optional
        The coupling method (default: ``rotation``).
    ffc_sets : optional
        The FFC design of the scenario (default: designed here, ``ffc.sets_for``).
    unit : float, optional
        The time unit of the sample numbers that index the result, in seconds (default:
        ``grid``; required when ``grid`` is 0); h must be a whole multiple of it.

    Returns
    -------
    Run
    """
    cand = cand or parse_candidate("rotation")
    unit = unit if unit is not None else grid
    if not unit > 0:
        raise ValueError("grid = 0 (every point) needs the unit of the sample numbers")
    s = scn.with_changes(
        step=step,
        ordering=ordering,
        decimation=decimation_for(step, grid) if grid > 0 else 1,
        record=("sup.f_coi",),
        engine=engine or scn.engine,
    )
    system = builder.build(s, ffc.sets_for(s) if ffc_sets is None else ffc_sets)
    if h_int is not None:
        dg = set(system.sg + system.ig)
        for comp in system.components:
            if comp.name in dg:
                comp.start = {**comp.start, "h_int": h_int}
    m = make_master(system, s, cand)
    res = m.run(s.stop_time, system.events)
    if not res.ok:
        raise RuntimeError(
            f"case {scn.case}, {cand.name}, {ordering}, h = {step * 1e3:g} ms: {res.error}"
        )
    t = res.data.index.to_numpy()
    k = np.rint(t / unit).astype(np.int64)
    if np.max(np.abs(k * unit - t)) > 1e-6 * unit:
        raise RuntimeError(f"h = {step} s: recorded times are off the {unit} s grid")
    freq = pd.Series(res.data["sup.f_coi"].to_numpy() * F0, index=k)
    hi = h_int if h_int is not None else default_substep()
    return Run(
        scn.case, ordering, step, hi, freq, res.steps, res.wall_time, m.engine, cand.name,
        calls_per_step(m, res.steps),
    )  # fmt: skip


def errors(
    freq: pd.Series, ref: pd.Series, unit: float, every: bool = True
) -> tuple[float, float, float]:
    """Largest absolute difference, its time, and rms difference of two frequency records.

    Parameters
    ----------
    freq, ref : pandas.Series
        Frequencies in Hz indexed by the sample number.
    unit : float
        The time unit of the sample numbers in seconds.
    every : bool
        Compare at every sample of ``freq`` (``ref`` must have them all); False: at the
        samples they share (a reference run against the extrapolated reference).

    Returns
    -------
    max_err, t_max_err, rms_err : float
        In Hz, s and Hz.
    """
    missing = freq.index.difference(ref.index)
    if every and len(missing):
        raise RuntimeError(
            f"{len(missing)} of {len(freq)} samples are not in the reference (first at "
            f"t = {missing[0] * unit:g} s)"
        )
    freq = freq.loc[freq.index.intersection(ref.index)]
    err = np.abs(freq.to_numpy() - ref.loc[freq.index].to_numpy())
    if not np.all(np.isfinite(err)):
        raise RuntimeError("non-finite frequency")
    j = int(np.argmax(err))
    return float(err[j]), float(freq.index[j] * unit), float(np.sqrt(np.mean(err**2)))


def extrapolated(fine: pd.Series, coarse: pd.Series, order: int = 1) -> pd.Series:
    """Richardson extrapolation ``(2^p f(h / 2) - f(h)) / (2^p - 1)`` of two runs.

    Parameters
    ----------
    fine, coarse : pandas.Series
        The runs at h / 2 and h; ``fine`` has every sample of ``coarse`` (the result has
        those of ``coarse``).
    order : int
        p, the order of the runs' error in h.

    Returns
    -------
    pandas.Series
    """
    if len(coarse.index.difference(fine.index)):
        raise RuntimeError("the two reference runs are on different grids")
    q = 2.0**order
    return (q * fine.loc[coarse.index] - coarse) / (q - 1.0)


def judge(run: Run, refs: dict[Reference, pd.Series]) -> tuple[Reference, Reference | None]:
    """The reference a run is compared with (the first of another ordering or method) and
    its own (same ordering and method), if any.

    Parameters
    ----------
    run : Run
    refs : dict of Reference to pandas.Series

    Returns
    -------
    (Reference, Reference or None)
    """
    own = next((r for r in refs if (r.ordering, r.cand.name) == (run.ordering, run.method)), None)
    other = next((r for r in refs if r is not own), None)
    if other is None:
        raise RuntimeError(f"no reference independent of {run.method}, {run.ordering}")
    return other, own


def compare(run: Run, refs: dict[Reference, pd.Series], unit: float) -> None:
    """Fill in the run's errors: against an independent reference, and its own.

    Parameters
    ----------
    run : Run
    refs : dict of Reference to pandas.Series
        The extrapolated references.
    unit : float
        The time unit of the sample numbers in seconds.
    """
    other, own = judge(run, refs)
    every = run.role != "ref. run"
    run.max_err, run.t_max_err, run.rms_err = errors(run.freq, refs[other], unit, every)
    run.ref = other.name
    run.own_err = errors(run.freq, refs[own], unit, every)[0] if own is not None else math.nan


def recommend(runs: list[Run], tol: float, attr: str = "max_err") -> float | None:
    """The largest step whose maximum error is below ``tol`` for every given run.

    Steps are taken in increasing order and the search stops at the first step that fails
    (a larger step that passes by chance after a failing one is not recommended).

    Parameters
    ----------
    runs : list of Run
        The compared runs of one case and method (reference runs and sub-step variants
        excluded); all of them must pass at a step.
    tol : float
        Error criterion in Hz.
    attr : str
        The error compared: ``"max_err"`` (against the independent reference) or
        ``"own_err"`` (against the own reference).

    Returns
    -------
    float or None
        The step in seconds, or None if even the smallest step fails.
    """
    best = None
    for h in sorted({r.step for r in runs}):
        at_h = [r for r in runs if r.step == h]
        if not at_h or any(not (getattr(r, attr) < tol) for r in at_h):
            break
        best = h
    return best


def fitted_order(runs: list[Run], floor: float) -> tuple[float, int]:
    """The log-log slope of error against h over the runs whose error is above ``floor``.

    Parameters
    ----------
    runs : list of Run
        One method and ordering at several steps.
    floor : float
        Errors at or below it (in Hz) are left out.

    Returns
    -------
    (float, int)
        The slope (nan with fewer than two steps) and the number of steps fitted.
    """
    pts = sorted((r.step, r.max_err) for r in runs if r.max_err > floor)
    if len(pts) < 2:
        return math.nan, len(pts)
    h, e = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    return float(np.polyfit(h, e, 1)[0]), len(pts)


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
                "method": r.method,
                "ordering": r.ordering,
                "h_ms": round(r.step * 1e3, 6),
                "h_int_ms": round(r.h_int * 1e3, 6),
                "role": r.role,
                "max_err_mHz": r.max_err * 1e3,
                "t_max_err_s": r.t_max_err,
                "rms_err_mHz": r.rms_err * 1e3,
                "ref": r.ref,
                "own_err_mHz": r.own_err * 1e3,
                "f_min_Hz": float(r.freq.min()),
                "wall_s": r.wall,
                "us_per_step": r.wall / r.steps * 1e6 if r.steps > 0 else math.nan,
                "calls_per_step": r.calls,
            }
        )
    return pd.DataFrame(rows)


HEADERS = {
    "case": "case",
    "method": "method",
    "ordering": "ordering",
    "h_ms": "h [ms]",
    "h_int_ms": "h_int [ms]",
    "role": "role",
    "max_err_mHz": "max |f - f_ref| [mHz]",
    "t_max_err_s": "at t [s]",
    "rms_err_mHz": "rms [mHz]",
    "ref": "reference",
    "own_err_mHz": "max vs own ref. [mHz]",
    "f_min_Hz": "f_min [Hz]",
    "wall_s": "wall [s]",
    "us_per_step": "us/step",
    "calls_per_step": "FMI calls/step",
}
FORMATS = {
    "case": "{:d}",
    "method": "{}",
    "ordering": "{}",
    "h_ms": "{:g}",
    "h_int_ms": "{:g}",
    "role": "{}",
    "max_err_mHz": "{:.4g}",
    "t_max_err_s": "{:.2f}",
    "rms_err_mHz": "{:.4g}",
    "ref": "{}",
    "own_err_mHz": "{:.4g}",
    "f_min_Hz": "{:.4f}",
    "wall_s": "{:.1f}",
    "us_per_step": "{:.1f}",
    "calls_per_step": "{:.0f}",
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
    align = ["---" if c in ("method", "ordering", "role", "ref") else "---:" for c in df.columns]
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
    ap.add_argument("--stop", type=float, default=None, help="stop time in s (the scenario's)")
    ap.add_argument("--cases", type=int, nargs="+", default=[2, 1], help="cases (default 2 1)")
    ap.add_argument(
        "--steps",
        type=float,
        nargs="+",
        default=[0.5, 1.0, 2.0, 5.0, 10.0],
        help="steps h compared with the references, in ms",
    )
    ap.add_argument(
        "--methods",
        nargs="+",
        default=["rotation", "difference", "derotated", "pc"],
        help="coupling methods METHOD[/INPUTS] (module docstring)",
    )
    ap.add_argument(
        "--orderings", nargs="+", choices=ORDERINGS, default=list(ORDERINGS), help="orderings"
    )
    ap.add_argument(
        "--refs",
        nargs="+",
        default=["feedthrough:derotated:2", "feedthrough:rotation:1"],
        help="references ORDERING:METHOD:ORDER (the first two's agreement is their error)",
    )
    ap.add_argument("--ref-step", type=float, default=0.05, help="reference step in ms (0.05)")
    ap.add_argument(
        "--ref-engine",
        choices=("python", "compiled"),
        default="compiled",
        help="engine of the references (default compiled: the same results as the Python "
        "engine, faster); the predictor-corrector candidates run in the Python engine",
    )
    ap.add_argument(
        "--substeps",
        type=float,
        nargs="*",
        default=[],
        help="DG sub-steps h_int studied, in ms (with the first method)",
    )
    ap.add_argument(
        "--substep-steps",
        type=float,
        nargs="*",
        default=[],
        help="steps h at which the DG sub-steps are studied, in ms",
    )
    ap.add_argument(
        "--grid",
        type=float,
        default=0.0,
        help="common sampling grid in ms; 0 (the default): every communication point of each "
        "run, compared with the references there",
    )
    ap.add_argument("--tol", type=float, default=1.0, help="error criterion in mHz (1)")
    ap.add_argument("--scenario", type=Path, default=ROOT / "scenarios" / "single_event.toml")
    ap.add_argument("--out", type=Path, default=None, help="folder for the CSV and Markdown")
    args = ap.parse_args(argv)

    grid = args.grid * 1e-3
    # the unit of the sample numbers: the grid, or the finer reference step (every point)
    unit = grid if grid > 0 else args.ref_step * 1e-3 / 2
    tol = args.tol * 1e-3
    h_ref = args.ref_step * 1e-3
    steps = sorted({h * 1e-3 for h in args.steps})
    cands = [parse_candidate(m) for m in args.methods]
    refs_spec = [parse_reference(r) for r in args.refs]
    if len(refs_spec) < 2:
        ap.error("--refs: at least two references (their agreement is their own error)")
    sub_default = default_substep()
    base = scenario.load(args.scenario)
    stop = args.stop if args.stop is not None else base.stop_time
    ops = ", ".join(
        f"{o.switch} {o.action}s at {o.time:g} s" for o in base.operations if o.time < stop
    )
    print(f"scenario {base.name} ({args.scenario.name}): {ops}; stop {stop:g} s")
    print(
        f"references: {', '.join(r.name for r in refs_spec)} (ordering:method:order), each "
        f"at h = {args.ref_step:g} and {args.ref_step / 2:g} ms, Richardson-extrapolated; "
        f"every run against the first reference of another ordering or method; "
        f"sup.f_coi x {F0:g} Hz "
        + (f"every {args.grid:g} ms" if grid > 0 else "at every communication point of a run")
        + f"; criterion {args.tol:g} mHz; DG "
        f"sub-step h_int = {sub_default * 1e3:g} ms unless the row says otherwise; runs under "
        f"test: {base.engine} engine (pc, pc-events, outder: python engine)"
    )
    all_runs: list[Run] = []
    lines: list[str] = []

    def ms(h):
        return "none of the steps" if h is None else f"{h * 1e3:g} ms"

    def log(msg):
        print(msg, file=sys.stderr, flush=True)

    for case in args.cases:
        why = case_available(case)
        # operations after the stop time are left out (a shortened study)
        ops_in = tuple(o for o in base.operations if o.time < stop)
        scn = base.with_changes(case=case, stop_time=stop, operations=ops_in)
        ref_runs: dict[tuple[Reference, float], Run] = {}
        sets = None
        if why is None:
            try:
                sets = ffc.sets_for(scn)
                for ref in refs_spec:
                    for h in (h_ref, h_ref / 2):
                        t0 = time.perf_counter()
                        r = run_one(
                            scn, ref.ordering, h, grid, engine=args.ref_engine, cand=ref.cand,
                            ffc_sets=sets, unit=unit,
                        )  # fmt: skip
                        r.role = "ref. run"
                        ref_runs[(ref, h)] = r
                        log(
                            f"  case {case} reference {ref.name} h = {h * 1e3:g} ms: "
                            f"{time.perf_counter() - t0:.1f} s"
                        )
            except Exception as exc:  # noqa: BLE001 - report and go on with other cases
                why = f"it does not run: {type(exc).__name__}: {exc}"
        if why is not None:
            print(f"\ncase {case}: not available yet: {why}")
            continue
        refs = {
            ref: extrapolated(
                ref_runs[(ref, h_ref / 2)].freq, ref_runs[(ref, h_ref)].freq, ref.order
            )
            for ref in refs_spec
        }
        r0, r1 = refs_spec[0], refs_spec[1]
        agree, t_agree, rms_agree = errors(refs[r0], refs[r1], unit)
        raw = errors(ref_runs[(r0, h_ref / 2)].freq, ref_runs[(r1, h_ref / 2)].freq, unit)[0]
        plan = [(c, o, h, None) for c in cands for o in args.orderings for h in steps]
        for h in sorted({x * 1e-3 for x in args.substep_steps}):
            for hi in sorted({x * 1e-3 for x in args.substeps}):
                if hi <= h * (1 + 1e-9) and abs(hi - sub_default) > 1e-12:
                    plan.append((cands[0], "feedthrough", h, hi))
        runs = []
        for cand, ordering, h, hi in plan:
            try:
                r = run_one(scn, ordering, h, grid, h_int=hi, cand=cand, ffc_sets=sets, unit=unit)
            except (RuntimeError, ValueError) as exc:
                log(f"  case {case} {cand.name} {ordering} h = {h * 1e3:g} ms: {exc}")
                lines.append(
                    f"case {case}: {cand.name}, {ordering}, h = {h * 1e3:g} ms failed: {exc}"
                )
                continue
            compare(r, refs, unit)
            runs.append(r)
            log(
                f"  case {case} {cand.name:>12s} {ordering:>11s} h = {h * 1e3:g} ms, h_int = "
                f"{r.h_int * 1e3:g} ms: max {r.max_err * 1e3:.4g} mHz, {r.wall:.1f} s"
            )
        for r in ref_runs.values():
            compare(r, refs, unit)
        lines.append(
            f"case {case}: the references {r0.name} and {r1.name} (each from "
            f"{args.ref_step:g} and {args.ref_step / 2:g} ms) differ by {agree * 1e3:.3g} mHz at "
            f"most (at t = {t_agree:.2f} s, rms {rms_agree * 1e3:.2g} mHz); their raw "
            f"{args.ref_step / 2:g} ms runs differ by {raw * 1e3:.3g} mHz"
        )
        main_runs = [r for r in runs if r.h_int == sub_default]
        for cand in cands:
            for o in args.orderings:
                mine = [r for r in main_runs if r.method == cand.name and r.ordering == o]
                if not mine:
                    continue
                slope, n = fitted_order(mine, 10 * agree)
                errs = ", ".join(f"{r.step * 1e3:g} ms: {r.max_err * 1e3:.4g}" for r in mine)
                lines.append(
                    f"case {case}: {cand.name}, {o}: max |f - f_ref| [mHz] {errs}; fitted "
                    f"order {slope:.2f} over {n} steps (error > 10 x the references' "
                    f"agreement); largest h below {args.tol:g} mHz: {ms(recommend(mine, tol))}"
                )
        for h in sorted({r.step for r in runs if r.h_int != sub_default}):
            at = sorted(
                (r for r in runs if r.ordering == "feedthrough" and r.step == h
                 and r.method == cands[0].name),
                key=lambda r: r.h_int,
            )  # fmt: skip
            errs = ", ".join(f"{r.h_int * 1e3:g} ms: {r.max_err * 1e3:.4g}" for r in at)
            lines.append(
                f"case {case}: DG sub-step at h = {h * 1e3:g} ms ({cands[0].name}, feedthrough), "
                f"max |f - f_ref| [mHz] by h_int: {errs}"
            )
        order_of = {c.name: k for k, c in enumerate(cands)}
        all_runs += sorted(ref_runs.values(), key=lambda r: (r.method, r.step))
        all_runs += sorted(
            runs,
            key=lambda r: (order_of[r.method], ORDERINGS.index(r.ordering), r.step, r.h_int),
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
