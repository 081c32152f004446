"""The compiled co-simulation core (``fmus/core/``) from Python: system descriptions and the
compiled engine.

The core is one shared library, ``mgcore.so``, built with the FMUs and installed beside them
(:func:`library_path`; its sources in :func:`sources_dir`).  It is the binary of every system
FMU (the FMI 2.0 and FMI 3.0 APIs, reading ``resources/system.txt``) and has a small C API of
its own, which :func:`run_compiled` uses: the engine behind ``Master(engine="compiled")``.
It takes what the Python engine takes: FMI 2.0 and FMI 3.0 Co-Simulation units, Real /
Integer / Boolean connections, records and events, FMI 3.0 arrays, event mode with early
return, Intermediate Update for rotating inputs, the Jacobi record points
(``docs/ssp-run.md``).

Set-up stays in Python and reaches the core as data (:func:`describe`): the units' variables
with the input dependencies of their outputs (``ModelStructure``), start values, connections
(FMI 3.0: each array's element and the array's start values), connections with their
delays, events, the time signals evaluated on the run's communication points,
and, for a link with jitter or loss (or a delay that is not a multiple of the step), the
arrival time of every packet, drawn from the link's seeded generator.  The core plans the
FMI calls of a communication point itself, as the Python engine does (an algebraic loop is an
error), and steps the FMUs.

The description is a line-based text (``mgcosim-system 1``), documented in
``fmus/core/README.md``.

Examples
--------
>>> from orchestrator.cosim.fmus import fmu_path
>>> from orchestrator.cosim.system import Component
>>> text, blob = describe([Component("sg", fmu_path("SynchronousGenerator"))], [], step=1e-3,
...                       stop_time=0.01, record=[("sg", "omega")])
>>> text.splitlines()[0]
'mgcosim-system 1'
"""

from __future__ import annotations

import ctypes
import math
import os
import time as _time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from orchestrator.cosim import fmus
from orchestrator.cosim.delays import LinkModel
from orchestrator.cosim.fmi import _parse_start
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
    UnitInfo,
    check_connections,
    default_record,
    feedthrough_inputs,
    unit_info,
)
from orchestrator.cosim.units import CONNECTABLE

__all__ = [
    "LIBRARY",
    "library_path",
    "sources_dir",
    "source_files",
    "Exposed",
    "describe",
    "CoreSystem",
    "CoreError",
    "run_compiled",
    "PROFILE_KINDS",
]

#: file name of the core library beside the built FMUs
LIBRARY = "mgcore.so"
#: the list of the library's C sources, installed with them (fmus/core/mgcore_sources.txt)
SOURCE_LIST = "mgcore_sources.txt"
#: what the core's profile counts, by kind of FMI call
PROFILE_KINDS = ("get", "set", "derivatives", "doStep", "events", "set-up")

_OK, _FMU_ERROR, _INVALID, _FINISHED = 0, 1, 2, 3


class CoreError(ValueError):
    """The core refused a system description or a call; the message names the field."""


def library_path() -> Path:
    """The core library (``mgcore.so``) beside the built FMUs.

    Raises
    ------
    orchestrator.cosim.fmus.FmuNotBuiltError
        If it is not built.
    """
    path = fmus.fmu_dir() / LIBRARY
    if not path.is_file():
        raise fmus.FmuNotBuiltError(
            f"{path} does not exist: the core is built with the FMUs by 'pip install .' "
            "(or set MGCOSIM_FMU_DIR to a build's fmu_out folder)"
        )
    return path


def sources_dir() -> Path:
    """The core's C sources as installed beside the library (for source-code system FMUs)."""
    path = fmus.fmu_dir() / "mgcore_src"
    if not (path / SOURCE_LIST).is_file():
        raise fmus.FmuNotBuiltError(f"{path} holds no core sources ({SOURCE_LIST})")
    return path


def source_files() -> tuple[str, ...]:
    """The core library's C sources, file names in :func:`sources_dir`, as CMake built them.

    Returns
    -------
    tuple of str
        The names listed in ``mgcore_sources.txt`` (comment lines start with ``#``).
    """
    text = (sources_dir() / SOURCE_LIST).read_text()
    return tuple(x.strip() for x in text.splitlines() if x.strip() and not x.startswith("#"))


