"""The report of ``mgcosim reproduce`` on small synthetic data (no co-simulation).

References: the paper's Tables V and VI (the percentages it prints follow from them), the
synthetic tables and sweep ratios built here (every number the report states about them is
known in advance), and a grep of the whole report for numpy reprs.
"""

from __future__ import annotations

import json
import re
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from orchestrator.microgrid import scenario
from orchestrator.studies import plots, reproduce, reproduce_report

F64 = np.float64
# the report of studies run at 0.5 ms with the phasor coupling (the synthetic tables below)
PHASOR = {"step": 5e-4, "extrapolation": "phasor"}
SE = scenario.shipped("single_event").with_changes(**PHASOR, decimation=10)
RS = scenario.shipped("restoration").with_changes(
    **PHASOR,
    decimation=20,
    stop_time=55.0,
    operations=tuple(o for o in scenario.shipped("restoration").operations if o.time < 55.0),
)
E_VALUES = [F64(x) for x in np.round(np.linspace(-0.8, 0.8, 3), 2)]
D_VALUES = [F64(x) for x in np.round(np.linspace(0.0, 0.5, 3), 2)]


def _table(metrics: dict[int, dict], failed: tuple[int, ...] = ()) -> pd.DataFrame:
    """A Table V/VI as ``reproduce._cases`` returns it (numpy floats, as pandas gives)."""
    rows = []
    for case, m in metrics.items():
        ok = case not in failed
        row = {"case": case, **{k: (F64(v) if ok else F64("nan")) for k, v in m.items()}}
        row["ok"] = ok
        row["status"] = "ok" if ok else "failed at t = 12.345 s"
        row["wall_s"] = F64(1.5)
        rows.append(row)
    return pd.DataFrame(rows).set_index("case")


TABLE_V = {
    1: {"df_pk": 0.2, "df_rms": 0.03, "dT_set": 3.9, "dPM_rms": 0.027, "dPIG_rms": 0.023},
    2: {"df_pk": 0.5, "df_rms": 0.27, "dT_set": 10.0, "dPM_rms": 0.024, "dPIG_rms": 0.028},
    3: {"df_pk": 0.7321, "df_rms": 0.15, "dT_set": 3.7, "dPM_rms": 0.026, "dPIG_rms": 0.025},
    4: {"df_pk": 0.67, "df_rms": 0.19, "dT_set": 10.0, "dPM_rms": 0.020, "dPIG_rms": 0.033},
}
TABLE_VI = {
    1: {"df_pk": 0.24, "df_rms": 0.042, "dT_set": 4.0, "dPM_rms": 0.012, "dPIG_rms": 0.0195},
    2: {"df_pk": 1.2, "df_rms": 0.20, "dT_set": 9.0, "dPM_rms": 0.010, "dPIG_rms": 0.0250},
    3: {"df_pk": 1.1, "df_rms": 0.115, "dT_set": 5.0, "dPM_rms": 0.024, "dPIG_rms": 0.0204},
    4: {"df_pk": 0.70, "df_rms": 0.141, "dT_set": 8.0, "dPM_rms": 0.0196, "dPIG_rms": 0.0265},
}
REFERENCE = {2: (0.5, 0.27), 3: (0.7321, 0.15), 4: (0.67, 0.19)}


