"""The test microgrid of a scenario as an SSP 1.0 system (``mgcosim ssp export``).

The SSD with its FMUs in ``resources/`` and the switch operations in ``events.json``; how
libcosim runs it and what an SSP cannot carry: :mod:`orchestrator.cosim.interop`.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from orchestrator.analysis import ffc
from orchestrator.cosim import fmus, interop, ssp
from orchestrator.cosim.master import Component
from orchestrator.microgrid import builder as microgrid
from orchestrator.microgrid import scenario

__all__ = ["export_ssp", "export_command"]


def export_ssp(scn, out: str | os.PathLike, pack: bool = False, system=None) -> Path:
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

    Returns
    -------
    Path
        The ``.ssp`` archive if ``pack``, else the ``SystemStructure.ssd`` file.

    Raises
    ------
    ValueError
        If the scenario has continuous disturbance signals (an SSP has no place for them).
    """
    if system is None:
        system = microgrid.build(scn, ffc.sets_for(scn))
    if system.signals:
        names = ", ".join(f"{s.component}.{s.variable}" for s in system.signals)
        raise ValueError(
            f"scenario {scn.name!r} drives {names} with time signals, which an SSP cannot "
            "carry; export a scenario without a disturbance"
        )
    out = Path(out)
    res = out / "resources"
    res.mkdir(parents=True, exist_ok=True)
    comps = []
    for c in system.components:
        kind = Path(c.fmu).stem
        target = res / f"{kind}.fmu"
        if not target.exists() or not os.path.samefile(target, fmus.fmu_path(kind)):
            shutil.copyfile(fmus.fmu_path(kind), target)
        comps.append(Component(c.name, Path("resources") / f"{kind}.fmu", dict(c.start)))
    ssd = ssp.write_ssd(
        out,
        comps,
        system.connections,
        scn.step,
        name=scn.name,
        stop_time=scn.stop_time,
        fmu_root=out,
    )
    interop.write_events(out / interop.EVENTS_FILE, system.events)
    if pack:
        return ssp.pack_ssp(out, out.with_name(out.name + ".ssp"))
    return ssd


def export_command(
    out: str | os.PathLike, scenario_file: str | os.PathLike | None = None, pack: bool = False
) -> Path:
    """What ``mgcosim ssp export OUT [--scenario FILE] [--pack]`` does.

    Parameters
    ----------
    out : path-like
        Destination folder (created if missing).
    scenario_file : path-like, optional
        Scenario TOML; by default the test microgrid as the faults left it (case 2, no
        switch operations).
    pack : bool
        Also write ``OUT.ssp``.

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
    return export_ssp(scn, out, pack=pack)