_LIBS: dict[tuple, ctypes.CDLL] = {}


def _lib() -> ctypes.CDLL:
    path = library_path()
    st = path.stat()
    key = (str(path), st.st_size, st.st_mtime_ns)
    if key in _LIBS:
        return _LIBS[key]
    lib = ctypes.CDLL(str(path))
    p, c_long, c_int, dbl = ctypes.c_void_p, ctypes.c_long, ctypes.c_int, ctypes.c_double
    sig = {
        "mgc_create": (
            p,
            [
                ctypes.c_char_p,
                ctypes.c_size_t,
                ctypes.c_char_p,
                ctypes.c_size_t,
                ctypes.c_char_p,
                ctypes.c_char_p,
                ctypes.c_size_t,
            ],
        ),
        "mgc_free": (None, [p]),
        "mgc_message": (ctypes.c_char_p, [p]),
        "mgc_plan": (ctypes.c_char_p, [p]),
        "mgc_grid": (c_long, [p, ctypes.POINTER(dbl), c_long]),
        "mgc_set_arrivals": (c_int, [p, c_int, ctypes.POINTER(dbl), c_long]),
        "mgc_set_profile": (None, [p, c_int]),
        "mgc_start": (c_int, [p]),
        "mgc_advance": (c_int, [p, c_long, ctypes.POINTER(c_long)]),
        "mgc_stop": (None, [p]),
        "mgc_steps": (c_long, [p]),
        "mgc_rows": (c_long, [p]),
        "mgc_columns": (c_int, [p]),
        "mgc_times": (ctypes.POINTER(dbl), [p]),
        "mgc_values": (ctypes.POINTER(dbl), [p]),
        "mgc_clear_rows": (None, [p]),
        "mgc_set_row_capacity": (c_int, [p, c_long]),
        "mgc_error_info": (
            c_int,
            [
                p,
                ctypes.POINTER(ctypes.c_char_p),
                ctypes.POINTER(ctypes.c_char_p),
                ctypes.POINTER(dbl),
                ctypes.POINTER(c_int),
                ctypes.POINTER(ctypes.c_char_p),
            ],
        ),
        "mgc_profile": (dbl, [p, c_int, c_int, ctypes.POINTER(c_long)]),
        "mgc_timer_cost": (dbl, []),
        "mgc_units": (c_int, [p]),
        "mgc_unit_name": (ctypes.c_char_p, [p, c_int]),
        "mgc_unit_counts": (c_int, [p, c_int, ctypes.POINTER(c_long), ctypes.POINTER(c_long)]),
    }
    for name, (res, args) in sig.items():
        fn = getattr(lib, name)
        fn.restype = res
        fn.argtypes = args
    _LIBS[key] = lib
    return lib


# ---------------------------------------------------------------- descriptions


def _tok(s: str) -> str:
    s = str(s)
    if s and not any(c in s for c in ' \t\r\n"#\\'):
        return s
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _real(x) -> str:
    return repr(float(x))


_TYPES = {
    "Real": "Real",
    "Integer": "Integer",
    "Enumeration": "Integer",
    "Boolean": "Boolean",
    "String": "String",
}


def _vtype(v) -> str:
    """The description's type of an FMI 2.0 variable (an Enumeration is read as an Integer)."""
    return _TYPES.get(v.type, "String")


def _kind(info: UnitInfo, el) -> str:
    """The description's type of an element: its kind (FMI 3.0 Float64 is Real, Int32 is
    Integer), ``String`` for a type the core neither sets nor reads."""
    if info.fmi_version == 2:
        return _vtype(el.variable)
    return el.kind if el.kind in CONNECTABLE else "String"


def _value(kind: str, name: str, value) -> str:
    if kind == "Real":
        return _real(value)
    if kind == "Boolean":
        return "1" if bool(value) else "0"
    if kind == "Integer":
        return str(int(value))
    raise ValueError(f"{name}: only Real, Integer and Boolean values can be set")


