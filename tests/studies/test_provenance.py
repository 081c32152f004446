"""Every result folder says which code and which input made it.

``metrics.json`` of a run and a sweep's ``summary.json`` / ``summary.csv`` carry the package
version (checked against pyproject.toml of the source tree) and the content hash of the
scenario as loaded: the same files in another folder give the same hash, a changed value
in the microgrid file a different one.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pandas as pd

from orchestrator.cli import main as cli_main
from orchestrator.microgrid import scenario
from orchestrator.studies import provenance, sweep

ROOT = Path(__file__).resolve().parents[2]
FEEDERS = ROOT / "scenarios" / "feeders"
HEX64 = re.compile(r"^[0-9a-f]{64}$")


def _pyproject_version() -> str:
    text = (ROOT / "pyproject.toml").read_text()
    return re.search(r'^version = "(.+?)"', text, re.M).group(1)


def _copy_feeder(dest: Path) -> Path:
    dest.mkdir()
    for name in ("cigre_mv_restoration.toml", "cigre_mv.toml"):
        shutil.copyfile(FEEDERS / name, dest / name)
    return dest / "cigre_mv_restoration.toml"


def test_the_scenario_hash_is_of_the_content_and_the_microgrid_file(tmp_path):
    a = scenario.load(_copy_feeder(tmp_path / "a"))
    b_path = _copy_feeder(tmp_path / "b")
    b = scenario.load(b_path)
    assert a.microgrid != b.microgrid  # two folders ...
    ha, hb = provenance.scenario_digest(a), provenance.scenario_digest(b)
    assert HEX64.match(ha) and ha == hb  # ... one content
    # a value in the microgrid file changes the hash, the scenario file untouched
    mg = b_path.parent / "cigre_mv.toml"
    text = mg.read_text()
    assert "s_rated_mva = 25.0" in text
    mg.write_text(text.replace("s_rated_mva = 25.0", "s_rated_mva = 26.0", 1))
    assert provenance.scenario_digest(scenario.load(b_path)) != ha
    # and so does a value of the scenario itself
    assert provenance.scenario_digest(a.with_changes(stop_time=24.0)) != ha


def test_metrics_json_of_a_run_names_the_version_and_the_scenario(tmp_path):
    scn = tmp_path / "s.toml"
    scn.write_text('name = "p"\ncase = 2\nstop_time = 0.2\nstart_topology = ["TSW1"]\n')
    assert cli_main(["run", str(scn), "--out", str(tmp_path / "o"), "--no-progress"]) == 0
    m = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert m["mgcosim"]["version"] == _pyproject_version()
    assert m["mgcosim"]["fmus"] and m["mgcosim"]["core"]["sha256"]
    assert HEX64.match(m["scenario_sha256"])
    # the hash is the scenario's as it ran: another stop time, another hash
    assert (
        cli_main(["run", str(scn), "--stop", "0.1", "--out", str(tmp_path / "o2"), "--no-progress"])
        == 0
    )
    m2 = json.loads((tmp_path / "o2" / "metrics.json").read_text())
    assert HEX64.match(m2["scenario_sha256"]) and m2["scenario_sha256"] != m["scenario_sha256"]


def test_a_sweep_summary_names_the_version_and_each_run_scenario(tmp_path):
    base = scenario.Scenario(name="p", case=1, stop_time=0.1, start_topology=("TSW1",))
    spec = sweep.SweepSpec(base, grid={"e": [0.0, 0.5]})
    sweep.run_sweep(spec, tmp_path / "sw", workers=1, progress=False)
    meta = json.loads((tmp_path / "sw" / "summary.json").read_text())
    assert meta["mgcosim"]["version"] == _pyproject_version()
    for df in (pd.read_csv(tmp_path / "sw" / "summary.csv"), sweep.read_summary(tmp_path / "sw")):
        hashes = list(df["scenario_sha256"])
        assert len(set(hashes)) == 2 and all(HEX64.match(h) for h in hashes)
    assert meta["scenario_sha256"] == dict(zip(df["id"], df["scenario_sha256"], strict=True))
