"""The whole microgrid as one system FMU (FMI 2.0 and 3.0): other importers get ``mgcosim run``.

References: ``mgcosim run`` of the same scenario (the compiled engine; the Python engine
agrees with it to the last bit, tests/cosim/test_engines.py) for the FMU stepped by fmpy's
``simulate_fmu`` and by libcosim; fmpy's ``validate_fmu`` for the model description; the
FMU's own results for the copy ``fmpy compile`` rebuilds; the system description format
(fmus/core/README.md) for the refusals; AddressSanitizer/UBSan (leak detection on) for the
fuzz of the resource file.
"""

from __future__ import annotations

import ctypes
import os
import random
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import need_libcosim
from core_build import run_sanitized, sanitized_driver
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2StepFinishedTYPE,
)
from fmpy.validation import validate_fmu

from orchestrator.analysis import ffc
from orchestrator.cli import main as cli_main
from orchestrator.cosim import core
from orchestrator.cosim.system_fmu import PLATFORM
from orchestrator.microgrid import scenario

ROOT = Path(__file__).resolve().parents[2]
SINGLE_EVENT = ROOT / "scenarios" / "single_event.toml"
H_IMPORTER = 0.01  # the importers' own step: 4 internal steps of 2.5 ms
F0 = 60.0  # sup.f_coi is in pu of f0: differences are compared in Hz


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """The system FMU of single_event case 1 and ``mgcosim run`` of the same, both by CLI."""
    tmp = tmp_path_factory.mktemp("system_fmu")
    fmu = tmp / "single_event_case1.fmu"
    assert cli_main(["fmus", "system", str(SINGLE_EVENT), "--case", "1", str(fmu)]) == 0
    out = tmp / "run"
    assert (
        cli_main(["run", str(SINGLE_EVENT), "--case", "1", "--out", str(out), "--no-progress"]) == 0
    )
    run = pd.read_parquet(out / "results.parquet").set_index("time")
    return fmu, run


def fmu_id(unzip: Path) -> str:
    return read_model_description(str(unzip / "modelDescription.xml")).coSimulation.modelIdentifier


def common_points(t_fmu, f_fmu, run):
    """The FMU's and the run's COI frequency (Hz) at their common time points."""
    ours = {round(t, 9): f for t, f in zip(run.index.to_numpy(), run["sup.f_coi"], strict=True)}
    pairs = [
        (ours[round(t, 9)], f) for t, f in zip(t_fmu, f_fmu, strict=True) if round(t, 9) in ours
    ]
    a, b = np.array(pairs).T
    return F0 * a, F0 * b


def assert_reproduces(label: str, t_fmu, f_fmu, run, points: int = 2501) -> None:
    """The importer's COI frequency equals the run's at every common point (<= 1e-9 Hz)."""
    a, b = common_points(t_fmu, f_fmu, run)
    err = np.max(np.abs(a - b))
    print(f"{label} vs mgcosim run: {len(a)} common points, max |df_coi| = {err:.3g} Hz")
    assert len(a) == points and err <= 1e-9
    assert np.ptp(a) > 0.05  # both operations move the frequency


def fmpy_run(fmu):
    return simulate_fmu(
        str(fmu), step_size=H_IMPORTER, output_interval=H_IMPORTER, stop_time=25.0,
        output=["sup.f_coi"],
    )  # fmt: skip


def test_fmpy_reproduces_mgcosim_run(built):
    fmu, run = built
    r = fmpy_run(fmu)
    assert_reproduces("fmpy (10 ms)", r["time"], r["sup.f_coi"], run)


def libcosim_run(fmu: Path, stop: float, step: float, variable: str = "sup.f_coi"):
    need_libcosim()
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_step_size(step_size=round(step * 1e9))
    idx = ex.add_local_slave(CosimLocalSlave(fmu_path=str(fmu), instance_name="mg"))
    assert idx >= 0
    ref = next(v.reference for v in ex.slave_variables(idx) if v.name.decode() == variable)
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    times, values = [], []
    for k in range(1, round(stop / step) + 1):
        assert ex.step(1), f"libcosim failed at step {k}"
        times.append(k * step)
        values.append(obs.last_real_values(idx, [ref])[0])
    return np.array(times), np.array(values)


