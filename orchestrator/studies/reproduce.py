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
* ``report.md`` with every table, and the CSV/Parquet/JSON data behind every number.

``quick=True`` runs a reduced version (shorter restoration scenario, a 3 x 3 robustness
grid on the single-event study) that finishes in minutes on 2 cores.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pandas as pd

from orchestrator.microgrid import metrics, scenario
from orchestrator.studies import plots, runner

__all__ = ["PAPER_TABLE_V", "PAPER_TABLE_VI", "reproduce"]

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


def _scenario(name: str) -> scenario.Scenario:
    return scenario.shipped(name)


def _cases(base: scenario.Scenario, out: Path, progress: bool) -> tuple[pd.DataFrame, dict]:
    rows, data = [], {}
    for case in (1, 2, 3, 4):
        scn = base.with_changes(case=case)
        t0 = time.perf_counter()
        res = runner.run_scenario(scn, out / f"case{case}", progress=progress)
        m = json.loads((out / f"case{case}" / "metrics.json").read_text())["metrics"]
        rows.append({"case": case, **m, "ok": res.ok, "wall_s": time.perf_counter() - t0})
        data[f"Case {case}"] = res.data
    return pd.DataFrame(rows).set_index("case"), data


def _beside(ours: pd.DataFrame, paper: dict, keys: list[str]) -> pd.DataFrame:
    out = pd.DataFrame(index=ours.index)
    for k in keys:
        out[f"{k} (ours)"] = ours[k]
        out[f"{k} (paper)"] = [paper[c][k] for c in ours.index]
    return out


def _cut(t: pd.DataFrame, key: str) -> float:
    return float(100 * (1 - t.loc[1, key] / t.loc[2, key]))


def _md_table(df: pd.DataFrame, floatfmt: str = ".4g") -> str:
    cols = [str(c) for c in df.columns]
    lines = ["| " + " | ".join([df.index.name or ""] + cols) + " |"]
    lines.append("|" + " --- |" * (len(cols) + 1))
    for idx, row in df.iterrows():
        cells = []
        for v in row:
            cells.append(format(v, floatfmt) if isinstance(v, (float, np.floating)) else str(v))
        lines.append("| " + " | ".join([str(idx)] + cells) + " |")
    return "\n".join(lines)


def _robustness(out: Path, quick: bool, workers, scheduler, progress) -> tuple[pd.DataFrame, dict]:
    from orchestrator.studies import sweep

    if quick:
        base = _scenario("single_event")
        e_values = [-0.8, 0.0, 0.8]
        d_values = [0.0, 0.2, 0.5]
    else:
        base = _scenario("restoration")
        e_values = [round(x, 2) for x in np.linspace(-0.8, 0.8, 9)]
        d_values = [round(x, 2) for x in np.linspace(0.0, 0.5, 11)]
    grid = sweep.SweepSpec(base, fixed={"case": 1}, grid={"e": e_values, "dT_d": d_values})
    df = sweep.run_sweep(
        grid, out / "case1", workers=workers, scheduler=scheduler, progress=progress
    )
    refs = sweep.SweepSpec(base, runs=[{"case": c} for c in (2, 3, 4)])
    rf = sweep.run_sweep(
        refs, out / "reference", workers=workers, scheduler=scheduler, progress=progress
    )
    ref = {int(r["case"]): r for _, r in rf.iterrows()}
    ratios = df[["e", "dT_d", "status", "df_pk", "df_rms"]].copy()
    for c in (2, 3, 4):
        for k in ("df_pk", "df_rms"):
            ratios[f"{k} / case {c}"] = ratios[k] / ref[c][k]
    ratios.to_csv(out / "ratios.csv", index=False)
    info = {
        "base": base.name,
        "e": e_values,
        "dT_d": d_values,
        "runs": int(len(df)),
        "failed": int((df["status"] != "ok").sum()),
        "reference": {c: {k: float(ref[c][k]) for k in ("df_pk", "df_rms")} for c in ref},
    }
    _plot_fig12(ratios, e_values, d_values, out / "fig12.png")
    return ratios, info