def _ratios(failed_at=None) -> pd.DataFrame:
    """Sweep ratios: df_pk of case 1 grows with dT_d only (0.3, 0.6, 0.9 Hz), df_rms is 0.1 Hz.

    So case 1 / case 4 (0.67 Hz) is below 1 at dT_d = 0 and 0.25 s, above at 0.5 s for every
    e; case 1 / case 3 (0.7321 Hz) too; case 1 / case 2 (0.5 Hz) only at dT_d = 0.
    """
    rows = []
    for e in E_VALUES:
        for k, d in enumerate(D_VALUES):
            pk = F64([0.3, 0.6, 0.9][k])
            rows.append({"e": e, "dT_d": d, "status": "ok", "df_pk": pk, "df_rms": F64(0.1)})
    df = pd.DataFrame(rows)
    if failed_at is not None:
        sel = (df["e"] == failed_at[0]) & (df["dT_d"] == failed_at[1])
        df.loc[sel, "status"] = "failed"
        df.loc[sel, ["df_pk", "df_rms"]] = np.nan
    for c, (pk, rms) in REFERENCE.items():
        df[f"df_pk / case {c}"] = df["df_pk"] / pk
        df[f"df_rms / case {c}"] = df["df_rms"] / rms
    return df


def _summary(ratios: pd.DataFrame) -> dict:
    """A summary as reproduce() builds it, with numpy scalars where numpy gives them."""
    fig8 = {
        op: {
            sig: {
                "nrmse": F64(0.0034),
                "extreme_cosim": F64(-0.00929),
                "extreme_linear": F64(-0.00929),
                "extreme_rel_diff": F64(0.0004),
            }
            for sig in ("df", "P_M")
        }
        for op in ("TSW4 closes", "SSW1 opens")
    }
    table_i = [
        {"reading": "paper", "system": "dT_d_max", "delay_s": F64(0.72), "paper_delay_s": 0.504},
        {"reading": "microgrid", "system": "dT_d_max", "delay_s": F64(0.647)},
    ]
    rob = {
        "base": "single-event",
        "e": E_VALUES,
        "dT_d": D_VALUES,
        "runs": len(ratios),
        "failed": int((ratios["status"] != "ok").sum()),
        "step_s": SE.step,
        "ordering": SE.ordering,
        "extrapolation": SE.extrapolation,
        # what today's code reads
        "below_1_pk_pct": F64(100 * (ratios["df_pk / case 2"] < 1).mean()),
        "below_1_rms_pct": F64(100 * (ratios["df_rms / case 2"] < 1).mean()),
        "worst": {k: F64(ratios[k].max()) for k in ratios.columns if "/ case" in k},
    }
    settle = {
        1: [
            {
                "operation": "close TSW4",
                "time": 5.0,
                "window_s": 10.0,
                "dT_set_s": 3.4,
                "settled": True,
            },
            {
                "operation": "open SSW1",
                "time": 15.0,
                "window_s": 10.0,
                "dT_set_s": 4.4,
                "settled": True,
            },
        ],
        2: [
            {
                "operation": "close TSW4",
                "time": 5.0,
                "window_s": 10.0,
                "dT_set_s": F64(10.0),
                "settled": False,
            },
            {
                "operation": "open SSW1",
                "time": 15.0,
                "window_s": 10.0,
                "dT_set_s": F64(6.5),
                "settled": True,
            },
        ],
    }
    return {
        "quick": True,
        "table_v_cut_pct": {"df_pk": F64(60.0), "df_rms": F64(88.9)},
        "table_vi_cut_pct": {"df_pk": F64(80.0), "df_rms": F64(79.0)},
        "table_vi_stress_pct": {"dPM_rms": F64(20.0), "dPIG_rms": F64(-22.0)},
        "fig8": fig8,
        "robustness": rob,
        "analysis": {"table_i": table_i},
        "settling": {"single_event": settle},
        "load_steps": [
            {"operation": "close TSW4", "time": 5.0, "dP_load_pu": F64(0.0523)},
            {"operation": "open SSW1", "time": 15.0, "dP_load_pu": F64(-0.0777)},
        ],
        "wall_time_s": F64(146.2),
    }


@pytest.fixture
def report(tmp_path):
    """report.md of synthetic data: case 3 of Table V failed, one sweep run failed."""
    table_v = _table(TABLE_V, failed=(3,))
    table_vi = _table(TABLE_VI)
    ratios = _ratios(failed_at=(E_VALUES[0], D_VALUES[2]))
    s = _summary(ratios)
    reproduce_report.write_report(tmp_path, s, table_v, table_vi, ratios, RS, se=SE)
    return (tmp_path / "report.md").read_text()


