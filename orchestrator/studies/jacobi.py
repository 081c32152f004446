"""What an SSP importer's own algorithm (Jacobi, no input extrapolation) gets on the test
microgrid, per communication step: the measured table, the notes written into the SSD and
the ``mgcosim ssp export --help`` text.

A module of its own so the CLI can build its help without importing the microgrid and the
analysis (:mod:`orchestrator.studies.export` uses it to write the notes).
"""

from __future__ import annotations

import math
import textwrap

__all__ = [
    "JACOBI_COI_ERROR_MHZ",
    "JACOBI_TOL_MHZ",
    "SYSTEM_FMU_NOTE",
    "jacobi_error",
    "jacobi_step",
    "importer_notes",
    "help_epilog",
]


#: The COI-frequency error [mHz] that a Jacobi importer without input extrapolation gets,
#: per communication step [s]: libcosim 0.11 (libcosimpy 0.0.6) running the exported
#: single-event study (TSW4 closes at 5 s, SSW1 opens at 15 s, 25 s), max |f - f_ref| over
#: the run on a 10 ms grid against the reference of docs/convergence.md that is independent
#: of the Jacobi ordering (our master's feedthrough ordering with phasor extrapolation,
#: 2 f(0.05 ms) - f(0.1 ms)), for case 2 and case 1.  Printed by
#: ``benchmarks/bench_jacobi_importer.py`` (the command is in README.md).
JACOBI_COI_ERROR_MHZ: dict[float, dict[int, float]] = {
    5e-3: {2: 495.0, 1: 93.74},
    2e-3: {2: 318.7, 1: 61.86},
    1e-3: {2: 195.7, 1: 39.16},
    5e-4: {2: 110.5, 1: 22.54},
    1e-4: {2: 24.56, 1: 5.12},
    5e-5: {2: 12.45, 1: 2.604},
    2e-5: {2: 5.023, 1: 1.053},
    4e-6: {2: 1.009, 1: 0.2117},
    2.5e-6: {2: 0.6309, 1: 0.1324},
}
#: the criterion of docs/convergence.md [mHz]
JACOBI_TOL_MHZ = 1.0
#: what the system FMU is, for the notes
SYSTEM_FMU_NOTE = (
    "The system FMU (`mgcosim fmus system`) packs the same FMUs with the project's own "
    "master algorithm (feedthrough ordering, second-order input extrapolation, "
    "communication delays, events at exact times) into one FMI 2.0 Co-Simulation FMU: an "
    "importer that steps it at any step gets the project's results."
)


def jacobi_step(tol_mhz: float = JACOBI_TOL_MHZ) -> float | None:
    """The largest measured step at which a Jacobi importer meets ``tol_mhz`` in every case.

    Parameters
    ----------
    tol_mhz : float

    Returns
    -------
    float or None
        Seconds; None if no measured step does.
    """
    ok = [h for h, errs in JACOBI_COI_ERROR_MHZ.items() if max(errs.values()) < tol_mhz]
    return max(ok) if ok else None


def jacobi_error(step: float) -> dict:
    """The COI-frequency error a Jacobi importer gets at ``step`` on the single-event study.

    Measured at the steps of :data:`JACOBI_COI_ERROR_MHZ`; between two of them interpolated
    (log-log: the error is close to first order in h below 0.5 ms, err / h is 221-252
    mHz/ms in case 2 and 45-53 mHz/ms in case 1 there, and grows more slowly above);
    outside, scaled from the nearest measured step in proportion to h.

    Parameters
    ----------
    step : float
        Seconds, > 0.

    Returns
    -------
    dict
        ``{case: mHz}`` for cases 2 and 1, and ``"how"``: ``"measured"``, ``"interpolated"``
        or ``"scaled"``.
    """
    if not (math.isfinite(step) and step > 0):
        raise ValueError(f"step = {step!r} must be a positive number of seconds")
    table = sorted(JACOBI_COI_ERROR_MHZ.items())
    for h, errs in table:
        if math.isclose(h, step, rel_tol=1e-9):
            return {**errs, "how": "measured"}
    below = [(h, e) for h, e in table if h < step]
    above = [(h, e) for h, e in table if h > step]
    if below and above:
        (h0, e0), (h1, e1) = below[-1], above[0]
        w = math.log(step / h0) / math.log(h1 / h0)
        errs = {c: math.exp((1 - w) * math.log(e0[c]) + w * math.log(e1[c])) for c in e0}
        return {**errs, "how": "interpolated"}
    h0, e0 = below[-1] if below else above[0]
    return {**{c: e * step / h0 for c, e in e0.items()}, "how": "scaled"}


