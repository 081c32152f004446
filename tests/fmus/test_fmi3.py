"""The FMI 3.0 builds of the four kinds against their FMI 2.0 twins, and the FMI 3.0 own parts.

References: the FMI 2.0 build of the same kind, driven with the same inputs through fmpy's
FMI 2 classes (its own tests check it against closed forms, pandapower and python-control);
the FMI 3.0 standard for the state machine and the intermediate update; fmpy's validation
for the model descriptions.  The FMI 3.0 build is driven through fmpy's FMI 3 classes.
"""

from __future__ import annotations

import ctypes
import json
import shutil
import zipfile
from pathlib import Path

import control
import numpy as np
import pytest
from conftest import built_kinds
from fmi_abuse import abuse3
from fmi_driver import ERROR, OK, Driver, Driver3, driver
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi2 import fmi2EventInfo
from fmpy.validation import validate_fmu
from sanitize import assert_abuse_clean, run_sanitized, sanitized_fmu

from orchestrator.cli import main as cli_main
from orchestrator.cosim import fmus
from orchestrator.microgrid import checks
from orchestrator.microgrid import supervisor as sup

KINDS = built_kinds()
DGS = ["SynchronousGenerator", "InverterGenerator"]
REL = 1e-12
H = 1e-3  # the default step of every kind


def _rel_diff(a: np.ndarray, b: np.ndarray) -> float:
    """Largest |a - b| relative to the larger of |a| and 1 (per column)."""
    scale = np.maximum(np.max(np.abs(a), axis=0), 1.0)
    return float(np.max(np.abs(a - b) / scale)) if a.size else 0.0


def _outputs(d) -> list[str]:
    """Every output by element name (the same list for both versions)."""
    return [
        n for v in d.md.modelVariables if v.causality == "output" for n in fmus.element_names(v)
    ]


def _read(d, names) -> list[float]:
    return [float(d.get(n)) for n in names]


# ------------------------------------------------------------------ model descriptions


@pytest.mark.parametrize("kind", KINDS)
def test_model_descriptions_are_valid(kind):
    """fmpy's validation (XSD, names, ModelStructure; buildDescription.xml read) of the FMI
    3.0 build, and of the FMI 2.0 one still."""
    assert validate_fmu(str(fmus.fmu_path(kind, 3))) == []
    assert validate_fmu(str(fmus.fmu_path(kind))) == []
    md = read_model_description(str(fmus.fmu_path(kind, 3)), validate=True)
    assert md.fmiVersion == "3.0" and md.coSimulation and md.modelExchange
    src = md.buildConfigurations[0].sourceFileSets[0].sourceFiles
    assert {"runtime.c", "fmi3Functions.c", "model.c"} <= set(src)
    with zipfile.ZipFile(fmus.fmu_path(kind, 3)) as zf:
        names = set(zf.namelist())
    assert {f"sources/{f}" for f in src} <= names
    assert any(n.startswith("binaries/x86_64-linux/") or n.startswith("binaries/aarch64")
               for n in names)  # fmt: skip


@pytest.mark.parametrize("kind", KINDS)
def test_array_elements_have_the_fmi2_names_and_value_references(kind):
    """The contract the engines rely on: element name[k] (row-major, 1-based) of an FMI 3.0
    array is the FMI 2.0 scalar of that name, and its FMI 2.0 value reference is the array's
    plus k - 1; a scalar has the same value reference in both; same start values."""
    md2 = read_model_description(str(fmus.fmu_path(kind)))
    md3 = read_model_description(str(fmus.fmu_path(kind, 3)))
    vr2 = {v.name: v.valueReference for v in md2.modelVariables}
    seen = []
    for v in md3.modelVariables:
        if v.causality == "independent":
            continue
        for k, name in enumerate(fmus.element_names(v)):
            assert vr2[name] == v.valueReference + k, (name, vr2[name], v.valueReference, k)
            seen.append(name)
    assert sorted(seen) == sorted(vr2)
    assert fmus.start_values(kind, fmi_version=3) == fmus.start_values(kind)
    arrays = [v for v in md3.modelVariables if v.shape]
    assert bool(arrays) == (kind in ("Network", "Supervisor"))


# ------------------------------------------------------------------ twins in Co-Simulation


def _supervisor_filters():
    sg = [control.tf([0.02 * (g + 1), 0.1], [1.0, 2.0 + g]) for g in range(4)]
    ig = [control.tf([0.01 * (i + 1)], [0.2, 1.0]) for i in range(4)]
    return sg, ig


