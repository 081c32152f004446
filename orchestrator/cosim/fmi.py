"""FMU instances behind raw ctypes calls, FMI 2.0 and FMI 3.0 Co-Simulation (the Python
engine's unit wrapper).

:func:`open_unit` instantiates a component's FMU and returns a :class:`Unit2` or
:class:`Unit3`, which share one interface: typed access to elements
(:class:`~orchestrator.cosim.units.Element`) through :class:`Reader` and :class:`Writer`
(one FMI call per type, an FMI 3.0 array set whole), initialization, the step with its
events, and the FMU state.  The functions come from fmpy's ctypes layer (``FMU2Slave`` /
``FMU3Slave``), called with pre-allocated buffers.

FMI 3.0 semantics (``docs/ssp-run.md`` has the whole list)
---------------------------------------------------------
* ``fmi3InstantiateCoSimulation(eventModeUsed = earlyReturnAllowed = hasEventMode,
  requiredIntermediateVariables = none, intermediateUpdate = the callback only for a unit
  with a rotating input, else NULL)``; start values are set in the Instantiated state, then
  ``fmi3EnterInitializationMode(no tolerance, startTime = t0, no stop time)``; after
  ``fmi3ExitInitializationMode`` a unit in event mode is taken through the discrete-state
  update (below) into step mode.
* A step from t to t + h: ``fmi3DoStep(t, h, noSetFMUStatePriorToCurrentPoint = true)``.
  When it returns ``eventHandlingNeeded``: ``fmi3EnterEventMode``, ``fmi3UpdateDiscreteStates``
  until ``discreteStatesNeedUpdate`` is false (at most :data:`MAX_EVENT_ITERATIONS` times),
  ``fmi3EnterStepMode``.  After an early return at ``lastSuccessfulTime`` t_e < t + h the step
  goes on with ``fmi3DoStep(t_e, t + h - t_e)`` (inputs unchanged) until it reaches t + h.
  ``terminateSimulation`` from the unit is an error naming the call.
* Intermediate Update: at a callback with ``intermediateVariableSetRequested`` at time t_s
  inside the step from t_k, each rotating input (re, im) of the unit is set to
  u_k + du_k (t_s - t_k), u_k the values set at t_k and du_k the derivatives an FMI 2.0 unit
  would get through ``fmi2SetRealInputDerivatives``; nothing else is set or read there, and
  no early return is requested.
"""

from __future__ import annotations

import ctypes
import itertools
import os
from collections import deque
from pathlib import Path

import numpy as np
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2CoSimulation,
    fmi2StepFinishedTYPE,
)
from fmpy.fmi3 import FMU3Slave, fmi3IntermediateUpdateCallback, fmi3LogMessageCallback
from fmpy.logging import addLoggerProxy

from orchestrator.cosim.system import Component, SimulationError
from orchestrator.cosim.units import Element, UnitInfo, unit_info

__all__ = ["open_unit", "Unit2", "Unit3", "Reader", "Writer", "MAX_EVENT_ITERATIONS"]

#: fmi3UpdateDiscreteStates calls at one event before the unit is taken to be stuck
MAX_EVENT_ITERATIONS = 100

_libc = ctypes.CDLL(None)

#: the log of each FMI 2.0 instance, by the componentEnvironment its callbacks carry
_LOGS: dict[int, deque] = {}


_LOG_KEYS = itertools.count(1)


def _register_log(log: deque) -> int:
    key = next(_LOG_KEYS)
    _LOGS[key] = log
    return key


@fmi2CallbackLoggerTYPE
def _fmi2_logger(env, name, status, category, message):
    # one logger for every instance: fmpy's formatting proxy forwards to a single function
    log = _LOGS.get(env or 0)
    if log is not None:
        log.append(message.decode(errors="replace"))


_libc.calloc.restype = ctypes.c_void_p
_libc.calloc.argtypes = [ctypes.c_size_t, ctypes.c_size_t]
_libc.free.argtypes = [ctypes.c_void_p]

