"""The master algorithm: steps FMI 2.0 and 3.0 Co-Simulation FMUs with per-connection delays.

The master knows nothing of microgrids: it takes components (an FMU and its start values),
connections (output -> input, each with a :class:`~orchestrator.cosim.delays.LinkModel`), external
events (a value set at an exact time) and continuous external signals, and steps them on a
fixed communication step ``h`` whose grid is cut at every event time.

Two orderings (the step loops in docs/architecture.md):

``"jacobi"``
    At each communication point every output is read, then every input is set, then every
    FMU steps.  A direct-feedthrough output (the Network's voltages) is then one step behind
    the inputs it depends on; this is what libcosim's fixed-step algorithm does.
``"feedthrough"``
    Outputs that depend on states only are read first; each FMU's inputs are set as soon as
    their sources are known; direct-feedthrough outputs are read after the inputs they depend
    on (from ``<ModelStructure><Outputs dependencies>``).  The algebraic network is then
    solved at the communication point itself.  A cycle of zero-delay feedthrough is an
    algebraic loop and is refused.

Two engines, one algorithm (docs/architecture.md):

``"compiled"`` (the default)
    The core in C (``fmus/core/``, :mod:`orchestrator.cosim.core`): it loads the FMUs'
    binaries and does the whole step loop; set-up stays here and reaches it as data.
``"python"``
    The loop below, on fmpy's raw ctypes functions with pre-allocated buffers
    (:mod:`orchestrator.cosim.fmi`): the reference.

Both take FMI 2.0 and FMI 3.0 units, Real, Integer and Boolean connections, FMI 3.0 event
mode and Intermediate Update, and the three Jacobi record points (``docs/ssp-run.md``).

Both make the same FMI calls with the same values in the same order, so their results
agree to the last bit (``tests/cosim/test_engines.py``).  The data types live in
:mod:`orchestrator.cosim.system` and are re-exported here.

Input extrapolation (:mod:`orchestrator.cosim.extrapolation`): after the inputs of a
communication point are set, the master sends the derivative of every rotating and
extrapolated input (``fmi2SetRealInputDerivatives``; an FMI 3.0 unit gets the line in its
Intermediate Update), so the units move these inputs on a straight line within the step.
``extrapolation="rotation"`` (the master's default) turns the phasors at their rate;
``"difference"`` and ``"derotated"`` take the change since the last communication point,
restarted at every event point, and make the coupling second order in h in the feedthrough
ordering (docs/convergence.md).  Both engines compute the lines in the same operations
(``fmus/core/mgcore_extrap.c``).
"""

from __future__ import annotations

import ctypes
import math
import time as _time
from collections import deque
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from orchestrator.cosim import core
from orchestrator.cosim.delays import DelayLine
from orchestrator.cosim.extrapolation import METHODS, Extrapolation
from orchestrator.cosim.fmi import Unit2, Unit3, Writer, open_unit
from orchestrator.cosim.results import ColumnMap, ResultWriter
from orchestrator.cosim.system import (
    Component,
    Connection,
    Delivery,
    Event,
    ExtrapolatedInput,
    Result,
    RotatingInput,
    Signal,
    SimulationError,
    check_connections,
    default_record,
    record_mask,
    time_grid,
    unit_info,
    write_result,
)
from orchestrator.cosim.units import CONNECTABLE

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
    "Master",
    "ORDERINGS",
    "RECORD_POINTS",
    "ENGINES",
    "EXTRAPOLATIONS",
    "record_mask",
    "write_result",
]

ORDERINGS = ("jacobi", "feedthrough")
#: when the Jacobi ordering records a value at t (``Master(record_point=...)``)
RECORD_POINTS = ("mixed", "before-inputs", "after-inputs")
ENGINES = ("compiled", "python")
#: the most parts a step that starts at an event point is split into (the core's limit)
MAX_EVENT_SUBSTEPS = 64
#: the input extrapolation methods (:mod:`orchestrator.cosim.extrapolation`)
EXTRAPOLATIONS = METHODS


class _Point:
    """Where the plan is evaluated: at a point of the grid (``inner`` False), or at an inner
    point of a step that starts at an event point and is taken in parts (``Master``'s
    ``event_substeps``), between the grid points ``ta`` and ``tb``: an inner point sends no
    packets on the delay lines and takes the time signals on the line between their values
    at ``ta`` and ``tb`` (as the compiled engine, which tabulates them on the grid)."""

    __slots__ = ("inner", "ta", "tb")

    def __init__(self):
        self.inner, self.ta, self.tb = False, 0.0, 0.0


_ON_GRID = _Point()


