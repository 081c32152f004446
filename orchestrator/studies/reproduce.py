"""``mgcosim reproduce``: every study of the paper and a report beside the paper's values.

Writes into OUT:

* ``single_event/`` -- cases 1-4 of the single-event study (TSW4 closes at 5 s, SSW1 opens
  at 15 s): Table V analog, Fig. 9 analog;
* ``restoration/`` -- cases 1-4 of the restoration scenario with RegD and PV: Table VI
  analog, Fig. 11 analog;
* ``fig8/`` -- the small-signal model against the co-simulation (Fig. 8 analog);
* ``robustness/`` -- the sweep over the FFC's model error e and delay dT_d (Fig. 12 analog):
  ratios of df_pk and df_rms of case 1 to cases 2, 3 and 4;
* ``analysis/`` -- the analyze job (Table I analog, Figs. 3-5 analogs);
* ``report.md`` and ``report.html`` (one page, figures inline) with every table, and the
  CSV/Parquet/JSON data behind every number; ``report.json`` with the summary, the version
  of the code and the hash of each study's scenario.

``quick=True`` runs a reduced version (shorter restoration scenario, a 3 x 3 robustness
grid on the single-event study) that finishes in minutes on 2 cores.  While it runs, one
line per study step on stderr says which runs, how many remain and the time left
(:mod:`orchestrator.studies.progress`).

With more than one worker (the default on a machine of two cores or more) a process of
its own beside the studies, from the start, takes what needs nothing of them, in the order
they are needed: the FFC designs of the two studies' case 1 (into the disk cache, where the
runs find them: the studies run their cases 2-4 first), Fig. 8's operations, the designs of
the Fig. 12 sweep and the analysis job (their lines give their own wall times), so that
the studies' process never imports python-control.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import importlib
import json
import multiprocessing
import os
import time
from pathlib import Path

import numpy as np
import pandas as pd

from orchestrator.cosim.files import json_ready
from orchestrator.microgrid import scenario
from orchestrator.studies import overrides, plots, provenance, runner
from orchestrator.studies.progress import Step, StudyProgress, duration
from orchestrator.studies.reproduce_report import (
    load_steps,
    robustness_stats,
    settling,
    write_report,
)

__all__ = ["reproduce", "study_lines"]

#: the studies, in the order they run, as the progress lines and the end name them
SINGLE_EVENT = "single-event study (Table V, Fig. 9)"
RESTORATION = "restoration scenario (Table VI, Fig. 11)"
FIG8 = "Fig. 8 (small-signal model against the co-simulation)"
ROBUSTNESS = "robustness (Fig. 12)"
ANALYSIS = "analysis (Table I, Figs. 3-5)"

# What the steps are expected to cost (wall seconds on 2 cores, measured on the development
# machine with a warm set-up cache); they only seed the estimate of the time left, which
# follows the measured speed from the first step on.
#: a run's wall seconds besides its steps (set-up, results, figure)
RUN_SETUP_S = 2.2
#: a run's wall seconds per simulated second
RUN_S_PER_SIM_S = 0.045
#: case 1's FFC designs (of each operation), besides its run
FFC_DESIGN_S = 3.0
#: a sweep's start: its worker processes and the set-up of its runs (FFC designs)
SWEEP_START_S = 8.0
#: one operation of Fig. 8 (its two runs and the linear model)
FIG8_S = 4.0
#: the analyze job, quick and full
ANALYSIS_S = {True: 15.0, False: 60.0}


def _scenario(name: str) -> scenario.Scenario:
    return scenario.shipped(name)


def _status(res) -> str:
    if res.ok:
        return "ok"
    t = getattr(res.error, "time", None)
    return "failed" + (f" at t = {t:.3f} s" if t is not None else "")


def _run_cost(scn: scenario.Scenario) -> float:
    return RUN_SETUP_S + RUN_S_PER_SIM_S * scn.stop_time


def _timed(target: str, *args, **kwargs) -> tuple:
    """``module:function`` called with the arguments, and its wall seconds: a task of the
    process beside the studies (its line gives that time, not the wait for it).  The
    function is named, not passed, so that its module (the analysis job's imports
    python-control) is imported only in the process that runs it."""
    module, _, name = target.partition(":")
    fn = getattr(importlib.import_module(module), name)
    t0 = time.perf_counter()
    return fn(*args, **kwargs), time.perf_counter() - t0


#: the order in which a study runs its cases: case 1 last, when its FFC designs computed
#: beside the studies are ready
CASE_ORDER = (2, 3, 4, 1)


def _cases(
    base: scenario.Scenario,
    out: Path,
    progress: bool,
    step=contextlib.nullcontext,
    designs: concurrent.futures.Future | None = None,
) -> tuple[pd.DataFrame, dict]:
    """Cases 1-4 of a scenario: the table (a failed run marked, its metrics NaN), the data.

    The cases run in :data:`CASE_ORDER`; ``designs`` (a future of
    :func:`~orchestrator.analysis.ffc.prepare`, the designs into the disk cache) is
    waited for before case 1.  ``step`` is entered around each case (a
    :meth:`StudyProgress.step`)."""
    rows, data = [], {}
    for case in CASE_ORDER:
        scn = base.with_changes(case=case)
        t0 = time.perf_counter()
        with step():
            if case == 1 and designs is not None:
                _wait_designs(designs)
            res = runner.run_to_folder(scn, out / f"case{case}", progress=progress)
        m = json.loads((out / f"case{case}" / "metrics.json").read_text())["metrics"]
        if not res.ok:  # a failed run has no metrics (metrics.of_run): NaN in the table
            m = dict.fromkeys(m, float("nan"))
        rows.append(
            {
                "case": case,
                **{k: float("nan") if v is None else v for k, v in m.items()},
                "ok": bool(res.ok),
                "status": _status(res),
                "error": None if res.ok else str(res.error),
                "wall_s": time.perf_counter() - t0,
            }
        )
        data[case] = res.data
    table = pd.DataFrame(rows).set_index("case").sort_index()
    return table, {f"Case {c}": data[c] for c in sorted(data)}


def _wait_designs(designs: concurrent.futures.Future) -> None:
    """Wait for the FFC designs computed beside the studies.  A failure there only means
    the run computes its designs itself (and reports what fails in them)."""
    try:
        designs.result()
    except Exception:  # noqa: BLE001 -- the run that needs the designs says what failed
        pass


def _labelled(runs: dict, table: pd.DataFrame) -> dict:
    """The runs keyed for a figure's legend: a failed run says so."""
    return {
        (
            label
            if table.loc[int(label.split()[1]), "ok"]
            else f"{label} ({table.loc[int(label.split()[1]), 'status']})"
        ): d
        for label, d in runs.items()
    }


