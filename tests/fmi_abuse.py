"""Misuse of the FMI API that every FMU kind must survive with fmi2Error and a message.

``abuse(kind)`` returns a list of problems (empty when the FMU behaved).  It runs in-process
in the normal suite and, through ``sanitize.run_sanitized``, under ASan/UBSan.
"""

from __future__ import annotations

import ctypes
import math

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