def _script(kind):
    """(start values, steps, {step index: [values to set, in order]}): the unit tests'
    disturbances of each kind (step responses, large steps into the limits, switch closing,
    coefficient delivery), all at communication points."""
    if kind in DGS:
        start = checks.dg_operating_point(kind)
        k = start["P0"] / 0.6  # S_rated / S_base
        v = 1.02 * np.exp(0.05j)
        return (
            start,
            600,
            {
                50: [{"dFR": 0.01}],  # small-signal step response (flat before it)
                150: [{"V_re": v.real, "V_im": v.imag}],  # voltage step
                300: [{"dFR": 0.45 * k}],  # large step: ramp / current limit
            },
        )
    if kind == "Network":
        return (
            {},
            40,
            {
                5: [{"sw[2]": True}],  # a switch closes (picks up a section)
                10: [{"load_scale": 1.2}],
                15: [{"I_re[1]": 0.40, "I_im[3]": -1.0}],
                20: [{"P_pv[1]": 0.01}],
                25: [{"sw[2]": False, "sw[5]": True}],
            },
        )
    start, _ = checks.supervisor_flat_case()
    sg, ig = _supervisor_filters()
    delivery = [values for _, values in sup.delivery_steps(2, 1, sg, ig)]
    return (
        start,
        1300,
        {
            100: [{"omega[1]": start["omega[1]"] + 2e-3}],  # speed step: COI, SFC at samples
            200: [{"nr[1]": 0.0}],
            700: delivery,  # a new FFC set delivered to slot 2 (event)
            800: [{"nr[2]": 1.0}],
        },
    )


def _set(d, values: dict) -> int:
    return d.set_many(values) if isinstance(d, Driver3) else _set2(d, values)


def _set2(d: Driver, values: dict) -> int:
    for name, value in values.items():
        st = d.set(name, value)
        if st:
            return st
    return OK


def _run_cs(version, kind, start, n, actions, **kw):
    d = driver(version, kind, **kw)
    assert d.init(start) == OK, d.last_error()
    names = _outputs(d)
    rows = [_read(d, names)]
    for k in range(n):
        for values in actions.get(k, []):
            assert _set(d, values) == OK, d.last_error()
        assert d.step(k * H, H) == OK, d.last_error()
        rows.append(_read(d, names))
    d.free()
    return names, np.array(rows)


@pytest.mark.parametrize("kind", KINDS)
def test_cs_twin_gives_the_fmi2_outputs(kind):
    """Co-Simulation at the default step: every output of the FMI 3.0 build equals the FMI
    2.0 build's to 1e-12 relative at every communication point, through the unit tests'
    disturbances (and the disturbances do move the outputs)."""
    start, n, actions = _script(kind)
    names2, y2 = _run_cs(2, kind, start, n, actions)
    names3, y3 = _run_cs(3, kind, start, n, actions)
    assert names2 == names3
    err = _rel_diff(y2, y3)
    print(f"{kind}: {len(names2)} outputs x {n + 1} points, largest relative difference {err:.2e}")
    assert err <= REL
    assert np.max(np.ptp(y2, axis=0)) > 1e-3  # the run is not flat


# ------------------------------------------------------------------ twins in Model Exchange


class _ME:
    """The Model Exchange calls of either version on a driver."""

    def __init__(self, d, version):
        self.d, self.v = d, version
        self.n = d.md.numberOfContinuousStates

    def _call(self, fn2, fn3, *args):
        return self.d.raw[fn2 if self.v == 2 else fn3](self.d.c, *args)

    def enter_ct(self):
        return self._call("fmi2EnterContinuousTimeMode", "fmi3EnterContinuousTimeMode")

    def enter_event(self):
        return self._call("fmi2EnterEventMode", "fmi3EnterEventMode")

    def update(self):
        """One event iteration; returns the next time event (inf if none)."""
        if self.v == 2:
            info = fmi2EventInfo()
            assert self._call("fmi2NewDiscreteStates", None, ctypes.byref(info)) == OK
            return info.nextEventTime if info.nextEventTimeDefined else np.inf
        b = [ctypes.c_bool() for _ in range(5)]
        t = ctypes.c_double()
        st = self._call(None, "fmi3UpdateDiscreteStates", *map(ctypes.byref, b), ctypes.byref(t))
        assert st == OK
        return t.value if b[4].value else np.inf

    def set_time(self, t):
        return self._call("fmi2SetTime", "fmi3SetTime", t)

    def states(self):
        x = (ctypes.c_double * max(self.n, 1))()
        assert self._call("fmi2GetContinuousStates", "fmi3GetContinuousStates", x, self.n) == OK
        return np.array(x[: self.n])

    def set_states(self, x):
        arr = (ctypes.c_double * max(self.n, 1))(*x)
        return self._call("fmi2SetContinuousStates", "fmi3SetContinuousStates", arr, self.n)

    def derivatives(self):
        dx = (ctypes.c_double * max(self.n, 1))()
        st = self._call("fmi2GetDerivatives", "fmi3GetContinuousStateDerivatives", dx, self.n)
        assert st == OK, self.d.last_error()
        return np.array(dx[: self.n])