def _robustness_spec(base: scenario.Scenario, e_values, d_values):
    """The Fig. 12 sweep of case 1 over a grid of :func:`_robustness_grid`."""
    from orchestrator.studies import sweep

    return sweep.SweepSpec(base, fixed={"case": 1}, grid={"e": e_values, "dT_d": d_values})


def _robustness_grid(quick: bool) -> tuple[scenario.Scenario, list[float], list[float]]:
    """The Fig. 12 sweep's base scenario and its grid of e and dT_d."""
    if quick:
        return _scenario("single_event"), [-0.8, 0.0, 0.8], [0.0, 0.2, 0.5]
    return (
        _scenario("restoration"),
        [float(round(x, 2)) for x in np.linspace(-0.8, 0.8, 9)],
        [float(round(x, 2)) for x in np.linspace(0.0, 0.5, 11)],
    )


def _robustness(
    out: Path,
    quick: bool,
    workers,
    scheduler,
    progress,
    step=contextlib.nullcontext,
    known: pd.DataFrame | None = None,
    designs: concurrent.futures.Future | None = None,
) -> tuple[pd.DataFrame, dict]:
    """The Fig. 12 sweep and its ratios to cases 2-4; ``known``: the table of a study of the
    same base scenario (cases 2-4 already run), else they are run here; ``designs``: a
    future of :func:`~orchestrator.analysis.ffc.prepare` of the sweep's runs, waited for
    before it starts."""
    from orchestrator.studies import sweep

    base, e_values, d_values = _robustness_grid(quick)
    grid = _robustness_spec(base, e_values, d_values)
    with step():
        if designs is not None:
            _wait_designs(designs)
        df = sweep.run_sweep(
            grid, out / "case1", workers=workers, scheduler=scheduler, progress=progress
        )
    if known is not None:
        ref = {
            c: {
                "df_pk": known.loc[c, "df_pk"],
                "df_rms": known.loc[c, "df_rms"],
                "status": "ok" if known.loc[c, "ok"] else known.loc[c, "status"],
            }
            for c in (2, 3, 4)
        }
    else:
        refs = sweep.SweepSpec(base, runs=[{"case": c} for c in (2, 3, 4)])
        with step():
            rf = sweep.run_sweep(
                refs, out / "reference", workers=workers, scheduler=scheduler, progress=progress
            )
        ref = {int(r["case"]): r for _, r in rf.iterrows()}
    ratios = df[["e", "dT_d", "status", "df_pk", "df_rms"]].copy()
    ratios.loc[ratios["status"] != "ok", ["df_pk", "df_rms"]] = np.nan
    for c in (2, 3, 4):
        for k in ("df_pk", "df_rms"):
            r = float(ref[c][k]) if ref[c]["status"] == "ok" else float("nan")
            ratios[f"{k} / case {c}"] = ratios[k] / r
    ratios.to_csv(out / "ratios.csv", index=False)
    info = {
        "base": base.name,
        "e": e_values,
        "dT_d": d_values,
        "runs": int(len(df)),
        "failed": int((df["status"] != "ok").sum()),
        "reference": {
            c: {k: float(ref[c][k]) for k in ("df_pk", "df_rms")} | {"status": ref[c]["status"]}
            for c in ref
        },
        "step_s": base.step,
        "ordering": base.ordering,
        "extrapolation": base.extrapolation,
    }
    plots.plot_fig12(ratios, e_values, d_values, out / "fig12.png")
    return ratios, info