def _section(text: str, title: str) -> str:
    start = text.index(title)
    end = text.find("\n## ", start + 1)
    return text[start : end if end > 0 else None]


# ---------------------------------------------------------------------------- item 11


def test_operating_stress_is_compared_like_with_like(report):
    """Our change of dPM_rms / dPIG_rms and the paper's are computed by the same formula
    (c1 - c2) / c2 from Table VI, and the report names it.

    Ours: 0.012 / 0.010 - 1 = +20.0 %, 0.0195 / 0.0250 - 1 = -22.0 %.  The paper's Table VI
    gives 0.163 / 0.130 - 1 = +25.4 % and 0.160 / 0.126 - 1 = +27.0 %; its text prints
    +20.2 % and +21.3 %, which are (c1 - c2) / c1.
    """
    sec = _section(report, "## Table VI analog")
    assert "+20.0 %" in sec and "-22.0 %" in sec
    assert "+25.4 %" in sec and "+27.0 %" in sec, sec
    assert "(c1 - c2) / c2" in sec
    # the paper's printed figures only beside the formula that gives them
    for printed in ("+20.2 %", "+21.3 %"):
        assert printed in sec
    assert "(c1 - c2) / c1" in sec


def test_paper_percentages_are_computed_from_the_papers_tables():
    p = reproduce_report.paper_percentages()
    assert p["table_v_cut"]["df_pk"] == pytest.approx(100 * (1 - 0.11 / 0.81))  # 86.4 %
    assert p["table_vi_cut"]["df_rms"] == pytest.approx(100 * (1 - 0.026 / 0.183))  # 85.8 %
    assert p["table_vi_change"]["dPM_rms"] == pytest.approx(100 * (0.163 / 0.130 - 1))
    assert p["table_vi_change_printed"]["dPIG_rms"] == pytest.approx(100 * (0.160 - 0.126) / 0.160)
    assert round(p["table_vi_change"]["dPM_rms"], 1) == 25.4
    assert round(p["table_vi_change_printed"]["dPM_rms"], 1) == 20.2
    assert round(p["table_vi_change_printed"]["dPIG_rms"], 1) == 21.3


# ---------------------------------------------------------------------------- item 12


def test_a_failed_case_is_marked_and_its_metrics_left_out(report):
    sec = _section(report, "## Table V analog")
    row = next(line for line in sec.splitlines() if line.startswith("| 3 |"))
    assert "failed at t = 12.345 s" in row
    # its metrics are not printed (the paper's values stay)
    cells = [c.strip() for c in row.strip("|").split("|")]
    header = next(line for line in sec.splitlines() if line.startswith("| case"))
    names = [c.strip() for c in header.strip("|").split("|")]
    ours = [cells[k] for k, n in enumerate(names) if n.endswith("(ours)")]
    assert ours and all(c == "-" for c in ours), row
    assert "0.7321" not in row
    # the cut against case 2 is still computed (cases 1 and 2 are complete)
    assert "60.0 %" in sec


def test_cases_leaves_out_the_metrics_of_a_failed_run(tmp_path, monkeypatch):
    """reproduce._cases with a run that fails at 12.345 s: partial data, metrics of it."""
    from orchestrator.cosim.master import SimulationError

    def fake_run(scn, out, progress=True):
        out.mkdir(parents=True, exist_ok=True)
        m = {k: 0.5 for k in ("df_pk", "df_rms", "dT_set", "dPM_rms", "dPIG_rms")}
        (out / "metrics.json").write_text(json.dumps({"metrics": m}))
        err = (
            SimulationError("net", "fmi2DoStep", 12.345, 3, "no solution")
            if scn.case == 3
            else None
        )
        t = np.arange(0.0, 13.0 if err else 25.0, 0.5)
        data = pd.DataFrame({"sup.df": np.zeros_like(t)}, index=t)
        return SimpleNamespace(ok=err is None, error=err, data=data)

    monkeypatch.setattr(reproduce.runner, "run_to_folder", fake_run)
    table, data = reproduce._cases(SE, tmp_path, progress=False)
    assert list(table.index) == [1, 2, 3, 4]
    assert not table.loc[3, "ok"] and table.loc[3, "status"] == "failed at t = 12.345 s"
    assert table.loc[3, ["df_pk", "df_rms", "dT_set"]].isna().all()
    assert (table.loc[[1, 2, 4], "df_pk"] == 0.5).all()
    assert len(data["Case 3"]) == 26  # the partial results are kept for the figure


