"""The test microgrid of a scenario as an SSP 1.0 system (``mgcosim ssp export``).

The SSD with its FMUs in ``resources/`` and the switch operations in ``events.json``; how
libcosim runs it and what an SSP cannot carry: :mod:`orchestrator.cosim.interop`.
"""

from __future__ import annotations

import math
import os
import shutil
import textwrap
from pathlib import Path

from orchestrator.analysis import ffc
from orchestrator.cosim import interop, ssp
from orchestrator.cosim.master import Component
from orchestrator.microgrid import builder as microgrid
from orchestrator.microgrid import scenario

__all__ = [
    "export_ssp",
    "export_command",
    "JACOBI_COI_ERROR_MHZ",
    "JACOBI_TOL_MHZ",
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
    "master algorithm (feedthrough ordering, phasor extrapolation of the DG voltages, "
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
        f"15 s; libcosim runs, {how}); {need}.  `mgcosim run` (feedthrough ordering, phasor "
        "extrapolation) meets it at 0.5 ms."
    )
    return {"jacobi-importer": jac, "system-fmu": SYSTEM_FMU_NOTE}


def export_ssp(
    scn,
    out: str | os.PathLike,
    pack: bool = False,
    system=None,
    step: float | None = None,
    connectors: str = "all",
) -> Path:
    """Write the microgrid of a scenario as an SSP 1.0 system.

    Parameters
    ----------
    scn : Scenario
        Its system is built with :func:`orchestrator.microgrid.builder.build`.
    out : path-like
        Folder for ``SystemStructure.ssd``, ``resources/<Kind>.fmu`` and ``events.json``
        (created if missing).
    pack : bool
        Also zip the folder as ``OUT.ssp`` (next to it).
    system : microgrid.System, optional
        The scenario's system if it is built already (building takes seconds).
    step : float, optional
        The communication step written into the SSD (s); default the scenario's.  The stop
        time and every event must lie on its grid.
    connectors : {"all", "connected-inputs"}
        Every input and output of the FMUs as a connector, or every output and only the
        connected inputs (what ``fmpy.ssp.simulate_ssp`` needs, see
        :func:`orchestrator.cosim.ssp.to_ssd`).

    Returns
    -------
    Path
        The ``.ssp`` archive if ``pack``, else the ``SystemStructure.ssd`` file.

    Raises
    ------
    ValueError
        If the scenario has continuous disturbance signals (an SSP has no place for them),
        or for a step that is not positive or off which the stop time or an event lies.
    """
    step = scn.step if step is None else step
    if not (isinstance(step, int | float) and math.isfinite(step) and step > 0):
        raise ValueError(f"step = {step!r} must be a positive number of seconds")
    if system is None:
        system = microgrid.build(scn, ffc.sets_for(scn))
    if system.signals:
        names = ", ".join(f"{s.component}.{s.variable}" for s in system.signals)
        raise ValueError(
            f"scenario {scn.name!r} drives {names} with time signals, which an SSP cannot "
            "carry; export a scenario without a disturbance"
        )
    for what, t in [("stop_time", scn.stop_time)] + [
        (f"event {e.component}.{e.variable}", e.time) for e in system.events
    ]:
        k = round(t / step)
        if abs(k * step - t) > 1e-9 * max(step, abs(t)):
            raise ValueError(f"step = {step!r}: {what} at t = {t!r} s is not on its grid")
    out = Path(out)
    res = out / "resources"
    res.mkdir(parents=True, exist_ok=True)
    comps = []
    for c in system.components:
        kind = Path(c.fmu).stem
        target = res / f"{kind}.fmu"
        # the unit's own FMU: for another feeder, the Network and Supervisor sized for it
        if not target.exists() or not os.path.samefile(target, c.fmu):
            shutil.copyfile(c.fmu, target)
        comps.append(Component(c.name, Path("resources") / f"{kind}.fmu", dict(c.start)))
    ssd = ssp.write_ssd(
        out,
        comps,
        system.connections,
        step,
        name=scn.name,
        stop_time=scn.stop_time,
        fmu_root=out,
        connectors=connectors,
        annotations=importer_notes(step, scn.case),
    )
    interop.write_events(out / interop.EVENTS_FILE, system.events)
    if pack:
        return ssp.pack_ssp(out, out.with_name(out.name + ".ssp"))
    return ssd


def export_command(
    out: str | os.PathLike,
    scenario_file: str | os.PathLike | None = None,
    pack: bool = False,
    step: float | None = None,
    connectors: str = "all",
) -> Path:
    """What ``mgcosim ssp export OUT [--scenario FILE] [--step H] [--pack]`` does.

    Parameters
    ----------
    out : path-like
        Destination folder (created if missing).
    scenario_file : path-like, optional
        Scenario TOML; by default the test microgrid as the faults left it (case 2, no
        switch operations).
    pack : bool
        Also write ``OUT.ssp``.
    step : float, optional
        The step written into the SSD (s); default the scenario's.
    connectors : {"all", "connected-inputs"}
        See :func:`export_ssp`.

    Returns
    -------
    Path
        The ``.ssp`` archive if ``pack``, else ``OUT/SystemStructure.ssd``.

    Raises
    ------
    ScenarioError
        For a bad scenario file (a ValueError: the CLI prints it as one line).
    """
    scn = scenario.load(scenario_file) if scenario_file else scenario.Scenario(name="microgrid")
    return export_ssp(scn, out, pack=pack, step=step, connectors=connectors)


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