def _element(infos: dict, component: str, name: str):
    """(element, description type) of a component's element (``x[i,j]`` names the element
    ``x[k]``); ValueError naming the component if it has none."""
    info = infos[component]
    el = info.element(component, name)
    return el, _kind(info, el)


def _unit_lines(name: str, info: UnitInfo, folder: str) -> list[str]:
    """The unit line and a var line per element (FMI 3.0: an array line before the elements
    of each array: its start values are what the elements it does not set keep)."""
    md = info.md
    out = [f"unit {_tok(name)} {_tok(folder)} {_tok(md.coSimulation.modelIdentifier)} "]
    if info.fmi_version == 2:
        out[0] += _tok(md.guid)
        for v in md.modelVariables:
            caus = v.causality or "local"
            var = v.variability or ("continuous" if v.type == "Real" else "discrete")
            line = f"var {_tok(name)} {_tok(v.name)} {v.valueReference} {_vtype(v)} {caus} {var}"
            deps = feedthrough_inputs(md, v.name) if caus == "output" else None
            if deps is None:
                line += " -1"
            else:
                line += f" {len(deps)}" + "".join(f" {_tok(d)}" for d in sorted(deps))
            out.append(line)
        return out
    caps = info.caps
    flags = [f for f, on in (("event_mode", caps.event_mode),
                             ("intermediate_update", caps.intermediate_update)) if on]  # fmt: skip
    out[0] += f"{_tok(md.instantiationToken or md.guid)} 3" + "".join(f" {f}" for f in flags)
    for el in info.elements.values():
        kind = _kind(info, el)
        array = bool(getattr(el.variable, "shape", None)) and kind != "String"
        if array and el.index == 0:
            start = " ".join(_value(kind, el.name, x) for x in _parse_start(el).tolist())
            out.append(f"array {_tok(name)} {el.vr} {kind} {el.size} {start}")
        line = f"var {_tok(name)} {_tok(el.name)} {el.vr} {kind} {el.causality} {el.variability}"
        deps = info.depends_on(el.name) if el.causality == "output" else None
        if deps is None:
            line += " -1"
        else:
            line += f" {len(deps)}" + "".join(f" {_tok(d)}" for d in sorted(deps))
        out.append(line + (f" {el.index + 1}" if array else ""))
    return out


@dataclass(frozen=True)
class Exposed:
    """A variable of a system FMU: ``kind`` is ``output`` / ``input`` / ``parameter`` (of the
    component ``component``, variable ``variable``) or ``schedule`` / ``link_delay`` /
    ``delay`` (a system parameter; ``delay`` of connection number ``connection``, 1-based).
    ``start`` is the start value of an input or parameter."""

    vr: int
    name: str
    kind: str
    component: str = ""
    variable: str = ""
    start: float | int | bool | None = None
    connection: int = 0


def _link_line(c: Connection, step: float) -> tuple[str, bool]:
    """The delay fields of a connect line, and whether the packets need arrival times."""
    link = c.link
    if link.is_ideal:
        return "0.0 0.0", False
    n = link.delay / step
    fixed = link.jitter == 0 and link.loss == 0 and abs(n - round(n)) <= 1e-9 * max(1.0, n)
    q = _real(link.quantum) if link.quantum else "0.0"
    if fixed:
        return f"{_real(link.delay)} {q}", False
    return f"{_real(link.delay)} {q} arrivals", True