def test_libcosim_reproduces_mgcosim_run(built):
    fmu, run = built
    t, f = libcosim_run(fmu, 25.0, H_IMPORTER)
    assert_reproduces("libcosim (10 ms)", t, f, run, points=2500)  # its samples from t = h


def test_validate_fmu_finds_no_problem(built):
    fmu, _ = built
    assert validate_fmu(str(fmu)) == []
    md = read_model_description(str(fmu))
    names = {v.name: v for v in md.modelVariables}
    for name in ("sup.f_coi", "sg1.P_m", "sg4.P_e", "ig2.P_IG", "net.Vmag[35]"):
        assert names[name].causality == "output"
    assert names["net.sw[11]"].causality == "input" and names["net.sw[11]"].type == "Boolean"
    assert names["sup.nr[1]"].causality == "input"
    assert names["link_delay"].variability == "tunable"
    assert names["delay[1]"].variability == "tunable"
    assert names["schedule"].type == "Boolean" and names["schedule"].start in (True, "true")
    assert names["sup.op_id[1]"].causality == "parameter"
    assert md.coSimulation.canHandleVariableCommunicationStepSize
    with zipfile.ZipFile(fmu) as zf:
        files = set(zf.namelist())
    assert {"resources/system.txt", "sources/mgcore.c", "sources/mgcore_fmi2.c"} <= files
    for kind in ("SynchronousGenerator", "InverterGenerator", "Network", "Supervisor"):
        assert f"resources/units/{kind}/modelDescription.xml" in files


@pytest.fixture(scope="module")
def built3(built, tmp_path_factory):
    """The FMI 3.0 system FMU of single_event case 1 (``--fmi 3``), beside ``built``'s run."""
    fmu = tmp_path_factory.mktemp("system_fmu3") / "single_event_case1_fmi3.fmu"
    assert (
        cli_main(["fmus", "system", str(SINGLE_EVENT), "--case", "1", "--fmi", "3", str(fmu)]) == 0
    )
    return fmu, built[1]


def test_the_fmi3_system_fmu_is_valid_and_fmpy_reproduces_mgcosim_run(built3):
    fmu, run = built3
    assert validate_fmu(str(fmu)) == []
    md = read_model_description(str(fmu))
    assert md.fmiVersion == "3.0" and md.coSimulation is not None
    names = {v.name: v for v in md.modelVariables}
    assert names["net.sw[11]"].type == "Boolean" and names["sup.f_coi"].type == "Float64"
    r = fmpy_run(fmu)
    assert_reproduces("fmpy (FMI 3.0, 10 ms)", r["time"], r["sup.f_coi"], run)


def test_ecos_loads_the_fmi3_system_fmu_and_reproduces_mgcosim_run(built3):
    """Ecos (ecospy) steps the FMI 3.0 system FMU alone at 10 ms; its clock is t += h, so its
    k-th sample sits at a time within rounding of k h: compared at k h."""
    from orchestrator.cosim.interop import _ecospy

    ecospy = _ecospy()
    ecospy.EcosLib.set_log_level("err")
    fmu, run = built3
    structure = ecospy.EcosSimulationStructure()
    structure.add_model("mg", str(fmu))
    sim = ecospy.EcosSimulation(structure=structure, step_size=H_IMPORTER)
    try:
        assert sim.init()
        n = round(25.0 / H_IMPORTER)
        f = [sim.get_real("mg::sup.f_coi")]
        for _ in range(n):
            sim.step(1)
            f.append(sim.get_real("mg::sup.f_coi"))
    finally:
        sim.terminate()
        sim.free()
    assert_reproduces("Ecos (FMI 3.0, 10 ms)", np.arange(n + 1) * H_IMPORTER, np.array(f), run)


