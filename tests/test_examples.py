"""The scripts in examples/ run as a user runs them (``python examples/X.py``), so they
never go stale: each must exit 0 and write what it says it writes."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def test_there_is_an_example_to_start_from():
    assert sorted(p.name for p in EXAMPLES.glob("*.py")), f"no example in {EXAMPLES}"


@pytest.mark.parametrize("script", sorted(EXAMPLES.glob("*.py")), ids=lambda p: p.name)
def test_example_runs(script, tmp_path):
    # the script's folder (examples/) is put on sys.path, the source tree is not; the
    # installed package is imported (Python 3.10 has no -P)
    res = subprocess.run(
        [sys.executable, str(script), "--out", str(tmp_path / "out")],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=tmp_path,
    )
    assert res.returncode == 0, res.stderr[-3000:]
    pngs = sorted((tmp_path / "out").rglob("*.png"))
    assert pngs, res.stdout
    # the sweep's plot and its data
    assert (tmp_path / "out" / "sweep.png").stat().st_size > 10_000
    assert (tmp_path / "out" / "sweep" / "summary.csv").is_file()