def _plot_fig12(ratios: pd.DataFrame, e_values, d_values, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(11, 4.5))
    for a, key in zip(ax, ("df_pk / case 2", "df_rms / case 2"), strict=True):
        grid = ratios.pivot_table(index="e", columns="dT_d", values=key).reindex(
            index=e_values, columns=d_values
        )
        im = a.imshow(
            grid.to_numpy(),
            origin="lower",
            aspect="auto",
            cmap="viridis",
            extent=[min(d_values), max(d_values), min(e_values), max(e_values)],
        )
        a.contour(grid.columns, grid.index, grid.to_numpy(), levels=[1.0], colors="r")
        a.set_xlabel("FFC delay dT_d [s]")
        a.set_ylabel("model error e on T_1g and T_Ei")
        a.set_title(f"{key.replace('/', 'of case 1 /')} (red: ratio 1)")
        fig.colorbar(im, ax=a)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def reproduce(
    out: str | Path,
    quick: bool = False,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
) -> dict:
    """Run every study and write the report; returns the summary dict (also report.json)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    summary: dict = {"quick": quick}
    t_start = time.perf_counter()

    # Table V, Fig. 9
    se = _scenario("single_event")
    table_v, runs_v = _cases(se, out / "single_event", progress)
    table_v.to_csv(out / "single_event" / "table_v.csv")
    plots.plot_cases(
        runs_v, out / "single_event" / "fig9.png", title="single-event study: cases 1-4"
    )
    summary["table_v"] = table_v.to_dict(orient="index")
    summary["table_v_cut_pct"] = {
        "df_pk": _cut(table_v, "df_pk"),
        "df_rms": _cut(table_v, "df_rms"),
    }

    # Table VI, Fig. 11
    rs = _scenario("restoration")
    if quick:
        rs = rs.with_changes(
            stop_time=55.0, operations=tuple(o for o in rs.operations if o.time < 55.0)
        )
    table_vi, runs_vi = _cases(rs, out / "restoration", progress)
    table_vi.to_csv(out / "restoration" / "table_vi.csv")
    plots.plot_cases(
        runs_vi,
        out / "restoration" / "fig11.png",
        title=f"restoration scenario (0-{rs.stop_time:g} s): cases 1-4",
    )
    summary["table_vi"] = table_vi.to_dict(orient="index")
    summary["table_vi_cut_pct"] = {
        "df_pk": _cut(table_vi, "df_pk"),
        "df_rms": _cut(table_vi, "df_rms"),
    }
    summary["table_vi_stress_pct"] = {
        k: float(100 * (table_vi.loc[1, k] / table_vi.loc[2, k] - 1))
        for k in ("dPM_rms", "dPIG_rms")
    }

    # Fig. 8
    from orchestrator.analysis import smallsignal

    fig8 = {}
    (out / "fig8").mkdir(exist_ok=True)
    for name, (sw, action, start) in smallsignal.FIG8_OPERATIONS.items():
        cosim, lin, figs = smallsignal.compare_operation(sw, action, start)
        fig8[name] = (cosim, lin, figs)
        key = name.replace(" ", "_")
        cosim.to_csv(out / "fig8" / f"{key}_cosim.csv")
        lin.to_csv(out / "fig8" / f"{key}_linear.csv")
    smallsignal.plot_fig8(fig8, out / "fig8" / "fig8.png")
    summary["fig8"] = {name: v[2] for name, v in fig8.items()}

    # Fig. 12
    ratios, rob = _robustness(out / "robustness", quick, workers, scheduler, progress)
    rob["below_1_pk_pct"] = float(100 * (ratios["df_pk / case 2"] < 1).mean())
    rob["below_1_rms_pct"] = float(100 * (ratios["df_rms / case 2"] < 1).mean())
    rob["worst"] = {k: float(ratios[k].max()) for k in ratios.columns if "/ case" in k}
    summary["robustness"] = rob

    # Table I, Figs. 3-5
    from orchestrator.analysis import report

    summary["analysis"] = report.analyze(out / "analysis", quick=quick, progress=progress)
    summary["wall_time_s"] = time.perf_counter() - t_start
    (out / "report.json").write_text(json.dumps(summary, indent=2, default=_json_default))
    _write_report(out, summary, table_v, table_vi, ratios, rs)
    return summary


def _dtd_max_sentence(s: dict) -> str:
    """The small-signal dT_d,max beside the delays where the co-simulated ratio stays < 1."""
    rows = s.get("analysis", {}).get("table_i", [])
    dmax = {r["reading"]: r["delay_s"] for r in rows if r.get("system") == "dT_d_max"}
    if not dmax:
        return ""
    rob = s["robustness"]
    return (
        f"The small-signal analysis gives dT_d,max = {dmax.get('paper', float('nan')):.3f} s "
        f"(aggregate reading; {dmax.get('microgrid', float('nan')):.3f} s for the microgrid "
        f"reading; paper 0.504 s); the co-simulated df_pk ratio of case 1 to case 2 stays below "
        f"1 up to the largest delay of the grid ({max(rob['dT_d']):g} s) in "
        f"{rob['below_1_pk_pct']:.0f} % of the grid."
    )


def _json_default(x):
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, (pd.Timestamp, Path)):
        return str(x)
    return str(x)


def _write_report(out: Path, s: dict, table_v, table_vi, ratios, rs) -> None:
    band = metrics.SETTLING_BAND_HZ
    lines = [
        "# mgcosim reproduce report" + (" (quick)" if s["quick"] else ""),
        "",
        "Our numbers beside the paper's. All runs: fixed communication step "
        f"{rs.step * 1e3:g} ms, feedthrough-aware ordering with phasor extrapolation of the "
        f"DGs' voltages; dT_set uses the band +-{band:g} Hz.",
        "",
        "## Table V analog: single-event study (TSW4 closes at 5 s, SSW1 opens at 15 s)",
        "",
        _md_table(_beside(table_v, PAPER_TABLE_V, ["df_pk", "df_rms", "dT_set"])),
        "",
        f"Case 1 cuts df_pk by {s['table_v_cut_pct']['df_pk']:.1f} % and df_rms by "
        f"{s['table_v_cut_pct']['df_rms']:.1f} % against case 2 (paper: 86.4 % and 89.5 %).",
        "",
        "![Fig. 9 analog](single_event/fig9.png)",
        "",
        f"## Table VI analog: restoration scenario, 0-{rs.stop_time:g} s, RegD and PV",
        "",
        _md_table(_beside(table_vi, PAPER_TABLE_VI, ["df_pk", "df_rms", "dPM_rms", "dPIG_rms"])),
        "",
        f"Case 1 cuts df_pk by {s['table_vi_cut_pct']['df_pk']:.1f} % and df_rms by "
        f"{s['table_vi_cut_pct']['df_rms']:.1f} % against case 2 (paper: 83.8 % and 85.8 %); "
        f"dPM_rms and dPIG_rms change by {s['table_vi_stress_pct']['dPM_rms']:+.1f} % and "
        f"{s['table_vi_stress_pct']['dPIG_rms']:+.1f} % (paper: +20.2 % and +21.3 %).",
        "",
        "![Fig. 11 analog](restoration/fig11.png)",
        "",
        "## Fig. 8 analog: small-signal model against the co-simulation (case 2)",
        "",
        "| operation | signal | NRMSE | extreme (co-sim) | extreme (linear) | rel. diff. |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for op, figs in s["fig8"].items():
        for sig, f in figs.items():
            lines.append(
                f"| {op} | {sig} | {f['nrmse']:.2%} | {f['extreme_cosim']:.5f} | "
                f"{f['extreme_linear']:.5f} | {f['extreme_rel_diff']:.2%} |"
            )
    rob = s["robustness"]
    lines += [
        "",
        "![Fig. 8 analog](fig8/fig8.png)",
        "",
        f"## Fig. 12 analog: robustness ({rob['base']} scenario, {rob['runs']} case-1 runs, "
        f"{rob['failed']} failed)",
        "",
        f"e in {rob['e']} (on T_1g and T_Ei as the FFC sees them), dT_d in {rob['dT_d']} s.",
        f"The ratio of df_pk of case 1 to case 2 stays below 1 in {rob['below_1_pk_pct']:.0f} % "
        f"of the grid, that of df_rms in {rob['below_1_rms_pct']:.0f} %; the largest ratios: "
        + ", ".join(f"{k} {v:.3f}" for k, v in rob["worst"].items())
        + ".",
        "",
        _dtd_max_sentence(s),
        "",
        "![Fig. 12 analog](robustness/fig12.png)",
        "",
        "Data: robustness/ratios.csv (every run), robustness/case1/summary.csv.",
        "",
        "## Table I analog and Figs. 3-5",
        "",
        "See analysis/ (table_i.md, fig3_bode.png, fig4_param_error.png, fig5_delay.png, "
        "analysis.json).",
        "",
        "## Where and why the numbers differ from the paper's",
        "",
        "- The test microgrid is this project's (`orchestrator/microgrid/data/test_mg`): the "
        "paper's Fig. 6 is not available, so the switch locations, DG sites and hence the restored "
        "and shed loads differ (TSW4 restores 0.071 pu, SSW1 sheds 0.088 pu of S_base here).",
        "- Case 2's df_pk is larger than the paper's: the same Table II gains meet these load "
        "steps, and the SGs' ramp-rate limit r_l = 0.05 pu/s (Table II) holds their P_m back.",
        f"- dT_set uses +-{band:g} Hz, a band the paper does not state; with the SFC sampled "
        "every T_s = 0.5 s, case 2 here often does not settle into it before the next "
        "operation (10 s), which then counts as 10 s.",
        "- dPM_rms and dPIG_rms are the rms of the total SG mechanical and IG powers' "
        "deviation from their initial values, in pu of S_base = 2.92 MVA; the paper does not "
        "define its base or reference, and its values are about 5 times ours.",
        "- The restoration scenario's RegD and PV amplitudes (`scenarios/restoration.toml`) "
        "are this project's choice; the paper does not give them.",
        "",
        f"Total wall time: {s['wall_time_s']:.0f} s.",
    ]
    (out / "report.md").write_text("\n".join(lines) + "\n")
