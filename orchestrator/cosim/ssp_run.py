"""``mgcosim ssp run``: any SSP 1.0 system of Co-Simulation FMUs on the master, with its
results, a plot and a summary (``docs/ssp-run.md``).

:func:`load_system` reads the system (an ``.ssp`` archive is extracted under a work folder,
never next to it) and checks it against its FMUs: every connector the SSD declares is a
variable of the FMU with the same causality, type and unit, every connection joins an
output to an input of one kind and unit (:func:`~orchestrator.cosim.system.check_connections`).
:func:`run_ssp` runs it and writes into ``out``: ``results.parquet`` (every output of every
unit, a ``time`` column; written as the run goes, ``docs/results.md``), ``results.csv`` only
when asked for, ``run.png``, ``metrics.json`` / ``metrics.md`` (engine, ordering, step,
steps, wall time, the FMU floor where the engine measures it) and ``error.json`` when an
FMU call failed.

Examples
--------
>>> from orchestrator.cosim.fmus import fmu_path
>>> from orchestrator.cosim.system import Component
>>> from orchestrator.cosim import ssp
>>> import tempfile, pathlib
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> _ = ssp.write_ssd(d / "sys", [Component("sg", fmu_path("SynchronousGenerator"))], [],
...                   step=1e-3, stop_time=0.01)
>>> result, summary = run_ssp(d / "sys", d / "out")
>>> result.ok, summary["engine"], summary["steps"]
(True, 'compiled', 10)
"""

from __future__ import annotations

import json
import shutil
import tempfile
import time
from pathlib import Path

import pandas as pd

from orchestrator.cosim import interop, results, ssp, units
from orchestrator.cosim.master import ENGINES, ORDERINGS, Master
from orchestrator.cosim.system import Result, check_connections
from orchestrator.cosim.units import CONNECTABLE

__all__ = ["load_system", "check_connectors", "run_ssp", "plot_recorded"]


def check_connectors(system: ssp.SspSystem, infos: dict[str, units.UnitInfo]) -> None:
    """Every connector the SSD declares is a variable of its component's FMU, with the
    declared causality (``kind``), type and unit (where the SSD gives them).

    Raises
    ------
    ValueError
        Naming the component, the connector and what differs.
    """
    for comp, declared in system.connectors.items():
        info = infos[comp]
        fmu = Path(info.path).name
        for c in declared.values():
            el = info.elements.get(c.name)
            if el is None:
                raise ValueError(
                    f"component {comp}: connector {c.name!r} is not a variable of {fmu}"
                )
            if c.kind in ("input", "output", "parameter", "calculatedParameter"):
                if c.kind != el.causality:
                    raise ValueError(
                        f"component {comp}: connector {c.name!r} is declared {c.kind}, "
                        f"{fmu} has it as {el.causality}"
                    )
            if c.type is not None and c.type != el.kind:
                raise ValueError(
                    f"component {comp}: connector {c.name!r} is declared {c.type}, "
                    f"{fmu} has a {el.type}"
                )
            if c.unit and el.unit and c.unit != el.unit:
                raise ValueError(
                    f"component {comp}: connector {c.name!r} is declared in {c.unit!r}, "
                    f"{fmu} has it in {el.unit!r}"
                )


def load_system(path, workdir) -> tuple[ssp.SspSystem, dict[str, units.UnitInfo], list]:
    """Read an SSP (``.ssp``, ``.ssd`` or a folder with ``SystemStructure.ssd``), its FMUs
    (extracted under ``workdir``) and its ``events.json`` if there is one beside the SSD.

    Returns
    -------
    system : SspSystem
    infos : dict
        Component name -> :class:`~orchestrator.cosim.units.UnitInfo`.
    events : list of Event

    Raises
    ------
    ValueError
        For anything wrong with the system (the message names it).
    """
    system = ssp.read_ssd(path, workdir=workdir)
    if not system.components:
        raise ValueError(f"{path}: the system has no components")
    infos = {c.name: units.unit_info(c.name, c.fmu, workdir=workdir) for c in system.components}
    check_connectors(system, infos)
    check_connections(system.connections, infos)
    for c in system.components:
        for name in c.start:
            el = infos[c.name].element(c.name, name)
            if el.causality == "structuralParameter":
                raise ValueError(
                    f"component {c.name}: {name} is a structural parameter (configuration mode "
                    "is not supported)"
                )
    events = []
    if system.folder is not None and (system.folder / interop.EVENTS_FILE).is_file():
        events = interop.read_events(system.folder)
    return system, infos, events


