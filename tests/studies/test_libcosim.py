"""Interoperability: the microgrid exported as SSP 1.0, read back, and run by libcosim.

References: the in-memory system that was exported (exact equality of every component,
start value, connection and link after the round trip, and of our master's run from the
re-read SSP); libcosim 0.11 (libcosimpy 0.0.6), an independent master, running the exported
SSP with its fixed-step (Jacobi) algorithm on the single-event study, whose COI frequency
must equal our Jacobi run's within 1e-9 Hz at every step of the 25 s.
"""

from __future__ import annotations

import dataclasses
import re
import time
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
from conftest import need_libcosim

from orchestrator.analysis import ffc
from orchestrator.cosim import interop, ssp
from orchestrator.cosim.delays import LinkModel
from orchestrator.microgrid import builder as microgrid
from orchestrator.microgrid import scenario
from orchestrator.microgrid.scenario import DEFAULT_STEP
from orchestrator.studies import export

need_libcosim()  # every test here runs libcosim

ROOT = Path(__file__).resolve().parents[2]
SINGLE_EVENT = ROOT / "scenarios" / "single_event.toml"
F0 = 60.0  # Hz: sup.f_coi is in pu of f0
EXPORT_STEP = 5e-4  # s: the step of the exported study


@pytest.fixture(scope="module")
def study():
    """The single-event study: scenario, its built system and its exported SSP (packed).
    At 0.5 ms with the phasor coupling (the step and coupling the stated Jacobi figures and
    their comparison below were measured with)."""
    scn = scenario.load(SINGLE_EVENT).with_changes(
        step=EXPORT_STEP, decimation=10, extrapolation="phasor"
    )
    system = microgrid.build(scn, ffc.sets_for(scn))
    return scn, system


@pytest.fixture(scope="module")
def exported(study, tmp_path_factory):
    scn, system = study
    out = tmp_path_factory.mktemp("ssp") / "single_event"
    packed = export.export_ssp(scn, out, pack=True, system=system)
    return out, packed


def _key(c):
    return (c.src, c.src_var, c.dst, c.dst_var)


def _link(c):
    lk = c.link
    return (lk.delay, lk.jitter, lk.loss, lk.seed)


def test_export_writes_every_component_parameter_and_connection(study, exported):
    scn, system = study
    out, _ = exported
    comps, conns, step = interop.load_ssp(out)
    assert step == scn.step
    assert [c.name for c in comps] == [c.name for c in system.components]
    assert len(comps) == 10
    for got, want in zip(comps, system.components, strict=True):
        assert got.fmu == out / "resources" / f"{Path(want.fmu).stem}.fmu"
        assert got.fmu.is_file()
        assert got.fmu.read_bytes() == Path(want.fmu).read_bytes()
        # every start value, exactly and with its type (bool stays bool)
        assert got.start == want.start
        assert {k: type(v) for k, v in got.start.items()} == {
            k: type(v) for k, v in want.start.items()
        }
    assert [_key(c) for c in conns] == [_key(c) for c in system.connections]
    assert all(c.link.is_ideal and c.link.seed is None for c in conns)  # no delays
    # the switch states at t = 0 are Network start values
    net = next(c for c in comps if c.name == "net")
    states = [net.start[f"sw[{k + 1}]"] for k in range(len(system.switch_states))]
    assert states == list(system.switch_states)

    # events are not SSP: they are in events.json
    def fields(events):
        return [(e.time, e.component, e.variable, e.value) for e in events]

    assert fields(interop.read_events(out)) == fields(system.events)
    assert [(e.time, e.variable, e.value) for e in interop.read_events(out)] == [
        (5.0, "sw[11]", True),
        (15.0, "sw[1]", False),
    ]


def test_packed_ssp_holds_the_same_system(study, exported, tmp_path):
    _, system = study
    out, packed = exported
    assert packed == out.with_name("single_event.ssp")
    with zipfile.ZipFile(packed) as zf:
        names = set(zf.namelist())
    kinds = {Path(c.fmu).stem for c in system.components}
    assert names == {"SystemStructure.ssd", "events.json"} | {f"resources/{k}.fmu" for k in kinds}
    copy = tmp_path / "copy.ssp"
    copy.write_bytes(packed.read_bytes())
    comps, conns, step = interop.load_ssp(copy)
    assert [(c.name, c.start) for c in comps] == [(c.name, c.start) for c in system.components]
    assert [_key(c) for c in conns] == [_key(c) for c in system.connections]
    assert all(c.fmu.is_file() for c in comps)
    # libcosim opens the archive itself
    lc = interop.run_libcosim(packed, 0.002, step)
    assert np.isfinite(lc["sup.f_coi"].iloc[1:]).all()