# (get, set) function names and the C type of each kind, per FMI version
_API = {
    2: {
        "Real": ("fmi2GetReal", "fmi2SetReal", ctypes.c_double),
        "Integer": ("fmi2GetInteger", "fmi2SetInteger", ctypes.c_int),
        "Boolean": ("fmi2GetBoolean", "fmi2SetBoolean", ctypes.c_int),
    },
    3: {
        "Real": ("fmi3GetFloat64", "fmi3SetFloat64", ctypes.c_double),
        "Integer": ("fmi3GetInt32", "fmi3SetInt32", ctypes.c_int32),
        "Boolean": ("fmi3GetBoolean", "fmi3SetBoolean", ctypes.c_bool),
    },
}
_DTYPE = {"Real": np.float64, "Integer": np.int32, "Boolean": np.bool_}


def _parse_start(el: Element) -> np.ndarray:
    """The start values of an element's whole variable (an FMI 3.0 array: space separated)."""
    raw = el.variable.start
    dtype = _DTYPE[el.kind]
    if raw is None:
        return np.zeros(el.size, dtype=dtype)
    words = str(raw).split() if isinstance(raw, str) else [raw]
    if el.kind == "Boolean":
        vals = [str(w).strip().lower() in ("true", "1") for w in words]
    else:
        vals = [float(w) for w in words]
    if len(vals) == 1 and el.size > 1:
        vals = vals * el.size
    if len(vals) != el.size:
        raise ValueError(f"{el.variable.name}: {len(vals)} start values for {el.size} elements")
    return np.array(vals, dtype=dtype)


class _Group:
    """The elements of one kind in one FMI get/set call: the distinct value references in
    order of first appearance (an FMI 3.0 array whole), a buffer for all their values and
    the position of each element in it."""

    __slots__ = ("kind", "names", "refs", "nvr", "buf", "view", "nvalues", "pos", "arrays")

    def __init__(self, unit: _UnitBase, kind: str, names: list[str]):
        self.kind, self.names = kind, names
        els = [unit.element(n) for n in names]
        vrs: list[int] = []
        seg: dict[int, tuple[int, int, Element]] = {}
        for e in els:
            if e.vr not in seg:
                size = e.size if unit.version == 3 else 1
                seg[e.vr] = (sum(s[1] for s in seg.values()), size, e)
                vrs.append(e.vr)
        self.refs = (ctypes.c_uint * len(vrs))(*vrs)
        self.nvr = len(vrs)
        self.nvalues = sum(s[1] for s in seg.values())
        ctype = _API[unit.version][kind][2]
        self.buf = (ctype * max(self.nvalues, 1))()
        self.view = np.ctypeslib.as_array(self.buf)
        self.pos = np.array(
            [seg[e.vr][0] + (e.index if unit.version == 3 else 0) for e in els], dtype=np.intp
        )
        # FMI 3.0 arrays: (start, size, vr) of each, kept in step with the unit's shadow
        self.arrays = [(s[0], s[1], vr) for vr, s in seg.items() if s[1] > 1]


class Reader:
    """Reads elements of one unit into slots of a float64 array (Integer and Boolean values
    become floats)."""

    __slots__ = ("unit", "groups", "slots", "out", "label")

    def __init__(self, unit: _UnitBase, names: list[str], out: np.ndarray, slots):
        self.unit, self.out = unit, out
        slots = list(slots)
        self.groups = []
        self.slots = []
        for kind in dict.fromkeys(unit.element(n).kind for n in names):
            idx = [k for k, n in enumerate(names) if unit.element(n).kind == kind]
            self.groups.append(_Group(unit, kind, [names[k] for k in idx]))
            self.slots.append(np.array([slots[k] for k in idx], dtype=np.intp))
        self.label = names[0] if len(names) == 1 else f"{names[0]}, ... ({len(names)} values)"

    def __call__(self, t: float) -> None:
        u = self.unit
        for g, slots in zip(self.groups, self.slots, strict=True):
            fn = u.getter[g.kind]
            if u.version == 3:
                st = fn(u.c, g.refs, g.nvr, g.buf, g.nvalues)
            else:
                st = fn(u.c, g.refs, g.nvr, g.buf)
            if st > 1:
                u.check(st, f"{u.getter_name[g.kind]}({self.label})", t)
            self.out[slots] = g.view[g.pos]


