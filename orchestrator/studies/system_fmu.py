"""The test microgrid of a scenario as one system FMU (``mgcosim fmus system``).

The generic writer is :func:`orchestrator.cosim.system_fmu.write_system_fmu`; this module
decides what the microgrid's FMU holds: the system :func:`orchestrator.microgrid.builder.build`
makes of the scenario, with the FFCs of case 1 that the analysis designs
(:func:`orchestrator.analysis.ffc.sets_for`, as for ``mgcosim run``), so that the FMU stepped
by any importer reproduces ``mgcosim run`` of the same scenario.  The FMU is FMI 2.0 or FMI
3.0 (``--fmi``); the units inside are by default of the system FMU's version (the FMI 3.0
builds of the four kinds inside an FMI 3.0 system FMU, ``--unit-fmi`` to choose), and give
the same results either way.

Its variables:

- outputs: ``sup.f_coi`` (COI frequency, Hz), every SG's ``P_m`` and ``P_e``, every IG's
  ``P_IG``, and the node voltages the scenario records (``net.Vmag[k]``; all of them with the
  default record);
- inputs (used with ``schedule = false``): the switch commands ``net.sw[k]`` and the
  Supervisor's NR-initiating slot inputs ``sup.nr[j]``;
- parameters: the Supervisor's FFC slot coefficients ``sup.S_num/S_den/H_num/H_den[...]`` and
  commits ``sup.op_id[j]`` (the slot protocol of fmus/Supervisor/README.md), ``schedule``,
  ``link_delay`` (the FFC delay dT_d) and ``delay[k]`` of each connection.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from orchestrator.analysis import ffc
from orchestrator.cosim.fmus import element_names
from orchestrator.cosim.system import unit_info
from orchestrator.cosim.system_fmu import write_system_fmu
from orchestrator.microgrid import builder as microgrid
from orchestrator.microgrid import scenario

__all__ = ["microgrid_system_fmu", "system_fmu_command"]

_SLOT_PARAMETER = re.compile(r"(S_num|S_den|H_num|H_den)\[|op_id\[")


def microgrid_system_fmu(scn, out: str | os.PathLike, system=None, fmi_version: int = 2) -> Path:
    """Write the microgrid of a scenario as one FMI 2.0 or 3.0 Co-Simulation FMU.

    Parameters
    ----------
    scn : orchestrator.microgrid.scenario.Scenario
        Its ``fmi_version`` picks the unit FMUs inside.
    out : path-like
        The ``.fmu`` file.
    system : orchestrator.microgrid.builder.System, optional
        The scenario's system if it is built already.
    fmi_version : {2, 3}
        The system FMU's API.

    Returns
    -------
    Path
    """
    if system is None:
        system = microgrid.build(scn, ffc.sets_for(scn))
    comps = {c.name: c for c in system.components}
    outputs = [("sup", "f_coi")]
    outputs += [(g, v) for g in system.sg for v in ("P_m", "P_e")]
    outputs += [(i, "P_IG") for i in system.ig]
    outputs += [(c, v) for c, v in system.record if c == "net" and v.startswith("Vmag[")]
    net = unit_info("net", comps["net"].fmu).md
    sup = unit_info("sup", comps["sup"].fmu).md
    # by element (an FMI 3.0 array's are x[k], x[i,j,k]: the FMI 2.0 scalars' names)
    inputs = [("net", n) for v in net.modelVariables for n in element_names(v)
              if n.startswith("sw[")]  # fmt: skip
    inputs += [("sup", n) for v in sup.modelVariables for n in element_names(v)
               if n.startswith("nr[")]  # fmt: skip
    parameters = [
        ("sup", n)
        for v in sup.modelVariables
        if v.causality == "parameter"
        for n in element_names(v)
        if _SLOT_PARAMETER.match(n)
    ]
    delivered = {id(e) for d in system.deliveries for e in d.events}
    events = [e for e in system.events if id(e) not in delivered]
    name = re.sub(r"[^A-Za-z0-9_]", "_", scn.name)
    return write_system_fmu(
        out,
        system.components,
        system.connections,
        scn.step,
        ordering=scn.ordering,
        record=system.record,
        events=events,
        deliveries=system.deliveries,
        signals=system.signals,
        **microgrid.coupling(system, scn),
        outputs=outputs,
        inputs=inputs,
        parameters=parameters,
        link_delay=scn.communication.delay,
        stop_time=scn.stop_time,
        name=f"{scn.name} (case {scn.case})",
        model_identifier=f"mgcosim_{name}",
        description=f"The test microgrid of scenario {scn.name!r}, case {scn.case}: "
        f"{scn.description}. Internal step {scn.step} s, ordering {scn.ordering}, "
        f"extrapolation {scn.extrapolation}, FMI {scn.fmi_version}.0 units; the switch "
        "operations and FFC deliveries apply inside at their exact times (schedule = true).",
        fmi_version=fmi_version,
    )


def system_fmu_command(
    scenario_file: str | os.PathLike,
    out: str | os.PathLike,
    case: int | None = None,
    fmi_version: int = 2,
    unit_fmi_version: int | None = None,
) -> Path:
    """What ``mgcosim fmus system SCENARIO.toml [--case N] [--fmi 2|3] [--unit-fmi 2|3]
    OUT.fmu`` does.

    Parameters
    ----------
    scenario_file : path-like
    out : path-like
    case : int, optional
        Overrides the scenario's case.
    fmi_version : {2, 3}
        The system FMU's API.
    unit_fmi_version : {2, 3}, optional
        The unit FMUs inside (default: ``fmi_version``).

    Returns
    -------
    Path
    """
    scn = scenario.load(scenario_file)
    if case is not None:
        scn = scn.with_changes(case=case)
    units = fmi_version if unit_fmi_version is None else unit_fmi_version
    return microgrid_system_fmu(scn.with_changes(fmi_version=units), out, fmi_version=fmi_version)
