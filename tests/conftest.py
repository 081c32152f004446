"""Shared fixtures: the FMUs under test are the installed package's (or MGCOSIM_FMU_DIR)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

# tests import their helpers (sanitize.py, fmi_driver.py) by module name
sys.path.insert(0, str(Path(__file__).parent))

from orchestrator.cosim import fmus  # noqa: E402

#: libcosimpy >= 0.0.6 has wheels for Python >= 3.11 only: the test extras leave it out on 3.10
LIBCOSIM_MISSING = "libcosimpy is not installed (its wheels >= 0.0.6 need Python >= 3.11)"


def need_libcosim():
    """Skip the calling test (or module) where libcosimpy is not installed."""
    return pytest.importorskip("libcosimpy", reason=LIBCOSIM_MISSING)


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


@pytest.fixture(scope="session")
def tp_fmus(tmp_path_factory):
    """``{(name, fmi_version): path}`` of the test units of tests/third_party_fmus/ (Lag,
    Gain, Ball; FMI 2.0 and 3.0), built once per session with the project's C flags and no
    code of the project's FMU pipeline."""
    from third_party_fmus.build import build_all

    return build_all(tmp_path_factory.mktemp("third_party_fmus"))