def test_cases_runs_case_1_last_after_its_designs_and_keeps_the_case_order(tmp_path, monkeypatch):
    """reproduce._cases waits for the designs computed beside it just before case 1 (which
    it runs last), and a failed design job does not stop the study; the table and the data
    are in case order."""
    import concurrent.futures

    calls = []

    def fake_run(scn, out, progress=True):
        calls.append(scn.case)
        out.mkdir(parents=True, exist_ok=True)
        (out / "metrics.json").write_text(json.dumps({"metrics": {"df_pk": scn.case}}))
        t = np.arange(0.0, 1.0, 0.5)
        return SimpleNamespace(ok=True, error=None, data=pd.DataFrame({"x": t}, index=t))

    class Designs(concurrent.futures.Future):
        def result(self, timeout=None):
            calls.append("designs")
            raise RuntimeError("the design job failed")

    monkeypatch.setattr(reproduce.runner, "run_to_folder", fake_run)
    table, data = reproduce._cases(SE, tmp_path, progress=False, designs=Designs())
    assert calls == [2, 3, 4, "designs", 1]
    assert list(table.index) == [1, 2, 3, 4] and list(table["df_pk"]) == [1, 2, 3, 4]
    assert list(data) == ["Case 1", "Case 2", "Case 3", "Case 4"]


# ---------------------------------------------------------------------------- item 13


def test_conclusions_come_from_the_data(report):
    diff = _section(report, "## Where and why")
    # case 2's df_pk: 0.5 Hz against the paper's 0.81 Hz (single event), 1.2 against 0.825
    assert "0.62 x the paper's" in diff and "1.45 x the paper's" in diff
    assert "larger than the paper's" not in report
    # settling: case 2 settles after 1 of 2 operations (close TSW4: not within 10 s)
    assert "often does not settle" not in report
    assert "case 2 settles into the band after 1 of the 2 operations" in diff
    assert "case 1 settles into the band after 2 of the 2 operations" in diff
    # the paper's stress values against ours: 0.163 / 0.012 ... computed, not 'about 5'
    assert "about 5 times" not in report
    ratios = [0.163 / 0.012, 0.130 / 0.010, 0.147 / 0.024, 0.118 / 0.0196]
    ratios += [0.160 / 0.0195, 0.126 / 0.025, 0.145 / 0.0204, 0.142 / 0.0265]
    assert f"{min(ratios):.1f} to {max(ratios):.1f} times ours" in diff
    # restored and shed loads from the run's data
    assert "close TSW4 changes the load by +0.0523 pu" in diff
    assert "open SSW1 by -0.0777 pu" in diff
    assert "0.071" not in report and "0.088" not in report
    # the set-up of each study, from its scenario
    head = report.split("## Table V")[0]
    assert "single-event study: step 0.5 ms, feedthrough ordering, phasor extrapolation" in head
    assert "restoration" in head


