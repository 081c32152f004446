"""Misuse of the FMI API that every FMU kind must survive with fmi2Error / fmi3Error and a
message.

``abuse(kind)`` (FMI 2.0) and ``abuse3(kind)`` (FMI 3.0: every call out of the order of its
state machine) return a list of problems (empty when the FMU behaved).  They run in-process
in the normal suite and, through ``sanitize.run_sanitized``, under ASan/UBSan.
"""

from __future__ import annotations

import ctypes
import math
import random
import struct
import zlib

from fmi_driver import ERROR, OK, Driver, Driver3

from orchestrator.cosim.fmus import fmu_path, intermediate_update_inputs


def _expect_error(problems, d, status, what, must_mention=""):
    if status < ERROR:
        problems.append(f"{what}: status {status}, expected an Error")
    elif not d.last_error():
        problems.append(f"{what}: fmi2Error without a logged message")
    elif must_mention and not any(must_mention in m for s, _, m in d.messages if s >= ERROR):
        # (the refusal of a call inside a callback is logged before the step's own error)
        problems.append(f"{what}: message {d.last_error()!r} does not mention {must_mention!r}")


def abuse(kind: str, bad_parameters: dict | None = None) -> list[str]:
    """Exercise call-order, argument and value errors on ``kind``; return what went wrong.

    Parameters
    ----------
    kind : str
        FMU kind.
    bad_parameters : dict, optional
        ``{name: value}`` each of which must be rejected (at set time or at initialization)
        with a message naming the variable.
    """
    problems: list[str] = []
    path = fmu_path(kind)

    # wrong GUID: no instance, a message
    d = Driver(path, guid="{00000000-0000-0000-0000-000000000000}")
    if d.ok:
        problems.append("instantiate with a wrong GUID returned an instance")
    elif not any("GUID" in m for _, _, m in d.messages):
        problems.append("wrong GUID: no message naming the GUID")
    d.free()

    # call order: doStep before initialization
    d = Driver(path)
    if not d.ok:
        return problems + [f"instantiate failed: {d.messages}"]
    _expect_error(problems, d, d.step(0.0, 1e-3), "doStep before initialization", "not allowed")
    # in the error state further steps are refused too, and freeing works
    _expect_error(problems, d, d.step(0.0, 1e-3), "doStep in the error state", "not allowed")
    d.free()

    # exitInitializationMode without enterInitializationMode
    d = Driver(path)
    st = d.raw["fmi2ExitInitializationMode"](d.c)
    _expect_error(problems, d, st, "exitInitializationMode first", "not allowed")
    d.free()

    d = Driver(path)
    st = d.init()
    if st != OK:
        return problems + [f"default initialization failed: {d.last_error()}"]
    md_vars = d.md.modelVariables
    outputs = [v for v in md_vars if v.causality == "output" and v.type == "Real"]
    inputs = [v for v in md_vars if v.causality == "input" and v.type == "Real"]
    fixed = [v for v in md_vars if v.causality == "parameter" and v.variability == "fixed"]
    if outputs:
        _expect_error(problems, d, d.set(outputs[0].name, 1.0), "set an output", outputs[0].name)
    d.free()

    d = Driver(path)
    d.init()
    if fixed:
        _expect_error(
            problems,
            d,
            d.set(fixed[0].name, 1.0),
            "set a fixed parameter after init",
            fixed[0].name,
        )
    d.free()

    d = Driver(path)
    d.init()
    bad_vr = (ctypes.c_uint * 1)(len(md_vars) + 7)
    out = (ctypes.c_double * 1)()
    _expect_error(
        problems, d, d.raw["fmi2GetReal"](d.c, bad_vr, 1, out), "unknown vr", "value reference"
    )
    d.free()

    d = Driver(path)
    d.init()
    if inputs:
        _expect_error(problems, d, d.set(inputs[0].name, math.nan), "NaN input", inputs[0].name)
    d.free()

    d = Driver(path)
    d.init()
    _expect_error(problems, d, d.step(0.0, -1e-3), "negative step size", "communicationStepSize")
    d.free()

    d = Driver(path)
    d.init()
    _expect_error(
        problems, d, d.step(5.0, 1e-3), "step from the wrong time", "currentCommunicationPoint"
    )
    d.free()

    # input derivatives: only first order, only continuous inputs, finite
    if inputs:
        for order, value, what, mention in (
            (2, 1.0, "second-order input derivative", "order 2"),
            (1, math.nan, "NaN input derivative", inputs[0].name),
        ):
            d = Driver(path)
            d.init()
            ref = (ctypes.c_uint * 1)(inputs[0].valueReference)
            st = d.raw["fmi2SetRealInputDerivatives"](
                d.c, ref, 1, (ctypes.c_int * 1)(order), (ctypes.c_double * 1)(value)
            )
            _expect_error(problems, d, st, what, mention)
            d.free()
    if outputs:
        d = Driver(path)
        d.init()
        ref = (ctypes.c_uint * 1)(outputs[0].valueReference)
        st = d.raw["fmi2SetRealInputDerivatives"](
            d.c, ref, 1, (ctypes.c_int * 1)(1), (ctypes.c_double * 1)(1.0)
        )
        _expect_error(problems, d, st, "derivative of an output", "not a continuous input")
        d.free()

    # serialization: garbage bytes are refused
    d = Driver(path)
    d.init()
    junk = (ctypes.c_char * 64)(*([7] * 64))
    state = ctypes.c_void_p()
    st = d.raw["fmi2DeSerializeFMUstate"](d.c, junk, 64, ctypes.byref(state))
    _expect_error(problems, d, st, "deserialize garbage")
    d.free()

    for name, value in (bad_parameters or {}).items():
        d = Driver(path)
        st = d.set(name, value)
        if st == OK:
            st = d.init()
        _expect_error(problems, d, st, f"bad parameter {name} = {value}", name)
        d.free()
    return problems