def reproduce(
    out: str | Path,
    quick: bool = False,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
) -> dict:
    """Run every study and write the report.

    Parameters
    ----------
    out : path
        Output folder (created).
    quick : bool
        The reduced studies (minutes on 2 cores).
    workers : int, optional
        Local worker processes of the robustness sweep (default: one per core); more than
        one: the analysis job runs in a process of its own beside the other studies.
    scheduler : str, optional
        Dask scheduler address for the sweep (the analysis job then runs here, last).
    progress : bool
        One line per study step on stderr (which study, how many steps after it, the time
        left); on a terminal also the progress bars of the runs and sweeps.

    Returns
    -------
    dict
        The summary (also written to ``report.json``): the tables, the studies' data, the
        version of the code (``mgcosim``), the scenario hashes (``scenario_sha256``) and
        each study's wall time (``studies``, :func:`study_lines`).
    """
    if workers is not None and (
        isinstance(workers, bool) or not isinstance(workers, int) or workers < 1
    ):
        raise ValueError(f"workers = {workers} must be a positive integer")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    beside = None  # the process beside the studies (a spawned one: no fork of threads)
    if scheduler is None and (workers or os.cpu_count() or 1) > 1:
        beside = concurrent.futures.ProcessPoolExecutor(
            1, mp_context=multiprocessing.get_context("spawn")
        )
    try:
        summary = _reproduce(out, quick, workers, scheduler, progress, t_start, beside)
    except BaseException:
        if beside is not None:  # the failure is not held up by the analysis still running
            beside.shutdown(wait=False, cancel_futures=True)
        raise
    if beside is not None:
        beside.shutdown()
    return summary