def _record(system: ssp.SspSystem, infos) -> list[tuple[str, str]]:
    """Every output element of a connectable kind, by component in declaration order."""
    return [
        (c.name, name)
        for c in system.components
        for name, el in infos[c.name].elements.items()
        if el.causality == "output" and el.kind in CONNECTABLE
    ]


def run_ssp(
    path,
    out,
    stop: float | None = None,
    step: float | None = None,
    engine: str | None = None,
    ordering: str = "feedthrough",
    progress: bool = False,
    record_point: str = "mixed",
    csv: bool = False,
) -> tuple[Result, dict]:
    """Run an SSP system and write its results into ``out``.

    Parameters
    ----------
    path : path-like
        ``.ssp``, ``.ssd`` or a folder with ``SystemStructure.ssd``.
    out : path-like
        Output folder (created); nothing is written elsewhere (an ``.ssp`` and the FMUs are
        extracted into a work folder inside it, removed at the end).
    stop, step : float, optional
        Default: the SSD's ``DefaultExperiment`` stop time and its fixed-step annotation.
    engine : {"compiled", "python"}, optional
        Default: the compiled core (it takes every system the Python engine takes).
    ordering : {"feedthrough", "jacobi"}
    progress : bool
    record_point : {"mixed", "before-inputs", "after-inputs"}
        Where the Jacobi ordering records (:class:`~orchestrator.cosim.master.Master`).
    csv : bool
        Also write ``results.csv`` (from ``results.parquet``, a row group at a time).

    Returns
    -------
    result : Result
    summary : dict
        What ``metrics.json`` holds.

    Raises
    ------
    ValueError
        For a bad system or option (the message names it); an FMU failing during the run is
        not raised: ``result.error``, with the results up to it written.
    """
    if engine is not None and engine not in ENGINES:
        raise ValueError(f"engine = {engine!r} must be one of {ENGINES}")
    if ordering not in ORDERINGS:
        raise ValueError(f"ordering = {ordering!r} must be one of {ORDERINGS}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=".ssp-run-", dir=out))
    try:
        wall = time.perf_counter()
        system, infos, events = load_system(path, work)
        h = step if step is not None else system.step
        if h is None:
            raise ValueError(
                f"{path}: the SSD gives no step (no osp:FixedStepAlgorithm annotation): give --step"
            )
        t1 = stop if stop is not None else system.stop_time
        if t1 is None:
            raise ValueError(f"{path}: the SSD gives no stop time (DefaultExperiment): give --stop")
        dropped = [e for e in events if not (system.start_time <= e.time <= t1)]
        events = [e for e in events if system.start_time <= e.time <= t1]
        record = _record(system, infos)
        if engine is None:
            engine = "compiled"
        master = Master(
            system.components,
            system.connections,
            step=h,
            ordering=ordering,
            record=record,
            engine=engine,
            profile=engine == "compiled",
            progress=progress,
            record_point=record_point,
        )
        result = master.run(t1, events, start_time=system.start_time, out=out)
        total = time.perf_counter() - wall
    finally:
        units.forget(work)
        shutil.rmtree(work, ignore_errors=True)
    if csv:
        results.write_csv(result.path, out / results.CSV_FILE)
    floor = result.profile["floor_s"] if result.profile else None
    summary = {
        "system": system.name,
        "source": str(path),
        "units": {
            c.name: {"fmu": Path(infos[c.name].path).name, "fmi": infos[c.name].fmi_version}
            for c in system.components
        },
        "engine": engine,
        "ordering": ordering,
        "record_point": record_point,
        "step_s": h,
        "start_time_s": system.start_time,
        "stop_time_s": t1,
        "events": len(events),
        "events_after_stop": len(dropped),
        "steps": result.steps,
        "wall_time_s": result.wall_time,
        "write_time_s": result.write_time,
        "total_time_s": total,
        "fmu_floor_s": floor,
        "counts": result.counts,
        "ok": result.ok,
        "error": result.error.to_dict() if result.error else None,
    }
    (out / "metrics.json").write_text(json.dumps(summary, indent=2) + "\n")
    versions = ", ".join(f"{n}: FMI {u['fmi']}" for n, u in summary["units"].items())
    lines = [
        f"# {system.name or Path(path).name}",
        "",
        f"{len(system.components)} units ({versions}), {len(system.connections)} connections, "
        f"{len(events)} events"
        + (f" ({len(dropped)} more after the stop time)" if dropped else ""),
        "",
        "| quantity | value |",
        "| --- | --- |",
        f"| engine | {engine} |",
        f"| ordering | {ordering} |",
        f"| step h | {h:g} s |",
        f"| time | {system.start_time:g} s to {t1:g} s |",
        f"| steps | {result.steps} |",
        f"| wall time of the run | {result.wall_time:.4g} s |",
        "| FMU floor (time inside the units' calls) | "
        + (f"{floor:.4g} s |" if floor is not None else "not measured by the Python engine |"),
    ]
    if result.error:
        lines += ["", f"**The run failed:** {result.error}"]
    (out / "metrics.md").write_text("\n".join(lines) + "\n")
    if result.rows > 1:
        plot_recorded(result, out / "run.png", title=system.name or Path(path).name)
    return result, summary


def plot_recorded(
    data: pd.DataFrame | Result,
    path,
    title: str = "",
    max_panels: int = 12,
    max_lines: int = 8,
) -> Path:
    """One panel per component (its recorded variables against time), PNG.

    Each line is the min/max envelope of its values with one bin per pixel column
    (:func:`~orchestrator.cosim.results.envelope`): no peak is lost, and a streamed run is
    read from its file a chunk at a time.

    Parameters
    ----------
    data : pandas.DataFrame or Result
        Columns ``component.variable``, time index; or a run's result.
    path : path-like
    title : str
    max_panels : int
        Components beyond this many are left out (the title says how many).
    max_lines : int
        Variables of a component beyond this many are left out (its legend says how many).

    Returns
    -------
    Path
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups: dict[str, list[str]] = {}
    for col in data.columns:
        groups.setdefault(col.split(".", 1)[0], []).append(col)
    names = list(groups)[:max_panels]
    left_out = len(groups) - len(names)
    width_in, dpi = 9, 100
    # a figure, not the data (that is results.parquet): the min/max envelope of what is
    # drawn, one bin per pixel column, read a chunk at a time
    drawn = [c for n in names for c in groups[n][:max_lines]]
    if isinstance(data, pd.DataFrame):
        view = results.envelope([data[drawn]], len(data), width_in * dpi)
    else:
        view = data.decimated(drawn, width_in * dpi)
    fig, axes = plt.subplots(len(names), 1, figsize=(width_in, 1.2 + 1.9 * len(names)),
                             sharex=True, squeeze=False)  # fmt: skip
    t = view.index.to_numpy()
    for ax, name in zip(axes[:, 0], names, strict=True):
        cols = groups[name]
        for col in cols[:max_lines]:
            ax.plot(t, view[col].to_numpy(), lw=0.9, label=col.split(".", 1)[1])
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
        more = f" (+{len(cols) - max_lines} more)" if len(cols) > max_lines else ""
        ax.legend(fontsize=7, ncol=6, loc="upper right", title=more or None, title_fontsize=7)
    axes[-1, 0].set_xlabel("time [s]")
    if left_out:
        title = f"{title} ({left_out} more units not shown)"
    axes[0, 0].set_title(title)
    # fixed margins: tight_layout would draw every line once more to measure the labels
    fig.subplots_adjust(left=0.1, right=0.98, bottom=0.3 / len(names) + 0.02, top=0.97,
                        hspace=0.12)  # fmt: skip
    path = Path(path)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
