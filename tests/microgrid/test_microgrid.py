"""The whole microgrid co-simulation: flat run, case studies, scenario errors, CLI.

References: equilibrium (a run with no events must stay flat), the paper's Table V claim
that case 1 cuts the frequency deviation by more than cases 3 and 4 do, and the metrics'
closed-form definitions (orchestrator/microgrid/metrics.py).
"""

from __future__ import annotations

import json
from functools import cache
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from orchestrator.analysis import ffc
from orchestrator.cli import main as cli_main
from orchestrator.microgrid import builder as microgrid
from orchestrator.microgrid import metrics, scenario

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "scenarios"


def test_flat_run_20_s():
    # the whole microgrid from its power flow, 20 s, no events: |df| < 1e-6 Hz
    scn = scenario.load(SCENARIOS / "flat.toml")
    assert scn.stop_time == 20.0 and not scn.operations
    r = ffc.run_with_ffcs(scn.with_changes(record=("sup.df", "net.P_load")))
    assert r.ok, r.error
    dev_hz = r.data["sup.df"].abs().max() * 60.0
    print(f"flat run: max |df| = {dev_hz:.3g} Hz over {r.data.index[-1]:.1f} s")
    assert dev_hz < 1e-6
    assert np.ptp(r.data["net.P_load"]) < 1e-8


@cache
def single_event(case: int) -> dict:
    """The quick single-event study: TSW4 closes at 5 s, stop at 12 s."""
    scn = scenario.load(SCENARIOS / "single_event.toml").with_changes(
        case=case,
        stop_time=12.0,
        operations=scenario.load(SCENARIOS / "single_event.toml").operations[:1],
        record=("sup.df",),
    )
    r = ffc.run_with_ffcs(scn)
    assert r.ok, r.error
    return metrics.compute(r.data, operations=[5.0])


def test_case1_cuts_the_frequency_deviation_by_80_percent():
    # quick settings: case 1 cuts df_pk and df_rms by >= 80 % against case 2
    c1, c2 = single_event(1), single_event(2)
    cut_pk = 1 - c1["df_pk"] / c2["df_pk"]
    cut_rms = 1 - c1["df_rms"] / c2["df_rms"]
    print(f"case 1 vs 2: df_pk cut {cut_pk:.1%}, df_rms cut {cut_rms:.1%} (paper 86.4 %, 89.5 %)")
    assert cut_pk >= 0.80
    assert cut_rms >= 0.80


@pytest.mark.parametrize("case", [3, 4])
def test_cases_3_and_4_do_not_reach_case_1(case):
    c1, c2, cx = single_event(1), single_event(2), single_event(case)
    for key in ("df_pk", "df_rms"):
        cut_case1 = 1 - c1[key] / c2[key]
        cut_other = 1 - cx[key] / c2[key]
        print(f"case {case}: {key} cut {cut_other:.1%} (case 1: {cut_case1:.1%})")
        assert cut_other < 0.80
        assert cx[key] > c1[key]


def test_ffc_delivery_follows_the_delay():
    """The FFC output of case 1 starts exactly dT_d after the operation."""
    base = scenario.load(SCENARIOS / "single_event.toml")
    out = {}
    for delay in (0.0, 0.2):
        scn = base.with_changes(
            case=1,
            stop_time=6.0,
            operations=base.operations[:1],
            decimation=1,
            communication__delay=delay,
            record=("sup.ffc_ig[1]",),
        )
        r = ffc.run_with_ffcs(scn)
        assert r.ok, r.error
        ffc_out = r.data["sup.ffc_ig[1]"]
        out[delay] = float(ffc_out.index[np.flatnonzero(np.abs(ffc_out.to_numpy()) > 1e-9)[0]])
    assert out[0.0] == pytest.approx(5.0, abs=1e-9)
    assert out[0.2] == pytest.approx(5.2, abs=1e-9)