def test_fmpy_compile_rebuilds_the_binary(built, tmp_path):
    from fmpy.build import build_platform_binary

    fmu, _ = built
    unzip = tmp_path / "src"
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(unzip)
    shutil.rmtree(unzip / "binaries")  # the system FMU's own; the units keep theirs
    (tmp_path / "build").mkdir()
    build_platform_binary(unzip, build_dir=tmp_path / "build")
    assert (unzip / "binaries" / "linux64" / f"{fmu_id(unzip)}.so").is_file()
    rebuilt = tmp_path / "rebuilt.fmu"
    with zipfile.ZipFile(rebuilt, "w", zipfile.ZIP_DEFLATED) as zf:
        for p in sorted(unzip.rglob("*")):
            if p.is_file():
                zf.write(p, p.relative_to(unzip).as_posix())
    kw = dict(
        step_size=H_IMPORTER,
        output_interval=H_IMPORTER,
        stop_time=8.0,
        output=["sup.f_coi", "sg1.P_m"],
    )
    a = simulate_fmu(str(fmu), **kw)
    b = simulate_fmu(str(rebuilt), **kw)
    np.testing.assert_array_equal(a["time"], b["time"])
    np.testing.assert_array_equal(a["sup.f_coi"], b["sup.f_coi"])
    np.testing.assert_array_equal(a["sg1.P_m"], b["sg1.P_m"])


def test_the_ffc_delay_is_a_tunable_parameter(built):
    """dT_d = 0.2 s set by the importer: the FMU runs what mgcosim run --delay 0.2 runs."""
    fmu, _ = built
    base = scenario.load(SINGLE_EVENT)
    scn = base.with_changes(
        case=1, communication__delay=0.2, stop_time=8.0, operations=base.operations[:1]
    )
    run = ffc.run_with_ffcs(scn)
    assert run.ok, run.error
    r = simulate_fmu(
        str(fmu), step_size=H_IMPORTER, output_interval=H_IMPORTER, stop_time=8.0,
        output=["sup.f_coi"], start_values={"link_delay": 0.2},
    )  # fmt: skip
    a, b = common_points(r["time"], r["sup.f_coi"], run.data)
    print(f"dT_d = 0.2 s through link_delay: max |df_coi| = {np.max(np.abs(a - b)):.3g} Hz")
    assert len(a) == 801 and np.max(np.abs(a - b)) <= 1e-9
    r0 = simulate_fmu(
        str(fmu),
        step_size=H_IMPORTER,
        output_interval=H_IMPORTER,
        stop_time=8.0,
        output=["sup.f_coi"],
    )
    assert F0 * np.max(np.abs(r0["sup.f_coi"] - r["sup.f_coi"])) > 1e-3  # and it matters


class Logged:
    """An fmpy FMU2Slave of an unpacked FMU whose log messages are kept."""

    def __init__(self, unzip: Path):
        self.md = read_model_description(str(unzip / "modelDescription.xml"))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.messages: list[tuple[int, str]] = []
        self.fmu = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=str(unzip),
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName="mg",
        )

        def logger(env, name, status, category, message):
            self.messages.append((status, message.decode().replace("%%", "%")))

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(lambda n, s: 0)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(lambda p: None)
        cb.stepFinished = fmi2StepFinishedTYPE()
        cb.componentEnvironment = None
        self.cb = cb

    def instantiate(self) -> bool:
        try:
            self.fmu.instantiate(callbacks=self.cb)
        except Exception:
            return False
        return True


@pytest.fixture
def unzipped(built, tmp_path):
    fmu, _ = built
    unzip = tmp_path / "fmu"
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(unzip)
    return unzip


def edit(unzip: Path, change) -> None:
    p = unzip / "resources" / "system.txt"
    p.write_text(change(p.read_text()))


def first(text: str, prefix: str) -> str:
    return next(line for line in text.splitlines() if line.startswith(prefix))


