"""Shared fixtures: the FMUs under test are the installed package's (or MGCOSIM_FMU_DIR)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

# tests import their helpers (sanitize.py, fmi_driver.py) by module name
sys.path.insert(0, str(Path(__file__).parent))

from orchestrator.cosim import fmus  # noqa: E402


def built_kinds() -> list[str]:
    """Every FMU kind the project has a source folder for.

    A kind that has sources but no built FMU fails its tests (fmu_path raises): a missing
    build is a defect, not a reason to skip.
    """
    root = Path(__file__).resolve().parents[1] / "fmus"
    if root.is_dir():
        return [k for k in fmus.KINDS if (root / k / "model.toml").is_file()]
    return fmus.available()


@pytest.fixture(scope="session")
def kinds() -> list[str]:
    return built_kinds()
