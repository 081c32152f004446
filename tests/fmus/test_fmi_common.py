"""FMI conformance checks that every FMU kind passes (parametrized over the kinds).

References: the FMI 2.0 standard (fmpy.validation checks modelDescription.xml against its
schema and rules), fmpy's own source-code build (``fmpy compile``) and its CS/ME simulation.
"""

from __future__ import annotations

import ctypes
import json
import math
import shutil
import struct
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from conftest import built_kinds
from fmi_abuse import SERIAL_HEADER, abuse, storage_offsets, with_crc
from fmi_driver import ERROR, OK, WARNING, Driver
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi2 import fmi2EventInfo
from fmpy.validation import validate_fmu
from sanitize import assert_abuse_clean, run_sanitized, sanitized_fmu

from orchestrator.cli import main as cli_main
from orchestrator.cosim import fmus

KINDS = built_kinds()


@pytest.mark.parametrize("kind", KINDS)
def test_model_description_is_valid(kind):
    assert validate_fmu(str(fmus.fmu_path(kind))) == []


@pytest.mark.parametrize("kind", KINDS)
def test_archive_layout(kind):
    path = fmus.fmu_path(kind)
    md = read_model_description(str(path))
    assert md.fmiVersion == "2.0"
    assert md.coSimulation is not None and md.modelExchange is not None
    with zipfile.ZipFile(path) as zf:
        names = set(zf.namelist())
    assert f"binaries/linux64/{kind}.so" in names
    listed = md.buildConfigurations[0].sourceFileSets[0].sourceFiles
    assert {"runtime.c", "model.c"} <= set(listed)
    for f in listed:
        assert f"sources/{f}" in names


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("interface", ["CoSimulation", "ModelExchange"])
def test_simulates_with_defaults(kind, interface):
    res = simulate_fmu(
        str(fmus.fmu_path(kind)),
        fmi_type=interface,
        stop_time=0.2,
        step_size=1e-3,
        output_interval=1e-2,
    )
    assert len(res) >= 20
    for name in res.dtype.names[1:]:
        assert np.all(np.isfinite(res[name].astype(float))), name


@pytest.mark.parametrize("kind", KINDS)
def test_source_code_fmu_rebuilds(kind, tmp_path):
    """fmpy compile on a copy without the binary rebuilds it; the result runs the same."""
    original = fmus.fmu_path(kind)
    copy = tmp_path / f"{kind}.fmu"
    with zipfile.ZipFile(original) as zin, zipfile.ZipFile(copy, "w") as zout:
        for item in zin.infolist():
            if not item.filename.startswith("binaries/"):
                zout.writestr(item, zin.read(item.filename))
    with zipfile.ZipFile(copy) as zf:
        assert not any(n.endswith(".so") for n in zf.namelist())
    cmake_dir = shutil.which("cmake")
    assert cmake_dir, "cmake is needed for fmpy compile (pip install cmake)"
    subprocess.run(
        [sys.executable, "-m", "fmpy", "compile", str(copy)],
        check=True,
        capture_output=True,
    )
    with zipfile.ZipFile(copy) as zf:
        assert f"binaries/linux64/{kind}.so" in zf.namelist()
    a = simulate_fmu(str(original), stop_time=0.1, step_size=1e-3, output_interval=1e-2)
    b = simulate_fmu(str(copy), stop_time=0.1, step_size=1e-3, output_interval=1e-2)
    for name in a.dtype.names:
        np.testing.assert_allclose(b[name].astype(float), a[name].astype(float), rtol=0, atol=1e-12)