def _next_above(best: float) -> str:
    """'4 us fails: 1.015 mHz' for the measured step above the one that meets it."""
    above = sorted(h for h in JACOBI_COI_ERROR_MHZ if h > best)
    if not above:
        return "the largest measured step"
    errs = JACOBI_COI_ERROR_MHZ[above[0]]
    return f"{above[0] * 1e6:g} us gives {max(errs.values()):.4g} mHz"


def importer_notes(step: float, case: int | None = None) -> dict[str, str]:
    """What an SSP importer should know at ``step``: the notes written into the SSD.

    Parameters
    ----------
    step : float
        The exported step (s).
    case : int, optional
        The exported scenario's case (its figure is named first).

    Returns
    -------
    dict
        ``{"jacobi-importer": ..., "system-fmu": ...}``.
    """
    from orchestrator.microgrid.scenario import DEFAULT_STEP

    err = jacobi_error(step)
    cases = [c for c in (case, 2, 1) if c in (1, 2)]
    cases = list(dict.fromkeys(cases))
    figures = " and ".join(f"{err[c]:.4g} mHz in case {c}" for c in cases)
    how = {
        "measured": "measured",
        "interpolated": "interpolated between measured steps",
        "scaled": "scaled in proportion to h from the nearest measured step",
    }[err["how"]]
    best = jacobi_step()
    need = (
        f"the {JACOBI_TOL_MHZ:g} mHz criterion of docs/convergence.md needs h <= "
        f"{best * 1e6:g} us ({max(JACOBI_COI_ERROR_MHZ[best].values()):.4g} mHz there; "
        f"{_next_above(best)})"
        if best
        else f"no measured step meets the {JACOBI_TOL_MHZ:g} mHz criterion of docs/convergence.md"
    )
    jac = (
        f"A Jacobi importer without input extrapolation (libcosim, fmpy.ssp) stepping this "
        f"system at h = {step * 1e3:g} ms gets a COI frequency up to {figures} off the "
        "project's reference on the single-event study (TSW4 closes at 5 s, SSW1 opens at "
        f"15 s; libcosim runs, {how}); {need}.  `mgcosim run` (feedthrough ordering, "
        f"second-order input extrapolation) meets it at its default step, "
        f"{DEFAULT_STEP * 1e3:g} ms."
    )
    return {"jacobi-importer": jac, "system-fmu": SYSTEM_FMU_NOTE}


def help_epilog() -> str:
    """The ``mgcosim ssp export --help`` text on what a Jacobi importer gets per step."""
    rows = "\n".join(
        f"  {h * 1e3:>7g} ms " + "".join(f"{errs[c]:>9.4g}" for c in (2, 1))
        for h, errs in sorted(JACOBI_COI_ERROR_MHZ.items(), reverse=True)
    )
    best = jacobi_step()
    head = (
        "A Jacobi importer without input extrapolation (libcosim, fmpy.ssp) reads every "
        "input one step late and holds it over the step; `mgcosim run` does neither.  Its "
        "COI frequency on the single-event study is this far off the reference of "
        "docs/convergence.md (libcosim runs, benchmarks/bench_jacobi_importer.py):"
    )
    tail = (
        (
            f"The 1 mHz criterion needs --step {best:g} (s) or smaller. "
            if best
            else "No measured step meets the 1 mHz criterion. "
        )
        + "The SSD states the figure for its step (annotation org.mgcosim.note). "
        + SYSTEM_FMU_NOTE
    )
    conn = (
        "--connectors connected-inputs leaves the unconnected inputs out, for "
        "fmpy.ssp.simulate_ssp (see README.md)."
    )
    return (
        textwrap.fill(head, 88, break_on_hyphens=False)
        + "\n\n       step   case 2   case 1  [mHz]\n"
        + rows
        + "\n\n"
        + textwrap.fill(tail, 88, break_on_hyphens=False)
        + "\n\n"
        + textwrap.fill(conn, 88, break_on_hyphens=False)
    )