def describe(
    components: Sequence[Component],
    connections: Sequence[Connection],
    step: float,
    ordering: str = "feedthrough",
    record: Sequence[tuple[str, str]] | None = None,
    decimation: int = 1,
    signals: Sequence[tuple[Signal, np.ndarray, np.ndarray]] = (),
    rotating_inputs: Sequence[RotatingInput] = (),
    events: Sequence[Event] = (),
    start_time: float = 0.0,
    stop_time: float | None = None,
    deliveries: Sequence[Delivery] = (),
    exposed: Sequence[Exposed] = (),
    name: str = "system",
    guid: str = "",
    link_delay: float | None = None,
    unit_dirs: dict[str, str] | None = None,
    infos: dict[str, UnitInfo] | None = None,
    record_point: str = "mixed",
    extrapolation: str = "rotation",
    extrapolated_inputs: Sequence[ExtrapolatedInput] = (),
    event_substeps: int = 1,
) -> tuple[str, bytes]:
    """The core's description of a system.

    Parameters
    ----------
    components, connections : sequence
        As for :class:`~orchestrator.cosim.master.Master`.
    step : float
        The communication (internal) step h.
    ordering : {"feedthrough", "jacobi"}
    record : sequence of (component, variable), optional
        What to record; default every Real output.
    decimation : int
    signals : sequence of (Signal, times, values)
        Each signal's table (knots): the core takes the value at a knot and interpolates
        linearly between knots.
    rotating_inputs : sequence of RotatingInput
    events : sequence of Event
    start_time, stop_time : float
    deliveries : sequence of Delivery
        Events sent over a link, moved by the system parameter ``link_delay`` (system FMU).
    exposed : sequence of Exposed
        The system FMU's variables.
    name, guid : str
        The system FMU's name and GUID.
    link_delay : float, optional
        The delay of the deliveries (their link's ``delay`` by default).
    unit_dirs : dict, optional
        Component name -> the folder of its extracted FMU as the core should find it
        (relative to the description's folder in a system FMU); default the folder fmpy
        extracted the FMU to.
    infos : dict, optional
        Component name -> :class:`~orchestrator.cosim.system.UnitInfo` (read when missing).
    record_point : {"mixed", "before-inputs", "after-inputs"}
        Where the Jacobi ordering records (:class:`~orchestrator.cosim.master.Master`).
    extrapolation : {"rotation", "difference", "derotated"}
    extrapolated_inputs : sequence of ExtrapolatedInput
        The input extrapolation (:mod:`orchestrator.cosim.extrapolation`).
    event_substeps : int
        The equal parts of a step that starts at an event point
        (:class:`~orchestrator.cosim.master.Master`).

    Returns
    -------
    text : str
    blob : bytes
        The signal tables the ``signal`` lines point into (little-endian doubles).

    Raises
    ------
    ValueError
        For an FMU that cannot be read, an unknown element, an event of mixed types, a value
        of a type other than Real, Integer and Boolean, a rotating input an FMI 3.0 unit does
        not declare for Intermediate Update; the core checks everything else when it reads
        the description.
    """
    infos = dict(infos or {})
    for c in components:
        if c.name not in infos:
            infos[c.name] = unit_info(c.name, c.fmu)
    check_connections(connections, infos)
    _check_intermediate(
        [("rotating input", r.component, (r.re, r.im)) for r in rotating_inputs]
        + [("extrapolated input", x.component, (x.variable,)) for x in extrapolated_inputs],
        infos,
    )
    if record is None:
        record = default_record(components, infos)
    for comp, var in record:
        if comp in infos:
            el = infos[comp].element(comp, var)
            if el.kind not in CONNECTABLE:
                raise ValueError(
                    f"record: {comp}.{var} is a {el.type} (Real/Float64, Integer/Int32 and "
                    "Boolean values can be recorded)"
                )

    def elem(comp: str, var: str) -> str:
        """The element's name as the core knows it (``x[k]`` for ``x[i,j]``)."""
        return infos[comp].element(comp, var).name if comp in infos else var

    out = ["mgcosim-system 1", f"name {_tok(name)}"]
    if guid:
        out.append(f"guid {_tok(guid)}")
    out += [
        f"step {_real(step)}",
        f"ordering {ordering}",
        f"start_time {_real(start_time)}",
        f"decimation {int(decimation)}",
    ]
    if record_point != "mixed":
        out.append(f"record_point {record_point}")
    if extrapolation != "rotation":
        out.append(f"extrapolation {extrapolation}")
    if event_substeps != 1:
        out.append(f"event_substeps {int(event_substeps)}")
    if stop_time is not None:
        out.append(f"stop_time {_real(stop_time)}")
    if link_delay is None and deliveries:
        link_delay = deliveries[0].link.delay
    if link_delay is not None:
        out.append(f"link_delay {_real(link_delay)}")
    for c in components:
        info = infos[c.name]
        out += _unit_lines(c.name, info, (unit_dirs or {}).get(c.name, info.unzip))
    for c in components:
        for k, value in c.start.items():
            el, kind = _element(infos, c.name, k)
            out.append(f"start {_tok(c.name)} {_tok(el.name)} {_value(kind, k, value)}")
    for c in connections:
        fields, _ = _link_line(c, step)
        out.append(
            f"connect {_tok(c.src)} {_tok(elem(c.src, c.src_var))} {_tok(c.dst)} "
            f"{_tok(elem(c.dst, c.dst_var))} {fields}"
        )
    blob = bytearray()
    for sig, t, v in signals:
        t = np.ascontiguousarray(t, dtype="<f8")
        v = np.ascontiguousarray(v, dtype="<f8")
        var = elem(sig.component, sig.variable)
        out.append(f"signal {_tok(sig.component)} {_tok(var)} {len(t)} {len(blob)}")
        blob += t.tobytes() + v.tobytes()
    for r in rotating_inputs:
        rc, rv = r.rate_source
        out.append(
            f"rotate {_tok(r.component)} {_tok(elem(r.component, r.re))} "
            f"{_tok(elem(r.component, r.im))} {_tok(rc)} {_tok(elem(rc, rv))} {_real(r.omega_b)}"
        )
    for x in extrapolated_inputs:
        period = _real(x.sample_period) if x.sample_period is not None else "0"
        out.append(
            f"extrapolate {_tok(x.component)} {_tok(elem(x.component, x.variable))} {period}"
        )
    for comp, var in record:
        out.append(f"record {_tok(comp)} {_tok(elem(comp, var))}")
    for e in sorted(events):
        out.append(f"event {_real(e.time)} " + _setop(e, infos))
    for d in deliveries:
        out.append(
            f"delivery {_real(d.t_send)} {_real(d.extra)} "
            f"{_real(d.link.quantum or 0.0)} {len(d.events)}"
        )
        for e in d.events:
            out.append("devent " + _setop(e, infos))
    for x in exposed:
        if x.kind == "output":
            var = elem(x.component, x.variable)
            out.append(f"output {x.vr} {_tok(x.name)} {_tok(x.component)} {_tok(var)}")
        elif x.kind in ("input", "parameter"):
            el, kind = _element(infos, x.component, x.variable)
            out.append(
                f"{x.kind} {x.vr} {_tok(x.name)} {_tok(x.component)} "
                f"{_tok(el.name)} {_value(kind, x.variable, x.start)}"
            )
        elif x.kind == "delay":
            out.append(f"sysparam {x.vr} {_tok(x.name)} delay {int(x.connection)}")
        else:
            out.append(f"sysparam {x.vr} {_tok(x.name)} {x.kind}")
    return "\n".join(out) + "\n", bytes(blob)