class _Get:
    """Read some outputs of one unit into the bus (FMI 2.0 Reals straight into it; other
    types and FMI 3.0 through a typed :class:`~orchestrator.cosim.fmi.Reader`)."""

    __slots__ = ("unit", "refs", "n", "ptr", "names", "sends", "bus_view", "reader", "point")

    def __init__(self, unit, names: list[str], bus, offset: int, sends, bus_view):
        self.unit = unit
        self.names = names
        self.n = len(names)
        self.reader = None
        if unit.version == 2 and all(unit.element(n).kind == "Real" for n in names):
            self.refs = (ctypes.c_uint * self.n)(*[unit.element(n).vr for n in names])
            self.ptr = ctypes.cast(
                ctypes.byref(bus, offset * ctypes.sizeof(ctypes.c_double)),
                ctypes.POINTER(ctypes.c_double),
            )
        else:
            self.reader = unit.reader(names, bus_view, range(offset, offset + self.n))
        # delay lines fed by these outputs: (line, bus index); sent as soon as read
        self.sends = sends
        self.bus_view = bus_view
        self.point = _ON_GRID

    def __call__(self, t: float) -> None:
        if self.reader is None:
            st = self.unit._get_real(self.unit.c, self.refs, self.n, self.ptr)
            if st > 1:
                self.unit.check(st, f"fmi2GetReal({', '.join(self.names)})", t)
        else:
            self.reader(t)
        if self.sends and not self.point.inner:
            for line, i in self.sends:
                line.send(t, float(self.bus_view[i]))


class _Set:
    """Set a unit's linked inputs from the bus, delay lines and signals (FMI 2.0 Reals in
    one fmi2SetReal; other types and FMI 3.0 through a typed
    :class:`~orchestrator.cosim.fmi.Writer`)."""

    __slots__ = (
        "unit",
        "refs",
        "n",
        "buf",
        "view",
        "bus_src",
        "bus_dst",
        "lines",
        "signals",
        "names",
        "_bus",
        "writer",
        "point",
    )

    def __init__(self, unit, items: list[tuple[str, object]], bus_view: np.ndarray):
        # items: (input name, source) with source an int (bus index), DelayLine or Signal
        self.unit = unit
        self.names = [name for name, _ in items]
        self.n = len(items)
        self.buf = (ctypes.c_double * self.n)()
        self.view = np.frombuffer(self.buf, dtype=np.float64)
        self.writer: Writer | None = None
        if unit.version == 2 and all(unit.element(n).kind == "Real" for n in self.names):
            self.refs = (ctypes.c_uint * self.n)(*[unit.element(n).vr for n in self.names])
        else:
            self.writer = unit.writer(self.names)
        direct = [(k, s) for k, (_, s) in enumerate(items) if isinstance(s, int)]
        self.bus_dst = np.array([k for k, _ in direct], dtype=np.intp)
        self.bus_src = np.array([s for _, s in direct], dtype=np.intp)
        self.lines = [(k, s) for k, (_, s) in enumerate(items) if isinstance(s, DelayLine)]
        self.signals = [(k, s.function) for k, (_, s) in enumerate(items) if isinstance(s, Signal)]
        self._bus = bus_view
        self.point = _ON_GRID

    def __call__(self, t: float) -> None:
        if len(self.bus_src):
            self.view[self.bus_dst] = self._bus[self.bus_src]
        for k, line in self.lines:
            self.view[k] = line.receive(t)
        if self.signals:
            p = self.point
            if p.inner:
                # signal_at in fmus/core/mgcore_step.c, between the knots ta and tb
                w = (t - p.ta) / (p.tb - p.ta)
                for k, fn in self.signals:
                    va = float(fn(p.ta))
                    self.view[k] = va + (float(fn(p.tb)) - va) * w
            else:
                for k, fn in self.signals:
                    self.view[k] = fn(t)
        if self.writer is not None:
            self.writer(self.view, t)
            return
        st = self.unit._set_real(self.unit.c, self.refs, self.n, self.buf)
        if st > 1:
            self.unit.check(st, f"fmi2SetReal({', '.join(self.names)})", t)