def test_export_command_defaults_to_the_microgrid_after_the_faults(tmp_path):
    """What ``mgcosim ssp export OUT`` writes without a scenario: no events."""
    ssd = export.export_command(tmp_path / "mg")
    assert ssd == tmp_path / "mg" / "SystemStructure.ssd"
    comps, conns, step = interop.load_ssp(ssd)
    assert len(comps) == 10 and len(conns) == 44 and step == DEFAULT_STEP
    assert interop.read_events(tmp_path / "mg") == []
    assert ET.parse(ssd).getroot().get("name") == "microgrid"


def test_delays_round_trip_as_annotations_that_libcosim_ignores(study, tmp_path):
    scn, system = study
    # a delayed variant: the Supervisor's references reach the DGs over lossy links
    conns = [
        dataclasses.replace(c, link=LinkModel(delay=0.05, jitter=0.002, loss=0.1, seed=k))
        if c.src == "sup"
        else c
        for k, c in enumerate(system.connections)
    ]
    delayed = dataclasses.replace(system, connections=conns)
    export.export_ssp(scn, tmp_path, system=delayed)
    root = ET.parse(tmp_path / "SystemStructure.ssd").getroot()
    links = root.findall(".//ssd:Connection/ssd:Annotations/ssc:Annotation/mg:Link", ssp.NS)
    assert len(links) == sum(c.src == "sup" for c in conns) == 8
    _, back, _ = interop.load_ssp(tmp_path)
    assert [(_key(c), _link(c)) for c in back] == [(_key(c), _link(c)) for c in conns]
    # libcosim loads the annotated SSD (and runs it without delays)
    lc = interop.run_libcosim(tmp_path, 0.002, scn.step)
    assert np.isfinite(lc["sup.f_coi"].iloc[1:]).all()


def test_master_run_from_reread_ssp_equals_in_memory_run(study, exported):
    scn, system = study
    out, _ = exported
    stop = 6.0  # includes TSW4 closing at 5 s
    events = [e for e in system.events if e.time <= stop]
    record = [("sup", "f_coi"), ("net", "Vmag[1]"), ("sg1", "P_e"), ("ig1", "P_IG")]
    ours = interop.run_master(
        system.components, system.connections, scn.step, stop, events, record, "feedthrough"
    )
    comps, conns, step = interop.load_ssp(out)
    again = interop.run_master(
        comps,
        conns,
        step,
        stop,
        [e for e in interop.read_events(out) if e.time <= stop],
        record,
        "feedthrough",
    )
    assert ours.ok and again.ok, (ours.error, again.error)
    assert again.data.equals(ours.data)
    assert np.ptp(ours.data["sup.f_coi"]) * F0 > 0.01  # the operation moved the frequency


def test_libcosim_runs_the_single_event_study_like_our_jacobi_master(study, exported):
    """libcosim and our master (Jacobi) on the exported SSP: COI frequency within 1e-9 Hz.

    libcosim's observer samples ``sup.f_coi`` at t_{k+1} as read right after the step
    t_k -> t_{k+1}: computed from the SG speeds the Supervisor was given at t_k (a
    direct-feedthrough output in a Jacobi step).  Our master records at t_k after the
    inputs at t_k are set: the same value.  So libcosim's sample k + 1 is compared with
    our sample k, for every step of the study.
    """
    scn, _ = study
    out, _ = exported
    events = interop.read_events(out)
    comps, conns, step = interop.load_ssp(out)

    wall = time.perf_counter()
    lc = interop.run_libcosim(out, scn.stop_time, step, events, observe=[("sup", "f_coi")])
    t_lc = time.perf_counter() - wall
    wall = time.perf_counter()
    ours = interop.run_master(comps, conns, step, scn.stop_time, events, [("sup", "f_coi")])
    t_ours = time.perf_counter() - wall
    assert ours.ok, ours.error
    print(f"\n25 s single-event study: libcosim {t_lc:.2f} s, our master {t_ours:.2f} s")

    n = round(scn.stop_time / step)
    assert len(lc) == len(ours.data) == n + 1
    np.testing.assert_allclose(lc.index.to_numpy(), ours.data.index.to_numpy(), rtol=0, atol=1e-12)
    f_lc = lc["sup.f_coi"].to_numpy()[1:] * F0  # t_1 .. t_n
    f_ours = ours.data["sup.f_coi"].to_numpy()[:-1] * F0  # t_0 .. t_{n-1}
    assert np.isfinite(f_lc).all() and np.isfinite(f_ours).all()
    diff = np.abs(f_lc - f_ours)
    print(f"max |f_coi(libcosim) - f_coi(ours)| = {diff.max():.3e} Hz over {n} steps")
    assert diff.max() <= 1e-9, (
        f"largest difference {diff.max():.3e} Hz at t = {ours.data.index[np.argmax(diff)]} s"
    )
    # the comparison covers both operations: the frequency moves after each
    t = ours.data.index.to_numpy()[:-1]
    for t_op in (5.0, 15.0):
        window = (t > t_op) & (t < t_op + 1.0)
        assert np.ptp(f_ours[window]) > 0.01


