"""FMI conformance checks that every FMU kind passes (parametrized over the kinds).

References: the FMI 2.0 standard (fmpy.validation checks modelDescription.xml against its
schema and rules), fmpy's own source-code build (``fmpy compile``) and its CS/ME simulation.
"""

from __future__ import annotations

import ctypes
import shutil
import subprocess
import sys
import zipfile

import numpy as np
import pytest
from conftest import built_kinds
from fmi_abuse import abuse
from fmi_driver import OK, Driver
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu
from sanitize import assert_abuse_clean, run_sanitized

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