def _reproduce(out, quick, workers, scheduler, progress, t_start, beside) -> dict:
    """:func:`reproduce` with the process beside the studies (None: all of it here)."""
    from orchestrator.analysis import ffc, smallsignal
    from orchestrator.cosim.cache import cache_dir

    se = _scenario("single_event")
    rs = _scenario("restoration")
    if quick:
        rs, _ = overrides.shortened(rs, 55.0)
    rob_base, e_values, d_values = _robustness_grid(quick)
    # the process beside, in the order the studies need them: the designs of the two
    # studies' case 1 (only worth it through the disk cache), Fig. 8's operations, the
    # designs of the Fig. 12 sweep, the analysis job
    se_designs = rs_designs = rob_designs = analysis = None
    fig8_jobs: dict = {}
    if beside is not None:
        cached = cache_dir() is not None
        if cached:
            se_designs = beside.submit(ffc.prepare, [se.with_changes(case=1)])
            rs_designs = beside.submit(ffc.prepare, [rs.with_changes(case=1)])
        fig8_jobs = {
            name: beside.submit(_timed, f"{smallsignal.__name__}:compare_operation", *op)
            for name, op in smallsignal.FIG8_OPERATIONS.items()
        }
        if cached:
            spec = _robustness_spec(rob_base, e_values, d_values)
            rob_designs = beside.submit(ffc.prepare, [r.scenario for r in spec.expand()])
        analysis = beside.submit(
            _timed, "orchestrator.analysis.analyze:analyze", out / "analysis", quick, progress=False
        )
    # the study whose scenario is Fig. 12's base: its cases 2-4 are Fig. 12's references
    rob_known = next(
        (
            name
            for name, scn in (("single_event", se), ("restoration", rs))
            if provenance.scenario_digest(scn) == provenance.scenario_digest(rob_base)
        ),
        None,
    )
    prog = StudyProgress(
        _plan(
            se,
            rs,
            rob_base,
            len(e_values) * len(d_values),
            quick,
            workers,
            scheduler,
            rob_known is None,
        ),  # fmt: skip
        enabled=progress,
    )
    bars = prog.bars  # the runs' and sweeps' own bars on a terminal only
    summary: dict = {
        "quick": quick,
        "mgcosim": provenance.version_info(),
        "scenario_sha256": {
            "single_event": provenance.scenario_digest(se),
            "restoration": provenance.scenario_digest(rs),
            "robustness": provenance.scenario_digest(rob_base),
        },
        "workers": workers,
        "scheduler": scheduler,
    }

    # Table V, Fig. 9
    table_v, runs_v = _cases(se, out / "single_event", bars, prog.step, se_designs)
    table_v.to_csv(out / "single_event" / "table_v.csv")
    plots.plot_cases(
        _labelled(runs_v, table_v),
        out / "single_event" / "fig9.png",
        title="single-event study: cases 1-4",
    )
    summary["table_v"] = table_v.to_dict(orient="index")

    # Table VI, Fig. 11
    table_vi, runs_vi = _cases(rs, out / "restoration", bars, prog.step, rs_designs)
    table_vi.to_csv(out / "restoration" / "table_vi.csv")
    plots.plot_cases(
        _labelled(runs_vi, table_vi),
        out / "restoration" / "fig11.png",
        title=f"restoration scenario (0-{rs.stop_time:g} s): cases 1-4",
    )
    summary["table_vi"] = table_vi.to_dict(orient="index")

    # what the report says about the runs, from their data
    # (a failed run's data says nothing about its case)
    studies = {"single_event": (se, runs_v, table_v), "restoration": (rs, runs_vi, table_vi)}
    summary["settling"] = {
        study: {c: settling(runs[f"Case {c}"], scn) for c in (1, 2) if table.loc[c, "ok"]}
        for study, (scn, runs, table) in studies.items()
    }
    summary["load_steps"] = load_steps(runs_v["Case 2"], se) if table_v.loc[2, "ok"] else []

    # Fig. 8
    fig8 = {}
    (out / "fig8").mkdir(exist_ok=True)
    for name, (sw, action, start) in smallsignal.FIG8_OPERATIONS.items():
        with prog.step():
            if name in fig8_jobs:
                (cosim, lin, figs), own_wall = fig8_jobs[name].result()
            else:
                cosim, lin, figs = smallsignal.compare_operation(sw, action, start)
        if name in fig8_jobs:
            prog.wall[-1] = own_wall  # it ran beside the others: its own time, not the wait
        fig8[name] = (cosim, lin, figs)
        key = name.replace(" ", "_")
        cosim.to_csv(out / "fig8" / f"{key}_cosim.csv")
        lin.to_csv(out / "fig8" / f"{key}_linear.csv")
    smallsignal.plot_fig8(fig8, out / "fig8" / "fig8.png")
    summary["fig8"] = {name: v[2] for name, v in fig8.items()}

    # Fig. 12
    # Fig. 12's cases 2-4 are those of the study of the same scenario, when there is one
    known = {"single_event": table_v, "restoration": table_vi}.get(rob_known)
    ratios, rob = _robustness(
        out / "robustness", quick, workers, scheduler, bars, prog.step, known, rob_designs
    )
    if rob_known is not None:
        rob["reference_from"] = rob_known
    rob["stats"] = robustness_stats(ratios, rob["e"], rob["dT_d"])
    summary["robustness"] = rob

    # Table I, Figs. 3-5
    if analysis is None:
        from orchestrator.analysis import analyze

        with prog.step():
            summary["analysis"] = analyze.analyze(out / "analysis", quick=quick, progress=bars)
    else:
        with prog.step():
            summary["analysis"], own_wall = analysis.result()
        prog.wall[-1] = own_wall  # it ran beside the others: its own time, not the wait
    summary["wall_time_s"] = time.perf_counter() - t_start
    summary["studies"] = prog.studies()
    write_report(out, summary, table_v, table_vi, ratios, rs, se=se)
    (out / "report.json").write_text(json.dumps(json_ready(summary), indent=2))
    return summary