@pytest.mark.parametrize("kind", KINDS)
def test_fmu_state_round_trip(kind):
    """Get/serialize the state, step on, restore: the repeated step gives identical outputs."""
    d = Driver(fmus.fmu_path(kind))
    assert d.init() == OK, d.last_error()
    outs = [v.name for v in d.md.modelVariables if v.causality == "output" and v.type == "Real"]
    t, h = 0.0, 1e-3
    for _ in range(10):
        assert d.step(t, h) == OK
        t += h
    state = ctypes.c_void_p()
    assert d.raw["fmi2GetFMUstate"](d.c, ctypes.byref(state)) == OK
    size = ctypes.c_size_t()
    assert d.raw["fmi2SerializedFMUstateSize"](d.c, state, ctypes.byref(size)) == OK
    buf = (ctypes.c_char * size.value)()
    assert d.raw["fmi2SerializeFMUstate"](d.c, state, buf, size) == OK
    for _ in range(5):
        assert d.step(t + _ * h, h) == OK
    first = [d.get(n) for n in outs]
    restored = ctypes.c_void_p()
    assert d.raw["fmi2DeSerializeFMUstate"](d.c, buf, size, ctypes.byref(restored)) == OK
    assert d.raw["fmi2SetFMUstate"](d.c, restored) == OK
    for _ in range(5):
        assert d.step(t + _ * h, h) == OK
    assert [d.get(n) for n in outs] == first
    d.raw["fmi2FreeFMUstate"](d.c, ctypes.byref(state))
    d.raw["fmi2FreeFMUstate"](d.c, ctypes.byref(restored))
    d.free()


@pytest.mark.parametrize("kind", KINDS)
def test_misuse_gives_errors(kind):
    assert abuse(kind) == []


@pytest.mark.parametrize("kind", KINDS)
def test_misuse_is_sanitizer_clean(kind, tmp_path):
    assert_abuse_clean(kind, tmp_path)


def test_cli_lists_and_exports(tmp_path, capsys):
    assert cli_main(["fmus", "list"]) == 0
    out = capsys.readouterr().out
    for kind in KINDS:
        guid = read_model_description(str(fmus.fmu_path(kind))).guid
        assert kind in out and guid in out and "2.0" in out
    assert cli_main(["fmus", "export", str(tmp_path / "x")]) == 0
    for kind in KINDS:
        assert (tmp_path / "x" / f"{kind}.fmu").read_bytes() == fmus.fmu_path(kind).read_bytes()


def test_unknown_kind_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown FMU kind 'Nope'"):
        fmus.fmu_path("Nope")


@pytest.mark.parametrize(
    "body, report",
    [
        # use after free: only AddressSanitizer sees it
        ("int *p = malloc(4 * sizeof *p); p[0] = n; free(p); return p[0];", "AddressSanitizer"),
        # signed overflow: only UBSan sees it
        ("int big = 2147483647 - 3; return big + n;", "runtime error"),
        # a block never freed: only LeakSanitizer sees it (the interpreter's own leaks are not
        # counted, this one is)
        ("char *p = malloc(24 + n); p[0] = 1; return p[0];", "1 leaks of the code under test"),
    ],
)
def test_sanitizer_harness_catches_a_real_bug(tmp_path, body, report):
    """The harness itself can fail: a real bug in a sanitized library is reported."""
    from sanitize import SANITIZE_FLAGS

    src = tmp_path / "bug.c"
    src.write_text("#include <stdlib.h>\nint bug(int n) { " + body + " }\n")
    lib = tmp_path / "libbug.so"
    subprocess.run(
        ["gcc", "-shared", "-fPIC", *SANITIZE_FLAGS, str(src), "-o", str(lib)], check=True
    )
    script = f"import ctypes; ctypes.CDLL({str(lib)!r}).bug(8)\n"
    with pytest.raises(AssertionError, match=report):
        run_sanitized(script, tmp_path)