def replace_line(prefix: str, new: str):
    """A change of the description: its first line starting with ``prefix`` becomes ``new``."""
    return lambda t: t.replace(first(t, prefix), new)


#: the internal step these cases' messages name (the description's step, given explicitly)
STEP_05 = replace_line("step ", "step 0.0005")


def both(*changes):
    """Several changes of the description, in order."""

    def change(t: str) -> str:
        for c in changes:
            t = c(t)
        return t

    return change


def drop_unit(name: str):
    return lambda t: "\n".join(x for x in t.splitlines() if not x.startswith(f"unit {name} "))


OMEGA = "connect sg1 omega sup"
I_RE = "connect sg1 I_re net"
BAD = {
    "missing unit": (lambda t: t, "unit net: cannot load"),
    "unknown unit": (drop_unit("ig3"), "unknown component 'ig3'"),
    "unknown variable": (
        replace_line(I_RE, "connect sg1 I_rx net I_re[1] 0.0 0.0"),
        "component sg1 has no variable 'I_rx'",
    ),
    "negative delay": (
        replace_line(OMEGA, "connect sg1 omega sup omega[1] -0.1 0.0"),
        "delay = -0.1 must be >= 0",
    ),
    "delay not a multiple of h": (
        both(STEP_05, replace_line(OMEGA, "connect sg1 omega sup omega[1] 0.0007 0.0")),
        "delay = 0.00069999999999999999 is not a multiple of step = 0.00050000000000000001",
    ),
    "Real wired to Boolean": (
        replace_line(I_RE, "connect sg1 I_re net sw[1] 0.0 0.0"),
        "net.sw[1] is not a Real (it is a Boolean)",
    ),
    "algebraic loop": (
        # the Network's load feeds its own load scale: every Network output waits for itself
        lambda t: t + "connect net P_load net load_scale 0.0 0.0\n",
        "algebraic loop of zero-delay direct feedthrough through ig1.P_IG, ig1.Q_IG",
    ),
}


@pytest.mark.parametrize("what", list(BAD))
def test_a_bad_system_description_fails_instantiation_naming_the_field(unzipped, what):
    change, message = BAD[what]
    edit(unzipped, change)
    if what == "missing unit":
        shutil.rmtree(unzipped / "resources" / "units" / "Network")
    fmu = Logged(unzipped)
    assert not fmu.instantiate()
    errors = [m for st, m in fmu.messages if st == 3]  # fmi2Error
    print(f"{what}: {errors}")
    assert errors and message in errors[-1]
    assert errors[-1].startswith("fmi2Instantiate: ")


def unit_line(text: str, name: str) -> list[str]:
    return first(text, f"unit {name} ").split(" ")


# a unit's library from outside resources/: an absolute folder, one that leaves resources/,
# and a model identifier with a path in it (each names the Network's own, loadable library)
OUTSIDE = {
    "absolute folder": (lambda u, tok: [*tok[:2], str(u / "resources" / tok[2]), *tok[3:]],
                        "folder = '{}' must be a path inside resources/"),
    "folder leaving resources": (lambda u, tok: [*tok[:2], f"../resources/{tok[2]}", *tok[3:]],
                                 "folder = '{}' must be a path inside resources/"),
    "model identifier with a path": (
        lambda u, tok: [*tok[:3], f"../../../{tok[2].split('/')[-1]}/binaries/{PLATFORM}/"
                        f"{tok[3]}", tok[4]],
        "modelIdentifier = '{}' must not hold '/'"),
}  # fmt: skip


@pytest.mark.parametrize("how", list(OUTSIDE))
def test_a_unit_library_outside_resources_is_refused(unzipped, how):
    change, message = OUTSIDE[how]
    text = (unzipped / "resources" / "system.txt").read_text()
    old = unit_line(text, "net")
    new = change(unzipped, old)
    edit(unzipped, lambda t: t.replace(" ".join(old), " ".join(new)))
    fmu = Logged(unzipped)
    assert not fmu.instantiate()
    errors = [m for st, m in fmu.messages if st == 3]
    print(f"{how}: {errors}")
    field = new[2] if "folder" in how else new[3]
    assert errors and message.format(field) in errors[-1]
    assert errors[-1].startswith("fmi2Instantiate: resources/system.txt: line ")