@pytest.mark.parametrize(
    "data, match",
    [
        ({"case": 5}, "case"),
        ({"step": -1.0}, "step"),
        ({"ordering": "gauss"}, "ordering"),
        ({"operation": [{"time": 1.0, "switch": "TSW4", "action": "toggle"}]}, "action"),
        (
            {
                "operation": [
                    {"time": 2.0, "switch": "TSW4", "action": "close"},
                    {"time": 1.0, "switch": "TSW1", "action": "close"},
                ]
            },
            "increasing",
        ),
        ({"communication": {"delay": -0.1}}, "delay"),
        ({"communication": {"lag": 0.1}}, "lag"),
        ({"ffc": {"load_model": "magic"}}, "load_model"),
        ({"csv": "yes"}, "csv = 'yes' must be true or false"),
        (
            {"stop_time": 1.0, "operation": [{"time": 2.0, "switch": "TSW4", "action": "close"}]},
            "stop_time",
        ),
    ],
)
def test_bad_scenarios_name_the_field(data, match):
    with pytest.raises(scenario.ScenarioError, match=match):
        scenario.Scenario.from_dict({"name": "bad", **data})


def test_operation_that_changes_nothing_is_refused():
    scn = scenario.Scenario.from_dict(
        {
            "name": "x",
            "stop_time": 1.0,
            "operation": [{"time": 0.5, "switch": "SSW1", "action": "close"}],
        }
    )
    with pytest.raises(scenario.ScenarioError, match="does not change the topology"):
        microgrid.build(scn)


def test_cli_run_writes_results_plot_and_metrics(tmp_path, capsys):
    scn = tmp_path / "s.toml"
    scn.write_text(
        'name = "cli"\ncase = 2\nstop_time = 2.0\nstart_topology = ["TSW1", "SSW3", "SSW2"]\n'
        '[[operation]]\ntime = 1.0\nswitch = "TSW4"\naction = "close"\n'
    )
    assert cli_main(["run", str(scn), "--out", str(tmp_path / "o"), "--no-progress", "--csv"]) == 0
    out = capsys.readouterr().out
    assert "df_pk" in out and "+-0.01 Hz" in out
    o = tmp_path / "o"
    for f in ("results.parquet", "results.csv", "run.png", "metrics.json", "metrics.md"):
        assert (o / f).is_file(), f
    m = json.loads((o / "metrics.json").read_text())
    assert m["ok"] and m["settling_band_hz"] == metrics.SETTLING_BAND_HZ
    data = pd.read_parquet(o / "results.parquet")
    assert data["time"].iloc[-1] == pytest.approx(2.0)
    # the CSV holds the same doubles, read back exactly
    csv = pd.read_csv(o / "results.csv", float_precision="round_trip")
    assert list(csv.columns) == list(data.columns)
    assert np.array_equal(csv.to_numpy(), data.to_numpy())
    # without --csv (and csv = false in the scenario) no CSV, and none left from before
    assert cli_main(["run", str(scn), "--out", str(o), "--no-progress"]) == 0
    assert not (o / "results.csv").exists() and (o / "results.parquet").is_file()


def test_cli_reports_a_bad_scenario_in_one_line(tmp_path, capsys):
    scn = tmp_path / "bad.toml"
    scn.write_text('name = "bad"\nstart_topology = ["NOPE"]\n')
    assert cli_main(["run", str(scn), "--out", str(tmp_path / "o"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "unknown switch 'NOPE'" in err


@pytest.mark.parametrize(
    "text, match",
    [
        ('name = "x\n', "not valid TOML"),
        (
            'name = "x"\nstep = 0.003\n[[operation]]\ntime = 1.0\nswitch = "TSW4"\n'
            'action = "close"\n',
            "not a multiple of step",
        ),
        ('name = "x"\n[communication]\ndelay = -0.2\n', "delay = -0.2"),
        ('name = "x"\nnmae = 1\n', "unknown field 'nmae'"),
    ],
)
def test_cli_bad_scenario_files_exit_2(tmp_path, capsys, text, match):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    assert cli_main(["run", str(f), "--out", str(tmp_path / "o"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and match in err and "bad.toml" in err


def test_cli_missing_scenario_and_unwritable_export_exit_2(tmp_path, capsys):
    assert cli_main(["run", str(tmp_path / "none.toml"), "--out", str(tmp_path)]) == 2
    assert "none.toml does not exist" in capsys.readouterr().err
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert cli_main(["fmus", "export", str(blocker / "sub")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("mgcosim: error:") and "sub" in err and err.count("\n") == 0