@pytest.mark.parametrize("kind", KINDS)
def test_input_derivatives_extrapolate_within_a_step(kind):
    """fmi2SetRealInputDerivatives (canInterpolateInputs): an input with derivative du is
    u_set + du (t - t_set) inside the step; a new value cancels the derivative."""
    d = Driver(fmus.fmu_path(kind))
    assert d.init() == OK, d.last_error()
    inputs = [
        v
        for v in d.md.modelVariables
        if v.causality == "input" and v.type == "Real" and v.variability == "continuous"
    ]
    if not inputs:
        d.free()
        pytest.skip(f"{kind} has no continuous Real input")
    v = inputs[0]
    u0 = d.get(v.name)
    ref = (ctypes.c_uint * 1)(v.valueReference)
    st = d.raw["fmi2SetRealInputDerivatives"](
        d.c, ref, 1, (ctypes.c_int * 1)(1), (ctypes.c_double * 1)(1e-3)
    )
    assert st == OK, d.last_error()
    assert d.step(0.0, 0.01) == OK, d.last_error()
    assert d.get(v.name) == pytest.approx(u0 + 1e-3 * 0.01, abs=1e-15)
    assert d.set(v.name, u0) == OK  # a new value: no derivative any more
    assert d.step(0.01, 0.01) == OK
    assert d.get(v.name) == u0
    d.free()


# ------------------------------------------------------------------ FMI 2.0 state machine


def _outputs(d):
    return [v.name for v in d.md.modelVariables if v.causality == "output" and v.type == "Real"]


@pytest.mark.parametrize("kind", KINDS)
def test_set_fmu_state_recovers_from_an_error(kind):
    """FMI 2.0 (2.1.3, fmi2Error): after an error an importer may restart from a state it
    stored before; the instance leaves the error state and steps on as from that state."""
    d = Driver(fmus.fmu_path(kind))
    assert d.init() == OK, d.last_error()
    t, h = 0.0, 1e-3
    for _ in range(3):
        assert d.step(t, h) == OK
        t += h
    st, saved = d.get_state()
    assert st == OK, d.last_error()
    for k in range(4):
        assert d.step(t + k * h, h) == OK
    expected = [d.get(n) for n in _outputs(d)]
    # an error: a step from the wrong time puts the instance into the error state
    assert d.step(t + 100.0, h) == ERROR
    assert d.step(t + 4 * h, h) == ERROR and "not allowed in state Error" in d.last_error()
    assert d.set_state(saved) == OK, d.last_error()
    for k in range(4):
        assert d.step(t + k * h, h) == OK, d.last_error()
    assert [d.get(n) for n in _outputs(d)] == expected
    d.free_state(saved)
    d.free()


@pytest.mark.parametrize("kind", KINDS)
def test_restored_state_carries_the_instance_state(kind):
    """Model Exchange: a state stored in ContinuousTimeMode restores ContinuousTimeMode (an
    error in between notwithstanding); one stored in EventMode restores EventMode."""
    d = Driver(fmus.fmu_path(kind), "ME")
    assert d.init() == OK, d.last_error()  # -> EventMode
    st, in_event = d.get_state()
    assert st == OK
    assert d.raw["fmi2EnterContinuousTimeMode"](d.c) == OK
    st, in_ct = d.get_state()
    assert st == OK
    assert d.raw["fmi2SetTime"](d.c, math.nan) == ERROR
    assert d.set_state(in_ct) == OK, d.last_error()
    enter, terminate = ctypes.c_int(), ctypes.c_int()
    completed = d.raw["fmi2CompletedIntegratorStep"](
        d.c, 1, ctypes.byref(enter), ctypes.byref(terminate)
    )
    assert completed == OK, d.last_error()  # allowed in ContinuousTimeMode only
    assert d.set_state(in_event) == OK, d.last_error()
    info = fmi2EventInfo()
    assert d.raw["fmi2NewDiscreteStates"](d.c, ctypes.byref(info)) == OK, d.last_error()
    for s in (in_event, in_ct):
        d.free_state(s)
    d.free()