def test_bad_connection_is_a_clear_error(exported, tmp_path):
    out, _ = exported
    text = (out / "SystemStructure.ssd").read_text()
    bad = text.replace('endElement="net"', 'endElement="nett"', 1)
    assert bad != text
    (tmp_path / "resources").symlink_to(out / "resources")
    (tmp_path / "SystemStructure.ssd").write_text(bad)
    with pytest.raises(ValueError, match="no component named 'nett'"):
        ssp.read_ssd(tmp_path)
    with pytest.raises(RuntimeError, match="libcosim could not load"):
        interop.run_libcosim(tmp_path, 0.01, 1e-3)


def test_unknown_connector_is_a_clear_error(exported, tmp_path):
    """A connection to a connector the component does not have: named by every reader.

    (ssp.read_ssd does not check connector names yet; our master then refuses the run.)
    """
    out, _ = exported
    text = (out / "SystemStructure.ssd").read_text()
    bad = text.replace('endConnector="I_re[1]"', 'endConnector="I_rx[1]"', 1)
    assert bad != text
    (tmp_path / "resources").symlink_to(out / "resources")
    (tmp_path / "SystemStructure.ssd").write_text(bad)
    with pytest.raises(ValueError, match=r"'I_rx\[1\]'"):
        comps, conns, step = interop.load_ssp(tmp_path)
        interop.run_master(comps, conns, step, 0.01)
    with pytest.raises(RuntimeError, match=r"No connector named: 'I_rx\[1\]'"):
        interop.run_libcosim(tmp_path, 0.01, 1e-3)


def test_libcosim_refuses_an_event_off_the_step_grid(exported):
    out, _ = exported
    from orchestrator.cosim.master import Event

    with pytest.raises(ValueError, match="not on the step grid"):
        interop.run_libcosim(out, 0.01, 1e-3, [Event(0.0025, "net", "sw[11]", True)])
    with pytest.raises(ValueError, match="no variable 'sw\\[99\\]'"):
        interop.run_libcosim(out, 0.01, 1e-3, [Event(0.002, "net", "sw[99]", True)])


def test_libcosim_gives_the_values_after_initialization_at_t0(study, exported):
    """Row t = 0 of run_libcosim: the values libcosim read after initialization.

    Reference: our master's record at t = 0 (taken after the initialization, before the
    first step) on the same exported system; a Real of each FMU kind and the Network's
    voltages, which the initialization computes (they are not start values).
    """
    out, _ = exported
    comps, conns, step = interop.load_ssp(out)
    observe = [
        ("sup", "f_coi"),
        ("net", "Vmag[2]"),
        ("net", "V_re[1]"),
        ("sg1", "P_e"),
        ("ig2", "P_IG"),
    ]
    lc = interop.run_libcosim(out, 2 * step, step, observe=observe)
    ours = interop.run_master(comps, conns, step, 2 * step, record=observe)
    assert ours.ok, ours.error
    first = lc.iloc[0]
    assert np.isfinite(first.to_numpy()).all(), first.to_dict()
    want = ours.data.iloc[0][first.index]
    np.testing.assert_allclose(first.to_numpy(), want.to_numpy(), rtol=0, atol=1e-12)
    assert first["net.Vmag[2]"] > 0.9  # computed in the initialization, not a zero default