def test_a_reset_before_initialization_calls_no_unit_out_of_order(unzipped):
    """fmi2Reset of an instance never initialized: its units are reset, not terminated (the
    units log a call out of order as an fmi2Error)."""
    fmu = Logged(unzipped)
    assert fmu.instantiate()
    f = fmu.fmu
    f.reset()
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    f.exitInitializationMode()
    f.doStep(0.0, H_IMPORTER)
    f.terminate()
    f.reset()
    f.freeInstance()
    errors = [m for st, m in fmu.messages if st >= 3]
    print(errors[:3])
    assert errors == []


def test_a_step_that_is_not_a_multiple_of_h_is_refused(unzipped):
    edit(unzipped, STEP_05)  # the internal step h = 0.5 ms
    fmu = Logged(unzipped)
    assert fmu.instantiate()
    f = fmu.fmu
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    f.exitInitializationMode()
    f.doStep(0.0, 0.01)  # 20 h
    f.doStep(0.01, 0.0005)  # 1 h: a varying H is fine
    with pytest.raises(Exception, match="status 3"):
        f.doStep(0.0105, 0.0007)
    assert "communicationStepSize = 0.00069999999999999999 is not a multiple of the internal " \
        "step h = 0.00050000000000000001" in fmu.messages[-1][1]  # fmt: skip
    with pytest.raises(Exception, match="status 3"):
        f.doStep(0.02, 0.01)  # not the FMU's time
    assert "is not the FMU's time" in fmu.messages[-1][1]
    f.terminate()
    f.freeInstance()


def test_without_the_schedule_the_importer_drives_the_switches(built, tmp_path):
    """schedule = false: the importer closes TSW4 (net.sw[11]) at 5 s itself; the FFC slot
    inputs and coefficient parameters are its to set too (here: case 1's first delivery)."""
    fmu, run = built
    unzip = tmp_path / "u"
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(unzip)
    text = (unzip / "resources" / "system.txt").read_text()
    delivery = text.split("\ndelivery ", 1)[1].splitlines()
    items = [x.split() for x in delivery[1:5]]  # coefficients, op_id, nr = 0, nr = 1
    f = Logged(unzip)
    assert f.instantiate()
    x = f.fmu
    x.setBoolean([f.vr["schedule"]], [False])
    x.setupExperiment(startTime=0.0)
    x.enterInitializationMode()
    x.exitInitializationMode()
    out, t = [], 0.0
    for k in range(800):
        if abs(t - 5.0) < 1e-9:
            x.setBoolean([f.vr["net.sw[11]"]], [True])
            for it in items:
                names, values = it[4::2], it[5::2]
                if it[2] == "Real":
                    x.setReal([f.vr[f"sup.{n}"] for n in names], [float(v) for v in values])
                else:
                    x.setInteger([f.vr[f"sup.{n}"] for n in names], [int(v) for v in values])
        x.doStep(t, H_IMPORTER)
        t = (k + 1) * H_IMPORTER
        out.append((t, x.getReal([f.vr["sup.f_coi"]])[0]))
    x.terminate()
    x.freeInstance()
    a, b = common_points(*np.array(out).T, run)
    err = np.max(np.abs(a - b))
    print(f"importer-driven switch and FFC at 5 s vs mgcosim run: max |df_coi| = {err:.3g} Hz")
    # the values arrive as the scheduled ones do, at the same communication point, but
    # through a second evaluation of it (the Network's warm start differs): not bit-exact
    assert err <= 1e-9
    assert np.ptp(a) > 0.05


# ----------------------------------------------------------- fuzz, under sanitizers

