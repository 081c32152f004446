"""A thin FMI 2.0 driver for tests: fmpy underneath, with a logger that records messages.

Every call returns its fmi2Status instead of raising, so tests can assert on errors and on
the message the FMU logged.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import (
    FMU2Model,
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2CoSimulation,
    fmi2ModelExchange,
    fmi2StepFinishedTYPE,
)

OK, WARNING, DISCARD, ERROR, FATAL = 0, 1, 2, 3, 4

_calloc = ctypes.CDLL(None).calloc
_calloc.restype = ctypes.c_void_p
_calloc.argtypes = [ctypes.c_size_t, ctypes.c_size_t]
_free = ctypes.CDLL(None).free
_free.argtypes = [ctypes.c_void_p]


class Driver:
    """One FMU instance driven through raw fmi2 calls.

    Parameters
    ----------
    fmu : path
        The .fmu file.
    interface : {"CS", "ME"}
    guid : str, optional
        Override the GUID passed to fmi2Instantiate (to test the mismatch check).
    resource_location : str, optional
        Override fmuResourceLocation.
    unzip : str, optional
        An extracted copy of ``fmu`` to load (default: extract it now).
    logging_on : bool, optional
        The ``loggingOn`` argument of fmi2Instantiate.
    """

    def __init__(
        self, fmu, interface="CS", guid=None, resource_location=None, unzip=None, logging_on=False
    ):
        self.md = read_model_description(str(fmu))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.var = {v.name: v for v in self.md.modelVariables}
        self.unzip = unzip or extract(str(fmu))
        cls = FMU2Slave if interface == "CS" else FMU2Model
        ident = (self.md.coSimulation or self.md.modelExchange).modelIdentifier
        self.fmu = cls(
            guid=self.md.guid, unzipDirectory=self.unzip, modelIdentifier=ident, instanceName="t"
        )
        self.messages: list[tuple[int, str, str]] = []
        # the raw ctypes functions: fmpy's wrappers raise on an error status
        self.raw = self.fmu._functions

        def logger(env, name, status, category, message):
            self.messages.append((status, category.decode(), message.decode()))

        self._cb = fmi2CallbackFunctions()
        self._cb.logger = fmi2CallbackLoggerTYPE(logger)
        self._cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(lambda n, s: _calloc(n, s))
        self._cb.freeMemory = fmi2CallbackFreeMemoryTYPE(lambda p: _free(p))
        self._cb.stepFinished = fmi2StepFinishedTYPE()
        self._cb.componentEnvironment = None
        location = (
            resource_location
            if resource_location is not None
            else (Path(self.unzip) / "resources").as_uri()
        )
        kind = fmi2CoSimulation if interface == "CS" else fmi2ModelExchange
        self.c = self.raw["fmi2Instantiate"](
            b"t",
            kind,
            (guid or self.md.guid).encode(),
            location.encode(),
            ctypes.byref(self._cb),
            0,
            1 if logging_on else 0,
        )
        self.interface = interface

    @property
    def ok(self) -> bool:
        return bool(self.c)

    def last_error(self) -> str:
        errs = [m for s, _, m in self.messages if s >= ERROR]
        return errs[-1] if errs else ""

    # -- raw calls returning the status
    def init(self, start: dict | None = None, t0: float = 0.0) -> int:
        st = self.raw["fmi2SetupExperiment"](self.c, 0, 0.0, t0, 0, 0.0)
        if st:
            return st
        for name, value in (start or {}).items():
            st = self.set(name, value)
            if st:
                return st
        st = self.raw["fmi2EnterInitializationMode"](self.c)
        if st:
            return st
        return self.raw["fmi2ExitInitializationMode"](self.c)

    def set(self, name: str, value) -> int:
        v = self.var[name]
        ref = (ctypes.c_uint * 1)(v.valueReference)
        if v.type == "Real":
            return self.raw["fmi2SetReal"](self.c, ref, 1, (ctypes.c_double * 1)(value))
        if v.type == "Boolean":
            return self.raw["fmi2SetBoolean"](self.c, ref, 1, (ctypes.c_int * 1)(int(bool(value))))
        return self.raw["fmi2SetInteger"](self.c, ref, 1, (ctypes.c_int * 1)(int(value)))

    def set_reals(self, values: dict) -> int:
        names = list(values)
        refs = (ctypes.c_uint * len(names))(*[self.vr[n] for n in names])
        vals = (ctypes.c_double * len(names))(*[values[n] for n in names])
        return self.raw["fmi2SetReal"](self.c, refs, len(names), vals)

    def get(self, name: str):
        v = self.var[name]
        ref = (ctypes.c_uint * 1)(v.valueReference)
        if v.type == "Real":
            out = (ctypes.c_double * 1)()
            st = self.raw["fmi2GetReal"](self.c, ref, 1, out)
        else:
            out = (ctypes.c_int * 1)()
            fn = self.fmu.fmi2GetBoolean if v.type == "Boolean" else self.fmu.fmi2GetInteger
            st = fn(self.c, ref, 1, out)
        if st:
            raise RuntimeError(f"get {name}: status {st}: {self.last_error()}")
        return out[0]

    def step(self, t: float, h: float) -> int:
        return self.raw["fmi2DoStep"](self.c, t, h, 1)

    def setup(self, t0: float = 0.0, stop: float | None = None) -> int:
        """fmi2SetupExperiment with an optional stop time."""
        return self.raw["fmi2SetupExperiment"](
            self.c, 0, 0.0, t0, 0 if stop is None else 1, 0.0 if stop is None else stop
        )

    def time(self) -> float:
        """fmi2GetRealStatus(fmi2LastSuccessfulTime) (Co-Simulation)."""
        out = ctypes.c_double()
        st = self.raw["fmi2GetRealStatus"](self.c, 2, ctypes.byref(out))
        if st:
            raise RuntimeError(f"fmi2GetRealStatus: status {st}: {self.last_error()}")
        return out.value

    def set_debug_logging(self, on: bool, categories: list[str]) -> int:
        """fmi2SetDebugLogging(on, len(categories), categories)."""
        arr = (ctypes.c_char_p * max(len(categories), 1))(*[c.encode() for c in categories])
        return self.raw["fmi2SetDebugLogging"](self.c, 1 if on else 0, len(categories), arr)

    # -- FMU state
    def get_state(self) -> tuple[int, ctypes.c_void_p]:
        """fmi2GetFMUstate into a new state; returns (status, state)."""
        state = ctypes.c_void_p()
        return self.raw["fmi2GetFMUstate"](self.c, ctypes.byref(state)), state

    def set_state(self, state) -> int:
        return self.raw["fmi2SetFMUstate"](self.c, state)

    def free_state(self, state) -> int:
        return self.raw["fmi2FreeFMUstate"](self.c, ctypes.byref(state))

    def serialize(self, state) -> bytes:
        """fmi2SerializedFMUstateSize + fmi2SerializeFMUstate of ``state``."""
        size = ctypes.c_size_t()
        st = self.raw["fmi2SerializedFMUstateSize"](self.c, state, ctypes.byref(size))
        if st:
            raise RuntimeError(f"fmi2SerializedFMUstateSize: status {st}: {self.last_error()}")
        buf = (ctypes.c_char * size.value)()
        st = self.raw["fmi2SerializeFMUstate"](self.c, state, buf, size)
        if st:
            raise RuntimeError(f"fmi2SerializeFMUstate: status {st}: {self.last_error()}")
        return bytes(buf)

    def deserialize(self, blob: bytes) -> tuple[int, ctypes.c_void_p]:
        """fmi2DeSerializeFMUstate of ``blob`` into a new state; returns (status, state)."""
        state = ctypes.c_void_p()
        buf = (ctypes.c_char * max(len(blob), 1)).from_buffer_copy(blob or b"\0")
        st = self.raw["fmi2DeSerializeFMUstate"](self.c, buf, len(blob), ctypes.byref(state))
        return st, state

    def free(self):
        if self.c:
            self.raw["fmi2FreeInstance"](self.c)
            self.c = None
        self.fmu.freeLibrary()


def outputs_across_a_set(d: Driver, values: dict) -> tuple[dict, dict]:
    """Every Real output read, ``values`` set, every Real output read again (no step between).

    What the C code computes, not what modelDescription.xml declares: an output without
    direct feedthrough from the inputs set must read the same both times.

    Returns
    -------
    before, after : dict
        ``{output name: value}`` before and after the set.
    """
    names = [v.name for v in d.md.modelVariables if v.causality == "output" and v.type == "Real"]
    before = {n: d.get(n) for n in names}
    st = d.set_reals(values)
    if st:
        raise RuntimeError(f"set {values}: status {st}: {d.last_error()}")
    return before, {n: d.get(n) for n in names}


def declared_dependencies(d: Driver) -> dict[str, set[str] | None]:
    """``{output name: names of the variables it depends on}`` from ModelStructure (None:
    depends on everything)."""
    out = {}
    for unknown in d.md.outputs:
        deps = unknown.dependencies
        out[unknown.variable.name] = None if deps is None else {v.name for v in deps}
    return out


def check_voltage_feedthrough(d: Driver, state_only: tuple[str, ...], on_v: tuple[str, ...]):
    """Change a DG's terminal voltage without a step: the outputs ``state_only`` read the same,
    the outputs ``on_v`` change, and every output whose declared dependencies leave V out
    keeps its value (what the C code does against what the XML says)."""
    v = 1.05 * np.exp(0.1j)
    before, after = outputs_across_a_set(d, {"V_re": v.real, "V_im": v.imag})
    for name in state_only:
        assert after[name] == before[name], (name, before[name], after[name])
    for name in on_v:
        assert after[name] != before[name], name
    for name, deps in declared_dependencies(d).items():
        if deps is not None and not deps & {"V_re", "V_im"}:
            assert after[name] == before[name], name
