"""The system FMU's FMI 3.0 API (fmus/core/mgcore_fmi3.c) at its edges, with spy units.

References: the FMI 3.0 Co-Simulation state machine (Instantiated, Initialization Mode, Step
Mode, Terminated; a call out of order returns fmi3Error with a message and leaves the
instance in its error state, where only the getters, fmi3Reset and fmi3FreeInstance are
allowed); the definitions in fmus/core/README.md of the stop time, the grid's range and the
importer's step, the same as for the FMI 2.0 API (tests/cosim/test_core_fmu.py); the spies'
record of the calls they got (tests/spy_fmu.c); AddressSanitizer/UBSan with leak detection
for the FMU's binary rebuilt from its own sources (tests/sanitize.py).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest
from fmi_driver import ERROR, FATAL, OK, Driver3
from sanitize import SANITIZE_FLAGS, run_sanitized
from spy_fmu import FAIL, build_spy, calls, violations

from orchestrator.cosim import core
from orchestrator.cosim.delays import LinkModel
from orchestrator.cosim.system import Component, Connection
from orchestrator.cosim.system_fmu import PLATFORM3, write_system_fmu

H = 1e-3
RANGE = "s is outside the time grid's range |t| <= 9007199.254740992 s (2^53 ns, where the " \
    "grid's nanosecond clock is exact)"  # fmt: skip


@pytest.fixture(scope="module")
def spy(tmp_path_factory):
    return build_spy(tmp_path_factory.mktemp("spy"))


@pytest.fixture
def spy_log(tmp_path, monkeypatch):
    log = tmp_path / "spy_calls.txt"
    monkeypatch.setenv("MGC_SPY_LOG", str(log))
    return log


def system_fmu(tmp_path, spy, b_start=None, delay=0.004) -> tuple[Path, Path]:
    """The FMI 3.0 system FMU of two spies, a's clock into b's input over a delay, outputs
    a.clock and b.y: the .fmu and its unpacked folder."""
    comps = [Component("a", spy), Component("b", spy, dict(b_start or {}))]
    conns = [Connection("a", "clock", "b", "u", LinkModel(delay=delay))]
    fmu = write_system_fmu(tmp_path / "spies3.fmu", comps, conns, H,
                           outputs=[("a", "clock"), ("b", "y")], fmi_version=3)  # fmt: skip
    unzip = tmp_path / "spies3"
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(unzip)
    return fmu, unzip


def system(tmp_path, spy, b_start=None, delay=0.004) -> Driver3:
    fmu, unzip = system_fmu(tmp_path, spy, b_start, delay)
    d = Driver3(fmu, unzip=str(unzip))
    assert d.ok, d.messages
    return d


def initialize(d: Driver3, t0=0.0, stop=None) -> None:
    d.setup(t0, stop)
    assert d.enter_init() == OK, d.last_error()
    assert d.raw["fmi3ExitInitializationMode"](d.c) == OK, d.last_error()


def steps(d: Driver3, t: float, n: int, h: float = H) -> float:
    for k in range(n):
        assert d.step(t + k * h, h) == OK, d.last_error()
    return t + n * h


def test_a_time_outside_the_grid_range_is_refused(tmp_path, spy):
    d = system(tmp_path, spy)
    d.setup(1e10)
    assert d.enter_init() == ERROR
    print(d.last_error())
    assert d.last_error() == f"fmi3EnterInitializationMode: startTime = 10000000000 {RANGE}"
    # the instance is in error: only getters, reset and free
    assert d.step(0.0, H) == ERROR
    assert d.last_error() == "fmi3DoStep is not allowed in the error state"
    assert d.raw["fmi3Reset"](d.c) == OK, d.last_error()
    d.setup(0.0, 1e10)
    assert d.enter_init() == ERROR
    assert d.last_error() == f"fmi3EnterInitializationMode: stopTime = 10000000000 {RANGE}"
    assert d.raw["fmi3Reset"](d.c) == OK
    initialize(d)
    assert d.step(0.0, 1e10) == ERROR  # no stop time: the step's end is checked
    assert d.last_error() == (
        f"fmi3DoStep: currentCommunicationPoint + communicationStepSize = 10000000000 {RANGE}"
    )
    assert d.time() == 0.0
    d.free()


def test_a_step_past_the_stop_time_is_refused(tmp_path, spy):
    d = system(tmp_path, spy)
    initialize(d, stop=0.02)
    t = steps(d, 0.0, 2, 0.01)
    assert d.time() == pytest.approx(0.02, abs=1e-15)
    assert d.step(t, 0.01) == ERROR
    print(d.last_error())
    assert "past the stop time 0.02 s (fmi3EnterInitializationMode's stopTime)" in d.last_error()
    assert d.time() == pytest.approx(0.02, abs=1e-15)
    d.free()


def test_a_stop_time_off_the_grid_is_the_last_point(tmp_path, spy):
    d = system(tmp_path, spy)
    initialize(d, stop=0.0155)
    t = steps(d, 0.0, 1, 0.01)
    assert d.step(t, 0.0055) == OK, d.last_error()  # to the stop time: not a multiple of h
    assert d.get("a.clock") == pytest.approx(0.0155, abs=1e-15)
    assert d.time() == pytest.approx(0.0155, abs=1e-15)
    d.free()


def test_a_step_far_below_h_or_off_the_grid_is_refused(tmp_path, spy):
    d = system(tmp_path, spy)
    initialize(d)
    assert d.step(0.0, 1e-10) == ERROR
    print(d.last_error())
    assert "communicationStepSize = 1e-10 is shorter than the internal step h = 0.001" in (
        d.last_error()
    )
    assert d.time() == 0.0
    assert d.raw["fmi3Reset"](d.c) == OK
    initialize(d)
    t = steps(d, 0.0, 1, 0.01)
    assert d.step(t, 0.0007) == ERROR
    assert "communicationStepSize = 0.00069999999999999999 is not a multiple of the internal " \
        "step h = 0.001" in d.last_error()  # fmt: skip
    d.free()


def test_a_fatal_unit_is_final(tmp_path, spy, spy_log):
    """A unit's fmi2Fatal makes the FMI 3.0 system FMU fatal: fmi3Fatal, every call but
    fmi3FreeInstance refused, and no instance of that unit's FMU called again."""
    d = system(tmp_path, spy, {"fail_call": FAIL["fmi2DoStep"], "fail_at": 0.005,
                               "fail_status": 4})  # fmt: skip
    initialize(d)
    t = steps(d, 0.0, 5)
    assert d.step(t, H) == FATAL
    print(d.last_error())
    assert "unit b: fmi2DoStep at t = 0.005000 s returned fmi2Fatal" in d.last_error()
    n = len(calls(spy_log))
    assert d.step(t, H) == FATAL
    assert "a unit returned fmi3Fatal: only fmi3FreeInstance is allowed" in d.last_error()
    assert d.raw["fmi3Reset"](d.c) == FATAL
    assert d.raw["fmi3Terminate"](d.c) == FATAL
    d.free()
    assert calls(spy_log)[n:] == []
    assert violations(spy_log) == []


