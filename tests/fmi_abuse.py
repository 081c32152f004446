"""Misuse of the FMI API that every FMU kind must survive with fmi2Error and a message.

``abuse(kind)`` returns a list of problems (empty when the FMU behaved).  It runs in-process
in the normal suite and, through ``sanitize.run_sanitized``, under ASan/UBSan.
"""

from __future__ import annotations

import ctypes
import math
import random
import struct
import zlib

from fmi_driver import ERROR, OK, Driver

from orchestrator.cosim.fmus import fmu_path


def _expect_error(problems, d, status, what, must_mention=""):
    if status < ERROR:
        problems.append(f"{what}: status {status}, expected fmi2Error")
    elif not d.last_error():
        problems.append(f"{what}: fmi2Error without a logged message")
    elif must_mention and must_mention not in d.last_error():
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


def fuzz_states(kind: str, n_random: int = 500, seed: int = 15) -> tuple[list[str], dict]:
    """Feed mutated serialized states to fmi2DeSerializeFMUstate of ``kind``.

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
    d = Driver(fmu_path(kind))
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
    outs = [v.valueReference for v in d.md.modelVariables if v.type == "Real"]
    refs = (ctypes.c_uint * len(outs))(*outs)
    values = (ctypes.c_double * len(outs))()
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
                t_now = ctypes.c_double()
                if d.raw["fmi2GetRealStatus"](d.c, 2, ctypes.byref(t_now)) == OK:
                    if d.step(t_now.value, h) == OK:
                        counts["stepped"] += 1
                d.raw["fmi2GetReal"](d.c, refs, len(outs), values)
            d.free_state(state)
        if d.set_state(original) != OK:
            problems.append(f"{label}: the original state could not be restored: {d.last_error()}")
            break
    d.free_state(original)
    d.free()
    return problems, counts