def _run_me(version, kind, start, n, actions, h):
    """Forward Euler through the ME interface, with the discrete inputs set in Event Mode and
    the time events handled; the rows are the derivatives and every output."""
    d = driver(version, kind, "ME")
    assert d.init(start) == OK, d.last_error()
    me = _ME(d, version)
    t_event = me.update()
    assert me.enter_ct() == OK
    names = _outputs(d)
    rows = []
    x = me.states()
    for k in range(n + 1):
        t = k * h
        assert me.set_time(t) == OK
        assert me.set_states(x) == OK
        if k in actions or t >= t_event - 1e-12:
            assert me.enter_event() == OK
            for values in actions.get(k, []):
                assert _set(d, values) == OK, d.last_error()
            t_event = me.update()
            assert me.enter_ct() == OK
            x = me.states()
        dx = me.derivatives()
        rows.append([*dx, *_read(d, names)])
        x = x + h * dx
    d.free()
    return np.array(rows)


@pytest.mark.parametrize("kind", KINDS)
def test_me_twin_gives_the_fmi2_derivatives(kind):
    """Model Exchange: the same Euler trajectory through both builds gives the same state
    derivatives and outputs to 1e-12 relative (time events and Event Mode sets included)."""
    start, n, actions = _script(kind)
    h = 1e-3 if kind != "SynchronousGenerator" else 2e-4  # explicit Euler stays stable
    y2 = _run_me(2, kind, start, n, actions, h)
    y3 = _run_me(3, kind, start, n, actions, h)
    err = _rel_diff(y2, y3)
    print(f"{kind} ME: {y2.shape[1]} columns x {len(y2)} points, largest difference {err:.2e}")
    assert err <= REL
    assert np.max(np.ptp(y2, axis=0)) > 1e-6


# --------------------------------------------------------------------- intermediate update


def _rotating(kind, w=2 * np.pi * 0.05):
    """Start values and the terminal voltage V(t) = V0 e^{j(theta0 + w t)} (a frequency
    offset of w / 2 pi against the rotating frame) with its time derivative."""
    start = checks.dg_operating_point(kind, 0.6, 0.2, 1.0, 0.1)
    v0 = complex(start["V_re"], start["V_im"])

    def v(t):
        return v0 * np.exp(1j * w * t), 1j * w * v0 * np.exp(1j * w * t)

    return start, v


def _run_rotating(kind, mode, n=800):
    """The DG against the rotating voltage, stepped at the default step: ``fmi2-derivatives``
    (fmi2SetRealInputDerivatives at each communication point), ``fmi3-callback`` (the
    intermediate-update callback sets u_set + du (t - t_set) at each stage), ``fmi2-held`` /
    ``fmi3-held`` (inputs held over the step; FMI 3.0 without a callback)."""
    start, v = _rotating(kind)
    version = 2 if mode.startswith("fmi2") else 3
    held = {}

    def stage(d, t):  # the master's extrapolation, exactly as the FMI 2.0 unit computes it
        u, du, t_set = held["u"], held["du"], held["t"]
        assert d.set_reals({"V_re": (u + du * (t - t_set)).real,
                            "V_im": (u + du * (t - t_set)).imag}) == OK  # fmt: skip

    kw = {"intermediate_update": stage} if mode == "fmi3-callback" else {}
    d = driver(version, kind, **kw)
    assert d.init({**start, "dFR": 0.0}) == OK, d.last_error()
    names = _outputs(d)
    rows = [_read(d, names)]
    refs = (ctypes.c_uint * 2)(d.vr["V_re"], d.vr["V_im"])
    for k in range(n):
        t = k * H
        u, du = v(t)
        held.update(u=u, du=du, t=t)
        assert d.set_reals({"V_re": u.real, "V_im": u.imag}) == OK
        if k == 100:
            assert d.set("dFR", 0.005) == OK
        if mode == "fmi2-derivatives":
            order = (ctypes.c_int * 2)(1, 1)
            ders = (ctypes.c_double * 2)(du.real, du.imag)
            assert d.raw["fmi2SetRealInputDerivatives"](d.c, refs, 2, order, ders) == OK
        assert d.step(t, H) == OK, d.last_error()
        rows.append(_read(d, names))
    stages = list(getattr(d, "stage_times", []))
    d.free()
    return np.array(rows), stages