ORDER_CASES = ["reset before init", "free before init", "free in initialization",
               "free after a failed init", "reset after a failed init",
               "terminate, reset, run again"]  # fmt: skip


@pytest.mark.parametrize("case", ORDER_CASES)
def test_the_units_are_called_in_fmi_order(tmp_path, spy, spy_log, case):
    fails = "failed init" in case
    b = {"fail_call": FAIL["fmi2ExitInitializationMode"]} if fails else None
    d = system(tmp_path, spy, b)
    exit_ = d.raw["fmi3ExitInitializationMode"]
    if case == "reset before init":
        assert d.raw["fmi3Reset"](d.c) == OK, d.last_error()
        initialize(d)
        steps(d, 0.0, 3)
    elif case == "free in initialization":
        assert d.enter_init() == OK
    elif fails:
        assert d.enter_init() == OK
        assert exit_(d.c) == ERROR
        assert "spy b: fmi2ExitInitializationMode fails as configured" in d.last_error()
        if case.startswith("reset"):
            assert d.raw["fmi3Reset"](d.c) == OK, d.last_error()
    elif case.startswith("terminate"):
        initialize(d)
        steps(d, 0.0, 3)
        assert d.raw["fmi3Terminate"](d.c) == OK
        assert d.raw["fmi3Reset"](d.c) == OK
        initialize(d)
        steps(d, 0.0, 3)
    errors = [m for st, _, m in d.messages if st >= ERROR and "fails as configured" not in m]
    d.free()
    assert violations(spy_log) == []
    assert errors == []
    log = calls(spy_log)
    for name in "ab":  # every instance is freed
        made = sum(c[:2] == (name, "fmi2Instantiate") for c in log)
        assert sum(c[:2] == (name, "fmi2FreeInstance") for c in log) == made


