"""The data of a co-simulation system and of its results, shared by the two engines.

A system is components (an FMU and its start values), connections (output -> input, each with
a :class:`~orchestrator.cosim.delays.LinkModel`), events (values set at exact times),
deliveries (events sent together over a link), time signals, rotating phasor inputs and
extrapolated scalar inputs.
:class:`~orchestrator.cosim.master.Master` runs one with either engine and returns a
:class:`Result`; a failed FMU call is a :class:`SimulationError`.

The communication points of a run (:func:`time_grid`) and the points it records
(:func:`record_mask`) are defined here once; the compiled core computes the same (and a test
holds the two to it).

Examples
--------
>>> time_grid(0.0, 0.003, 1e-3, [0.0015]).tolist()
[0.0, 0.001, 0.0015, 0.002, 0.003]
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from orchestrator.cosim import results
from orchestrator.cosim.delays import LinkModel
from orchestrator.cosim.units import CONNECTABLE, UnitInfo, feedthrough_inputs, unit_info

__all__ = [
    "Component",
    "Connection",
    "Event",
    "Delivery",
    "Signal",
    "RotatingInput",
    "ExtrapolatedInput",
    "SimulationError",
    "Result",
    "STATUS",
    "UnitInfo",
    "unit_info",
    "feedthrough_inputs",
    "check_connections",
    "default_record",
    "time_grid",
    "record_mask",
    "write_result",
]

#: FMI 2.0 status names
STATUS = {0: "fmi2OK", 1: "fmi2Warning", 2: "fmi2Discard", 3: "fmi2Error", 4: "fmi2Fatal"}
_STATUS = STATUS
#: FMI 3.0 status names (of a call named fmi3...)
STATUS3 = {k: v.replace("fmi2", "fmi3") for k, v in STATUS.items()}


def _status_name(call: str, status: int) -> str:
    names = STATUS3 if call.startswith("fmi3") else STATUS
    return names.get(status, str(status))


@dataclass
class Component:
    """One FMU instance of the system."""

    name: str
    fmu: Path
    start: dict[str, float | bool] = field(default_factory=dict)


@dataclass
class Connection:
    """An output of one component feeding an input of another."""

    src: str
    src_var: str
    dst: str
    dst_var: str
    link: LinkModel = field(default_factory=LinkModel)


@dataclass(order=True)
class Event:
    """A value set on a component's variable at an exact time (input or tunable parameter).

    ``variable`` may also be a dict ``{name: value}`` of variables of one type, set in one
    FMI call (``value`` is then ignored).  Events at the same time apply in list order.
    """

    time: float
    component: str = field(compare=False)
    variable: str | dict = field(compare=False)
    value: float | bool | None = field(compare=False, default=None)


@dataclass
class Delivery:
    """Events sent together over a link at ``t_send`` (a packet): they apply at its
    arrival ``link.arrive(t_send, extra)``, ``extra`` being the link's seeded jitter draw
    for this packet.  ``events`` carry that arrival as their time."""

    link: LinkModel
    t_send: float
    extra: float
    events: list[Event]

    @property
    def arrival(self) -> float:
        """When the events apply."""
        return self.link.arrive(self.t_send, self.extra)


@dataclass
class Signal:
    """A continuous external input, ``function(t)`` evaluated at every communication point.

    The compiled engine evaluates it on all the run's communication points before the run:
    with ``vectorized=True`` in one call on the array of them (``function`` must then give
    for each element what it gives for that element alone)."""

    component: str
    variable: str
    function: Callable[[float], float]
    vectorized: bool = False


@dataclass
class RotatingInput:
    """A phasor input (re, im) that turns at ``omega_b * rate`` rad/s between communication
    points, ``rate`` being the output ``rate_source`` (for example the COI frequency deviation
    in pu).  The master passes the phasor's time derivative with
    ``fmi2SetRealInputDerivatives`` so the FMU extrapolates it within the step
    (canInterpolateInputs): a phasor held in a frame fixed at f0 while the system runs off f0
    would lag by omega_b * df * h at the end of each step.  An FMI 3.0 unit gets the same
    through Intermediate Update: at each intermediate time t_s of the step from t_k the
    master sets u_k + du_k (t_s - t_k), u_k and du_k what an FMI 2.0 unit would be sent
    (``docs/ssp-run.md``)."""

    component: str
    re: str
    im: str
    rate_source: tuple[str, str]
    omega_b: float


@dataclass
class ExtrapolatedInput:
    """A scalar Real input that the master extrapolates within a step from its last two
    communication points (``Master(extrapolation="difference" or "derotated")``, see
    :mod:`orchestrator.cosim.extrapolation`); it must be fed by a zero-delay connection.

    ``sample_period``: the source output is sampled and held every ``sample_period``
    seconds from the start time (it jumps there), so no difference spans a sample instant;
    None for an output that is continuous between events."""

    component: str
    variable: str
    sample_period: float | None = None


class SimulationError(RuntimeError):
    """An FMU call failed: names the component, the call, the time and the status."""

    def __init__(self, component: str, call: str, time: float, status: int, message: str):
        self.component, self.call, self.status = component, call, int(status)
        self.time = float(time)
        self.message = message
        super().__init__(
            f"{component}: {call} at t = {time:.6f} s returned {_status_name(call, status)}"
            + (f": {message}" if message else "")
        )

    def __reduce__(self):
        # pickled (to another process) by its fields: the default would call __init__ with
        # the message alone
        return (type(self), (self.component, self.call, self.time, self.status, self.message))

    def to_dict(self) -> dict:
        return {
            "component": self.component,
            "call": self.call,
            "time": self.time,
            "status": _status_name(self.call, self.status),
            "message": self.message,
        }


class Result:
    """What a run produced: its recorded values (time index) and the error if it failed.

    A run with an output folder streamed its rows into ``results.parquet`` as it went
    (:class:`~orchestrator.cosim.results.ResultWriter`) and holds none of them: its
    :attr:`data` is read back from the file when first asked for (and then kept), so for a
    long run prefer :meth:`chunks` (bounded memory) and :attr:`rows` / :attr:`columns`
    (read from the file's footer).  A run without an output folder holds its frame.

    Parameters
    ----------
    data : DataFrame, optional
        The recorded values (time index); None for a streamed run (then ``path``).
    error : SimulationError or None
    steps : int
    wall_time : float
        Seconds of the run (writing its results included).
    notes : dict, optional
    path : Path, optional
        The results file of a streamed run.
    write_time : float
        Seconds the run spent handing its rows to the writer (converting and writing).

    Attributes
    ----------
    profile : dict or None
        Time inside the unit FMUs' calls (compiled engine with ``profile=True``), see
        :meth:`orchestrator.cosim.core.CoreSystem.profile`.
    counts : dict
        Per unit, what the Python engine counted: FMI 3.0 event-mode entries
        (``event_mode``) and Intermediate Update callbacks (``intermediate_updates``).
    """

    def __init__(
        self,
        data: pd.DataFrame | None,
        error: SimulationError | None,
        steps: int,
        wall_time: float,
        notes: dict | None = None,
        profile: dict | None = None,
        counts: dict | None = None,
        *,
        path: Path | None = None,
        write_time: float = 0.0,
    ):
        if data is None and path is None:
            raise ValueError("a Result needs its data or the path of its results file")
        self._data = data
        self.path = None if path is None else Path(path)
        self.error = error
        self.steps = steps
        self.wall_time = wall_time
        #: what the system's builder wants the run's summary to show (``Master(notes=...)``)
        self.notes = dict(notes or {})
        self.profile = profile
        self.counts = dict(counts or {})
        self.write_time = write_time

    @property
    def ok(self) -> bool:
        return self.error is None

    @property
    def data(self) -> pd.DataFrame:
        """The recorded values, time index (a streamed run's are read from its file once)."""
        if self._data is None:
            self._data = results.read_frame(self.path)
        return self._data

    @property
    def streamed(self) -> bool:
        """Whether the rows are in a file and not (yet) in memory."""
        return self._data is None

    @property
    def rows(self) -> int:
        """How many rows were recorded."""
        return len(self._data) if self._data is not None else results.row_count(self.path)

    @property
    def columns(self) -> list[str]:
        """The recorded columns (``component.variable``)."""
        if self._data is not None:
            return list(self._data.columns)
        return results.column_names(self.path)

    def chunks(self, columns=None, rows: int | None = None):
        """The recorded values as DataFrames (time index) of at most ``rows`` rows, in order.

        A streamed run's are read from its file (its row groups by default), so memory
        holds one chunk at a time.

        Parameters
        ----------
        columns : sequence of str, optional
            Only these (default all).
        rows : int, optional

        Returns
        -------
        iterator of DataFrame
        """
        if self._data is None:
            return results.iter_chunks(self.path, columns, rows)
        d = self._data if columns is None else self._data[list(columns)]
        n = rows or max(len(d), 1)
        return (d.iloc[k : k + n] for k in range(0, len(d), n))

    def decimated(self, columns=None, bins: int = results.ENVELOPE_BINS) -> pd.DataFrame:
        """A view of the run for a figure: the min/max envelope of ``columns`` in ``bins``
        bins of rows (:func:`~orchestrator.cosim.results.envelope`), from :meth:`chunks`."""
        return results.envelope(self.chunks(columns), self.rows, bins)

    def __repr__(self) -> str:
        where = f"streamed to {self.path}" if self._data is None else "in memory"
        return (
            f"Result(ok={self.ok}, steps={self.steps}, rows={self.rows}, {where}, "
            f"wall_time={self.wall_time:.3g} s)"
        )


def check_connections(connections: Iterable[Connection], infos: dict[str, UnitInfo]) -> None:
    """Check that each connection joins an element of one component to an *input* of another,
    both of one kind (Real/Float64, Integer/Int32 or Boolean), and, when both declare a
    physical unit, the same unit.

    Raises
    ------
    ValueError
        Naming the connection and what is wrong with it.
    """
    for c in connections:
        for who in (c.src, c.dst):
            if who not in infos:
                raise ValueError(f"connection {c}: unknown component {who!r}")
        label = f"connection {c.src}.{c.src_var} -> {c.dst}.{c.dst_var}"
        a = infos[c.src].element(c.src, c.src_var)
        b = infos[c.dst].element(c.dst, c.dst_var)
        if b.causality != "input":
            raise ValueError(f"{label}: {c.dst}.{c.dst_var} is not an input")
        if a.kind not in CONNECTABLE:
            raise ValueError(
                f"{label}: {c.src}.{c.src_var} is a {a.type} (connections carry Real/Float64, "
                "Integer/Int32 and Boolean values)"
            )
        if b.kind != a.kind:
            raise ValueError(f"{label}: {c.dst}.{c.dst_var} is not a {a.kind} (it is a {b.type})")
        if a.unit and b.unit and a.unit != b.unit:
            raise ValueError(
                f"{label}: the units differ ({c.src}.{c.src_var} in {a.unit!r}, "
                f"{c.dst}.{c.dst_var} in {b.unit!r})"
            )


def default_record(components, infos: dict[str, UnitInfo]) -> list[tuple[str, str]]:
    """Every Real (Float64) output element of every component, in declaration order."""
    return [
        (c.name, name)
        for c in components
        for name, el in infos[c.name].elements.items()
        if el.causality == "output" and el.kind == "Real"
    ]


#: the grid's range: its times are whole nanoseconds, counted exactly in a double up to
#: 2**53 ns (about 104 days), its step indices exact up to 2**53 too (as in the compiled core)
GRID_T_MAX = 2**53 / 1e9


def _check_grid_range(t0: float, t1: float, step: float) -> None:
    """ValueError for a run outside the grid's range (the compiled core's words)."""
    for what, t in (("start_time", t0), ("stop_time", t1)):
        if not abs(t) <= GRID_T_MAX:
            raise ValueError(
                f"{what} = {t:.17g} s is outside the time grid's range |t| <= 9007199.254740992 "
                "s (2^53 ns, where the grid's nanosecond clock is exact)"
            )
        if not abs(t - t0) / step <= 2**53:
            raise ValueError(
                f"{what} = {t:.17g} s is more than 2^53 steps of h = {step:.17g} s from the "
                f"start time {t0:.17g} s"
            )


def time_grid(t0: float, t1: float, step: float, event_times: Iterable[float]) -> np.ndarray:
    """The communication points of a run from ``t0`` to ``t1``.

    The points t0 + k h (on an integer-nanosecond clock when h and t0 are whole nanoseconds,
    as libcosim's: each point is the double nearest the exact time, not an accumulated
    product), ``t1`` itself, and every event time in (t0, t1), sorted; a point within 1e-9 h
    of the one before it is dropped.  The times must lie within the grid's range,
    |t| <= 2**53 ns (:data:`GRID_T_MAX` s), where the nanosecond counts are exact.

    Parameters
    ----------
    t0, t1 : float
        Start and stop time.
    step : float
        The communication step h.
    event_times : iterable of float

    Returns
    -------
    numpy.ndarray

    Raises
    ------
    ValueError
        For a start or stop time outside the grid's range.
    """
    _check_grid_range(t0, t1, step)
    n = int(math.floor((t1 - t0) / step + 1e-9))
    h_ns, t0_ns = step * 1e9, t0 * 1e9
    whole = abs(h_ns - round(h_ns)) <= 1e-6 * h_ns and abs(t0_ns - round(t0_ns)) <= 1e-6
    if whole and h_ns <= 2**53:
        grid = (round(t0_ns) + round(h_ns) * np.arange(n + 1, dtype=np.int64)) / 1e9
    else:
        grid = t0 + step * np.arange(n + 1)
    if grid[-1] < t1 - 1e-9 * step:
        grid = np.append(grid, t1)
    extra = [t for t in event_times if t0 < t < t1]
    if extra:
        grid = np.union1d(grid, extra)
        keep = np.concatenate([[True], np.diff(grid) > 1e-9 * step])
        grid = grid[keep]
    return grid


def record_mask(grid: np.ndarray, t0: float, step: float, decimation: int) -> np.ndarray:
    """Which communication points are recorded: those at t0 + j decimation h.

    A point is on the regular grid when it is within 1e-9 h of t0 + k h (k the nearest
    integer, ties to even); it is recorded when k is a multiple of ``decimation``.  Points
    that an event adds off the grid are not recorded, so they shift no later sample.

    Parameters
    ----------
    grid : numpy.ndarray
        The communication points.
    t0, step : float
        Start time and communication step h.
    decimation : int

    Returns
    -------
    numpy.ndarray of bool

    Examples
    --------
    >>> record_mask(np.array([0.0, 0.1, 0.15, 0.2]), 0.0, 0.1, 2).tolist()
    [True, False, False, True]
    """
    k = np.rint((grid - t0) / step)
    regular = np.abs(grid - (t0 + k * step)) <= 1e-9 * step
    return regular & (k.astype(np.int64) % int(decimation) == 0)


def write_result(result: Result, out: Path) -> None:
    """Write ``results.parquet`` (and ``error.json`` when the run failed) into ``out``.

    A run streamed into ``out`` has its results there already: only ``error.json`` is
    written (or an old one removed).  Any other run's rows are written as a streamed run's
    are (:class:`~orchestrator.cosim.results.ResultWriter`), in chunks.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    target = out / results.RESULTS_FILE
    if result.path is None or result.path.resolve() != target.resolve():
        writer = results.ResultWriter(result.columns, out)
        for chunk in result.chunks(rows=writer.chunk_rows):
            writer.append(chunk.index.to_numpy(dtype=np.float64), chunk.to_numpy(np.float64))
        writer.close()
    err = out / "error.json"
    if result.error is not None:
        err.write_text(json.dumps(result.error.to_dict(), indent=2))
    elif err.exists():
        err.unlink()