class _Extrapolate:
    """Send the extrapolated inputs' lines (after the inputs are set): the line of
    :class:`~orchestrator.cosim.extrapolation.Extrapolation` at this point, per unit with
    all of its extrapolated inputs.  An FMI 2.0 unit gets (u_k, du_k) through one
    ``fmi2SetRealInputDerivatives``; an FMI 3.0 unit keeps them for its Intermediate Update
    callback, which sets u_k + du_k (t_s - t_k) at each intermediate time t_s of the step
    (:mod:`orchestrator.cosim.fmi`)."""

    __slots__ = ("ex", "calls", "values", "epoch", "buf", "view", "perm", "src")

    def __init__(self, ex: Extrapolation, groups, values: np.ndarray, epoch):
        # groups: (unit, [(input name, position in the line)]) in call order; the
        # derivatives of all calls sit in one buffer, each call's run contiguous
        self.ex, self.values, self.epoch = ex, values, epoch
        n_all = sum(len(items) for _, items in groups)
        self.buf = (ctypes.c_double * max(n_all, 1))()
        self.view = np.frombuffer(self.buf, dtype=np.float64)[:n_all]
        self.perm = np.array([k for _, items in groups for _, k in items], dtype=np.intp)
        self.src = ex.sources[self.perm]  # the bus slot of each input, in call order
        self.calls = []
        offset = 0
        for unit, items in groups:
            n = len(items)
            names = [name for name, _ in items]
            if unit.version == 2:
                refs = (ctypes.c_uint * n)(*[unit.element(name).vr for name in names])
                ptr = ctypes.cast(
                    ctypes.byref(self.buf, offset * ctypes.sizeof(ctypes.c_double)),
                    ctypes.POINTER(ctypes.c_double),
                )
                fn = unit.raw["fmi2SetRealInputDerivatives"]
                call = (unit, names, refs, n, (ctypes.c_int * n)(*[1] * n), ptr, fn)
            else:
                # (writer, t_k, u_k, du_k) read by the unit's Intermediate Update callback
                extra = [unit.writer(names), 0.0, np.zeros(n), np.zeros(n)]
                unit.extrapolations.append(extra)
                call = (unit, names, extra, n, offset, None, None)
            self.calls.append(call)
            offset += n

    def __call__(self, t: float) -> None:
        self.send(self.ex.step(t, self.values, self.epoch()).du, t)

    def send(self, du: np.ndarray, t: float) -> None:
        """Give the units the line from t_k = t with the derivatives ``du`` (in the line's
        order) and the values just set."""
        self.view[:] = du[self.perm]
        for unit, names, refs, n, order, ptr, fn in self.calls:
            if fn is None:  # FMI 3.0: refs is the unit's extrapolation, order the offset
                refs[1] = t
                refs[2][:] = self.values[self.src[order : order + n]]
                refs[3][:] = self.view[order : order + n]
                continue
            st = fn(unit.c, refs, n, order, ptr)
            if st > 1:
                unit.check(st, f"fmi2SetRealInputDerivatives({', '.join(names)})", t)