# --------------------------------------------------- the state machine, under sanitizers

#: (what, the calls before it, the call, what the message must hold); each on a fresh
#: instance: it must return fmi3Error with the message, and the instance is then in error
MISUSE = [
    ("doStep before initialization", [], "step", "fmi3DoStep is not allowed in Instantiated"),
    ("exit before enter", [], "exit", "fmi3ExitInitializationMode is not allowed in "
     "Instantiated"),
    ("get in Instantiated", [], "get", "fmi3GetFloat64 is not allowed in Instantiated"),
    ("terminate in Instantiated", [], "terminate", "fmi3Terminate is not allowed"),
    ("enter twice", ["enter"], "enter", "fmi3EnterInitializationMode is not allowed in "
     "Initialization Mode"),
    ("doStep in initialization", ["enter"], "step", "fmi3DoStep is not allowed in "
     "Initialization Mode"),
    ("terminate in initialization", ["enter"], "terminate", "fmi3Terminate is not allowed in "
     "Initialization Mode"),
    ("enter in Step Mode", ["enter", "exit"], "enter", "not allowed in Step Mode"),
    ("event mode", ["enter", "exit"], "event", "no Event Mode (hasEventMode = false)"),
    ("step mode", ["enter", "exit"], "stepmode", "no Event Mode"),
    ("update discrete states", ["enter", "exit"], "update", "no Event Mode"),
    ("doStep not at the FMU's time", ["enter", "exit"], "step_late", "is not the FMU's time"),
    ("doStep with a NULL output", ["enter", "exit"], "step_null", "an output argument is NULL"),
    ("set after terminate", ["enter", "exit", "terminate"], "set", "not allowed in Terminated"),
    ("doStep after terminate", ["enter", "exit", "terminate"], "step", "not allowed in "
     "Terminated"),
    ("nValues of an array", ["enter", "exit"], "get_n", "nValues = 2, but the 1 variables"),
    ("unknown value reference", ["enter", "exit"], "get_vr", "no variable has valueReference "
     "999"),
    ("Float64 getter of a Boolean", ["enter", "exit"], "get_type", "schedule is a Boolean"),
    ("set an output", ["enter", "exit"], "set_output", "a.clock is an output"),
    ("set the time", [], "set_time", "time is the independent variable"),
    ("a delay off the grid", [], "set_delay", "is not a multiple of the internal step"),
    ("Float32", ["enter", "exit"], "float32", "has no Float32 variables"),
    ("FMU state", ["enter", "exit"], "state", "canGetAndSetFMUState is false"),
    ("configuration mode", [], "config", "no structural parameters"),
    ("directional derivative", ["enter", "exit"], "dirder", "providesDirectionalDerivatives"),
    ("Model Exchange", ["enter", "exit"], "me", "Co-Simulation only"),
    ("clocks", ["enter", "exit"], "interval", "no clocks"),
]  # fmt: skip

#: instantiations refused: (what, the arguments changed, what the message must hold)
BAD_INSTANCES = [
    ("eventModeUsed", {"event_mode_used": True}, "eventModeUsed = true"),
    ("wrong token", {"token": "{00000000-0000-0000-0000-000000000000}"},
     "instantiationToken '{00000000-0000-0000-0000-000000000000}' does not match"),
    ("no resources", {"resource_path": "/nonexistent/"}, "cannot read /nonexistent/system.txt"),
]  # fmt: skip