def test_a_jacobi_run_without_extrapolation_is_said_so(tmp_path):
    table_v, table_vi, ratios = _table(TABLE_V), _table(TABLE_VI), _ratios()
    s = _summary(ratios)
    rs = RS.with_changes(ordering="jacobi", extrapolation="none", step=0.001)
    reproduce_report.write_report(tmp_path, s, table_v, table_vi, ratios, rs, se=SE)
    head = (tmp_path / "report.md").read_text().split("## Table V")[0]
    assert "restoration scenario: step 1 ms, Jacobi ordering, no input extrapolation" in head
    assert "single-event study: step 0.5 ms, feedthrough ordering, phasor" in head


def test_settling_and_load_steps_from_a_run():
    """settling(): per operation, settled when |f - f0| ends inside the band before the
    next operation; load_steps(): net.P_load right after minus right before."""
    t = np.round(np.arange(0.0, 25.0 + 1e-9, 0.005), 3)
    df = np.where(t >= 5, 0.001 * np.exp(-(t - 5) / 0.5), 0.0)  # settles after TSW4
    df = np.where(t >= 15, 0.001 + 0.0 * t, df)  # stays 0.06 Hz off after SSW1
    p = np.where(t >= 5, 0.70, 0.65) - np.where(t >= 15, 0.08, 0.0)
    data = pd.DataFrame({"sup.df": df, "net.P_load": p}, index=t)
    rows = reproduce_report.settling(data, SE)
    assert [r["operation"] for r in rows] == ["close TSW4", "open SSW1"]
    assert rows[0]["settled"] and not rows[1]["settled"]
    assert rows[0]["dT_set_s"] == pytest.approx(0.5 * np.log(0.06 / 0.01), abs=0.01)
    assert rows[1]["dT_set_s"] == pytest.approx(10.0) and rows[1]["window_s"] == 10.0
    # a run that ends early: the operations whose window it does not reach are left out
    assert [r["operation"] for r in reproduce_report.settling(data.loc[:20.0], SE)] == [
        "close TSW4"
    ]
    steps = reproduce_report.load_steps(data, SE)
    assert [round(r["dP_load_pu"], 6) for r in steps] == [0.05, -0.08]


# ---------------------------------------------------------------------------- item 14

REPR = re.compile(r"np\.|numpy|array\(|dtype|float64|int64|\bnan\b|\bNaN\b|\binf\b|None")


def test_no_numpy_repr_anywhere_in_the_report(report):
    bad = [line for line in report.splitlines() if REPR.search(line)]
    assert not bad, "\n".join(bad)
    assert "-0.8, 0, 0.8" in report  # the e grid as plain numbers


# ---------------------------------------------------------------------------- item 15


def test_fig12_section_states_the_grid_share_and_delay_per_case(report):
    """Per case 2-4 and metric: share of the grid below 1 and the largest dT_d up to which
    case 1 wins for every e, beside the paper's claim.

    Synthetic: one run (e = -0.8, dT_d = 0.5 s) failed, 8 completed.  df_pk / case 2 is
    below 1 at dT_d = 0 only (3 of 8); against cases 3 and 4 at 0 and 0.25 s (6 of 8);
    df_rms is below 1 everywhere (8 of 8), but with the failed run case 1 "wins for every e"
    only up to 0.25 s.
    """
    sec = _section(report, "## Fig. 12 analog")
    assert "case 1 stays below cases 2, 3 and 4 over the whole grid" in sec  # the paper
    rows = {
        tuple(c.strip() for c in line.strip("|").split("|")[:2]): line
        for line in sec.splitlines()
        if line.startswith("| case ")
    }
    assert "| 38 % (3 of 8) |" in rows[("case 2", "df_pk")]
    assert "| 0 s |" in rows[("case 2", "df_pk")]
    for c in ("case 3", "case 4"):
        assert "| 75 % (6 of 8) |" in rows[(c, "df_pk")], rows[(c, "df_pk")]
        assert "| 0.25 s |" in rows[(c, "df_pk")]
        assert "| 100 % (8 of 8) |" in rows[(c, "df_rms")]
        assert "| 0.25 s |" in rows[(c, "df_rms")]
    assert "1 failed" in sec
    # the verdict follows from the data
    assert "does not hold" in sec
    assert "up to the largest delay of the grid" not in sec


