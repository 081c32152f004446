"""The comparison factors of paper Tables V and VI, computed from a run's results.

All from the recorded rows of :func:`orchestrator.microgrid.builder.build_and_run`, taken
in time order a chunk at a time (:class:`Stream`; :func:`compute` on a whole frame), so a
long run's metrics come from its results file without holding the run in memory:

``df_pk``  [Hz]
    peak-to-peak of the COI frequency f over the evaluated window.
``df_rms`` [Hz]
    rms of f - f0 over the window.
``dT_set`` [s]
    settling time: for each switch operation, the time from the operation until |f - f0|
    stays inside the band ``SETTLING_BAND_HZ`` (+-0.01 Hz) up to the next operation (or the
    end); the mean over the operations (the paper does not state its band).
``dPM_rms`` [pu]
    rms of the total SG mechanical power's deviation from its initial value (system pu).
``dPIG_rms`` [pu]
    rms of the total IG power's deviation from its initial value (system pu).

Examples
--------
>>> import numpy as np, pandas as pd
>>> t = np.linspace(0, 10, 1001)
>>> df = pd.DataFrame({"sup.df": np.where(t > 5, 0.001 * np.exp(-(t - 5)), 0.0)}, index=t)
>>> m = compute(df, f0=60.0, operations=[5.0])
>>> round(m["df_pk"], 3), round(m["dT_set"], 2)
(0.059, 1.8)
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "SETTLING_BAND_HZ",
    "Stream",
    "compute",
    "compute_chunks",
    "of_run",
    "METRIC_UNITS",
    "METRIC_NAMES",
]

SETTLING_BAND_HZ = 0.01

METRIC_UNITS = {
    "df_pk": "Hz",
    "df_rms": "Hz",
    "dT_set": "s",
    "dPM_rms": "pu",
    "dPIG_rms": "pu",
}
#: the metrics of :func:`compute`, in table order
METRIC_NAMES = tuple(METRIC_UNITS)


class _Rms:
    """sqrt((1 / T) int x^2 dt) by the trapezoid rule, over samples streamed in time order
    (each chunk joined to the last sample of the one before)."""

    def __init__(self):
        self.integral = 0.0
        self.n = 0
        self.t_first = self.t_last = self.x_last = math.nan

    def add(self, t: np.ndarray, x: np.ndarray) -> None:
        if not len(t):
            return
        if self.n:
            t, x = np.concatenate([[self.t_last], t]), np.concatenate([[self.x_last], x])
        else:
            self.t_first = float(t[0])
        self.integral += float(np.trapezoid(x**2, t))
        self.n += len(t) - (1 if self.n else 0)
        self.t_last, self.x_last = float(t[-1]), float(x[-1])

    def value(self) -> float:
        if self.n < 2:
            return float("nan")
        return float(np.sqrt(self.integral / (self.t_last - self.t_first)))


class _Settling:
    """The settling time after one operation at ``t_op``: over the samples from ``t_op`` to
    the next operation (``t_next``, included), the time of the sample after the last one
    outside the band (or of that sample, if it is the segment's last); 0 if none is."""

    def __init__(self, t_op: float, t_next: float):
        self.t_op, self.t_next = t_op, t_next
        self.outside = False  # some sample was outside the band
        self.pending = False  # the last sample so far was outside: the next one settles
        self.t_settle = math.nan

    def add(self, t: np.ndarray, outside: np.ndarray) -> None:
        a, b = np.searchsorted(t, self.t_op, "left"), np.searchsorted(t, self.t_next, "right")
        if a >= b:
            return
        ts, out = t[a:b], np.flatnonzero(outside[a:b])
        if out.size:
            j = out[-1]
            self.outside = True
            self.pending = j + 1 == len(ts)
            self.t_settle = float(ts[j] if self.pending else ts[j + 1])
        elif self.pending:
            self.t_settle, self.pending = float(ts[0]), False

    def value(self) -> float:
        return self.t_settle - self.t_op if self.outside else 0.0


class Stream:
    """The comparison factors of rows streamed in time order, one chunk at a time.

    :func:`compute` is this on one chunk; a long run's results are read chunk by chunk
    (:meth:`orchestrator.cosim.system.Result.chunks`), so no frame of the whole run is held.
    The parameters are those of :func:`compute`.

    Examples
    --------
    >>> import pandas as pd
    >>> t = np.linspace(0, 10, 1001)
    >>> df = pd.DataFrame({"sup.df": np.where(t > 5, 0.001 * np.exp(-(t - 5)), 0.0)}, index=t)
    >>> s = Stream(f0=60.0, operations=[5.0])
    >>> for k in range(0, 1001, 300):
    ...     _ = s.add(df.iloc[k : k + 300])
    >>> m = s.values()
    >>> round(m["df_pk"], 3), round(m["dT_set"], 2)
    (0.059, 1.8)
    """

    def __init__(
        self,
        f0: float = 60.0,
        operations: list[float] | None = None,
        window: tuple[float, float] | None = None,
        band_hz: float = SETTLING_BAND_HZ,
    ):
        self.f0, self.window, self.band_hz = f0, window, band_hz
        self.ops = sorted(operations or [])
        self.t_first = self.t_last = math.nan
        self.hi = self.lo = math.nan
        self.rms = {"df_rms": _Rms(), "dPM_rms": _Rms(), "dPIG_rms": _Rms()}
        self.power: dict[str, list[str]] | None = None
        self.power_0: dict[str, float] = {}
        self.settling: list[_Settling] | None = None

    def add(self, chunk: pd.DataFrame) -> Stream:
        """Take the next rows (time index, columns as :func:`compute` reads them)."""
        if "sup.df" not in chunk:
            raise ValueError("the results have no 'sup.df' column (the COI frequency deviation)")
        d = chunk
        if self.window is not None:
            d = chunk.loc[(chunk.index >= self.window[0]) & (chunk.index <= self.window[1])]
        if self.power is None:
            self.power = {
                key: [c for c in chunk.columns if c.endswith(suffix)]
                for key, suffix in (("dPM_rms", ".P_m"), ("dPIG_rms", ".P_IG"))
            }
        if not len(d):
            return self
        t = d.index.to_numpy(dtype=float)
        df_hz = d["sup.df"].to_numpy(dtype=float) * self.f0
        if self.settling is None:
            # the operations inside the results; the last one's segment ends with them
            self.t_first = float(t[0])
            ops = [o for o in self.ops if o >= self.t_first]
            self.settling = [
                _Settling(o, ops[k + 1] if k + 1 < len(ops) else math.inf)
                for k, o in enumerate(ops)
            ]
        self.t_last = float(t[-1])
        hi, lo = np.max(df_hz), np.min(df_hz)  # NaN stays NaN, as in np.max of the whole
        self.hi = hi if self.rms["df_rms"].n == 0 else float(np.maximum(self.hi, hi))
        self.lo = lo if self.rms["df_rms"].n == 0 else float(np.minimum(self.lo, lo))
        self.rms["df_rms"].add(t, df_hz)
        outside = np.abs(df_hz) > self.band_hz
        for s in self.settling:
            s.add(t, outside)
        for key, cols in self.power.items():
            if cols:
                total = d[cols].sum(axis=1).to_numpy(dtype=float)
                base = self.power_0.setdefault(key, float(total[0]))
                self.rms[key].add(t, total - base)
        return self

    def values(self) -> dict[str, float]:
        """The metrics of the rows taken so far (:data:`METRIC_NAMES` -> float, NaN where
        undefined)."""
        n = self.rms["df_rms"].n
        out = {
            "df_pk": float(self.hi - self.lo) if n else float("nan"),
            "df_rms": self.rms["df_rms"].value(),
        }
        settle = [s.value() for s in self.settling or [] if s.t_op <= self.t_last]
        out["dT_set"] = float(np.mean(settle)) if settle else float("nan")
        for key in ("dPM_rms", "dPIG_rms"):
            out[key] = self.rms[key].value() if (self.power or {}).get(key) else float("nan")
        return out


def compute(
    data: pd.DataFrame,
    f0: float = 60.0,
    operations: list[float] | None = None,
    window: tuple[float, float] | None = None,
    band_hz: float = SETTLING_BAND_HZ,
) -> dict[str, float]:
    """Compute the comparison factors of a frame (:class:`Stream` on one chunk).

    Parameters
    ----------
    data : DataFrame
        Index: time [s]; columns ``sup.df`` (COI deviation, pu), and optionally
        ``sgN.P_m`` and ``igN.P_IG`` (system pu).
    f0 : float
        Nominal frequency [Hz].
    operations : list of float, optional
        Switch-operation times, for the settling time.
    window : (t0, t1), optional
        Evaluate only this part of the run.
    band_hz : float
        Half-width of the settling band [Hz].
    """
    return Stream(f0, operations, window, band_hz).add(data).values()


def compute_chunks(
    chunks: Iterable[pd.DataFrame],
    f0: float = 60.0,
    operations: list[float] | None = None,
    window: tuple[float, float] | None = None,
    band_hz: float = SETTLING_BAND_HZ,
) -> dict[str, float]:
    """:func:`compute` of rows streamed in chunks (in time order), one chunk in memory at
    a time; equal to it on the concatenated frame up to the rounding of the rms sums.

    Raises
    ------
    ValueError
        If no chunk comes, or one has no ``sup.df``.
    """
    s = Stream(f0, operations, window, band_hz)
    seen = False
    for chunk in chunks:
        s.add(chunk)
        seen = True
    if not seen:
        raise ValueError("the results have no rows and no columns (no 'sup.df')")
    return s.values()


def of_run(scn, result) -> dict[str, float | None]:
    """The metrics of one run of a scenario, as ``mgcosim run`` and the sweeps record them.

    :func:`compute` over the whole run, at the nominal frequency of the scenario's network,
    with the scenario's operations for the settling time, from the run's rows a chunk at a
    time (:func:`compute_chunks`; a streamed run's are read from its results file); for a
    run that failed, every metric is None: its results stop at the failure and say nothing
    of the case.

    Parameters
    ----------
    scn : orchestrator.microgrid.scenario.Scenario
    result : orchestrator.cosim.master.Result
        The run's result (``error`` None when it ran to its stop time).

    Returns
    -------
    dict
        :data:`METRIC_NAMES` -> float (or None).
    """
    # (here, not at the top: the sweep's worker processes import this module when they
    # start, and the builder imports the whole master)
    from orchestrator.microgrid import builder

    if result.error is not None:
        return dict.fromkeys(METRIC_NAMES)
    f0 = builder.microgrid_of(scn).f_hz
    # only the columns the metrics read, a chunk at a time (a streamed run: from its file)
    cols = [c for c in result.columns if c == "sup.df" or c.endswith((".P_m", ".P_IG"))]
    m = compute_chunks(
        result.chunks(columns=cols), f0=f0, operations=[op.time for op in scn.operations]
    )
    return {k: float(m[k]) for k in METRIC_NAMES}