class Master:
    """Co-simulation of connected FMUs on a fixed communication step.

    Parameters
    ----------
    components : sequence of Component
    connections : sequence of Connection
        Real output -> Real input links; each carries its own delay/jitter/loss model.
    step : float
        Communication step h in seconds.
    ordering : {"feedthrough", "jacobi"}
    record : list of (component, variable), optional
        What to record; default: every output of every component.
    decimation : int
        Record the communication points at t0 + j decimation h (j = 0, 1, ...).
    signals : sequence of Signal, optional
        Continuous external inputs.
    progress : bool
        Show a progress bar on the terminal (stderr).
    rotating_inputs : sequence of RotatingInput, optional
        Phasor inputs whose derivative is sent every step (input extrapolation).
    engine : {"compiled", "python"}
        The loop that steps the FMUs: the compiled core (default) or the Python loop (the
        reference).  Same calls, same results.
    extrapolation : {"rotation", "difference", "derotated"}
        How the rotating (and extrapolated) inputs move within a step
        (:mod:`orchestrator.cosim.extrapolation`): ``"rotation"`` (the default) turns each
        phasor at its rate; ``"difference"`` and ``"derotated"`` add the change since the
        last communication point, restarted at every event point (second order in h).
    extrapolated_inputs : sequence of ExtrapolatedInput, optional
        Scalar inputs extrapolated from their last two communication points (with
        ``"difference"`` or ``"derotated"``).
    event_substeps : int
        A step that starts at a point where events were applied is taken in this many equal
        parts (1, the default: not split).  The extrapolation restarts there, so the first
        part holds what its history cannot give yet; a shorter first part cuts the error
        that hold makes where the system moves fastest (docs/convergence.md).  Their inner
        points are communication points that record nothing and send no packets on the
        delay lines; the time signals there lie on the line between the step's ends.
    notes : dict, optional
        Copied into every :class:`Result` (counts the system's builder reports, for
        example deliveries dropped because they arrive after the stop time).
    column_map : ColumnMap, optional
        Renamed and derived columns of the results
        (:class:`~orchestrator.cosim.results.ColumnMap`), in both engines.
    profile : bool
        Time every FMU call (compiled engine): :attr:`Result.profile` holds the "FMU floor".
    record_point : {"mixed", "before-inputs", "after-inputs"}
        Jacobi ordering only: where a communication point t records its values.  "mixed"
        (the default): a link source as read for the links, before the inputs at t are set,
        every other value after; "before-inputs": every value before the inputs at t are set
        (what libcosim's observers sample); "after-inputs": every value after (what Ecos
        samples).  The coupling is the same; only a direct-feedthrough output differs, as
        it depends on the inputs it is read after.

    Examples
    --------
    >>> from orchestrator.cosim.fmus import fmu_path
    >>> m = Master([Component("sg", fmu_path("SynchronousGenerator"))], [], step=1e-3,
    ...            record=[("sg", "omega")])
    >>> r = m.run(0.01)
    >>> r.ok, len(r.data)
    (True, 11)
    """

    def __init__(
        self,
        components: Sequence[Component],
        connections: Sequence[Connection],
        step: float,
        ordering: str = "feedthrough",
        record: Sequence[tuple[str, str]] | None = None,
        decimation: int = 1,
        signals: Sequence[Signal] = (),
        progress: bool = False,
        rotating_inputs: Sequence[RotatingInput] = (),
        engine: str = "compiled",
        notes: dict | None = None,
        profile: bool = False,
        record_point: str = "mixed",
        extrapolation: str = "rotation",
        extrapolated_inputs: Sequence[ExtrapolatedInput] = (),
        column_map: ColumnMap | None = None,
        event_substeps: int = 1,
    ):
        if engine not in ENGINES:
            raise ValueError(f"engine = {engine!r} must be one of {ENGINES}")
        if extrapolation not in EXTRAPOLATIONS:
            raise ValueError(f"extrapolation = {extrapolation!r} must be one of {EXTRAPOLATIONS}")
        if extrapolation == "rotation" and extrapolated_inputs:
            raise ValueError(
                "extrapolated_inputs need extrapolation = 'difference' or 'derotated' "
                "('rotation' extrapolates rotating inputs only)"
            )
        self.extrapolation = extrapolation
        self.extrapolated_inputs = list(extrapolated_inputs)
        if (
            isinstance(event_substeps, bool)
            or not isinstance(event_substeps, int)
            or not (1 <= event_substeps <= MAX_EVENT_SUBSTEPS)
        ):
            raise ValueError(
                f"event_substeps = {event_substeps!r} must be an integer from 1 to "
                f"{MAX_EVENT_SUBSTEPS}"
            )
        self.event_substeps = event_substeps
        self._point = _Point()
        self.engine = engine
        self.notes = dict(notes or {})
        self.column_map = column_map
        self.profile = bool(profile)
        if not (math.isfinite(step) and step > 0):
            raise ValueError(f"step = {step!r} must be finite and > 0")
        if ordering not in ORDERINGS:
            raise ValueError(f"ordering = {ordering!r} must be one of {ORDERINGS}")
        if record_point not in RECORD_POINTS:
            raise ValueError(f"record_point = {record_point!r} must be one of {RECORD_POINTS}")
        if record_point != "mixed" and ordering != "jacobi":
            raise ValueError(f"record_point = {record_point!r} applies to the Jacobi ordering")
        self.record_point = record_point
        if decimation < 1:
            raise ValueError(f"decimation = {decimation!r} must be >= 1")
        names = [c.name for c in components]
        if len(set(names)) != len(names):
            raise ValueError(f"component names must be unique, got {names}")
        self.components = list(components)
        self.connections = list(connections)
        self.step = float(step)
        self.ordering = ordering
        self.decimation = int(decimation)
        self.signals = list(signals)
        self.rotating_inputs = list(rotating_inputs)
        self.progress = progress
        self._record = list(record) if record is not None else None
        self.units: dict[str, Unit2 | Unit3] = {}
        # event points applied so far, and their number when the link sources were last
        # read (the restart of the extrapolation, orchestrator/cosim/extrapolation.py)
        self._epoch = 0
        self._read_epoch = 0

    # ------------------------------------------------------------------ set-up
    def _instantiate(self, t0: float) -> None:
        self._start_time = float(t0)
        self._epoch = self._read_epoch = 0
        infos = {c.name: unit_info(c.name, c.fmu) for c in self.components}
        check_connections(self.connections, infos)
        for s in self.signals:
            info = infos.get(s.component)
            el = info.element(s.component, s.variable) if info else None
            if el is None or el.causality != "input" or el.kind != "Real":
                raise ValueError(f"signal {s.component}.{s.variable} is not a Real input")
        rotating = {r.component for r in self.rotating_inputs}
        rotating |= {x.component for x in self.extrapolated_inputs}
        for comp in self.components:
            self.units[comp.name] = open_unit(comp, intermediate=comp.name in rotating)
        for comp in self.components:
            self.units[comp.name].setup(t0, comp.start)

    def _build(self) -> None:
        """Allocate the bus and compile the per-step call plan."""
        record = self._record_list()
        for comp, var in record:
            if comp not in self.units:
                raise ValueError(f"record: unknown component {comp!r}")
            el = self.units[comp].element(var)
            if el.kind not in CONNECTABLE:
                raise ValueError(
                    f"record: {comp}.{var} is a {el.type} (Real/Float64, Integer/Int32 and "
                    "Boolean values can be recorded)"
                )
        reads: dict[str, list[str]] = {n: [] for n in self.units}
        for c in self.connections:
            if c.src_var not in reads[c.src]:
                reads[c.src].append(c.src_var)
        for comp, var in record:
            if var not in reads[comp]:
                reads[comp].append(var)
        for rot in self.rotating_inputs:
            comp, var = rot.rate_source
            if comp not in reads:
                raise ValueError(f"rotating input: unknown component {comp!r}")
            if var not in reads[comp]:
                reads[comp].append(var)
        index: dict[tuple[str, str], int] = {}
        for n, names in reads.items():
            for v in names:
                index[(n, v)] = len(index)
        # record_point="after-inputs" (Jacobi): recorded link sources get a second slot
        self._late: dict[tuple[str, str], int] = {}
        self._late_reads: dict[str, list[str]] = {}
        if self.ordering == "jacobi" and self.record_point == "after-inputs":
            linked = {(c.src, c.src_var) for c in self.connections}
            for n, names in reads.items():
                again = [v for v in names if (n, v) in linked and (n, v) in set(record)]
                if again:
                    self._late_reads[n] = again
                    for v in again:
                        self._late[(n, v)] = len(index) + len(self._late)
        self.bus = (ctypes.c_double * max(len(index) + len(self._late), 1))()
        self.bus_view = np.frombuffer(self.bus, dtype=np.float64)
        self.index = index
        self.record_cols = [f"{c}.{v}" for c, v in record]
        self.record_idx = np.array(
            [self._late.get((c, v), index[(c, v)]) for c, v in record], dtype=np.intp
        )

        # the source of each linked input
        self.lines: list[tuple[Connection, DelayLine]] = []
        sources: dict[str, list[tuple[str, object]]] = {n: [] for n in self.units}
        for c in self.connections:
            if c.link.is_ideal:
                sources[c.dst].append((c.dst_var, index[(c.src, c.src_var)]))
            else:
                line = DelayLine(c.link, initial=math.nan)
                self.lines.append((c, line))
                sources[c.dst].append((c.dst_var, line))
        for s in self.signals:
            sources[s.component].append((s.variable, s))
        for n, items in sources.items():
            dst = [name for name, _ in items]
            dup = {d for d in dst if dst.count(d) > 1}
            if dup:
                raise ValueError(f"component {n}: input(s) {sorted(dup)} are fed twice")

        def make_get(n, names):
            start = index[(n, names[0])]
            idx = [index[(n, v)] for v in names]
            assert idx == list(range(start, start + len(names)))  # bus slots are contiguous
            sends = [
                (line, i) for c, line in self.lines for i in [index[(c.src, c.src_var)]] if i in idx
            ]
            return _Get(self.units[n], names, self.bus, start, sends, self.bus_view)

        # a plain read of everything (before the initial values propagate: fills the bus
        # and gives the delay lines the value they hold until the first packet arrives);
        # it sends nothing, so the first packet on each line is the one sent at t0
        self.read_all = []
        for n, names in reads.items():
            if names:
                g = make_get(n, names)
                g.sends = []
                self.read_all.append(g)

        plan: list[object] = []
        if self.ordering == "jacobi":
            # link sources are read before any input changes (the Jacobi lag); values read
            # only for recording are read after, so a recorded input shows what was set
            linked = {(c.src, c.src_var) for c in self.connections}
            early = [
                (n, [v for v in names if (n, v) in linked or self.record_point == "before-inputs"])
                for n, names in reads.items()
            ]
            plan += [make_get(n, names) for n, names in early if names]
            # external events are set here, with the inputs (after the link sources are read)
            self._events_at = len(plan)
            plan += [
                _Set(self.units[n], items, self.bus_view) for n, items in sources.items() if items
            ]
            late = [] if self.record_point == "before-inputs" else [
                (n, [v for v in names if (n, v) not in linked]) for n, names in reads.items()
            ]  # fmt: skip
            plan += [make_get(n, names) for n, names in late if names]
            if self.record_point == "after-inputs":
                # recorded link sources read again after the inputs are set, into slots of
                # their own (the links keep the values read before)
                plan += [
                    _Get(self.units[n], names, self.bus, self._late[(n, names[0])], [],
                         self.bus_view)
                    for n, names in self._late_reads.items()
                ]  # fmt: skip
        else:
            self._events_at = 0  # events first: feedthrough outputs are read after them
            plan = self._feedthrough_plan(reads, sources, index, make_get)
        # the derivatives of the extrapolated inputs, from the values just read
        extrapolation = self._extrapolation_plan(index)
        if extrapolation is not None:
            plan.append(extrapolation)
        self.plan = plan
        for a in plan:
            if isinstance(a, (_Get, _Set)):
                a.point = self._point

    def _extrapolation_plan(self, index) -> _Extrapolate | None:
        """The action that sends the extrapolated inputs' derivatives (None if there are
        none): pairs first, then scalars, one call per unit in order of appearance."""
        feeds = {
            (c.dst, c.dst_var): index[(c.src, c.src_var)]
            for c in self.connections
            if c.link.is_ideal
        }
        pairs, scalars = [], []
        groups: dict[str, list[tuple[str, int]]] = {}
        seen: set[tuple[str, str]] = set()

        def claim(comp: str, var: str, what: str) -> int:
            """The bus index that feeds an extrapolated input."""
            if comp not in self.units:
                raise ValueError(f"{what}: unknown component {comp!r}")
            unit = self.units[comp]
            el = unit.element(var)
            if unit.version == 3 and not (
                unit.info.caps.intermediate_update and el.intermediate_update
            ):
                kind = " ".join(what.split()[:2])  # "rotating input" or "extrapolated input"
                raise ValueError(
                    f"{kind} {comp}.{var}: an FMI 3.0 unit takes it through Intermediate "
                    "Update (providesIntermediateUpdate and the input's "
                    'intermediateUpdate="true"), which this unit does not declare'
                )
            if (comp, var) in seen:
                raise ValueError(f"{what}: {comp}.{var} is extrapolated twice")
            seen.add((comp, var))
            if (comp, var) not in feeds:
                raise ValueError(f"{what} must be fed by zero-delay connections")
            return feeds[(comp, var)]

        for rot in self.rotating_inputs:
            what = f"rotating input {rot.component}.{rot.re}/{rot.im}"
            src = (claim(rot.component, rot.re, what), claim(rot.component, rot.im, what))
            k = 2 * len(pairs)
            pairs.append((src[0], src[1], index[tuple(rot.rate_source)], rot.omega_b))
            groups.setdefault(rot.component, []).extend([(rot.re, k), (rot.im, k + 1)])
        for x in self.extrapolated_inputs:
            src = claim(x.component, x.variable, f"extrapolated input {x.component}.{x.variable}")
            el = self.units[x.component].element(x.variable)
            if el.causality != "input" or el.variability != "continuous" or el.kind != "Real":
                raise ValueError(
                    f"extrapolated input {x.component}.{x.variable} is not a continuous Real input"
                )
            # the scalars follow the pairs in the line
            groups.setdefault(x.component, []).append((x.variable, 2 * len(pairs) + len(scalars)))
            scalars.append((src, x.sample_period))
        if not pairs and not scalars:
            return None
        ex = Extrapolation(self.extrapolation, pairs, scalars, self._start_time)
        ordered = [(self.units[n], items) for n, items in groups.items()]
        return _Extrapolate(ex, ordered, self.bus_view, lambda: self._read_epoch)

    def _feedthrough_plan(self, reads, sources, index, make_get):
        """Order gets and sets so each feedthrough output is read after its inputs."""
        # which of a unit's reads wait for which of its inputs
        waits: dict[tuple[str, str], set[str]] = {}
        for n, names in reads.items():
            inputs = set(self.units[n].info.elements_of("input"))
            for v in names:
                deps = self.units[n].depends_on(v)
                waits[(n, v)] = inputs if deps is None else deps
        linked = {n: {name for name, _ in items} for n, items in sources.items()}
        line_src = {id(line): index[(c.src, c.src_var)] for c, line in self.lines}
        read_done: set[tuple[str, str]] = set()
        set_done: set[str] = set()
        plan: list[object] = []
        pending_reads = {(n, v) for n, names in reads.items() for v in names}
        while pending_reads or len(set_done) < sum(1 for i in sources.values() if i):
            progress = False
            # reads whose input dependencies are all set (or not linked at all)
            for n, names in reads.items():
                ready = [
                    v
                    for v in names
                    if (n, v) in pending_reads
                    and (n in set_done or not (waits[(n, v)] & linked[n]))
                ]
                # keep the bus contiguous: read runs of consecutive names
                run: list[str] = []
                for v in names:
                    if v in ready:
                        run.append(v)
                    elif run:
                        plan.append(make_get(n, run))
                        run = []
                if run:
                    plan.append(make_get(n, run))
                for v in ready:
                    pending_reads.discard((n, v))
                    read_done.add((n, v))
                    progress = True
            # a unit's inputs are set once every zero-delay source has been read
            for n, items in sources.items():
                if not items or n in set_done:
                    continue
                # zero-delay sources, also lossy or jittery ones (a packet may arrive at t)
                srcs = [s for _, s in items if isinstance(s, int)] + [
                    line_src[id(s)]
                    for _, s in items
                    if isinstance(s, DelayLine) and s.model.delay == 0
                ]
                keys = {k for k, i in index.items() if i in srcs}
                if keys <= read_done:
                    plan.append(_Set(self.units[n], items, self.bus_view))
                    set_done.add(n)
                    progress = True
            if not progress:
                stuck = sorted(f"{n}.{v}" for n, v in pending_reads)
                raise ValueError(
                    "algebraic loop of zero-delay direct feedthrough through " + ", ".join(stuck)
                )
        return plan

    # -------------------------------------------------------------------- run
    def run(
        self,
        stop_time: float,
        events: Sequence[Event] = (),
        start_time: float = 0.0,
        out: Path | None = None,
        chunk_rows: int | None = None,
    ) -> Result:
        """Run from ``start_time`` to ``stop_time``; never raises for an FMU failure.

        Parameters
        ----------
        stop_time : float
        events : sequence of Event
            Values set at exact times (they become communication points).
        start_time : float
        out : Path, optional
            Folder for ``results.parquet`` (and ``error.json`` if the run failed): the
            recorded rows are written into it as the run goes, in chunks, and what was
            recorded up to a failure stays in it.  Without it, the rows are kept in memory
            (:attr:`Result.data`).
        chunk_rows : int, optional
            The most rows held before they are written (one Parquet row group); default
            :func:`~orchestrator.cosim.results.chunk_rows_for` of the recorded columns.

        Returns
        -------
        Result
            With ``out``, a streamed result: its ``data`` is read back from the file when
            asked for (:class:`~orchestrator.cosim.system.Result`).
        """
        if not (stop_time > start_time):
            raise ValueError(f"stop_time = {stop_time!r} must be > start_time = {start_time!r}")
        events = sorted(events)
        for e in events:
            if not (start_time <= e.time <= stop_time):
                raise ValueError(f"event {e} is outside [{start_time}, {stop_time}]")
        if self.event_substeps > 1:
            fixed = [
                c.name for c in self.components if not unit_info(c.name, c.fmu).caps.variable_step
            ]
            if fixed:
                raise ValueError(
                    f"event_substeps = {self.event_substeps}: {', '.join(fixed)} declare(s) "
                    "canHandleVariableCommunicationStepSize = false, so their step cannot be "
                    "taken in parts (use event_substeps = 1)"
                )
        if self.engine == "compiled":
            result = core.run_compiled(
                self.components,
                self.connections,
                self.step,
                self.ordering,
                self._record,
                self.decimation,
                self.signals,
                self.rotating_inputs,
                events,
                start_time,
                stop_time,
                progress=self.progress,
                profile=self.profile,
                notes=self.notes,
                record_point=self.record_point,
                out=out,
                chunk_rows=chunk_rows,
                extrapolation=self.extrapolation,
                extrapolated_inputs=self.extrapolated_inputs,
                column_map=self.column_map,
                event_substeps=self.event_substeps,
            )
        else:
            result = self._run_python(stop_time, events, start_time, out, chunk_rows)
        if out is not None:
            write_result(result, out)  # the rows are there: error.json
        return result

    def plan_text(self) -> str:
        """The FMI calls of one communication point as this engine plans them, one action a
        line: ``get UNIT a,b`` (fmi2GetReal), ``set UNIT a,b`` (fmi2SetReal), ``der UNIT
        re,im`` (fmi2SetRealInputDerivatives) and ``events`` where the events apply.

        Returns
        -------
        str
        """
        if self.engine == "compiled":
            text, blob = core.describe(
                self.components,
                self.connections,
                self.step,
                self.ordering,
                self._record,
                self.decimation,
                signals=[(s, np.zeros(1), np.zeros(1)) for s in self.signals],
                rotating_inputs=self.rotating_inputs,
                record_point=self.record_point,
                extrapolation=self.extrapolation,
                extrapolated_inputs=self.extrapolated_inputs,
            )
            with core.CoreSystem(text, blob) as cs:
                return cs.plan()
        try:
            self._instantiate(0.0)
            self._build()
            lines = []
            for k, action in enumerate(self.plan):
                if k == self._events_at:
                    lines.append("events")
                if isinstance(action, _Extrapolate):
                    for unit, names, *_ in action.calls:
                        lines.append(f"der {unit.name} {','.join(names)}")
                    continue
                kind = {_Get: "get", _Set: "set"}[type(action)]
                lines.append(f"{kind} {action.unit.name} {','.join(action.names)}")
            if self._events_at == len(self.plan):
                lines.append("events")
            return "\n".join(lines) + "\n"
        finally:
            for u in self.units.values():
                u.free()
            self.units.clear()

    def _record_list(self) -> list[tuple[str, str]]:
        """What the run records (every Real output by default)."""
        if self._record is not None:
            return list(self._record)
        infos = {c.name: unit_info(c.name, c.fmu) for c in self.components}
        return default_record(self.components, infos)

    def _run_python(
        self,
        stop_time: float,
        events: list[Event],
        start_time: float,
        out: Path | None = None,
        chunk_rows: int | None = None,
    ) -> Result:
        """The Python engine's loop; its recorded rows go to a
        :class:`~orchestrator.cosim.results.ResultWriter` a chunk at a time."""
        wall = _time.perf_counter()
        grid = time_grid(start_time, stop_time, self.step, [e.time for e in events])
        recorded = record_mask(grid, start_time, self.step, self.decimation)
        cols = [f"{c}.{v}" for c, v in self._record_list()]
        writer = ResultWriter(cols, out, chunk_rows, self.column_map)
        cap = max(1, min(writer.chunk_rows, int(recorded.sum())))
        rows = np.full((cap, len(cols)), np.nan)
        times = np.full(cap, np.nan)
        error: SimulationError | None = None
        n_done = 0  # steps taken: the grid's, and the parts of the split ones
        rec = 0
        bar = None
        ended = False
        try:
            self._instantiate(start_time)
            self._build()
            ev = deque(events)
            self._apply_events(ev, start_time)
            # delay lines start out holding their source's initial value
            for g in self.read_all:
                g(start_time)
            for c, line in self.lines:
                line.reset(float(self.bus_view[self.index[(c.src, c.src_var)]]))
            # initial values: propagate through the links (twice: feedthrough chains)
            for _ in range(2):
                self._evaluate(start_time)
            for u in self.units.values():
                u.exit_initialization(start_time)
            if self.progress:
                from tqdm import tqdm

                bar = tqdm(
                    total=len(grid) - 1,
                    unit="step",
                    desc="co-simulation",
                    leave=False,
                    disable=None,
                )  # no bar when stderr is not a terminal
            units = list(self.units.values())
            # FMI 2.0: fmi2DoStep called straight from the loop (no method call per step)
            steps = [(u._do_step, u.c, u) if u.version == 2 else (None, None, u) for u in units]
            point = self._point
            for k in range(len(grid) - 1):
                t, t_next = grid[k], grid[k + 1]
                epoch = self._epoch
                self._evaluate(t, ev)
                if recorded[k]:
                    times[rec] = t
                    rows[rec] = self.bus_view[self.record_idx]
                    rec += 1
                    if rec == cap:
                        writer.append(times, rows)
                        rec = 0
                parts = self.event_substeps if self._epoch != epoch else 1
                t_a = t
                for j in range(1, parts + 1):
                    # the inner points as next_point in fmus/core/mgcore_step.c computes them
                    t_b = t_next if j == parts else t + (t_next - t) * j / parts
                    h = t_b - t_a
                    for do_step, c, u in steps:
                        if do_step is None:
                            u.step(t_a, h)  # FMI 3.0: through its events (orchestrator.cosim.fmi)
                            continue
                        st = do_step(c, t_a, h, 1)
                        if st > 1:
                            u.check(st, "fmi2DoStep", t_a)
                    n_done += 1
                    if j < parts:
                        point.inner, point.ta, point.tb = True, t, t_next
                        try:
                            self._evaluate(t_b)
                        finally:
                            point.inner = False
                    t_a = t_b
                if bar is not None and k % 1000 == 0:
                    bar.update(min(1000, len(grid) - 1 - bar.n))
            t = grid[-1]
            self._evaluate(t, ev)
            if recorded[-1]:
                times[rec] = t
                rows[rec] = self.bus_view[self.record_idx]
                rec += 1
            ended = True
        except SimulationError as exc:
            error = exc
            ended = True
        finally:
            if bar is not None:
                bar.close()
            counts = {n: dict(u.counts) for n, u in self.units.items() if u.version == 3}
            for u in self.units.values():
                u.free()
            self.units.clear()
            # the rows up to the end, or up to the failure
            writer.append(times[:rec], rows[:rec])
            writer.close(create=ended)
        result = Result(
            writer.frame() if out is None else None,
            error,
            n_done,
            _time.perf_counter() - wall,
            dict(self.notes),
            path=writer.path,
            write_time=writer.write_time,
        )
        result.counts = counts
        return result

    def _apply_events(self, ev: deque, t: float) -> None:
        eps = 1e-9 * max(1.0, abs(t))
        if ev and ev[0].time <= t + eps:
            self._epoch += 1  # a discontinuity: the extrapolation restarts
        while ev and ev[0].time <= t + eps:
            e = ev.popleft()
            if isinstance(e.variable, dict):
                self.units[e.component].set_values(e.variable, t)
            else:
                self.units[e.component].set_value(e.variable, e.value, t)

    def _evaluate(self, t: float, ev: deque | None = None) -> None:
        """Bring every input up to date at communication point t.

        The events due at t (from ``ev``) are set before any output is read in the
        feedthrough ordering, and together with the inputs, after the link sources are
        read, in the Jacobi ordering: a Jacobi step from t sees outputs at t as they were
        before the event (as libcosim's override manipulator does).
        """
        plan, split = self.plan, self._events_at
        for action in plan[:split]:
            action(t)
        before = self._epoch
        if ev is not None:
            self._apply_events(ev, t)
        # the values the extrapolation differences show this point's events in the
        # feedthrough ordering (the link sources are read after them), not in Jacobi
        self._read_epoch = before if self.ordering == "jacobi" else self._epoch
        for action in plan[split:]:
            action(t)