def test_fig12_has_panels_against_cases_2_3_4_with_the_ratio_1_contour(tmp_path):
    ratios = _ratios()
    panels = plots.plot_fig12(ratios, E_VALUES, D_VALUES, tmp_path / "fig12.png")
    assert (tmp_path / "fig12.png").stat().st_size > 10_000
    got = {p["ratio"]: p["contour"] for p in panels}
    assert set(got) == {f"{k} / case {c}" for c in (2, 3, 4) for k in ("df_pk", "df_rms")}
    # df_pk crosses 1 against every case; df_rms never does (0.1 Hz against >= 0.15 Hz)
    assert all(got[f"df_pk / case {c}"] for c in (2, 3, 4))
    assert not any(got[f"df_rms / case {c}"] for c in (2, 3, 4))


def test_robustness_stats_on_a_grid_without_failures():
    stats = reproduce_report.robustness_stats(_ratios(), E_VALUES, D_VALUES)
    by = {(r["case"], r["metric"]): r for r in stats}
    assert by[(4, "df_pk")]["below_pct"] == pytest.approx(100 * 6 / 9)
    assert by[(4, "df_pk")]["wins_up_to_s"] == 0.25
    assert by[(2, "df_pk")]["wins_up_to_s"] == 0.0
    assert by[(2, "df_rms")]["wins_up_to_s"] == 0.5 and by[(2, "df_rms")]["below_pct"] == 100
    worst = by[(4, "df_pk")]
    assert worst["max"] == pytest.approx(0.9 / 0.67) and worst["max_at"] == (-0.8, 0.5)
    # nowhere below 1: no delay at all
    r = _ratios()
    r["df_pk / case 2"] = 2.0
    by = {
        (x["case"], x["metric"]): x
        for x in reproduce_report.robustness_stats(r, E_VALUES, D_VALUES)
    }
    assert by[(2, "df_pk")]["wins_up_to_s"] is None and by[(2, "df_pk")]["below_pct"] == 0


# ---------------------------------------------------------------------------- report.html

MD_TABLE_ROW = re.compile(r"^\|.*\|$")


def _prose(text: str) -> list[str]:
    """The lines of report.md that are not table rows."""
    return [line for line in text.splitlines() if not MD_TABLE_ROW.match(line)]


def test_the_settling_of_each_operation_is_a_table_not_a_sentence(report):
    """Synthetic settling (single-event study): case 1 settles after both operations in
    3.4 s and 4.4 s, case 2 not within 10 s after close TSW4 and in 6.5 s after open SSW1.
    Each operation is one row (not listed once per case), each case a pair of columns."""
    diff = _section(report, "## Where and why")
    long = [line for line in _prose(report) if len(line) > 400]
    assert not long, long
    rows = [line for line in diff.splitlines() if MD_TABLE_ROW.match(line)]
    header = [c.strip() for c in rows[0].strip("|").split("|")]
    assert header[:3] == ["study", "operation", "at"], header
    body = {
        c[1]: c
        for c in ([x.strip() for x in r.strip("|").split("|")] for r in rows[2:])
        if c[0] == "single-event study"
    }
    assert list(body) == ["close TSW4", "open SSW1"]
    col = {name: k for k, name in enumerate(header)}
    close, open_ = body["close TSW4"], body["open SSW1"]
    assert close[col["at"]] == "5 s" and open_[col["at"]] == "15 s"
    assert close[col["case 1: dT_set"]] == "3.4 s" and close[col["case 1: settled"]] == "yes"
    assert close[col["case 2: dT_set"]] == "10 s" and close[col["case 2: settled"]] == "no"
    assert open_[col["case 2: dT_set"]] == "6.5 s" and open_[col["case 2: settled"]] == "yes"
    # each operation once in the whole section
    assert diff.count("close TSW4") == 2  # the settling table's row and the load step
    assert "case 2 settles into the band after 1 of the 2 operations" in diff