@pytest.mark.parametrize("kind", KINDS)
def test_do_step_past_the_stop_time_is_an_error(kind):
    """fmi2SetupExperiment's stopTime is checked by fmi2DoStep; fmi2Reset clears it."""
    d = Driver(fmus.fmu_path(kind))
    assert d.setup(0.0, stop=0.005) == OK
    assert d.raw["fmi2EnterInitializationMode"](d.c) == OK
    assert d.raw["fmi2ExitInitializationMode"](d.c) == OK
    assert d.step(0.0, 0.01) == ERROR
    assert "stopTime" in d.last_error() and "0.005" in d.last_error(), d.last_error()
    assert d.raw["fmi2Reset"](d.c) == OK
    assert d.setup(0.0, stop=0.005) == OK
    assert d.raw["fmi2EnterInitializationMode"](d.c) == OK
    assert d.raw["fmi2ExitInitializationMode"](d.c) == OK
    assert d.step(0.0, 0.005) == OK, d.last_error()  # up to the stop time exactly
    assert d.raw["fmi2Reset"](d.c) == OK
    # no fmi2SetupExperiment after the reset: no stop time any more
    assert d.raw["fmi2EnterInitializationMode"](d.c) == OK
    assert d.raw["fmi2ExitInitializationMode"](d.c) == OK
    assert d.step(0.0, 0.01) == OK, d.last_error()
    d.free()


def test_discrete_inputs_are_refused_in_continuous_time_mode():
    """FMI 2.0 ME state table: in ContinuousTimeMode only continuous Real inputs may be set;
    discrete inputs (the Network's switches, sw[2] among them) in EventMode only."""
    tried = 0
    for kind in KINDS:
        md = read_model_description(str(fmus.fmu_path(kind)))
        discrete = [
            v for v in md.modelVariables if v.causality == "input" and v.variability == "discrete"
        ]
        unzip = extract(str(fmus.fmu_path(kind))) if discrete else None
        for v in discrete:
            d = Driver(fmus.fmu_path(kind), "ME", unzip=unzip)
            assert d.init() == OK, d.last_error()
            value = (v.start in ("true", True)) if v.type == "Boolean" else 0
            assert d.set(v.name, value) == OK, d.last_error()  # EventMode
            assert d.raw["fmi2EnterContinuousTimeMode"](d.c) == OK
            assert d.set(v.name, value) == ERROR, f"{kind} {v.name} set in ContinuousTimeMode"
            assert v.name in d.last_error() and "ContinuousTimeMode" in d.last_error()
            d.free()
            tried += 1
    assert tried >= 11  # the Network's 11 switches at least


# ------------------------------------------------------------------ logging categories


def _events(d, n0=0):
    return [m for s, c, m in d.messages[n0:] if c == "logEvents"]


def _run_past_a_sample(d, t0):
    """Step the Supervisor over one of its sample instants (a time event, logged)."""
    t, h = t0, 0.1
    for _ in range(6):
        assert d.step(t, h) == OK, d.last_error()
        t += h
    return t


def test_logging_categories_are_honoured():
    """fmi2SetDebugLogging: each category on its own; (false, k categories) turns off those
    k only; an unknown category is answered with a warning and changes nothing else."""
    d = Driver(fmus.fmu_path("Supervisor"), logging_on=True)
    assert d.init() == OK, d.last_error()
    t = _run_past_a_sample(d, 0.0)
    assert _events(d), "no event message with logging on"
    # only errors: no event message, errors still reported
    assert d.set_debug_logging(True, ["logStatusError"]) == OK
    n0 = len(d.messages)
    t = _run_past_a_sample(d, t)
    assert _events(d, n0) == [], _events(d, n0)
    # only events: they arrive again, the FMI calls (logAll) do not
    assert d.set_debug_logging(True, ["logEvents"]) == OK
    n0 = len(d.messages)
    t = _run_past_a_sample(d, t)
    assert _events(d, n0)
    assert not [m for _, c, m in d.messages[n0:] if c == "logAll"]
    # all on, then logAll off: events keep arriving
    assert d.set_debug_logging(True, []) == OK
    assert d.set_debug_logging(False, ["logAll"]) == OK
    n0 = len(d.messages)
    t = _run_past_a_sample(d, t)
    assert _events(d, n0)
    assert not [m for _, c, m in d.messages[n0:] if c == "logAll"]
    # an unknown category: a warning naming it, the instance carries on
    n0 = len(d.messages)
    assert d.set_debug_logging(True, ["logEvents", "logNope"]) == WARNING
    warned = [m for s, c, m in d.messages[n0:] if s == WARNING]
    assert warned and "logNope" in warned[-1], d.messages[n0:]
    n0 = len(d.messages)
    t = _run_past_a_sample(d, t)
    assert _events(d, n0)
    # everything off: nothing at all, not even the error of a bad call
    assert d.set_debug_logging(False, []) == OK
    n0 = len(d.messages)
    _run_past_a_sample(d, t)
    assert d.step(t + 5.0, 0.1) == ERROR
    assert d.messages[n0:] == []
    d.free()