class Writer:
    """Sets elements of one unit from float values, one FMI call per kind; the elements of
    an FMI 3.0 array that it does not set keep their last values (the unit's shadow)."""

    __slots__ = ("unit", "groups", "index", "label")

    def __init__(self, unit: _UnitBase, names: list[str]):
        self.unit = unit
        self.groups = []
        self.index = []
        for kind in dict.fromkeys(unit.element(n).kind for n in names):
            if kind not in _API[unit.version]:
                raise ValueError(
                    f"component {unit.name}: {names[0]} is a {unit.element(names[0]).type}: "
                    "only Real/Float64, Integer/Int32 and Boolean values can be set"
                )
            idx = [k for k, n in enumerate(names) if unit.element(n).kind == kind]
            self.groups.append(_Group(unit, kind, [names[k] for k in idx]))
            self.index.append(np.array(idx, dtype=np.intp))
        self.label = names[0] if len(names) == 1 else f"{names[0]}, ... ({len(names)} values)"

    def __call__(self, values, t: float) -> None:
        u = self.unit
        values = np.asarray(values)
        for g, idx in zip(self.groups, self.index, strict=True):
            for start, size, vr in g.arrays:
                g.view[start : start + size] = u.shadow(vr, g.names)
            v = values[idx]
            if g.kind == "Boolean":
                g.view[g.pos] = v.astype(bool)
            elif g.kind == "Integer":
                g.view[g.pos] = np.rint(v.astype(np.float64)).astype(np.int32)
            else:
                g.view[g.pos] = v
            for start, size, vr in g.arrays:
                u.shadow(vr, g.names)[:] = g.view[start : start + size]
            fn = u.setter[g.kind]
            if u.version == 3:
                st = fn(u.c, g.refs, g.nvr, g.buf, g.nvalues)
            else:
                st = fn(u.c, g.refs, g.nvr, g.buf)
            if st > 1:
                u.check(st, f"{u.setter_name[g.kind]}({self.label})", t)


def _load(cls, comp: Component, **kw):
    """fmpy's FMU2Slave / FMU3Slave: loads the binary and its functions."""
    try:
        return cls(**kw)
    except Exception as exc:  # fmpy raises a bare Exception for a missing or broken binary
        raise ValueError(
            f"component {comp.name}: cannot load {Path(comp.fmu).name}: {exc}"
        ) from exc