def _write_figures(out) -> list[str]:
    """A real PNG at every figure path the report names (small matplotlib figures)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = [
        "single_event/fig9.png",
        "restoration/fig11.png",
        "fig8/fig8.png",
        "robustness/fig12.png",
        "analysis/fig3_bode.png",
        "analysis/fig4_param_error.png",
        "analysis/fig5_delay.png",
    ]
    for k, rel in enumerate(paths):
        p = out / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        fig, ax = plt.subplots(figsize=(4, 3))
        ax.plot([0, 1, 2], [0, k, 0])
        ax.set_title(rel)
        fig.savefig(p, dpi=60)
        plt.close(fig)
    return paths


@pytest.fixture
def report_dir(tmp_path):
    """report.md and report.html of synthetic data, with a PNG for every figure."""
    figures = _write_figures(tmp_path)
    table_v = _table(TABLE_V, failed=(3,))
    ratios = _ratios(failed_at=(E_VALUES[0], D_VALUES[2]))
    s = _summary(ratios)
    s["mgcosim"] = {"version": "9.9.9", "code_sha256": "c0de" * 16}
    reproduce_report.write_report(tmp_path, s, table_v, _table(TABLE_VI), ratios, RS, se=SE)
    return tmp_path, figures


class _Cells(__import__("html.parser").parser.HTMLParser):
    """The text of every table cell and the src of every image of an HTML page."""

    def __init__(self):
        super().__init__()
        self.cells, self.images, self.links, self.scripts = [], [], [], 0
        self._cell = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag in ("td", "th"):
            self._cell = []
        elif tag == "img":
            self.images.append(a.get("src", ""))
        elif tag == "link" or (tag == "a" and not a.get("href", "#").startswith("#")):
            self.links.append(a)
        elif tag == "script":
            self.scripts += 1

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None:
            self.cells.append(" ".join("".join(self._cell).split()))
            self._cell = None


def _md_cells(text: str) -> list[str]:
    cells = []
    for line in text.splitlines():
        if MD_TABLE_ROW.match(line) and not re.match(r"^\|( --- \|)+$", line):
            cells += [" ".join(c.replace("`", "").split()) for c in line.strip("|").split("|")]
    return cells


def test_report_html_is_one_page_from_the_same_data(report_dir):
    import base64

    out, figures = report_dir
    md = (out / "report.md").read_text()
    page = _Cells()
    page.feed((out / "report.html").read_text())
    # the same tables, cell for cell, in the same order
    assert page.cells == _md_cells(md)
    # every figure inline: the PNG's own bytes as a data URI, nothing fetched
    assert len(page.images) == len(figures) == len(re.findall(r"!\[[^]]*\]\(", md))
    for rel, src in zip(figures, page.images, strict=True):
        head, _, b64 = src.partition(",")
        assert head == "data:image/png;base64", src[:40]
        assert base64.b64decode(b64) == (out / rel).read_bytes(), rel
    assert not page.links and page.scripts == 0
    html = (out / "report.html").read_text()
    assert '<meta name="viewport" content="width=device-width, initial-scale=1">' in html
    assert "http://" not in html and "https://" not in html
    # the run's settings and version, in both
    for text in (md, html):
        assert "9.9.9" in text and "c0de" * 3 in text
        assert "step 0.5 ms, feedthrough ordering" in text


def test_report_html_in_a_browser(report_dir, tmp_path_factory):
    """Chromium (headless) at a phone's and a desktop's width: no console error, every
    figure decoded, no sideways scrolling of the page on the phone; a screenshot of each."""
    import browser

    out, figures = report_dir
    shots = browser.check_page(out / "report.html", tmp_path_factory.mktemp("shots"), figures)
    for s in shots:
        assert s.stat().st_size > 5_000