# ---------------------------------------------------------------------------- FMU state blobs
#
# The serialized FMU state (fmus/common/runtime.c): a header of SERIAL_HEADER bytes
# (magic, format version, payload size, CRC-32 of the payload as zlib.crc32 computes it, the
# GUID in 64 bytes) followed by the payload, the instance's ModelState.  The payload starts
# with the time (a double), then the Real, Integer and Boolean storage arrays in value
# reference order of each type.

SERIAL_HEADER = 80
CRC_OFFSET = 12
SIZE_OFFSET = 8


def with_crc(blob: bytes) -> bytes:
    """``blob`` with the CRC field recomputed over its payload (a crafted, not a corrupted,
    blob: only the runtime's checks of each field can refuse it)."""
    b = bytearray(blob)
    b[CRC_OFFSET : CRC_OFFSET + 4] = struct.pack("<I", zlib.crc32(bytes(b[SERIAL_HEADER:])))
    return bytes(b)


def storage_offsets(md) -> dict[str, int]:
    """Byte offset in the serialized blob of each scalar variable's storage."""
    by_type: dict[str, list] = {"Real": [], "Integer": [], "Boolean": []}
    for v in md.modelVariables:
        by_type[v.type].append(v)
    n_real = max(len(by_type["Real"]), 1)
    n_int = max(len(by_type["Integer"]), 1)
    base = {
        "Real": SERIAL_HEADER + 8,
        "Integer": SERIAL_HEADER + 8 + 8 * n_real,
        "Boolean": SERIAL_HEADER + 8 + 8 * n_real + 4 * n_int,
    }
    width = {"Real": 8, "Integer": 4, "Boolean": 4}
    return {v.name: base[t] + width[t] * k for t, vs in by_type.items() for k, v in enumerate(vs)}