class _UnitBase:
    """What both FMI versions' instances share."""

    version = 0

    def __init__(self, comp: Component, info: UnitInfo):
        self.name = comp.name
        self.info = info
        self.md = info.md
        self.unzip = info.unzip
        self.log: deque[str] = deque(maxlen=20)
        self.c = None
        self._shadow: dict[int, np.ndarray] = {}
        self._writers: dict[tuple, Writer] = {}
        #: event-mode entries and intermediate updates (FMI 3.0), for the run's summary
        self.counts = {"event_mode": 0, "intermediate_updates": 0}
        api = _API[self.version]
        raw = self.raw
        self.getter = {k: raw[g] for k, (g, _, _) in api.items()}
        self.setter = {k: raw[s] for k, (_, s, _) in api.items()}
        self.getter_name = {k: g for k, (g, _, _) in api.items()}
        self.setter_name = {k: s for k, (_, s, _) in api.items()}

    # ------------------------------------------------------------------ variables
    def element(self, name: str) -> Element:
        return self.info.element(self.name, name)

    def last_message(self) -> str:
        return self.log[-1] if self.log else ""

    def check(self, status: int, call: str, t: float) -> None:
        if status > 1:
            raise SimulationError(self.name, call, t, status, self.last_message())

    def shadow(self, vr: int, names) -> np.ndarray:
        """The last values set of the FMI 3.0 array ``vr`` (its start values at first)."""
        if vr not in self._shadow:
            el = next(self.element(n) for n in names if self.element(n).vr == vr)
            self._shadow[vr] = _parse_start(el)
        return self._shadow[vr]

    def reader(self, names: list[str], out: np.ndarray, slots) -> Reader:
        return Reader(self, list(names), out, slots)

    def writer(self, names) -> Writer:
        key = tuple(names)
        if key not in self._writers:
            self._writers[key] = Writer(self, list(key))
        return self._writers[key]

    def set_values(self, values: dict, t: float) -> None:
        """Set elements (``{name: value}``): one FMI call per kind."""
        self.writer(list(values))(np.array(list(values.values()), dtype=object), t)

    def set_value(self, name: str, value, t: float) -> None:
        self.set_values({name: value}, t)

    def get_value(self, name: str, t: float = 0.0):
        """One element's value (bool for a Boolean, int for an Integer)."""
        out = np.zeros(1)
        self.reader([name], out, [0])(t)
        kind = self.element(name).kind
        return bool(out[0]) if kind == "Boolean" else int(out[0]) if kind == "Integer" else out[0]

    def depends_on(self, output: str) -> set[str] | None:
        """Input elements the output element depends on directly; None means all of them."""
        return self.info.depends_on(output)

    def _logger_append(self, message: str) -> None:
        self.log.append(message)

    # ------------------------------------------------------------------ FMU state, free
    #: the version's names of get, set and free FMU state, terminate and free instance
    _CALLS: tuple[str, str, str, str, str] = ("",) * 5

    def _state_call(self, call: str, *args):
        if not self.info.caps.fmu_state:
            raise ValueError(f"component {self.name}: the FMU cannot get and set its state")
        self.check(self.raw[call](self.c, *args), call, float("nan"))

    def get_state(self) -> ctypes.c_void_p:
        """A copy of the FMU's state (``fmi2GetFMUstate`` / ``fmi3GetFMUState``)."""
        state = ctypes.c_void_p()
        self._state_call(self._CALLS[0], ctypes.byref(state))
        return state

    def set_state(self, state: ctypes.c_void_p) -> None:
        """Restore a state from :meth:`get_state` (``fmi2SetFMUstate`` / ``fmi3SetFMUState``)."""
        self._state_call(self._CALLS[1], state)

    def free_state(self, state: ctypes.c_void_p) -> None:
        self._state_call(self._CALLS[2], ctypes.byref(state))

    def free(self) -> None:
        """Terminate and free the instance (once; a second call does nothing)."""
        if self.c:
            try:
                self.raw[self._CALLS[3]](self.c)
            finally:
                self.raw[self._CALLS[4]](self.c)
                self.c = None