def _check_intermediate(items, infos: dict[str, UnitInfo]) -> None:
    """An FMI 3.0 unit takes a rotating or extrapolated input through Intermediate Update:
    each ``(what, component, inputs)`` must be declared for it (the Python engine's words,
    orchestrator.cosim.master._Extrapolate)."""
    for what, comp, names in items:
        info = infos.get(comp)
        if info is None or info.fmi_version != 3:
            continue
        for n in names:
            declared = info.element(comp, n).intermediate_update
            if not (info.caps.intermediate_update and declared):
                raise ValueError(
                    f"{what} {comp}.{n}: an FMI 3.0 unit takes it through "
                    "Intermediate Update (providesIntermediateUpdate and the input's "
                    'intermediateUpdate="true"), which this unit does not declare'
                )


def _setop(e: Event, infos: dict[str, UnitInfo]) -> str:
    """``unit type n var value ...`` of an event."""
    values = e.variable if isinstance(e.variable, dict) else {e.variable: e.value}
    if e.component in infos:
        found = {n: _element(infos, e.component, n) for n in values}
        types = {kind for _, kind in found.values()}
        if len(types) != 1:
            raise ValueError(f"{e.component}: one event sets variables of types {sorted(types)}")
        vtype = types.pop()
        items = " ".join(
            f"{_tok(el.name)} {_value(kind, n, values[n])}" for n, (el, kind) in found.items()
        )
    else:  # the core names the unknown component
        vtype = "Real"
        items = " ".join(f"{_tok(n)} 0.0" for n in values)
    return f"{_tok(e.component)} {vtype} {len(values)} {items}"