_INTS = [-1, 0, 1, 2, 3, 7, 64, 255, 1000, 65536, 0x7FFFFFFF, -0x80000000]
_DOUBLES = [math.nan, math.inf, -math.inf, 0.0, -0.0, 1e308, -1e308, 5e-324, 1e-300, -1.0]


def mutated_blobs(blob: bytes, n_random: int, seed: int = 15):
    """Mutations of a valid serialized state: ``(label, blob, must_reject)``.

    Every aligned 4-byte word of the payload set to INT_MAX, to 1000 (an index past every
    array here that does not wrap) and to -1, every aligned 8-byte word set to NaN (all with
    the CRC recomputed, so that only the field checks stand in the way), and
    ``n_random`` random mutations: bit flips anywhere (CRC kept: must be refused), special
    integers and doubles at random aligned places (CRC recomputed), truncation and extension
    (must be refused), header fields (must be refused).
    """
    rng = random.Random(seed)
    out = []
    for value in (0x7FFFFFFF, 1000, -1):
        for off in range(SERIAL_HEADER, len(blob) - 3, 4):
            b = bytearray(blob)
            b[off : off + 4] = struct.pack("<i", value)
            out.append((f"int {value} at {off}", with_crc(bytes(b)), False))
    for off in range(SERIAL_HEADER, len(blob) - 7, 8):
        b = bytearray(blob)
        b[off : off + 8] = struct.pack("<d", math.nan)
        out.append((f"NaN at {off}", with_crc(bytes(b)), False))
    for k in range(n_random):
        kind = rng.random()
        b = bytearray(blob)
        if kind < 0.25:
            off = rng.randrange(len(b))
            b[off] ^= 1 << rng.randrange(8)
            out.append((f"#{k} bit flip at {off}", bytes(b), True))
        elif kind < 0.55:
            off = SERIAL_HEADER + 4 * rng.randrange((len(b) - SERIAL_HEADER) // 4)
            val = rng.choice(_INTS + [rng.randrange(-(2**31), 2**31)])
            b[off : off + 4] = struct.pack("<i", val)
            out.append((f"#{k} int {val} at {off}", with_crc(bytes(b)), False))
        elif kind < 0.85:
            off = SERIAL_HEADER + 8 * rng.randrange((len(b) - SERIAL_HEADER) // 8)
            val = rng.choice(_DOUBLES + [rng.uniform(-1e6, 1e6)])
            b[off : off + 8] = struct.pack("<d", val)
            out.append((f"#{k} double {val} at {off}", with_crc(bytes(b)), False))
        elif kind < 0.95:
            if rng.random() < 0.5:
                cut = rng.randrange(len(b))
                out.append((f"#{k} truncated to {cut}", bytes(b[:cut]), True))
            else:
                extra = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 64)))
                out.append((f"#{k} extended by {len(extra)}", with_crc(bytes(b) + extra), True))
        else:
            off = rng.randrange(SERIAL_HEADER)
            if CRC_OFFSET <= off < CRC_OFFSET + 4:
                off = 0
            b[off] = (b[off] + 1 + rng.randrange(255)) % 256
            out.append((f"#{k} header byte {off}", with_crc(bytes(b)), True))
    return out