# ------------------------------------------------------------------ serialized FMU state


def _serialized(d):
    st, state = d.get_state()
    assert st == OK, d.last_error()
    blob = d.serialize(state)
    d.free_state(state)
    return blob


@pytest.mark.parametrize("kind", KINDS)
def test_deserialization_checks_every_field(kind):
    """A crafted blob (CRC recomputed) is refused with a message naming what is wrong; a
    corrupted one (CRC not recomputed) and one of another size or GUID are refused."""
    d = Driver(fmus.fmu_path(kind))
    assert d.init() == OK, d.last_error()
    assert d.step(0.0, 1e-3) == OK
    blob = _serialized(d)
    st, state = d.deserialize(blob)
    assert st == OK, d.last_error()  # the untouched blob: accepted
    d.free_state(state)
    offsets = storage_offsets(d.md)

    def refused(b, mention):
        st, state = d.deserialize(b)
        assert st == ERROR and not state.value, mention
        assert mention in d.last_error(), (mention, d.last_error())

    def patched(off, fmt, value):
        b = bytearray(blob)
        b[off : off + struct.calcsize(fmt)] = struct.pack(fmt, value)
        return with_crc(bytes(b))

    refused(patched(SERIAL_HEADER, "<d", math.nan), "time")
    refused(patched(offsets["h_int"], "<d", 0.0), "h_int")
    refused(patched(offsets["h_int"], "<d", math.inf), "h_int")
    reals = [v for v in d.md.modelVariables if v.type == "Real" and v.causality == "output"]
    refused(patched(offsets[reals[0].name], "<d", math.nan), reals[0].name)
    bools = [v for v in d.md.modelVariables if v.type == "Boolean"]
    if bools:
        refused(patched(offsets[bools[0].name], "<i", 2), bools[0].name)
    b = bytearray(blob)
    b[-1] ^= 0x40  # corrupted: the CRC no longer matches
    refused(bytes(b), "checksum")
    refused(blob[:-1], "bytes")
    refused(with_crc(blob + b"\0" * 8), "bytes")
    b = bytearray(blob)
    b[16 + 60] = ord("x")  # a byte of the GUID field past the GUID's terminating zero
    refused(with_crc(bytes(b)), "GUID")
    d.free()
    # a state of a Model Exchange instance (stored in ContinuousTimeMode) is no state of a
    # Co-Simulation instance
    me = Driver(fmus.fmu_path(kind), "ME")
    assert me.init() == OK and me.raw["fmi2EnterContinuousTimeMode"](me.c) == OK
    me_blob = _serialized(me)
    me.free()
    d = Driver(fmus.fmu_path(kind))
    assert d.init() == OK
    refused(me_blob, "ContinuousTimeMode")
    d.free()


