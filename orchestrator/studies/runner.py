"""``mgcosim run``: one scenario, its results, a plot and a metrics summary."""

from __future__ import annotations

import json
import math
from pathlib import Path

from orchestrator.analysis import ffc
from orchestrator.cosim import results, timeline
from orchestrator.cosim.files import json_ready, markdown_table
from orchestrator.cosim.master import Result
from orchestrator.microgrid import builder, metrics, scenario
from orchestrator.microgrid import results as network_tables
from orchestrator.studies import plots, provenance

__all__ = ["run_to_folder"]


def run_to_folder(
    path_or_scn, out: str | Path, progress: bool = True, csv: bool | None = None
) -> Result:
    """Run a scenario and write into ``out``: results.parquet (as the run goes), run.png,
    metrics.json and metrics.md (and error.json if an FMU failed, with the results up to
    the failure kept); results.csv when asked for; the network's tables (nodes.csv,
    operating_points.csv: :func:`orchestrator.microgrid.results.write_tables`).

    The metrics and the figure are computed from the results file a chunk at a time, so a
    long run is never held in memory whole.

    Parameters
    ----------
    path_or_scn : path or Scenario
    out : path
        Output folder (created).
    progress : bool
        Progress bar on the terminal.
    csv : bool, optional
        Also write results.csv (default: the scenario's ``csv``).

    Returns
    -------
    Result
        Streamed (:class:`~orchestrator.cosim.system.Result`: its ``data`` is read from
        results.parquet when asked for).
    """
    scn = path_or_scn if isinstance(path_or_scn, scenario.Scenario) else scenario.load(path_or_scn)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    result = ffc.run_with_ffcs(scn, out=out, progress=progress)
    timeline.mark("run end")
    if scn.csv if csv is None else csv:
        results.write_csv(result.path, out / results.CSV_FILE)
        timeline.mark("csv written")
    network_tables.write_tables(scn, result, out)
    m = metrics.of_run(scn, result)
    timeline.mark("metrics computed")
    summary = {
        "scenario": scn.name,
        # the code and the input that made this folder
        "mgcosim": provenance.version_info(),
        "scenario_sha256": provenance.scenario_digest(scn),
        "case": scn.case,
        "stop_time_s": scn.stop_time,
        "step_s": scn.step,
        "ordering": scn.ordering,
        "ffc_delay_s": scn.communication.delay,
        "settling_band_hz": metrics.SETTLING_BAND_HZ,
        "metrics": m,
        "units": metrics.METRIC_UNITS,
        "ok": result.ok,
        "error": result.error.to_dict() if result.error else None,
        "wall_time_s": result.wall_time,
        # of it, handing the recorded rows to results.parquet
        "write_time_s": result.write_time,
        "steps": result.steps,
        # FFC deliveries that would arrive after the stop time (not part of the run)
        "dropped_deliveries": result.notes.get("dropped_deliveries", 0),
    }
    (out / "metrics.json").write_text(json.dumps(json_ready(summary), indent=2))
    table = markdown_table(
        ["metric", "value", "unit"],
        [
            [k, "-" if v is None or not math.isfinite(v) else f"{v:.4g}", metrics.METRIC_UNITS[k]]
            for k, v in m.items()
        ],
    )
    lines = [f"# {scn.name}: case {scn.case}", "", scn.description, "", table]
    lines += [
        "",
        f"dT_set: time after each operation until |f - f0| stays within "
        f"+-{metrics.SETTLING_BAND_HZ} Hz (mean over the operations).",
    ]
    if result.error:
        lines += ["", f"**The run failed:** {result.error}"]
    (out / "metrics.md").write_text("\n".join(lines) + "\n")
    if result.rows > 1:
        ops = [op.time for op in scn.operations]
        plots.plot_run(
            result,
            out / "run.png",
            title=f"{scn.name}, case {scn.case}",
            f0=builder.microgrid_of(scn).f_hz,
            operations=ops,
        )
    timeline.mark("figure drawn")
    return result