def fuzz_states(
    kind: str, n_random: int = 500, seed: int = 15, fmi_version: int = 2
) -> tuple[list[str], dict]:
    """Feed mutated serialized states to the deserialization (fmi2DeSerializeFMUstate /
    fmi3DeserializeFMUState) of ``kind``.

    A refused blob must give fmi2Error with a message; an accepted one must be settable with
    fmi2SetFMUstate and the instance must survive a step and a read of every output (under the
    sanitizers: with no invalid memory access).  After each blob the instance goes back to
    the original state (fmi2SetFMUstate also leaves the error state).

    Returns
    -------
    problems : list of str
        What went wrong (empty when the FMU behaved).
    counts : dict
        ``blobs``, ``refused``, ``accepted``, ``stepped`` (accepted and stepped with fmi2OK).
    """
    problems: list[str] = []
    d = (Driver if fmi_version == 2 else Driver3)(fmu_path(kind, fmi_version))
    if d.init() != OK:
        return [f"initialization failed: {d.last_error()}"], {}
    t, h = 0.0, 1e-3
    for _ in range(3):
        d.step(t, h)
        t += h
    st, original = d.get_state()
    if st != OK:
        return [f"fmi2GetFMUstate failed: {d.last_error()}"], {}
    blob = d.serialize(original)
    reals = [v for v in d.md.modelVariables if v.type in ("Real", "Float64")]
    counts = {"blobs": 0, "refused": 0, "accepted": 0, "stepped": 0}
    for label, b, must_reject in mutated_blobs(blob, n_random, seed):
        counts["blobs"] += 1
        n0 = len(d.messages)
        st, state = d.deserialize(b)
        if st != OK:
            counts["refused"] += 1
            if st != ERROR or not [m for s, _, m in d.messages[n0:] if s >= ERROR]:
                problems.append(f"{label}: status {st} without an error message")
            if state.value:
                problems.append(f"{label}: refused but a state was returned")
        else:
            counts["accepted"] += 1
            if must_reject:
                problems.append(f"{label}: accepted")
            if d.set_state(state) != OK:
                problems.append(
                    f"{label}: deserialized but fmi2SetFMUstate failed: {d.last_error()}"
                )
            else:
                try:
                    if d.step(d.time(), h) == OK:
                        counts["stepped"] += 1
                    for v in reals:  # every Real (an error status is fine, no crash)
                        d.get_array(v) if fmi_version == 3 else d.get(v.name)
                except RuntimeError:
                    pass
            d.free_state(state)
        if d.set_state(original) != OK:
            problems.append(f"{label}: the original state could not be restored: {d.last_error()}")
            break
    d.free_state(original)
    d.free()
    return problems, counts


# ------------------------------------------------------------------------------ FMI 3.0


def _call(d, fname, *args):
    return d.raw[fname](d.c, *args)


def _flags(n):
    return [ctypes.byref(ctypes.c_bool()) for _ in range(n)]