SCRIPT = r"""
import ctypes, json, sys
sys.path.insert(0, {tests!r})
from fmi_driver import Driver3
fmu, unzip = {fmu!r}, {unzip!r}
misuse, bad = json.loads({misuse!r}), json.loads({bad!r})
problems = []
dbl, u32, b = ctypes.c_double, ctypes.c_uint32, ctypes.c_bool

def call(d, what):
    r, c = d.raw, d.c
    if what == "enter": return d.enter_init()
    if what == "exit": return r["fmi3ExitInitializationMode"](c)
    if what == "terminate": return r["fmi3Terminate"](c)
    if what == "step": return d.step(0.0, 0.001)
    if what == "step_late": return d.step(0.5, 0.001)
    if what == "step_null":
        f = b()
        return r["fmi3DoStep"](c, 0.0, 0.001, True, ctypes.byref(f), None, ctypes.byref(f),
                               None)
    if what == "event": return r["fmi3EnterEventMode"](c)
    if what == "stepmode": return r["fmi3EnterStepMode"](c)
    if what == "update":
        f = [b() for _ in range(5)]
        return r["fmi3UpdateDiscreteStates"](c, *map(ctypes.byref, f), ctypes.byref(dbl()))
    if what in ("get", "get_n", "get_vr", "get_type"):
        vr = {{"get": d.vr["a.clock"], "get_n": d.vr["a.clock"], "get_vr": 999,
              "get_type": d.vr["schedule"]}}[what]
        n = 2 if what == "get_n" else 1
        return r["fmi3GetFloat64"](c, (u32 * 1)(vr), 1, (dbl * 2)(), n)
    if what in ("set", "set_output", "set_time", "set_delay"):
        name = {{"set": "delay[1]", "set_output": "a.clock", "set_time": "time",
                "set_delay": "delay[1]"}}[what]
        x = 0.0015 if what == "set_delay" else 0.002
        return r["fmi3SetFloat64"](c, (u32 * 1)(d.vr[name]), 1, (dbl * 1)(x), 1)
    if what == "float32":
        return r["fmi3GetFloat32"](c, (u32 * 1)(1), 1, (ctypes.c_float * 1)(), 1)
    if what == "state":
        s = ctypes.c_void_p()
        return r["fmi3GetFMUState"](c, ctypes.byref(s))
    if what == "config": return r["fmi3EnterConfigurationMode"](c)
    if what == "dirder":
        return r["fmi3GetDirectionalDerivative"](c, (u32 * 1)(1), 1, (u32 * 1)(1), 1,
                                                 (dbl * 1)(1.0), 1, (dbl * 1)(), 1)
    if what == "me":
        n = ctypes.c_size_t()
        return r["fmi3GetNumberOfContinuousStates"](c, ctypes.byref(n))
    if what == "interval":
        return r["fmi3GetIntervalDecimal"](c, (u32 * 1)(1), 1, (dbl * 1)(), (ctypes.c_int * 1)())
    raise ValueError(what)

for what, before, bad_call, mention in misuse:
    d = Driver3(fmu, unzip=unzip)
    if not d.ok:
        problems.append(f"{{what}}: not instantiated: {{d.messages}}")
        continue
    d.setup(0.0, None)
    for x in before:
        if call(d, x) != 0:
            problems.append(f"{{what}}: {{x}} before it failed: {{d.last_error()}}")
    st = call(d, bad_call)
    if st != 3:
        problems.append(f"{{what}}: status {{st}}, not fmi3Error")
    elif mention not in d.last_error():
        problems.append(f"{{what}}: message {{d.last_error()!r}} does not say {{mention!r}}")
    # in error now: doStep refused, a getter answers, reset and a whole run work again
    if d.step(0.0, 0.001) != 3 or "not allowed in the error state" not in d.last_error():
        problems.append(f"{{what}}: doStep after the error: {{d.last_error()!r}}")
    if call(d, "get") != 0:
        problems.append(f"{{what}}: a getter in the error state: {{d.last_error()!r}}")
    if d.raw["fmi3Reset"](d.c) != 0 or d.enter_init() != 0 or call(d, "exit") != 0 \
            or d.step(0.0, 0.001) != 0 or call(d, "terminate") != 0:
        problems.append(f"{{what}}: reset and run again: {{d.last_error()!r}}")
    d.free()
for what, kw, mention in bad:
    d = Driver3(fmu, unzip=unzip, **kw)
    if d.ok:
        problems.append(f"instantiate with {{what}} returned an instance")
    elif not any(mention in m for _, _, m in d.messages):
        problems.append(f"{{what}}: no message saying {{mention!r}}: {{d.messages}}")
    d.free()
d = Driver3(fmu, unzip=unzip)
from fmpy.fmi3 import fmi3LogMessageCallback
msgs = []
cb = fmi3LogMessageCallback(lambda env, st, cat, msg: msgs.append(msg.decode()))
inst = d.raw["fmi3InstantiateModelExchange"](b"me", d.md.guid.encode(), unzip.encode(), False,
                                             False, None, cb)
if inst or not any("Co-Simulation only" in m for m in msgs):
    problems.append(f"Model Exchange: instance {{inst}}, messages {{msgs}}")
d.free()
print(json.dumps(problems))
assert problems == [], problems
"""