def test_libcosim_sampled_every_n_steps_equals_every_step(exported):
    """``sample_every``: libcosim steps several steps per call; the samples are those of the
    run sampled at every step (an event between two samples included)."""
    out, _ = exported
    from orchestrator.cosim.master import Event

    step = EXPORT_STEP
    events = [Event(0.0035, "net", "sw[11]", True)]  # between two samples 2 ms apart
    observe = [("sup", "f_coi"), ("net", "Vmag[2]"), ("net", "energized[1]")]
    every = interop.run_libcosim(out, 0.01, step, events, observe)
    sampled = interop.run_libcosim(out, 0.01, step, events, observe, sample_every=0.002)
    assert len(sampled) == 6 and len(every) == 21
    np.testing.assert_allclose(sampled.index.to_numpy(), [0, 0.002, 0.004, 0.006, 0.008, 0.01])
    pd_equal = every.iloc[::4].to_numpy()
    np.testing.assert_array_equal(sampled.to_numpy(), pd_equal)
    assert np.ptp(sampled["net.Vmag[2]"].iloc[1:]) > 1e-4  # the event moved the voltages
    # a Boolean has no initialization sample through libcosimpy (documented), later 0 or 1
    assert np.isnan(sampled["net.energized[1]"].iloc[0])
    assert set(sampled["net.energized[1]"].iloc[1:]) <= {0.0, 1.0}
    with pytest.raises(ValueError, match="sample_every"):
        interop.run_libcosim(out, 0.01, step, observe=observe, sample_every=0.003)


def test_every_binding_is_in_one_named_parameter_set(study, exported):
    """One parameter set, ssp.PARAMETER_SET, holds every start value: on each component
    (libcosim) and once on the system with qualified names (fmpy.ssp), the same values."""
    _, system = study
    out, _ = exported
    root = ET.parse(out / "SystemStructure.ssd").getroot()
    sets = root.findall(".//ssv:ParameterSet", ssp.NS)
    assert {s.get("name") for s in sets} == {ssp.PARAMETER_SET}
    on_system = root.findall(
        "ssd:System/ssd:ParameterBindings/ssd:ParameterBinding/ssd:ParameterValues/"
        "ssv:ParameterSet/ssv:Parameters/ssv:Parameter",
        ssp.NS,
    )
    want = {f"{c.name}.{k}": v for c in system.components for k, v in c.start.items()}
    assert len(want) == sum(len(c.start) for c in system.components) > 100
    got = {p.get("name"): ssp._value(p) for p in on_system}
    assert got == want
    # read back: the system-level set agrees with the components' (a conflict is an error)
    comps, _, _ = interop.load_ssp(out)
    assert {f"{c.name}.{k}": v for c in comps for k, v in c.start.items()} == want
    text = (out / "SystemStructure.ssd").read_text()
    key = next(k for k in want if k.startswith("sg1."))
    bad = re.sub(
        rf'(<ssv:Parameter name="{re.escape(key)}">\s*<ssv:Real value=")[^"]+',
        r"\g<1>12345.0",
        text,
        count=1,
    )
    assert bad != text
    with pytest.raises(ValueError, match=rf"parameter '{re.escape(key)}' = 12345.0"):
        ssp.from_ssd(bad)


def test_fmpy_ssp_runs_the_export(study, tmp_path):
    """fmpy.ssp.simulate_ssp (fmpy 0.3) on the export without unconnected inputs.

    With every connector listed, fmpy wires an unconnected input to the source of the input
    before it (the Network's load_scale gets a DG current: "below its minimum 0").  fmpy
    applies one parameter set, given at its call: the system-level set, read by
    interop.fmpy_parameter_set (fmpy's reader leaves SSV values as strings and sets a
    Boolean "false" true).  fmpy sets every connected input to 0 for the first step (no
    initialization exchange), so the run starts with a dip that decays.
    References: libcosim's energized flags (the topology) and our master's load P.
    """
    from fmpy.ssp.simulation import simulate_ssp

    scn, system = study
    packed = export.export_ssp(
        scn, tmp_path / "se", pack=True, system=system, connectors="connected-inputs"
    )
    root = ET.parse(tmp_path / "se" / "SystemStructure.ssd").getroot()
    net = next(c for c in root.iter(ssp._q("ssd:Component")) if c.get("name") == "net")
    names = {c.get("name") for c in net.iter(ssp._q("ssd:Connector"))}
    assert "load_scale" not in names and "I_re[1]" in names and "Vmag[1]" in names
    pset = interop.fmpy_parameter_set(packed)
    n_start = sum(len(c.start) for c in system.components)
    assert pset.name == ssp.PARAMETER_SET and len(pset.parameters) == n_start
    stop, step = 0.5, scn.step
    r = simulate_ssp(str(packed), stop_time=stop, step_size=step, parameter_set=pset)
    assert len(r) == round(stop / step)
    flags = [("net", f"energized[{k}]") for k in (1, 2, 3)]
    lc = interop.run_libcosim(tmp_path / "se", stop, step, observe=flags)
    for c, v in flags:
        assert set(r[f"{c}.{v}"]) == {bool(lc[f"{c}.{v}"].iloc[-1])}, v
    comps, conns, _ = interop.load_ssp(tmp_path / "se")
    ours = interop.run_master(comps, conns, step, stop, record=[("net", "P_load")])
    assert ours.ok, ours.error
    p_ours = ours.data["net.P_load"].iloc[-1]
    assert abs(r["net.P_load"][-1] - p_ours) < 0.01 * p_ours
    f = r["sup.f_coi"][1:] * F0
    print(f"\nfmpy: largest |f - 60 Hz| {np.max(np.abs(f - F0)) * 1e3:.1f} mHz (first-step dip)")
    assert np.all(np.isfinite(f)) and np.max(np.abs(f - F0)) < 0.1