class Unit2(_UnitBase):
    """An FMI 2.0 Co-Simulation instance."""

    version = 2
    _CALLS = ("fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2FreeFMUstate", "fmi2Terminate",
              "fmi2FreeInstance")  # fmt: skip

    def __init__(self, comp: Component, info: UnitInfo):
        md = info.md
        self.fmu = _load(
            FMU2Slave,
            comp,
            guid=md.guid,
            unzipDirectory=info.unzip,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=comp.name,
        )
        self.raw = self.fmu._functions
        super().__init__(comp, info)
        raw = self.raw
        self._get_real = raw["fmi2GetReal"]
        self._set_real = raw["fmi2SetReal"]
        self._do_step = raw["fmi2DoStep"]

        cb = fmi2CallbackFunctions()
        cb.logger = _fmi2_logger
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(lambda n, s: _libc.calloc(n, s))
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(lambda p: _libc.free(p))
        cb.stepFinished = fmi2StepFinishedTYPE()
        self._env = _register_log(self.log)
        cb.componentEnvironment = self._env
        # the message is a printf format with variadic arguments, which ctypes cannot
        # pass to Python: fmpy's native proxy formats it (vsnprintf) and calls the logger
        addLoggerProxy(ctypes.byref(cb))
        self._cb = cb  # keep the callbacks alive as long as the instance
        location = (Path(info.unzip) / "resources").as_uri()
        self.c = raw["fmi2Instantiate"](
            comp.name.encode(),
            fmi2CoSimulation,
            md.guid.encode(),
            location.encode(),
            ctypes.byref(cb),
            0,
            0,
        )
        if not self.c:
            raise SimulationError(comp.name, "fmi2Instantiate", 0.0, 3, self.last_message())

    def setup(self, t0: float, start: dict) -> None:
        """``fmi2SetupExperiment``, the start values (one call each), then
        ``fmi2EnterInitializationMode``."""
        self.check(
            self.raw["fmi2SetupExperiment"](self.c, 0, 0.0, t0, 0, 0.0), "fmi2SetupExperiment", t0
        )
        for name, value in start.items():
            self.set_value(name, value, t0)
        self.check(
            self.raw["fmi2EnterInitializationMode"](self.c), "fmi2EnterInitializationMode", t0
        )

    def exit_initialization(self, t0: float) -> None:
        self.check(self.raw["fmi2ExitInitializationMode"](self.c), "fmi2ExitInitializationMode", t0)

    def step(self, t: float, h: float) -> None:
        st = self._do_step(self.c, t, h, 1)
        if st > 1:
            self.check(st, "fmi2DoStep", t)

    def free(self) -> None:
        try:
            super().free()
        finally:
            _LOGS.pop(self._env, None)  # the instance's entry in the one logger's registry