def sanitized_system_fmu(tmp_path: Path, unzip: Path) -> Path:
    """The system FMU's binary rebuilt from the core's sources with ASan + UBSan."""
    ident = next((unzip / "binaries" / PLATFORM3).glob("*.so")).stem
    src = core.sources_dir()
    subprocess.run(
        ["gcc", "-std=c99", "-shared", "-fPIC", "-fvisibility=hidden", *SANITIZE_FLAGS,
         "-Wall", "-Wextra", "-Werror", "-I", str(src),
         *(str(src / f) for f in core.source_files()),
         "-o", str(unzip / "binaries" / PLATFORM3 / f"{ident}.so"), "-ldl"],
        check=True, capture_output=True, text=True,
    )  # fmt: skip
    return unzip


def test_the_state_machine_refuses_calls_out_of_order_under_sanitizers(tmp_path, spy):
    fmu, unzip = system_fmu(tmp_path, spy)
    sanitized_system_fmu(tmp_path, unzip)
    script = SCRIPT.format(
        tests=str(Path(__file__).resolve().parents[1]), fmu=str(fmu), unzip=str(unzip),
        misuse=json.dumps(MISUSE), bad=json.dumps(BAD_INSTANCES),
    )  # fmt: skip
    res = run_sanitized(script, tmp_path, leak_roots=[str(core.sources_dir())])
    print(f"{len(MISUSE)} calls out of order and {len(BAD_INSTANCES) + 1} bad instantiations "
          "refused with fmi3Error and a message, under ASan/UBSan with leak detection")  # fmt: skip
    assert json.loads(res.stdout.strip().splitlines()[-1]) == []


def test_the_sanitizer_check_sees_a_leak(tmp_path, spy):
    """The leak check reaches the core's allocations: a mutant core that forgets to free the
    instance's name leaks in every instance, and the check says so."""
    fmu, unzip = system_fmu(tmp_path, spy)
    src = tmp_path / "src"
    shutil.copytree(core.sources_dir(), src)
    parse = src / "mgcore_parse.c"
    text = parse.read_text()
    assert "    free(s->instance_name);\n" in text
    parse.write_text(text.replace("    free(s->instance_name);\n", ""))
    ident = next((unzip / "binaries" / PLATFORM3).glob("*.so")).stem
    subprocess.run(
        ["gcc", "-std=c99", "-shared", "-fPIC", *SANITIZE_FLAGS, "-I", str(src),
         *(str(src / f) for f in core.source_files()),
         "-o", str(unzip / "binaries" / PLATFORM3 / f"{ident}.so"), "-ldl"],
        check=True, capture_output=True, text=True,
    )  # fmt: skip
    script = (
        f"import sys; sys.path.insert(0, {str(Path(__file__).resolve().parents[1])!r})\n"
        "from fmi_driver import Driver3\n"
        f"d = Driver3({str(fmu)!r}, unzip={str(unzip)!r})\nassert d.ok\nd.free()\n"
    )
    with pytest.raises(AssertionError, match=r"1 leaks of the code under test"):
        run_sanitized(script, tmp_path, leak_roots=[str(src)])