def _stated_mhz(note: str, case: int) -> float:
    m = re.search(rf"up to (?:[0-9.]+ mHz in case \d and )?([0-9.]+) mHz in case {case}", note)
    assert m, note
    return float(m.group(1))


def test_export_states_what_a_jacobi_importer_gets(exported, tmp_path, capsys):
    """The SSD's note, ``ssp export --help`` and README name the COI error of a Jacobi
    importer at the exported step, the step that meets 1 mHz, and the system FMU."""
    from orchestrator import cli

    out, packed = exported
    notes = ssp.notes(out)
    assert ssp.notes(packed) == notes
    jac = notes["jacobi-importer"]
    assert "h = 0.5 ms" in jac and "single-event study" in jac
    assert _stated_mhz(jac, 2) == export.JACOBI_COI_ERROR_MHZ[EXPORT_STEP][2]
    best = export.jacobi_step()
    assert best is not None and max(export.JACOBI_COI_ERROR_MHZ[best].values()) < 1.0
    assert f"needs h <= {best * 1e6:g} us" in jac
    assert "project's own master algorithm" in notes["system-fmu"]
    # at the step that meets the criterion the note says so, with the measured figure
    ssd = export.export_command(tmp_path / "fine", SINGLE_EVENT, step=best)
    fine = ssp.notes(ssd)["jacobi-importer"]
    assert _stated_mhz(fine, 2) < 1.0 and "measured" in fine
    assert interop.load_ssp(ssd)[2] == best
    # off the measured steps: interpolated, and said so
    mid = export.jacobi_error(2.5e-4)
    assert mid["how"] == "interpolated"
    assert export.JACOBI_COI_ERROR_MHZ[1e-4][2] < mid[2] < export.JACOBI_COI_ERROR_MHZ[5e-4][2]
    with pytest.raises(ValueError, match="not on its grid"):
        export.export_command(tmp_path / "bad", SINGLE_EVENT, step=0.0007)
    with pytest.raises(SystemExit):
        cli.main(["ssp", "export", "--help"])
    text = capsys.readouterr().out
    assert "--step" in text and f"--step {best:g}" in text and "system FMU" in text
    readme = (ROOT / "README.md").read_text()
    assert f"{export.JACOBI_COI_ERROR_MHZ[EXPORT_STEP][2]:.4g} mHz" in readme
    assert "--step" in readme and "system FMU" in readme


def test_stated_jacobi_error_is_that_of_a_libcosim_run(study, exported):
    """The error the SSD states for its step, against libcosim running it.

    libcosim (Jacobi, no input extrapolation) on the exported single-event study at the
    exported 0.5 ms, sampled every 10 ms as it labels its samples, against our master
    (feedthrough ordering, phasor extrapolation) at 0.5 ms on the same grid.  The stated
    figure was measured against the reference of docs/convergence.md (the feedthrough
    ordering's 2 f(0.05 ms) - f(0.1 ms)), from which the 0.5 ms run is at most 0.4024 mHz
    off (case 2, "max vs own ref." in docs/convergence.md): tolerance 0.45 mHz.
    """
    scn, _ = study
    out, _ = exported
    stated = _stated_mhz(ssp.notes(out)["jacobi-importer"], scn.case)
    grid = 0.01
    lc = interop.run_libcosim(
        out, scn.stop_time, scn.step, interop.read_events(out), sample_every=grid
    )
    ref = ffc.run_with_ffcs(
        scn.with_changes(decimation=round(grid / scn.step), record=("sup.f_coi",))
    )
    assert ref.ok, ref.error
    assert len(ref.data) == len(lc) == round(scn.stop_time / grid) + 1
    np.testing.assert_allclose(ref.data.index.to_numpy(), lc.index.to_numpy(), atol=1e-9)
    err = np.abs(lc["sup.f_coi"].to_numpy() - ref.data["sup.f_coi"].to_numpy()) * F0 * 1e3
    print(f"\nJacobi importer at {scn.step * 1e3:g} ms: {err.max():.4g} mHz, stated {stated} mHz")
    assert abs(err.max() - stated) <= 0.45