# ------------------------------------------------------------------ the handle


class CoreSystem:
    """A system description loaded into the core (a context manager that frees it).

    Parameters
    ----------
    text : str
        The description.
    blob : bytes
        Its signal tables.
    base_dir : path-like, optional
        The folder relative unit folders are taken from.

    Raises
    ------
    CoreError
        If the core refuses the description (the message names the line and field).
    """

    def __init__(self, text: str, blob: bytes = b"", base_dir: str | os.PathLike = "."):
        self._lib = _lib()
        data = text.encode()
        err = ctypes.create_string_buffer(4096)
        self._blob = bytes(blob)
        self._h = self._lib.mgc_create(
            data, len(data), self._blob, len(self._blob), str(base_dir).encode(), err, 4096
        )
        if not self._h:
            raise CoreError(err.value.decode(errors="replace"))

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.free()

    def __del__(self):
        self.free()

    def free(self) -> None:
        """Terminate and free the units and the core's data."""
        if getattr(self, "_h", None):
            self._lib.mgc_free(self._h)
            self._h = None

    @property
    def message(self) -> str:
        """The reason of the last refusal."""
        return self._lib.mgc_message(self._h).decode(errors="replace")

    def plan(self) -> str:
        """The FMI calls of one communication point, one action a line."""
        return self._lib.mgc_plan(self._h).decode()

    def n_points(self) -> int:
        """How many communication points the run has (counted, none kept)."""
        n = self._lib.mgc_grid(self._h, None, 0)
        if n < 0:
            raise CoreError(self.message)
        return n

    def grid(self) -> np.ndarray:
        """The communication points of the run."""
        n = self.n_points()
        out = np.empty(n)
        self._lib.mgc_grid(self._h, out.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), n)
        return out

    def set_arrivals(self, k: int, arrival: np.ndarray) -> None:
        """Arrival times (NaN: lost) of the packets of the k-th line with arrivals."""
        a = np.ascontiguousarray(arrival, dtype=np.float64)
        ptr = a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        if self._lib.mgc_set_arrivals(self._h, k, ptr, len(a)) != _OK:
            raise CoreError(self.message)

    def set_profile(self, on: bool) -> None:
        """Time every FMU call (the FMU floor)."""
        self._lib.mgc_set_profile(self._h, int(bool(on)))

    def start(self) -> int:
        """Load, instantiate and initialize; the core's return code."""
        rc = self._lib.mgc_start(self._h)
        if rc == _INVALID:
            raise CoreError(self.message)
        return rc

    def advance(self, max_steps: int) -> tuple[int, int]:
        """Take up to ``max_steps`` steps: (return code, steps taken)."""
        done = ctypes.c_long()
        rc = self._lib.mgc_advance(self._h, max_steps, ctypes.byref(done))
        if rc == _INVALID:
            raise CoreError(self.message)
        return rc, done.value

    @property
    def steps(self) -> int:
        return self._lib.mgc_steps(self._h)

    @property
    def n_rows(self) -> int:
        """The rows the core holds (recorded since the last :meth:`clear_rows`)."""
        return self._lib.mgc_rows(self._h)

    def rows(self, copy: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """(times, values) the core holds; ``copy=False``: views of the core's buffer,
        valid until the next :meth:`advance`, :meth:`clear_rows` or :meth:`free`."""
        n, m = self._lib.mgc_rows(self._h), self._lib.mgc_columns(self._h)
        if n == 0:
            return np.empty(0), np.empty((0, m))
        t = np.ctypeslib.as_array(self._lib.mgc_times(self._h), shape=(n,))
        v = np.ctypeslib.as_array(self._lib.mgc_values(self._h), shape=(n * max(m, 1),))
        v = v[: n * m].reshape(n, m)
        return (t.copy(), v.copy()) if copy else (t, v)

    def clear_rows(self) -> None:
        """Drop the rows held (after reading them)."""
        self._lib.mgc_clear_rows(self._h)

    def set_row_capacity(self, cap: int) -> None:
        """Hold at most ``cap`` rows (0: unbounded): :meth:`advance` then stops early while
        the buffer is full, until :meth:`clear_rows`."""
        if self._lib.mgc_set_row_capacity(self._h, int(cap)) != _OK:
            raise CoreError(self.message)

    def error(self) -> SimulationError | None:
        """The failed FMU call, if any."""
        unit, call, msg = ctypes.c_char_p(), ctypes.c_char_p(), ctypes.c_char_p()
        t, st = ctypes.c_double(), ctypes.c_int()
        if not self._lib.mgc_error_info(
            self._h,
            ctypes.byref(unit),
            ctypes.byref(call),
            ctypes.byref(t),
            ctypes.byref(st),
            ctypes.byref(msg),
        ):
            return None
        return SimulationError(
            unit.value.decode(),
            call.value.decode(),
            t.value,
            st.value,
            msg.value.decode(errors="replace"),
        )

    def counts(self) -> dict:
        """Per FMI 3.0 unit, its event-mode entries and Intermediate Update callbacks (as
        :attr:`orchestrator.cosim.system.Result.counts`)."""
        ev, iu = ctypes.c_long(), ctypes.c_long()
        out = {}
        for u in range(self._lib.mgc_units(self._h)):
            version = self._lib.mgc_unit_counts(self._h, u, ctypes.byref(ev), ctypes.byref(iu))
            if version == 3:
                name = self._lib.mgc_unit_name(self._h, u).decode()
                out[name] = {"event_mode": ev.value, "intermediate_updates": iu.value}
        return out

    def profile(self) -> dict:
        """Seconds and calls inside the unit FMUs' calls: ``{"floor_s", "raw_s", "timer_s",
        "calls", "units": {name: {kind: (seconds, calls)}}}``.

        ``raw_s`` sums the timed calls; each timed call also holds the clock's own cost,
        ``timer_s`` (measured on empty regions), so ``floor_s = raw_s - calls * timer_s``.
        The per-unit figures are raw."""
        n = ctypes.c_long()
        units = {}
        for u in range(self._lib.mgc_units(self._h)):
            name = self._lib.mgc_unit_name(self._h, u).decode()
            kinds = {}
            for k, kind in enumerate(PROFILE_KINDS):
                sec = self._lib.mgc_profile(self._h, u, k, ctypes.byref(n))
                kinds[kind] = (sec, n.value)
            units[name] = kinds
        raw = self._lib.mgc_profile(self._h, -1, -1, ctypes.byref(n))
        timer = self._lib.mgc_timer_cost()
        return {
            "floor_s": raw - n.value * timer,
            "raw_s": raw,
            "timer_s": timer,
            "calls": n.value,
            "units": units,
        }


# ------------------------------------------------------------- the engine


def _signal_values(sig: Signal, grid: np.ndarray) -> np.ndarray:
    if sig.vectorized:
        values = np.asarray(sig.function(grid), dtype=np.float64)
        if values.shape != grid.shape:
            raise ValueError(
                f"signal {sig.component}.{sig.variable}: the vectorized function returned "
                f"shape {values.shape} for {grid.shape} points"
            )
        return values
    return np.array([float(sig.function(t)) for t in grid])


def _arrivals(link: LinkModel, grid: np.ndarray) -> np.ndarray:
    arrive = link.sampler()
    out = np.empty(len(grid))
    for k, t in enumerate(grid):
        a = arrive(float(t))
        out[k] = math.nan if a is None else a
    return out


def run_compiled(
    components: Sequence[Component],
    connections: Sequence[Connection],
    step: float,
    ordering: str,
    record: Sequence[tuple[str, str]] | None,
    decimation: int,
    signals: Sequence[Signal],
    rotating_inputs: Sequence[RotatingInput],
    events: Sequence[Event],
    start_time: float,
    stop_time: float,
    progress: bool = False,
    profile: bool = False,
    notes: dict | None = None,
    record_point: str = "mixed",
    out: Path | None = None,
    chunk_rows: int | None = None,
    extrapolation: str = "rotation",
    extrapolated_inputs: Sequence[ExtrapolatedInput] = (),
    column_map: ColumnMap | None = None,
    event_substeps: int = 1,
) -> Result:
    """Run a system with the compiled core (what ``Master(engine="compiled").run`` does).

    Parameters are those of :class:`~orchestrator.cosim.master.Master` and its ``run``;
    ``profile`` times every FMU call (:attr:`Result.profile`).  The core holds at most
    ``chunk_rows`` recorded rows (:meth:`CoreSystem.set_row_capacity`); each full buffer
    goes to the :class:`~orchestrator.cosim.results.ResultWriter` (``out``'s
    ``results.parquet``, or memory without ``out``) and is cleared.

    Returns
    -------
    Result
        Never raises for an FMU failure: the error and the rows recorded up to it (in
        ``out/results.parquet`` when ``out`` is given).

    Raises
    ------
    ValueError
        For a bad system (the core's message names the field).
    """
    wall = _time.perf_counter()
    infos = {c.name: unit_info(c.name, c.fmu) for c in components}
    for comp, _ in record or ():
        if comp not in infos:
            raise ValueError(f"record: unknown component {comp!r}")
    rec = list(record) if record is not None else default_record(components, infos)
    cols = [f"{c}.{v}" for c, v in rec]
    common = dict(
        components=components,
        connections=connections,
        step=step,
        ordering=ordering,
        record=rec,
        decimation=decimation,
        rotating_inputs=rotating_inputs,
        events=events,
        start_time=start_time,
        stop_time=stop_time,
        infos=infos,
        record_point=record_point,
        extrapolation=extrapolation,
        extrapolated_inputs=extrapolated_inputs,
        event_substeps=event_substeps,
    )
    needs_grid = bool(signals) or any(_link_line(c, step)[1] for c in connections)
    text, _ = describe(**common)
    core = CoreSystem(text)
    try:
        if needs_grid:
            grid = core.grid()
            tables = [(s, grid, _signal_values(s, grid)) for s in signals]
            text, blob = describe(signals=tables, **common)
            core.free()
            core = CoreSystem(text, blob)
            k = 0
            for c in connections:
                if _link_line(c, step)[1]:
                    core.set_arrivals(k, _arrivals(c.link, grid))
                    k += 1
        core.set_profile(profile)
        bar = None
        # the grid's length before start: walking the grid resets the core's step pointer
        n_steps = core.n_points() - 1 if progress else 0
        writer = ResultWriter(cols, out, chunk_rows, column_map)
        core.set_row_capacity(writer.chunk_rows)
        rc = core.start()
        t_loop = _time.perf_counter()
        if rc == _OK and progress:
            from tqdm import tqdm

            bar = tqdm(total=n_steps, unit="step", desc="co-simulation", leave=False, disable=None)
        ended = False
        try:
            while rc == _OK:
                rc, done = core.advance(2000)
                if bar is not None:
                    bar.update(done)
                if core.n_rows >= writer.chunk_rows:
                    _flush(core, writer)
            ended = True
        finally:
            if bar is not None:
                bar.close()
            # the rows up to the end, or up to the failure
            _flush(core, writer)
            writer.close(create=ended)
        t_end = _time.perf_counter()
        error = core.error() if rc == _FMU_ERROR else None
        steps = core.steps
        counts = core.counts()
        prof = core.profile() if profile else None
        if prof is not None:
            # the wall time of the set-up (description to the first row) and of the steps
            prof["setup_wall_s"] = t_loop - wall
            prof["loop_wall_s"] = t_end - t_loop
    finally:
        core.free()
    data = writer.frame() if out is None else None
    result = Result(
        data,
        error,
        steps,
        _time.perf_counter() - wall,
        dict(notes or {}),
        path=writer.path,
        write_time=writer.write_time,
    )
    result.profile = prof
    result.counts = counts
    return result


def _flush(core: CoreSystem, writer: ResultWriter) -> None:
    """Hand the rows the core holds to the writer and clear them."""
    times, values = core.rows(copy=False)
    writer.append(times, values)
    core.clear_rows()
