"""``mgcosim reproduce --quick`` end to end, as a new user runs it, with its output in a log.

One run of the real command (about 2 min on 2 cores) in a subprocess whose stdout and
stderr are pipes, not a terminal: what it says while it runs (one line per study step, no
carriage returns), the line per study at the end, the version and scenario hashes in
report.json, and report.html in a real browser.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
HEX64 = re.compile(r"^[0-9a-f]{64}$")
STEP = re.compile(r"^reproduce: step (\d+) of (\d+): (.+); (\d+) after it; about (.+) left$")
STUDIES = (
    "single-event study",
    "restoration scenario",
    "Fig. 8",
    "robustness",
    "analysis",
)

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce") / "mgcosim-report"
    # outside the source tree, so -m finds the installed package (Python 3.10 has no -P)
    res = subprocess.run(
        [sys.executable, "-m", "orchestrator", "reproduce", "--quick", "--out", str(out)],
        capture_output=True,
        timeout=1800,
        cwd=out.parent,
    )
    # bytes decoded as they are: text mode would turn every carriage return into a newline
    stdout, stderr = res.stdout.decode(), res.stderr.decode()
    assert res.returncode == 0, stderr[-3000:]
    return out, stdout, stderr


def test_a_log_gets_one_line_per_study_step_and_no_carriage_return(quick):
    _, _, err = quick
    assert "\r" not in err, err[:2000]
    steps = [STEP.match(line) for line in err.splitlines() if line.startswith("reproduce: step")]
    assert steps and all(steps), err
    n = int(steps[0].group(2))
    assert [int(m.group(1)) for m in steps] == list(range(1, n + 1))
    assert [int(m.group(4)) for m in steps] == list(range(n - 1, -1, -1))
    # each study by name, in order, and an estimate of the time left on every line
    names = [m.group(3) for m in steps]
    firsts = [next(k for k, x in enumerate(names) if x.startswith(s)) for s in STUDIES]
    assert firsts == sorted(firsts), names
    assert all(re.fullmatch(r"(\d+ min )?\d+ s", m.group(5)) for m in steps), names
    # nothing else fills the log: the step lines are all it says (a line per step)
    assert len(err.splitlines()) == n, err


def test_the_end_gives_one_line_per_study_with_its_wall_time(quick):
    _, out, _ = quick
    tail = out.splitlines()[-len(STUDIES) - 2 :]
    assert tail[0] == "wall time per study:", tail
    for study, line in zip(STUDIES, tail[1:-1], strict=True):
        assert re.fullmatch(rf"  {re.escape(study)}[^:]*: (\d+ min )?\d+ s", line), line
    assert tail[-1].startswith("report written to ") and "report.html" in tail[-1]


def test_report_json_names_the_version_and_the_scenarios(quick):
    out, _, _ = quick
    text = (ROOT / "pyproject.toml").read_text()
    version = re.search(r'^version = "(.+?)"', text, re.M).group(1)
    rep = json.loads((out / "report.json").read_text())
    assert rep["mgcosim"]["version"] == version
    assert set(rep["scenario_sha256"]) == {"single_event", "restoration", "robustness"}
    assert all(HEX64.match(h) for h in rep["scenario_sha256"].values())
    # the quick restoration scenario is the shipped one cut at 55 s: its own hash
    assert rep["scenario_sha256"]["restoration"] != rep["scenario_sha256"]["single_event"]
    case1 = json.loads((out / "single_event" / "case1" / "metrics.json").read_text())
    assert case1["mgcosim"] == rep["mgcosim"]
    for name in ("report.md", "report.html"):
        assert version in (out / name).read_text()


def test_report_html_of_the_quick_run_in_a_browser(quick, tmp_path_factory):
    import browser

    out, _, _ = quick
    md = (out / "report.md").read_text()
    figures = re.findall(r"!\[[^]]*\]\(([^)]+)\)", md)
    assert len(figures) >= 7
    browser.check_page(out / "report.html", tmp_path_factory.mktemp("shots"), figures)
