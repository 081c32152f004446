"""The test microgrid of a scenario as an SSP 1.0 system (``mgcosim ssp export``).

The SSD with its FMUs in ``resources/`` and the switch operations in ``events.json``; how
libcosim runs it and what an SSP cannot carry: :mod:`orchestrator.cosim.interop`.
"""

from __future__ import annotations

import math
import os
import shutil
from pathlib import Path

from orchestrator.analysis import ffc
from orchestrator.cosim import interop, ssp
from orchestrator.cosim.master import Component
from orchestrator.microgrid import builder as microgrid
from orchestrator.microgrid import scenario
from orchestrator.studies.jacobi import (  # noqa: F401  (names of this module's API)
    JACOBI_COI_ERROR_MHZ,
    JACOBI_TOL_MHZ,
    help_epilog,
    importer_notes,
    jacobi_error,
    jacobi_step,
)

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