@pytest.mark.parametrize("kind", DGS)
def test_intermediate_update_gives_the_input_derivative_run(kind):
    """A DG whose importer answers every intermediate update with the extrapolated voltage
    u_set + du (t - t_set) gives the FMI 2.0 run with fmi2SetRealInputDerivatives to 1e-12;
    without the callback it gives the FMI 2.0 run with inputs held, which differs: the
    extrapolation is exercised."""
    ext2, _ = _run_rotating(kind, "fmi2-derivatives")
    ext3, stages = _run_rotating(kind, "fmi3-callback")
    held2, _ = _run_rotating(kind, "fmi2-held")
    held3, none = _run_rotating(kind, "fmi3-held")
    err = _rel_diff(ext2, ext3)
    gap = _rel_diff(ext2, held2)
    print(f"{kind}: callback vs input derivatives {err:.2e}; held vs extrapolated {gap:.2e}")
    assert err <= REL
    assert _rel_diff(held2, held3) <= REL
    assert gap > 1e-9
    assert stages and none == []


@pytest.mark.parametrize("kind", DGS)
def test_intermediate_update_points_are_the_rk4_stages(kind):
    """The callback comes at t0, t0 + h/2 and t0 + h of every RK4 sub-step (h = h_int) and at
    the step's end: the contract an importer implements."""
    d = Driver3(fmus.fmu_path(kind, 3), intermediate_update=lambda d, t: None)
    assert d.init(checks.dg_operating_point(kind)) == OK
    h_int = d.get("h_int")
    assert d.step(0.0, H) == OK
    n = round(H / h_int)
    expect = [t for j in range(n) for t in (j * h_int, (j + 0.5) * h_int, (j + 1) * h_int)]
    np.testing.assert_allclose(d.stage_times, [*expect, H], rtol=0, atol=1e-15)
    d.free()


#: the inputs the master's coupling extrapolates within a step (docs/convergence.md): the DGs'
#: terminal voltage and reference, the Supervisor's SG speeds; the Network has none
EXTRAPOLATED = {
    "SynchronousGenerator": ("V_re", "V_im", "dFR"),
    "InverterGenerator": ("V_re", "V_im", "dFR"),
    "Network": (),
    "Supervisor": ("omega",),
}


def test_only_the_extrapolated_inputs_ask_for_intermediate_updates():
    for kind in KINDS:
        md = read_model_description(str(fmus.fmu_path(kind, 3)))
        iu = fmus.intermediate_update_inputs(kind)
        assert iu == EXTRAPOLATED[kind], (kind, iu)
        assert md.coSimulation.providesIntermediateUpdate == bool(EXTRAPOLATED[kind])


# ------------------------------------------------------------------ state machine, states


@pytest.mark.parametrize("kind", KINDS)
def test_calls_out_of_order_are_refused(kind):
    assert abuse3(kind) == []


@pytest.mark.parametrize("kind", KINDS)
def test_calls_out_of_order_are_sanitizer_clean(kind, tmp_path):
    """The same under ASan/UBSan with leak checking (a leak of the FMU's code fails)."""
    assert_abuse_clean(kind, tmp_path, fmi_version=3)


@pytest.mark.parametrize("kind", KINDS)
def test_mutated_states_are_sanitizer_clean(kind, tmp_path):
    """More than 1000 corrupted and crafted FMU-state blobs, under ASan/UBSan: refused with
    fmi3Error and a message, or accepted, set and stepped without an invalid memory access."""
    fmu_dir = sanitized_fmu(kind, tmp_path, 3)
    here = str(Path(__file__).parents[1])
    script = (
        f"import sys; sys.path.insert(0, {here!r})\n"
        "from fmi_abuse import fuzz_states\n"
        f"problems, counts = fuzz_states({kind!r}, n_random=400, fmi_version=3)\n"
        "import json; print('fuzz', json.dumps(counts))\n"
        "assert problems == [], problems[:20]\n"
    )
    res = run_sanitized(script, fmu_dir, timeout=900)
    counts = json.loads([x for x in res.stdout.splitlines() if x.startswith("fuzz")][-1][5:])
    print(kind, counts)
    assert counts["refused"] >= 1000 and counts["accepted"] > 0