@pytest.mark.parametrize("kind", KINDS)
def test_mutated_states_are_sanitizer_clean(kind, tmp_path):
    """At least 500 random mutations plus every payload word set to INT_MAX and every double
    set to NaN, under ASan/UBSan (leak checking on): refused with fmi2Error and a message, or
    accepted, set and stepped without any invalid memory access."""
    fmu_dir = sanitized_fmu(kind, tmp_path)
    here = str(Path(__file__).parents[1])
    script = (
        f"import sys; sys.path.insert(0, {here!r})\n"
        "from fmi_abuse import fuzz_states\n"
        f"problems, counts = fuzz_states({kind!r}, n_random=500)\n"
        "import json; print('fuzz', json.dumps(counts))\n"
        "assert problems == [], problems[:20]\n"
    )
    res = run_sanitized(script, fmu_dir, timeout=900)
    line = [x for x in res.stdout.splitlines() if x.startswith("fuzz")][-1]
    print(kind, line)
    counts = json.loads(line.split(" ", 1)[1])
    assert counts["blobs"] >= 500 + 100 and counts["refused"] > 0 and counts["accepted"] > 0


# ------------------------------------------------------------------ start values and ranges


@pytest.mark.parametrize("kind", KINDS)
def test_exact_start_values_are_honoured(kind):
    """A variable declared initial="exact" that is not a parameter or input keeps a start
    value set before initialization (else the declaration would be false)."""
    d = Driver(fmus.fmu_path(kind))
    exact = [
        v
        for v in d.md.modelVariables
        if v.initial == "exact" and v.causality in ("local", "output") and v.type == "Real"
    ]
    assert d.setup() == OK
    values = {v.name: float(v.start) + 0.25 for v in exact}
    for name, x in values.items():
        assert d.set(name, x) == OK, d.last_error()
    assert d.raw["fmi2EnterInitializationMode"](d.c) == OK
    assert d.raw["fmi2ExitInitializationMode"](d.c) == OK, d.last_error()
    changed = {n: (x, d.get(n)) for n, x in values.items() if d.get(n) != x}
    assert not changed, f"initialization overwrote exact start values: {changed}"
    d.free()


@pytest.mark.parametrize("kind", KINDS)
def test_min_attributes_are_the_runtime_limits(kind):
    """min/max in modelDescription.xml are inclusive: the runtime accepts a parameter at its
    min (and max) and refuses the next double beyond, naming the variable."""
    d = Driver(fmus.fmu_path(kind))
    bounded = [
        v
        for v in d.md.modelVariables
        if v.causality == "parameter"
        and v.type == "Real"
        and (v.min is not None or v.max is not None)
    ]
    assert bounded
    bad = []
    for v in bounded:
        for limit, beyond in ((v.min, -math.inf), (v.max, math.inf)):
            if limit is None:
                continue
            x = float(limit)
            if d.set(v.name, x) != OK:
                bad.append(f"{v.name} = {x!r} (its limit) refused: {d.last_error()}")
            elif d.set(v.name, math.nextafter(x, beyond)) != ERROR or v.name not in d.last_error():
                bad.append(f"{v.name} = {math.nextafter(x, beyond)!r} (beyond its limit) accepted")
            assert d.raw["fmi2Reset"](d.c) == OK
    d.free()
    assert not bad, "\n".join(bad)


def test_leak_check_sees_a_block_the_fmu_never_freed(tmp_path):
    """With leak checking on, an FMU state the importer never frees is reported as a leak of
    the FMU's code (fmi2GetFMUstate allocated it), among the interpreter's own blocks."""
    fmu_dir = sanitized_fmu("SynchronousGenerator", tmp_path)
    here = str(Path(__file__).parents[1])
    script = (
        f"import sys; sys.path.insert(0, {here!r})\n"
        "from fmi_driver import Driver\n"
        "from orchestrator.cosim.fmus import fmu_path\n"
        "d = Driver(fmu_path('SynchronousGenerator'))\n"
        "assert d.init() == 0\n"
        "st, state = d.get_state()\n"
        "del state\n"
        "d.free()\n"
    )
    with pytest.raises(
        AssertionError, match=r"1 leaks of the code under test[\s\S]*fmi2GetFMUstate"
    ):
        run_sanitized(script, fmu_dir)