class Unit3(_UnitBase):
    """An FMI 3.0 Co-Simulation instance (event mode when the unit has it; the Intermediate
    Update callback when ``intermediate`` is true)."""

    version = 3
    _CALLS = ("fmi3GetFMUState", "fmi3SetFMUState", "fmi3FreeFMUState", "fmi3Terminate",
              "fmi3FreeInstance")  # fmt: skip

    def __init__(self, comp: Component, info: UnitInfo, intermediate: bool = False):
        md = info.md
        self.fmu = _load(
            FMU3Slave,
            comp,
            guid=md.instantiationToken or md.guid,
            unzipDirectory=info.unzip,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=comp.name,
        )
        self.raw = self.fmu._functions
        super().__init__(comp, info)
        raw = self.raw
        self._do_step_fn = raw["fmi3DoStep"]
        self.event_mode = info.caps.event_mode
        #: (writer, t_k, u_k, du_k) of each rotating input, set by the master every step
        self.extrapolations: list[list] = []
        self._callback_error: BaseException | None = None
        self._step_flags = [ctypes.c_bool() for _ in range(3)]  # fmi3DoStep's outputs
        self._event_flags = [ctypes.c_bool() for _ in range(5)]  # fmi3UpdateDiscreteStates'
        self._last = ctypes.c_double()
        self._next = ctypes.c_double()

        def log(env, status, category, message):
            self.log.append((message or b"").decode(errors="replace"))

        def update(env, t_s, set_requested, get_allowed, finished, can_return, early, early_t):
            try:
                self.counts["intermediate_updates"] += 1
                if set_requested:
                    for writer, t_k, u_k, du_k in self.extrapolations:
                        writer(u_k + du_k * (t_s - t_k), t_s)
                if early:
                    early[0] = False
            except BaseException as exc:  # never raise through the FMU's C frames
                self._callback_error = exc

        self._log_cb = fmi3LogMessageCallback(log)
        cb = fmi3IntermediateUpdateCallback
        self._update_cb = cb(update) if intermediate else cb()  # NULL: no intermediate update
        resources = os.path.join(info.unzip, "resources") + os.path.sep
        self.c = raw["fmi3InstantiateCoSimulation"](
            comp.name.encode(),
            (md.instantiationToken or md.guid).encode(),
            resources.encode(),
            False,
            False,
            self.event_mode,
            self.event_mode,
            None,
            0,
            None,
            self._log_cb,
            self._update_cb,
        )
        if not self.c:
            raise SimulationError(
                comp.name, "fmi3InstantiateCoSimulation", 0.0, 3, self.last_message()
            )

    def setup(self, t0: float, start: dict) -> None:
        """The start values (in the Instantiated state), then
        ``fmi3EnterInitializationMode``."""
        for name, value in start.items():
            self.set_value(name, value, t0)
        self.check(
            self.raw["fmi3EnterInitializationMode"](self.c, False, 0.0, t0, False, 0.0),
            "fmi3EnterInitializationMode",
            t0,
        )

    def exit_initialization(self, t0: float) -> None:
        self.check(self.raw["fmi3ExitInitializationMode"](self.c), "fmi3ExitInitializationMode", t0)
        if self.event_mode:  # the unit is in event mode now
            self._update_discrete_states(t0)

    def _update_discrete_states(self, t: float) -> None:
        need, term, nom, val, defined = self._event_flags
        fn = self.raw["fmi3UpdateDiscreteStates"]
        for _ in range(MAX_EVENT_ITERATIONS):
            self.check(
                fn(
                    self.c,
                    *(ctypes.byref(x) for x in (need, term, nom, val, defined)),
                    ctypes.byref(self._next),
                ),
                "fmi3UpdateDiscreteStates",
                t,
            )
            if term.value:
                raise SimulationError(
                    self.name,
                    "fmi3UpdateDiscreteStates",
                    t,
                    0,
                    "the unit asked to terminate the simulation",
                )
            if not need.value:
                break
        else:
            raise SimulationError(
                self.name,
                "fmi3UpdateDiscreteStates",
                t,
                0,
                f"discreteStatesNeedUpdate still true after {MAX_EVENT_ITERATIONS} calls",
            )
        self.check(self.raw["fmi3EnterStepMode"](self.c), "fmi3EnterStepMode", t)
        self.counts["event_mode"] += 1

    def step(self, t: float, h: float) -> None:
        """``fmi3DoStep`` from t to t + h, through the unit's events (see the module)."""
        t_end = t + h
        ehn, term, early = self._step_flags
        last = self._last
        while True:
            st = self._do_step_fn(
                self.c,
                t,
                t_end - t,
                True,
                ctypes.byref(ehn),
                ctypes.byref(term),
                ctypes.byref(early),
                ctypes.byref(last),
            )
            if self._callback_error is not None:
                exc, self._callback_error = self._callback_error, None
                if isinstance(exc, SimulationError):
                    raise exc
                raise SimulationError(self.name, "intermediate update", t, 3, str(exc)) from exc
            if st > 1:
                self.check(st, "fmi3DoStep", t)
            if term.value:
                raise SimulationError(
                    self.name, "fmi3DoStep", t, st, "the unit asked to terminate the simulation"
                )
            t_reached = last.value if early.value else t_end
            if ehn.value:
                if not self.event_mode:
                    raise SimulationError(
                        self.name, "fmi3DoStep", t, st, "eventHandlingNeeded without event mode"
                    )
                self.check(self.raw["fmi3EnterEventMode"](self.c), "fmi3EnterEventMode", t_reached)
                self._update_discrete_states(t_reached)
            if not early.value or t_reached >= t_end - 1e-12 * max(1.0, abs(t_end)):
                return
            if not t_reached > t and not ehn.value:
                raise SimulationError(
                    self.name,
                    "fmi3DoStep",
                    t,
                    st,
                    f"returned early at {t_reached!r} without an event",
                )
            t = t_reached


def open_unit(comp: Component, intermediate: bool = False) -> Unit2 | Unit3:
    """Instantiate a component's FMU (FMI 2.0 or 3.0 Co-Simulation).

    Parameters
    ----------
    comp : Component
    intermediate : bool
        Pass the Intermediate Update callback (FMI 3.0 units with a rotating input).

    Returns
    -------
    Unit2 or Unit3
    """
    info = unit_info(comp.name, comp.fmu)
    if info.fmi_version == 3:
        return Unit3(comp, info, intermediate=intermediate)
    return Unit2(comp, info)