@pytest.mark.parametrize("kind", KINDS)
def test_fmu_state_round_trip(kind):
    """Get, serialize, step on, deserialize and set: the run repeats exactly; a blob of the
    FMI 2.0 build (another token) is refused with a message."""
    start, n, actions = _script(kind)
    d = Driver3(fmus.fmu_path(kind, 3))
    assert d.init(start) == OK
    names = _outputs(d)
    for k in range(20):
        assert d.step(k * H, H) == OK
    st, s = d.get_state()
    blob = d.serialize(s)
    assert d.free_state(s) == OK
    ref = []
    for k in range(20, 40):
        assert d.step(k * H, H) == OK
        ref.append(_read(d, names))
    st, s = d.deserialize(blob)
    assert st == OK and d.set_state(s) == OK
    again = []
    for k in range(20, 40):
        assert d.step(k * H, H) == OK
        again.append(_read(d, names))
    assert again == ref
    d2 = Driver(fmus.fmu_path(kind))
    assert d2.init(start) == OK
    st2, s2 = d2.get_state()
    blob2 = d2.serialize(s2)
    d2.free_state(s2)
    d2.free()
    st, s = d.deserialize(blob2)
    assert st == ERROR and "instantiation token" in d.last_error()
    d.free()


# ------------------------------------------------------------------ source-code FMUs


@pytest.mark.parametrize("kind", KINDS)
def test_fmpy_compile_rebuilds_it(kind, tmp_path):
    """fmpy's compile (CMake) builds the binary from sources/ and buildDescription.xml
    alone; the rebuilt FMU gives the shipped one's results."""
    from fmpy.build import build_platform_binary

    if shutil.which("cmake") is None:
        pytest.fail("cmake is not on PATH (the test extra installs it)")
    unzip = tmp_path / "fmu"
    with zipfile.ZipFile(fmus.fmu_path(kind, 3)) as zf:
        zf.extractall(unzip)
    shutil.rmtree(unzip / "binaries")
    (tmp_path / "build").mkdir()
    build_platform_binary(unzip, build_dir=tmp_path / "build")
    assert list((unzip / "binaries").rglob(f"{kind}.so"))
    rebuilt = tmp_path / f"{kind}.fmu"
    with zipfile.ZipFile(rebuilt, "w") as zf:
        for p in sorted(unzip.rglob("*")):
            zf.write(p, p.relative_to(unzip).as_posix())
    a = simulate_fmu(str(fmus.fmu_path(kind, 3)), stop_time=0.2, output_interval=1e-2)
    b = simulate_fmu(str(rebuilt), stop_time=0.2, output_interval=1e-2)
    for name in a.dtype.names:
        np.testing.assert_array_equal(a[name], b[name])


# ------------------------------------------------------------------ where they are found


def test_paths_versions_and_cli(tmp_path, capsys):
    assert fmus.available(3) == list(KINDS)
    with pytest.raises(ValueError, match="FMI 2 and 3"):
        fmus.fmu_path("Network", 4)
    assert cli_main(["fmus", "list"]) == 0
    out = capsys.readouterr().out
    for kind in KINDS:
        for v in (2, 3):
            i = fmus.info(kind, v)
            assert i.fmi_version == f"{v}.0" and i.guid in out
    assert cli_main(["fmus", "export", str(tmp_path / "x3"), "--fmi", "3"]) == 0
    assert cli_main(["fmus", "export", str(tmp_path / "x2"), "--kind", "Network"]) == 0
    for kind in KINDS:
        got = (tmp_path / "x3" / f"{kind}.fmu").read_bytes()
        assert got == fmus.fmu_path(kind, 3).read_bytes()
    assert (tmp_path / "x2" / "Network.fmu").read_bytes() == fmus.fmu_path("Network").read_bytes()


def test_check_runs_the_fmi3_builds():
    """``mgcosim fmus check`` for FMI 3.0: validation and flat runs in CS and ME."""
    assert checks.run_all(verbose=False, fmi_versions=(3,))


def test_flat_run_of_fmi3_can_fail():
    """The FMI 3.0 flat run reads the FMU: unbalanced Supervisor speeds move it."""
    r = checks.flat_run_supervisor("CoSimulation", 2.0, omega=[1.001, 1.0, 1.0, 1.0],
                                   fmi_version=3)  # fmt: skip
    assert not r.ok
