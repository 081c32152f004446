"""The real disturbance data shipped with the package: PJM RegD and measured PV power.

Both come from ``orchestrator/microgrid/data/`` (copied from the project's shared data with their
READMEs naming the sources): ``regd/pjm_regd_2020-07-22_1000-1400.csv`` (2 s, dimensionless
in [-1, 1]) and ``pv/nrel_serf_west_ac_power_2021-04-14_1100-1500.csv`` (1 min, watts).

Examples
--------
>>> t, v = regd()
>>> len(t), float(v.min()), float(v.max())
(7201, -1.0, 1.0)
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

import numpy as np

__all__ = ["DATA_DIR", "regd", "pv"]

DATA_DIR = Path(__file__).parent / "data"


def _read(path: Path) -> tuple[np.ndarray, np.ndarray]:
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    if data.ndim != 2 or data.shape[1] != 2 or not np.all(np.isfinite(data)):
        raise ValueError(f"{path}: expected two finite columns time_s,value")
    if np.any(np.diff(data[:, 0]) <= 0):
        raise ValueError(f"{path}: time_s must increase")
    return data[:, 0], data[:, 1]


@cache
def regd() -> tuple[np.ndarray, np.ndarray]:
    """The RegD signal: (time in s from 10:00, value in [-1, 1])."""
    return _read(DATA_DIR / "regd" / "pjm_regd_2020-07-22_1000-1400.csv")


@cache
def pv() -> tuple[np.ndarray, np.ndarray]:
    """Measured PV AC power: (time in s from 11:00, watts)."""
    return _read(DATA_DIR / "pv" / "nrel_serf_west_ac_power_2021-04-14_1100-1500.csv")