def _plan(
    se, rs, rob_base, n_grid: int, quick: bool, workers, scheduler, references: bool = True
) -> list[Step]:
    """The steps of :func:`reproduce` in the order it runs them, with their expected cost
    (``references``: Fig. 12's cases 2-4 are run as a sweep of their own)."""
    from orchestrator.analysis import smallsignal

    pool = 1 if scheduler else max(1, workers or os.cpu_count() or 1)
    ffc = {1: FFC_DESIGN_S}
    steps = [Step(SINGLE_EVENT, f"case {c}", _run_cost(se) + ffc.get(c, 0)) for c in CASE_ORDER]
    steps += [Step(RESTORATION, f"case {c}", _run_cost(rs) + ffc.get(c, 0)) for c in CASE_ORDER]
    steps += [Step(FIG8, name, FIG8_S) for name in smallsignal.FIG8_OPERATIONS]
    sweeps = [(f"case 1 over the e x dT_d grid, {n_grid} runs", n_grid)]
    sweeps += [("cases 2-4", 3)] if references else []
    for label, n in sweeps:
        steps.append(
            Step(ROBUSTNESS, label, SWEEP_START_S + n * _run_cost(rob_base) / min(pool, n))
        )
    steps.append(Step(ANALYSIS, "quick" if quick else "full", ANALYSIS_S[quick]))
    return steps


def study_lines(summary: dict) -> list[str]:
    """One line per study of a :func:`reproduce` summary: its name and wall time."""
    return [f"{x['study']}: {duration(x['wall_s'])}" for x in summary.get("studies", [])]