def abuse3(kind: str, bad_parameters: dict | None = None) -> list[str]:
    """Every call out of the order of the FMI 3.0 state machines, bad arguments and values on
    ``kind``'s FMI 3.0 build; return what went wrong (each must give fmi3Error and a logged
    message; the instance then refuses further calls but frees cleanly).

    Parameters
    ----------
    kind : str
        FMU kind.
    bad_parameters : dict, optional
        ``{name: value}`` each of which must be rejected with a message naming the variable.
    """
    problems: list[str] = []
    path = fmu_path(kind, 3)
    dbl = ctypes.c_double

    def fresh(interface="CS", init=False, **kw):
        d = Driver3(path, interface, **kw)
        if not d.ok:
            raise AssertionError(f"instantiate failed: {d.messages}")
        if init and d.init() != OK:
            raise AssertionError(f"initialization failed: {d.last_error()}")
        return d

    def expect(what, call, must_mention="", interface="CS", init=False, **kw):
        d = fresh(interface, init, **kw)
        try:
            _expect_error(problems, d, call(d), what, must_mention)
        finally:
            d.free()

    # instantiation: wrong token, Event Mode in CS, Scheduled Execution: no instance, a message
    for what, kw, mention in (
        ("wrong instantiationToken", {"token": "{00000000-0000-0000-0000-000000000000}"},
         "instantiationToken"),
        ("eventModeUsed = true", {"event_mode_used": True}, "eventModeUsed"),
    ):  # fmt: skip
        d = Driver3(path, **kw)
        if d.ok:
            problems.append(f"instantiate with {what} returned an instance")
        elif not any(mention in m for _, _, m in d.messages):
            problems.append(f"{what}: no message naming {mention}: {d.messages}")
        d.free()
    d = Driver3(path)
    msgs = []
    from fmpy.fmi3 import (
        fmi3ClockUpdateCallback,
        fmi3LockPreemptionCallback,
        fmi3LogMessageCallback,
        fmi3UnlockPreemptionCallback,
    )

    cb = fmi3LogMessageCallback(lambda env, st, cat, msg: msgs.append(msg.decode()))
    inst = d.raw["fmi3InstantiateScheduledExecution"](
        b"s", d.md.guid.encode(), b"", False, False, None, cb, fmi3ClockUpdateCallback(),
        fmi3LockPreemptionCallback(), fmi3UnlockPreemptionCallback(),
    )  # fmt: skip
    if inst or not any("Scheduled Execution" in m for m in msgs):
        problems.append(f"Scheduled Execution: instance {inst}, messages {msgs}")
    d.free()

    # Instantiated: everything that needs initialization first
    dostep = lambda d: d.step(0.0, 1e-3)  # noqa: E731
    for what, call in (
        ("doStep in Instantiated", dostep),
        ("exitInitializationMode in Instantiated",
         lambda d: _call(d, "fmi3ExitInitializationMode")),
        ("terminate in Instantiated", lambda d: _call(d, "fmi3Terminate")),
        ("enterStepMode in Instantiated", lambda d: _call(d, "fmi3EnterStepMode")),
        ("enterEventMode in Instantiated", lambda d: _call(d, "fmi3EnterEventMode")),
        ("get in Instantiated", lambda d: _call(
            d, "fmi3GetFloat64", (ctypes.c_uint32 * 1)(0), 1, (dbl * 1)(), 1)),
        ("updateDiscreteStates in Instantiated",
         lambda d: _call(d, "fmi3UpdateDiscreteStates", *_flags(5), ctypes.byref(dbl()))),
        ("exitConfigurationMode in Instantiated",
         lambda d: _call(d, "fmi3ExitConfigurationMode")),
        ("getOutputDerivatives in Instantiated", lambda d: _call(
            d, "fmi3GetOutputDerivatives", None, 0, None, None, 0)),
    ):  # fmt: skip
        expect(what, call, "not allowed")
    expect("enterConfigurationMode (no structural parameters)",
           lambda d: _call(d, "fmi3EnterConfigurationMode"), "structural")  # fmt: skip

    # the error state refuses further steps; free works
    d = fresh()
    d.step(0.0, 1e-3)
    _expect_error(problems, d, d.step(0.0, 1e-3), "doStep in the error state", "not allowed")
    d.free()

    # Initialization Mode
    def in_init(call):
        def run(d):
            st = d.enter_init()
            return st if st else call(d)

        return run

    for what, call in (
        ("enterInitializationMode twice", lambda d: d.enter_init()),
        ("doStep in InitializationMode", dostep),
        ("terminate in InitializationMode", lambda d: _call(d, "fmi3Terminate")),
        ("enterStepMode without Event Mode", lambda d: _call(d, "fmi3EnterStepMode")),
        ("enterContinuousTimeMode in InitializationMode",
         lambda d: _call(d, "fmi3EnterContinuousTimeMode")),
    ):  # fmt: skip
        expect(what, in_init(call), "not allowed" if "StepMode" not in what else "Event Mode")

    # Step Mode (CS after initialization)
    for what, call, mention in (
        ("enterInitializationMode in StepMode", lambda d: d.enter_init(), "not allowed"),
        ("exitInitializationMode in StepMode",
         lambda d: _call(d, "fmi3ExitInitializationMode"), "not allowed"),
        ("enterEventMode in CS", lambda d: _call(d, "fmi3EnterEventMode"), "Event Mode"),
        ("enterStepMode in StepMode", lambda d: _call(d, "fmi3EnterStepMode"), "not allowed"),
        ("updateDiscreteStates in StepMode", lambda d: _call(
            d, "fmi3UpdateDiscreteStates", *_flags(5), ctypes.byref(dbl())), "not allowed"),
        ("enterContinuousTimeMode in StepMode",
         lambda d: _call(d, "fmi3EnterContinuousTimeMode"), "not allowed"),
        ("setTime in StepMode", lambda d: _call(d, "fmi3SetTime", 0.5), "not allowed"),
        ("getContinuousStateDerivatives in StepMode", lambda d: _call(
            d, "fmi3GetContinuousStateDerivatives", (dbl * 1)(), 0), "not allowed"),
        ("exitConfigurationMode in StepMode",
         lambda d: _call(d, "fmi3ExitConfigurationMode"), "not allowed"),
        ("enterConfigurationMode in StepMode",
         lambda d: _call(d, "fmi3EnterConfigurationMode"), "structural"),
        ("negative step size", lambda d: d.step(0.0, -1e-3), "communicationStepSize"),
        ("step from the wrong time", lambda d: d.step(5.0, 1e-3), "currentCommunicationPoint"),
        ("doStep with NULL outputs", lambda d: _call(
            d, "fmi3DoStep", 0.0, 1e-3, True, None, None, None, None), "NULL"),
        ("get a Float64 as Int32", lambda d: _call(
            d, "fmi3GetInt32", (ctypes.c_uint32 * 1)(d.vr[_first_real(d).split("[")[0]]), 1,
            (ctypes.c_int32 * 1)(), 1), "Int32"),
        ("unknown value reference", lambda d: _call(
            d, "fmi3GetFloat64", (ctypes.c_uint32 * 1)(100000), 1, (dbl * 1)(), 1),
         "value reference"),
        ("wrong nValues", lambda d: _call(
            d, "fmi3GetFloat64", (ctypes.c_uint32 * 1)(d.vr[_first_real(d).split("[")[0]]), 1,
            (dbl * 64)(), 64), "nValues"),
        ("set the independent variable", lambda d: _call(
            d, "fmi3SetFloat64", (ctypes.c_uint32 * 1)(d.vr["time"]), 1, (dbl * 1)(1.0), 1),
         "time"),
        ("a Float32 variable", lambda d: _call(
            d, "fmi3GetFloat32", (ctypes.c_uint32 * 1)(0), 1, (ctypes.c_float * 1)(), 1),
         "value reference"),
        ("clocks", lambda d: _call(
            d, "fmi3GetClock", (ctypes.c_uint32 * 1)(0), 1, (ctypes.c_bool * 1)()), "clocks"),
        ("directional derivatives", lambda d: _call(
            d, "fmi3GetDirectionalDerivative", None, 0, None, 0, None, 0, None, 0),
         "directional"),
        ("deserialize garbage", lambda d: d.deserialize(bytes([7] * 64))[0], "expected"),
    ):  # fmt: skip
        expect(what, call, mention, init=True)
    inner = _inner_element_vr(path)
    if inner is not None:
        expect("value reference inside an array", lambda d: _call(
            d, "fmi3GetFloat64", (ctypes.c_uint32 * 1)(inner), 1, (dbl * 1)(), 1),
            "value reference", init=True)  # fmt: skip

    # Terminated
    def terminated(call):
        def run(d):
            st = _call(d, "fmi3Terminate")
            return st if st else call(d)

        return run

    for what, call in (
        ("doStep after terminate", dostep),
        ("terminate twice", lambda d: _call(d, "fmi3Terminate")),
        ("set after terminate", lambda d: d.set(_first_input(d) or _first_real(d), 1.0)),
    ):  # fmt: skip
        expect(what, terminated(call), "", init=True)

    # Model Exchange
    for what, call in (
        ("doStep on Model Exchange", dostep),
        ("completedIntegratorStep in EventMode", lambda d: _call(
            d, "fmi3CompletedIntegratorStep", True, *_flags(2))),
        ("enterEventMode in EventMode", lambda d: _call(d, "fmi3EnterEventMode")),
    ):  # fmt: skip
        expect(what, call, "not allowed", interface="ME", init=True)
    expect("enterStepMode on Model Exchange", lambda d: _call(d, "fmi3EnterStepMode"),
           "Co-Simulation", interface="ME", init=True)  # fmt: skip
    expect("setContinuousStates in Instantiated", lambda d: _call(
        d, "fmi3SetContinuousStates", (dbl * 1)(), 0), "not allowed", interface="ME")  # fmt: skip

    # values: outputs and fixed parameters cannot be set, NaN inputs are refused
    d = fresh(init=True)
    outputs = [v for v in d.md.modelVariables if v.causality == "output" and v.type == "Float64"]
    fixed = [v for v in d.md.modelVariables if v.causality == "parameter"
             and v.variability == "fixed" and not v.shape]  # fmt: skip
    inp = _first_input(d)
    d.free()
    if outputs:
        n = outputs[0].name + ("[1]" if outputs[0].shape else "")
        expect("set an output", lambda d: d.set(n, 1.0), outputs[0].name, init=True)
    if fixed:
        expect("set a fixed parameter after init", lambda d: d.set(fixed[0].name, 1.0),
               fixed[0].name, init=True)  # fmt: skip
    if inp:
        expect("NaN input", lambda d: d.set(inp, math.nan), inp.split("[")[0], init=True)

    # the intermediate update: only intermediateUpdate inputs, nothing else, may be called
    iu = list(intermediate_update_inputs(kind))
    if iu:
        # the elements the driver addresses (an array's first element, x[1])
        inputs = [v for v in fresh_md(path).modelVariables if v.causality == "input"]
        first = {v.name: v.name + ("[1]" if v.shape else "") for v in inputs}
        others = [first[v.name] for v in inputs if v.name not in iu]
        iu_el = first[iu[0]]
        for what, cb, mention in (
            ("set a non-intermediate input in the callback",
             lambda d, t: d.set(others[0], 0.0), "IntermediateUpdateMode"),
            ("get in the callback", lambda d, t: d.get(iu_el), "not allowed"),
            ("doStep in the callback", lambda d, t: d.step(t, 1e-3), "not allowed"),
            ("reset in the callback", lambda d, t: _call(d, "fmi3Reset"), "not allowed"),
        ):  # fmt: skip
            if "non-intermediate" in what and not others:
                continue
            expect(what, dostep, mention, init=True, intermediate_update=_guarded(cb))
        d = Driver3(path, required=["time"], intermediate_update=lambda d, t: None)
        if d.ok or not any("requiredIntermediateVariables" in m for _, _, m in d.messages):
            problems.append("a requiredIntermediateVariables entry that is no intermediate "
                            "input was accepted")  # fmt: skip
        d.free()

    for name, value in (bad_parameters or {}).items():
        d = fresh()
        st = d.set(name, value)
        if st == OK:
            st = d.init()
        _expect_error(problems, d, st, f"bad parameter {name} = {value}", name)
        d.free()
    return problems


def _guarded(cb):
    """Call ``cb`` once (the first stage) so that a refused call is not repeated."""
    done = []

    def run(d, t):
        if not done:
            done.append(t)
            try:
                cb(d, t)
            except RuntimeError:
                pass

    return run


def fresh_md(path):
    from fmpy import read_model_description

    return read_model_description(str(path))


def _first_real(d) -> str:
    return next(v.name + ("[1]" if v.shape else "") for v in d.md.modelVariables
                if v.type == "Float64" and v.causality == "output")  # fmt: skip


def _first_input(d) -> str | None:
    return next((v.name + ("[1]" if v.shape else "") for v in d.md.modelVariables
                 if v.type == "Float64" and v.causality == "input"), None)  # fmt: skip


def _inner_element_vr(path) -> int | None:
    """The FMI 2.0 value reference of element 2 of the first array (no FMI 3.0 variable)."""
    for v in fresh_md(path).modelVariables:
        if v.shape and v.type == "Float64":
            return v.valueReference + 1
    return None
