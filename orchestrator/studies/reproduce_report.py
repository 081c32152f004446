"""The report of ``mgcosim reproduce``: our numbers beside the paper's.

Tables V and VI and Figs. 8 and 12 beside the paper's, and every percentage, comparison and
conclusion computed from them, built once as a document (:func:`build_report`) and written
as ``report.md`` and ``report.html`` (:func:`write_report`)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from orchestrator.microgrid import metrics, scenario
from orchestrator.microgrid.network import S_BASE_MVA
from orchestrator.studies import provenance
from orchestrator.studies.progress import duration
from orchestrator.studies.report_doc import (
    Bullets,
    Document,
    Figure,
    Heading,
    Paragraph,
    Table,
    to_markdown,
)
from orchestrator.studies.report_html import to_html

__all__ = [
    "PAPER_TABLE_V",
    "PAPER_TABLE_VI",
    "PAPER_FIG12_CLAIM",
    "CHANGE_FORMULA",
    "change_pct",
    "paper_percentages",
    "settling",
    "load_steps",
    "robustness_stats",
    "build_report",
    "write_report",
]

PAPER_TABLE_V = {
    1: {"df_pk": 0.11, "df_rms": 0.02, "dT_set": 2.89},
    2: {"df_pk": 0.81, "df_rms": 0.19, "dT_set": 5.91},
    3: {"df_pk": 0.69, "df_rms": 0.08, "dT_set": 6.89},
    4: {"df_pk": 0.60, "df_rms": 0.16, "dT_set": 8.73},
}
PAPER_TABLE_VI = {
    1: {"df_pk": 0.134, "df_rms": 0.026, "dPM_rms": 0.163, "dPIG_rms": 0.160},
    2: {"df_pk": 0.825, "df_rms": 0.183, "dPM_rms": 0.130, "dPIG_rms": 0.126},
    3: {"df_pk": 0.716, "df_rms": 0.159, "dPM_rms": 0.147, "dPIG_rms": 0.145},
    4: {"df_pk": 0.613, "df_rms": 0.163, "dPM_rms": 0.118, "dPIG_rms": 0.142},
}


#: the paper's conclusion from its Fig. 12
PAPER_FIG12_CLAIM = (
    "case 1 stays below cases 2, 3 and 4 over the whole grid (e in [-0.8, 0.8], dT_d in [0, 0.5] s)"
)
#: how every percentage of the report is formed from case 1 (c1) and case 2 (c2)
CHANGE_FORMULA = "(c1 - c2) / c2"


def change_pct(c1: float, c2: float) -> float:
    """100 (c1 - c2) / c2: the change of case 1 relative to case 2, in percent.

    A cut is its negative, 100 (1 - c1 / c2).  NaN when either value is NaN (a failed run).

    Parameters
    ----------
    c1, c2 : float

    Returns
    -------
    float
    """
    return float(100.0 * (c1 - c2) / c2)


def paper_percentages() -> dict[str, dict[str, float]]:
    """The paper's percentages, computed from its Tables V and VI.

    Returns
    -------
    dict
        ``table_v_cut`` and ``table_vi_cut``: 100 (1 - c1 / c2) of df_pk and df_rms (they
        equal the paper's printed 86.4 / 89.5 % and 83.8 / 85.8 %); ``table_vi_change``:
        :func:`change_pct` of dPM_rms and dPIG_rms (+25.4 % and +27.0 %, the formula of our
        figures); ``table_vi_change_printed``: 100 (c1 - c2) / c1, which gives the +20.2 %
        and +21.3 % that the paper's text prints.
    """
    v, vi = PAPER_TABLE_V, PAPER_TABLE_VI
    stress = ("dPM_rms", "dPIG_rms")
    return {
        "table_v_cut": {k: -change_pct(v[1][k], v[2][k]) for k in ("df_pk", "df_rms")},
        "table_vi_cut": {k: -change_pct(vi[1][k], vi[2][k]) for k in ("df_pk", "df_rms")},
        "table_vi_change": {k: change_pct(vi[1][k], vi[2][k]) for k in stress},
        "table_vi_change_printed": {
            k: float(100.0 * (vi[1][k] - vi[2][k]) / vi[1][k]) for k in stress
        },
    }


def _op_label(op) -> str:
    return f"{op.action} {op.switch}"


def _windows(scn: scenario.Scenario) -> list[tuple[str, float, float]]:
    """(label, t_op, t_next) of every operation: up to the next operation or the end."""
    ops = sorted(scn.operations, key=lambda o: o.time)
    ends = [o.time for o in ops[1:]] + [scn.stop_time]
    return [(_op_label(o), o.time, t1) for o, t1 in zip(ops, ends, strict=True)]


def settling(data: pd.DataFrame, scn: scenario.Scenario, f0: float = 60.0) -> list[dict]:
    """Per operation: settling time and whether f settled before the next operation.

    Parameters
    ----------
    data : DataFrame
        A run's results (``sup.df``).
    scn : Scenario
        The run's scenario (its operations and stop time).
    f0 : float

    Returns
    -------
    list of dict
        ``operation`` ("close TSW4"), ``time``, ``window_s`` (to the next operation or the
        end), ``dT_set_s`` (:func:`orchestrator.microgrid.metrics.compute` over the window,
        up to the last sample before the next operation: about the window's length when f
        has not settled) and ``settled`` (|f - f0| is inside the band
        +-``metrics.SETTLING_BAND_HZ`` at the window's last sample); operations whose
        window the data does not reach to its end are left out.
    """
    rows = []
    t = data.index.to_numpy(dtype=float)
    windows = _windows(scn)
    for k, (label, t0, t1) in enumerate(windows):
        # up to the last sample before the next operation (the sample at its time may
        # already show it), or to the end
        last_window = k == len(windows) - 1
        inside = (t >= t0) & ((t <= t1) if last_window else (t < t1))
        if not inside.any() or t[-1] < t1 - 1e-9:
            continue
        m = metrics.compute(data, f0=f0, operations=[t0], window=(t0, t[inside][-1]))
        last = abs(float(data["sup.df"].to_numpy()[inside][-1])) * f0
        rows.append(
            {
                "operation": label,
                "time": float(t0),
                "window_s": float(t1 - t0),
                "dT_set_s": float(m["dT_set"]),
                "settled": bool(last <= metrics.SETTLING_BAND_HZ),
            }
        )
    return rows


def load_steps(data: pd.DataFrame, scn: scenario.Scenario) -> list[dict]:
    """The load each operation restores or sheds: ``net.P_load`` just after minus just before.

    Parameters
    ----------
    data : DataFrame
        A run's results (``net.P_load``, pu of S_base).
    scn : Scenario

    Returns
    -------
    list of dict
        ``operation``, ``time``, ``dP_load_pu`` (the last sample before the operation to the
        first after it); empty without ``net.P_load``.
    """
    if "net.P_load" not in data:
        return []
    t = data.index.to_numpy(dtype=float)
    p = data["net.P_load"].to_numpy(dtype=float)
    rows = []
    for label, t0, _ in _windows(scn):
        before, after = np.flatnonzero(t < t0), np.flatnonzero(t > t0)
        if before.size and after.size:
            rows.append(
                {
                    "operation": label,
                    "time": float(t0),
                    "dP_load_pu": float(p[after[0]] - p[before[-1]]),
                }
            )
    return rows


def robustness_stats(ratios: pd.DataFrame, e_values, d_values) -> list[dict]:
    """Where case 1 beats cases 2, 3 and 4 on the Fig. 12 grid, per metric.

    Parameters
    ----------
    ratios : DataFrame
        One row per case-1 run: ``e``, ``dT_d`` and the columns ``"df_pk / case 2"``, ...
        (NaN for a failed run).
    e_values, d_values : sequence of float
        The grid.

    Returns
    -------
    list of dict
        For case 2, 3, 4 and metric df_pk, df_rms: ``n`` (completed runs), ``failed``,
        ``below`` and ``below_pct`` (runs with a ratio < 1, of the completed ones),
        ``wins_up_to_s`` (the largest dT_d such that at it and at every smaller delay of the
        grid the ratio is < 1 for every e; a failed run counts as not won; None if case 1
        loses already at the smallest delay), ``max`` and ``max_at`` (e, dT_d).
    """
    out = []
    d_sorted = sorted(float(d) for d in d_values)
    for c in (2, 3, 4):
        for k in ("df_pk", "df_rms"):
            col = f"{k} / case {c}"
            grid = ratios.pivot_table(index="e", columns="dT_d", values=col, dropna=False)
            grid = grid.reindex(index=list(e_values), columns=list(d_values))
            vals = ratios[col].to_numpy(dtype=float)
            done = np.isfinite(vals)
            below = int((vals[done] < 1).sum())
            wins = None
            for d in d_sorted:
                column = grid[d].to_numpy(dtype=float) if d in grid.columns else np.array([])
                if column.size == len(e_values) and np.all(column < 1):
                    wins = d
                else:
                    break
            row = {
                "case": c,
                "metric": k,
                "n": int(done.sum()),
                "failed": int((~done).sum()),
                "below": below,
                "below_pct": 100.0 * below / done.sum() if done.any() else float("nan"),
                "wins_up_to_s": wins,
                "max": float("nan"),
                "max_at": None,
            }
            if done.any():
                j = int(np.nanargmax(vals))
                row["max"] = float(vals[j])
                row["max_at"] = (float(ratios["e"].iloc[j]), float(ratios["dT_d"].iloc[j]))
            out.append(row)
    return out


def _beside(ours: pd.DataFrame, paper: dict, keys: list[str]) -> pd.DataFrame:
    out = pd.DataFrame(index=ours.index)
    for k in keys:
        out[f"{k} (ours)"] = ours[k]
        out[f"{k} (paper)"] = [paper[c][k] for c in ours.index]
    if "status" in ours:
        out["run"] = ours["status"]
    return out


def _cut(t: pd.DataFrame, key: str) -> float:
    return -change_pct(t.loc[1, key], t.loc[2, key])


def _num(x, spec: str = ".4g") -> str:
    """A plain number (numpy scalars included); "-" for None or NaN."""
    if x is None:
        return "-"
    if isinstance(x, bool | np.bool_):
        return "yes" if x else "no"
    if isinstance(x, int | np.integer):
        return str(int(x))
    if isinstance(x, float | np.floating):
        return "-" if not math.isfinite(float(x)) else format(float(x), spec)
    return str(x)


def _nums(values, spec: str = "g") -> str:
    return ", ".join(_num(v, spec) for v in values)


def _pct(x, spec: str = ".1f") -> str:
    return "-" if x is None or not math.isfinite(float(x)) else f"{float(x):{spec}} %"


def _df_table(df: pd.DataFrame, floatfmt: str = ".4g") -> Table:
    """A DataFrame as a report table, its index as the first column."""
    header = (df.index.name or "", *(str(c) for c in df.columns))
    rows = tuple((_num(idx), *(_num(v, floatfmt) for v in row)) for idx, row in df.iterrows())
    return Table(header, rows)


def _setup(scn: scenario.Scenario) -> str:
    """'step 0.5 ms, feedthrough ordering, phasor extrapolation of the DGs' voltages'."""
    order = {"feedthrough": "feedthrough", "jacobi": "Jacobi"}.get(scn.ordering, scn.ordering)
    extra = {
        "derotated": "second-order input extrapolation (derotated: the DGs' voltages, the SG "
        "speeds and the Supervisor's references)",
        "phasor": "phasor extrapolation of the DGs' voltages",
    }.get(scn.extrapolation, "no input extrapolation")
    return f"step {scn.step * 1e3:g} ms, {order} ordering, {extra}"


def _dmax(s: dict) -> dict:
    rows = s.get("analysis", {}).get("table_i", [])
    return {r["reading"]: r for r in rows if r.get("system") == "dT_d_max"}


def _claim_here(r: dict, d_max: float) -> str:
    """Whether the paper's Fig. 12 claim holds for one (case, metric) ratio, and why not."""
    if r["n"] > 0 and r["below"] == r["n"] and r["failed"] == 0:
        return "holds"
    if r["n"] == 0:
        return "no completed run"
    if r["below"] == r["n"]:
        return f"below 1 in every completed run, but {r['failed']} run(s) failed"
    if r["wins_up_to_s"] is None:
        return "does not hold: not below 1 for every e even at the smallest delay"
    return (
        f"does not hold: below 1 for every e only up to dT_d = {_num(r['wins_up_to_s'], 'g')} s "
        f"(grid up to {d_max:g} s)"
    )


def _fig12_blocks(s: dict, ratios: pd.DataFrame) -> list:
    rob = s["robustness"]
    stats = rob.get("stats") or robustness_stats(ratios, rob["e"], rob["dT_d"])
    d_max = max(float(d) for d in rob["dT_d"])
    blocks: list = [
        Paragraph(
            f"e in {{{_nums(rob['e'])}}} (on T_1g and T_Ei as the FFC sees them), dT_d in "
            f"{{{_nums(rob['dT_d'])}}} s: {rob['runs']} case-1 runs, {rob['failed']} failed "
            "(a failed run has no ratio; for 'case 1 wins for every e' it counts as not won). "
            f"Run set-up: {_setup_from(rob)}."
        ),
        Paragraph(
            f"The paper: {PAPER_FIG12_CLAIM}.  Here, the ratio of case 1's metric to the "
            "other case's:"
        ),
    ]
    rows = []
    for r in stats:
        at = (
            "-"
            if r["max_at"] is None
            else f"({_num(r['max_at'][0], 'g')}, {_num(r['max_at'][1], 'g')} s)"
        )
        wins = "none" if r["wins_up_to_s"] is None else f"{_num(r['wins_up_to_s'], 'g')} s"
        below = f"{_pct(r['below_pct'], '.0f')} ({r['below']} of {r['n']})"
        rows.append(
            (
                f"case {r['case']}",
                r["metric"],
                below,
                wins,
                _num(r["max"], ".4g"),
                at,
                _claim_here(r, d_max),
            )
        )
    header = (
        "ratio of case 1 to",
        "metric",
        "below 1 (share of the completed runs)",
        "case 1 wins for every e up to dT_d",
        "largest ratio",
        "at (e, dT_d)",
        "the paper's claim here",
    )
    blocks.append(Table(header, tuple(rows)))
    fails = [r for r in stats if _claim_here(r, d_max) != "holds"]
    if not fails:
        verdict = "The paper's claim holds on this grid: every ratio is below 1 against every case."
    else:
        verdict = (
            f"The paper's claim does not hold on this grid for {len(fails)} of the "
            f"{len(stats)} ratios (the last column says why)."
        )
    dmax = _dmax(s)
    if dmax:
        paper = dmax.get("paper", {})
        vs2 = next(r for r in stats if r["case"] == 2 and r["metric"] == "df_pk")
        wins = vs2["wins_up_to_s"]
        verdict += (
            f" The small-signal analysis gives dT_d,max = {_num(paper.get('delay_s'), '.3f')} s "
            f"(paper reading; {_num(dmax.get('microgrid', {}).get('delay_s'), '.3f')} s for the "
            f"microgrid reading) against the paper's "
            f"{_num(paper.get('paper_delay_s'), '.3f')} s; in the co-simulation case 1's df_pk "
            "stays below case 2's for every e "
            + (
                "at no delay of the grid"
                if wins is None
                else f"up to dT_d = {_num(wins, 'g')} s (the grid ends at {d_max:g} s)"
            )
            + "."
        )
    blocks.append(Paragraph(verdict))
    return blocks


def _setup_from(rob: dict) -> str:
    if "step_s" not in rob:
        return f"{rob['base']} scenario"
    scn = scenario.Scenario(
        step=rob["step_s"], ordering=rob["ordering"], extrapolation=rob["extrapolation"]
    )
    return f"{rob['base']} scenario, {_setup(scn)}"


def _failed_lines(table: pd.DataFrame) -> list[Paragraph]:
    if "ok" not in table:
        return []
    lines = []
    for case, row in table.iterrows():
        if not bool(row["ok"]):
            err = row.get("error")
            lines.append(
                f"Case {case} {row.get('status', 'failed')}"
                + (f" ({err})" if isinstance(err, str) and err else "")
                + ": its metrics are left out."
            )
    return [Paragraph(x) for x in lines]


def _cut_sentence(table: pd.DataFrame, paper_cut: dict) -> str:
    ours = {k: _cut(table, k) for k in ("df_pk", "df_rms")}
    if not all(math.isfinite(v) for v in ours.values()):
        missing = [c for c in (1, 2) if not math.isfinite(float(table.loc[c, "df_pk"]))]
        return (
            "The cut of case 1 against case 2 cannot be computed: case "
            + " and ".join(str(c) for c in missing)
            + " has no metrics."
        )
    return (
        f"Case 1 cuts df_pk by {_pct(ours['df_pk'])} and df_rms by {_pct(ours['df_rms'])} "
        f"against case 2, 100 (1 - c1 / c2) (the paper's table by the same formula: "
        f"{_pct(paper_cut['df_pk'])} and {_pct(paper_cut['df_rms'])})."
    )


def _stress_sentence(table_vi: pd.DataFrame, pp: dict) -> str:
    keys = ("dPM_rms", "dPIG_rms")
    ours = {k: change_pct(table_vi.loc[1, k], table_vi.loc[2, k]) for k in keys}
    paper, printed = pp["table_vi_change"], pp["table_vi_change_printed"]
    head = (
        f"dPM_rms and dPIG_rms of case 1 change by {_pct(ours['dPM_rms'], '+.1f')} and "
        f"{_pct(ours['dPIG_rms'], '+.1f')} relative to case 2"
        if all(math.isfinite(v) for v in ours.values())
        else "The change of dPM_rms and dPIG_rms cannot be computed (case 1 or 2 failed)"
    )
    return (
        f"{head}, {CHANGE_FORMULA}; the paper's Table VI gives "
        f"{_pct(paper['dPM_rms'], '+.1f')} and {_pct(paper['dPIG_rms'], '+.1f')} by the same "
        f"formula (its text prints {_pct(printed['dPM_rms'], '+.1f')} and "
        f"{_pct(printed['dPIG_rms'], '+.1f')}, which are (c1 - c2) / c1 of its table)."
    )


_STUDY_NAMES = {"single_event": "single-event study", "restoration": "restoration scenario"}


def _settling_lines(s: dict) -> list[str]:
    """Per study and case: after how many operations f settled into the band."""
    out = []
    for study, per_case in (s.get("settling") or {}).items():
        for case, rows in sorted(per_case.items(), key=lambda kv: int(kv[0])):
            if not rows:
                continue
            n_ok = sum(bool(r["settled"]) for r in rows)
            out.append(
                f"{_STUDY_NAMES.get(study, study)}: case {case} settles into the band after "
                f"{n_ok} of the {len(rows)} operations before the next one"
            )
    return out


def _settling_table(s: dict) -> Table | None:
    """One row per operation of each study, a pair of columns (dT_set, settled) per case."""
    per_study = s.get("settling") or {}
    cases = sorted({int(c) for per_case in per_study.values() for c in per_case})
    rows = []
    for study, per_case in per_study.items():
        by_case = {
            int(c): {(r["operation"], r["time"]): r for r in rs} for c, rs in per_case.items()
        }
        ops: dict[tuple, float] = {}
        for rs in per_case.values():
            for r in rs:
                ops.setdefault((r["operation"], r["time"]), r["window_s"])
        for (op, t0), window in sorted(ops.items(), key=lambda kv: kv[0][1]):
            row = [
                _STUDY_NAMES.get(study, study),
                op,
                f"{_num(t0, 'g')} s",
                f"{_num(window, 'g')} s",
            ]
            for c in cases:
                r = by_case.get(c, {}).get((op, t0))
                row += (
                    ["-", "-"]
                    if r is None
                    else [f"{_num(r['dT_set_s'], '.3g')} s", _num(bool(r["settled"]))]
                )
            rows.append(tuple(row))
    if not rows:
        return None
    header = ["study", "operation", "at", "window"]
    for c in cases:
        header += [f"case {c}: dT_set", f"case {c}: settled"]
    return Table(tuple(header), tuple(rows))


def _settings_table(s: dict, se: scenario.Scenario, rs: scenario.Scenario) -> Table:
    """The run's settings and the version of the code that made it."""
    v = s.get("mgcosim") or {}
    hashes = s.get("scenario_sha256") or {}
    rob = s.get("robustness") or {}
    fmu_groups: dict[str, list[str]] = {}
    for f in v.get("fmus") or []:
        fmu_groups.setdefault(f["fmi_version"], []).append(f["kind"])
    core = v.get("core") or {}
    rows = [
        ("mode", "quick (reduced studies)" if s.get("quick") else "full"),
        ("single-event study", f"{_setup(se)}; 0-{se.stop_time:g} s"),
        ("restoration scenario", f"{_setup(rs)}; 0-{rs.stop_time:g} s"),
        (
            "robustness sweep",
            f"{rob.get('base', '-')} scenario, {rob.get('runs', '-')} case-1 runs"
            + (f", {s['workers']} workers" if s.get("workers") else "")
            + (f", Dask scheduler {s['scheduler']}" if s.get("scheduler") else ""),
        ),
        ("dT_set band", f"+-{metrics.SETTLING_BAND_HZ:g} Hz"),
        ("mgcosim", f"{v.get('version', '-')}, code `{provenance.short(v.get('code_sha256'))}`"),
        (
            "FMUs",
            "; ".join(f"FMI {k}: {', '.join(kinds)}" for k, kinds in fmu_groups.items()) or "-",
        ),
        (
            "compiled core",
            f"{core.get('library', '-')} `{provenance.short(core.get('sha256'))}`, sources "
            f"`{provenance.short(core.get('sources_sha256'))}`, {core.get('compiler', '-')}"
            if core.get("built")
            else "-",
        ),
        ("Python", v.get("python", "-")),
    ]
    rows += [
        (f"scenario {name}", f"`{provenance.short(h)}` (SHA-256 of the scenario as run)")
        for name, h in hashes.items()
    ]
    rows += [(f"wall time: {x['study']}", duration(x["wall_s"])) for x in s.get("studies", [])]
    rows.append(("total wall time", f"{_num(s.get('wall_time_s'), '.0f')} s"))
    return Table(("setting", "value"), tuple(rows))


def build_report(s: dict, table_v, table_vi, ratios, rs, se=None) -> Document:
    """The report of ``mgcosim reproduce`` as a document (rendered by :func:`write_report`).

    Every percentage, comparison and conclusion in it is computed here from the summary
    ``s``, the tables and the sweep's ratios (and from the paper's tables); nothing about
    the runs is written as fixed text.
    """
    se = se or scenario.shipped("single_event")
    band = metrics.SETTLING_BAND_HZ
    pp = paper_percentages()
    rob = s["robustness"]
    blocks: list = [
        Paragraph(
            "Our numbers beside the paper's. Runs: single-event study: "
            f"{_setup(se)}; restoration scenario: {_setup(rs)}."
        ),
        Paragraph(
            f"dT_set uses the band +-{band:g} Hz. Percentages: 100 {CHANGE_FORMULA} of case 1 "
            "(c1) against case 2 (c2), and the paper's figures are computed from its own "
            "tables by the same formula. The run's settings and version: the last section."
        ),
        Heading(
            "Table V analog: single-event study ("
            + ", ".join(f"{op} at {t0:g} s" for op, t0, _ in _windows(se))
            + ")"
        ),
        _df_table(_beside(table_v, PAPER_TABLE_V, ["df_pk", "df_rms", "dT_set"])),
        *_failed_lines(table_v),
        Paragraph(_cut_sentence(table_v, pp["table_v_cut"])),
        Figure("single_event/fig9.png", "Fig. 9 analog"),
        Heading(f"Table VI analog: restoration scenario, 0-{rs.stop_time:g} s, RegD and PV"),
        _df_table(_beside(table_vi, PAPER_TABLE_VI, ["df_pk", "df_rms", "dPM_rms", "dPIG_rms"])),
        *_failed_lines(table_vi),
        Paragraph(_cut_sentence(table_vi, pp["table_vi_cut"])),
        Paragraph(_stress_sentence(table_vi, pp)),
        Figure("restoration/fig11.png", "Fig. 11 analog"),
        Heading("Fig. 8 analog: small-signal model against the co-simulation (case 2)"),
        Table(
            ("operation", "signal", "NRMSE", "extreme (co-sim)", "extreme (linear)", "rel. diff."),
            tuple(
                (
                    op,
                    sig,
                    _pct(100 * f["nrmse"], ".2f"),
                    _num(f["extreme_cosim"], ".5f"),
                    _num(f["extreme_linear"], ".5f"),
                    _pct(100 * f["extreme_rel_diff"], ".2f"),
                )
                for op, figs in s["fig8"].items()
                for sig, f in figs.items()
            ),
        ),
        Figure("fig8/fig8.png", "Fig. 8 analog"),
        Heading(
            f"Fig. 12 analog: robustness ({rob['base']} scenario, {rob['runs']} case-1 runs, "
            f"{rob['failed']} failed)"
        ),
        *_fig12_blocks(s, ratios),
        Figure("robustness/fig12.png", "Fig. 12 analog"),
        Paragraph("Data: `robustness/ratios.csv` (every run), `robustness/case1/summary.csv`."),
        Heading("Table I analog and Figs. 3-5"),
        Paragraph(
            "Table I analog, its notes and the data: `analysis/table_i.md`, "
            "`analysis/analysis.json`."
        ),
        Figure("analysis/fig3_bode.png", "Fig. 3 analog"),
        Figure("analysis/fig4_param_error.png", "Fig. 4 analog"),
        Figure("analysis/fig5_delay.png", "Fig. 5 analog"),
        Heading("Where and why the numbers differ from the paper's"),
        Bullets(tuple(_difference_notes(s, table_v, table_vi, rs))),
    ]
    settle = _settling_table(s)
    if settle is not None:
        blocks += [
            Paragraph(
                f"Settling into +-{band:g} Hz before the next operation (dT_set per operation "
                "in the table below):"
            ),
            Bullets(tuple(_settling_lines(s))),
            settle,
        ]
    blocks += [
        Heading("Run settings and version"),
        _settings_table(s, se, rs),
    ]
    title = "mgcosim reproduce report" + (" (quick)" if s["quick"] else "")
    return Document(title, tuple(blocks))


def write_report(out: Path, s: dict, table_v, table_vi, ratios, rs, se=None) -> Document:
    """Write ``report.md`` and ``report.html`` (one document, :func:`build_report`).

    Returns
    -------
    Document
        What both files render.
    """
    doc = build_report(s, table_v, table_vi, ratios, rs, se=se)
    out = Path(out)
    (out / "report.md").write_text(to_markdown(doc))
    (out / "report.html").write_text(to_html(doc, out))
    return doc


def _difference_notes(s: dict, table_v, table_vi, rs) -> list[str]:
    notes = [
        "The test microgrid is this project's (`orchestrator/microgrid/data/test_mg`): the "
        "paper's Fig. 6 is not available, so the switch locations, DG sites and hence the "
        "restored and shed loads differ."
    ]
    steps = s.get("load_steps") or []
    if steps:
        loads = ", ".join(
            f"{r['operation']} changes the load by {_num(r['dP_load_pu'], '+.3g')} pu"
            if k == 0
            else f"{r['operation']} by {_num(r['dP_load_pu'], '+.3g')} pu"
            for k, r in enumerate(steps)
        )
        notes.append(
            "The loads restored and shed here (single-event study, case 2, the Network's total "
            f"load P from the last sample before to the first after each operation, of S_base "
            f"= {S_BASE_MVA:g} MVA): {loads}."
        )
    for name, table, paper in (
        ("single-event study", table_v, PAPER_TABLE_V),
        ("restoration scenario", table_vi, PAPER_TABLE_VI),
    ):
        x = float(table.loc[2, "df_pk"]) / paper[2]["df_pk"]
        if math.isfinite(x):
            notes.append(
                f"{name}: case 2's df_pk is {_num(float(table.loc[2, 'df_pk']), '.3g')} Hz, "
                f"{x:.2f} x the paper's {paper[2]['df_pk']:g} Hz"
                f"{'' if abs(x - 1) < 0.005 else (' (larger)' if x > 1 else ' (smaller)')}."
            )
    notes.append(
        f"dT_set uses +-{metrics.SETTLING_BAND_HZ:g} Hz, a band the paper does not state; an "
        "operation after which f has not settled into it before the next operation (or the "
        "end) counts with the whole interval (per operation: the table below)."
    )
    ratios = [
        PAPER_TABLE_VI[c][k] / float(table_vi.loc[c, k])
        for c in (1, 2, 3, 4)
        for k in ("dPM_rms", "dPIG_rms")
        if math.isfinite(float(table_vi.loc[c, k])) and float(table_vi.loc[c, k]) > 0
    ]
    notes.append(
        "dPM_rms and dPIG_rms are the rms of the total SG mechanical and IG powers' "
        f"deviation from their initial values, in pu of S_base = {S_BASE_MVA:g} MVA; the "
        "paper does not define its base or reference"
        + (
            f"; its Table VI values are {min(ratios):.1f} to {max(ratios):.1f} times ours"
            if ratios
            else ""
        )
        + "."
    )
    d = rs.disturbance
    notes.append(
        "The restoration scenario's RegD and PV amplitudes are this project's choice "
        f"(`scenarios/restoration.toml`: regd_scale = {d.regd_scale:g}, pv_scale = "
        f"{d.pv_scale:g}, time compression {d.time_compression:g}); the paper does not give "
        "them."
    )
    return notes