TOKENS = ["", "nan", "inf", "-inf", "-1", "0", "1e308", "-1e-308", "99999999999999999999",
          "abc", "#", '"', "sw[1]", "Boolean", "Real", "Integer", "output", "input", "-2",
          "1.5", "x" * 5000, "units/Network", "net", "sup", "/nonexistent"]  # fmt: skip


def mutate(text: str, rng: random.Random) -> bytes:
    lines = text.splitlines()
    values = [k for k, x in enumerate(lines) if x.split(" ")[0] in ("start", "event", "devent")]
    for _ in range(rng.randint(1, 3)):
        op = rng.randrange(9)
        k = rng.randrange(len(lines))
        if op >= 7:  # a start or event value: the description stays valid, the run may not
            k = rng.choice(values)
            toks = lines[k].split(" ")
            i = rng.randrange(3, len(toks))
            toks[i] = rng.choice(["-1", "0", "1", "1e6", "-1e-9", "nan", "2.5", "true", "7"])
            lines[k] = " ".join(toks)
        elif op == 0:
            del lines[k]
        elif op == 1:
            lines.insert(k, lines[rng.randrange(len(lines))])
        elif op == 2:
            j = rng.randrange(len(lines))
            lines[k], lines[j] = lines[j], lines[k]
        elif op in (3, 4):
            toks = lines[k].split(" ")
            i = rng.randrange(len(toks))
            toks[i] = rng.choice(TOKENS) if op == 3 else rng.choice(text.split())
            lines[k] = " ".join(toks)
        elif op == 5:
            toks = lines[k].split(" ")
            lines[k] = " ".join(toks[: rng.randrange(len(toks) + 1)])
        else:
            lines[k] = lines[k] + " " + rng.choice(TOKENS)
    data = ("\n".join(lines) + "\n").encode()
    r = rng.random()
    if r < 0.05:
        data = data[: rng.randrange(len(data))]
    elif r < 0.1:
        i = rng.randrange(len(data))
        data = data[:i] + bytes(rng.randrange(256) for _ in range(rng.randint(1, 8))) + data[i:]
    return data


def test_fuzzed_system_descriptions_never_crash_under_sanitizers(unzipped, tmp_path):
    exe = sanitized_driver(tmp_path)
    # the internal step the driver's 0.5 ms importer step is a multiple of
    good = STEP_05((unzipped / "resources" / "system.txt").read_text())
    guid = read_model_description(str(unzipped / "modelDescription.xml")).guid
    rng = random.Random(20261215)
    cases = []
    for k in range(520):
        p = tmp_path / f"case{k:03d}.txt"
        p.write_bytes(mutate(good, rng))
        cases.append(str(p))
    res = run_sanitized(
        [str(exe), "fmu", str(unzipped / "resources"), guid, "2", "0.0005", *cases], cwd=tmp_path
    )
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    summary = res.stdout.strip().splitlines()[-1]
    print(summary)
    n, ok, refused, failed = (int(x) for x in summary.split()[1::2])
    assert n == 520 and ok + refused + failed == n
    assert refused >= 100 and ok >= 50  # the fuzz reaches both the checks and the runs
    # every refusal said why, naming a line or a unit
    for line in res.stdout.splitlines():
        if " refused: " in line:
            assert "fmi2Instantiate: " in line, line


def test_one_library_is_engine_and_fmu_binary_and_needs_no_libm():
    """The source-code FMU is rebuilt without -lm (fmpy compile links nothing): the core
    calls no libm function."""
    lib = ctypes.CDLL(str(core.library_path()))
    assert lib.fmi2GetVersion is not None and lib.mgc_create is not None
    assert os.path.isfile(core.sources_dir() / "mgcore.c")
    undefined = subprocess.run(
        ["nm", "-D", "--undefined-only", str(core.library_path())], capture_output=True, text=True
    ).stdout.split()
    libm = {"floor", "ceil", "round", "nearbyint", "rint", "fabs", "pow", "sqrt", "fmod", "lround"}
    assert not libm & {s.split("@")[0] for s in undefined}
