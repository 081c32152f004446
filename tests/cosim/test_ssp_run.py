"""``mgcosim ssp run`` on SSP systems of FMUs that are not the project's, and against the
independent masters libcosim (libcosimpy) and Ecos (ecospy) on FMI 2.0 systems.

References: our master run on the same components in memory (the SSP reader and the CLI
must give it bit for bit, with either engine; the Python engine is the reference of the
compiled one); libcosim 0.11 and Ecos 0.7 running the same SSP file with their fixed-step
Jacobi algorithms, every recorded value within 1e-12 relative.  Bad systems: one
error line each, exit code 2, nothing written outside ``--out``.
"""

from __future__ import annotations

import json
import re
import shutil
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import need_libcosim

from orchestrator.cli import main
from orchestrator.cosim import interop, master, ssp, ssp_run
from orchestrator.cosim.master import Component, Connection, Master

ROOT = Path(__file__).resolve().parents[2]
SSV = 'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"'
SINGLE_EVENT = ROOT / "scenarios" / "single_event.toml"


def write_system(folder: Path, tp_fmus, comps, conns, step=0.01, stop=1.0, name="test"):
    """An SSP folder: SystemStructure.ssd and the FMUs under resources/."""
    (folder / "resources").mkdir(parents=True, exist_ok=True)
    rel = []
    for c in comps:
        src = Path(c.fmu)
        shutil.copyfile(src, folder / "resources" / src.name)
        rel.append(Component(c.name, f"resources/{src.name}", dict(c.start)))
    ssp.write_ssd(folder, rel, conns, step=step, stop_time=stop, fmu_root=folder, name=name)
    return folder


def mixed(tp_fmus):
    """FMI 3.0 ball -> FMI 2.0 lag (array element) -> FMI 3.0 gain -> FMI 2.0 gain, with
    Int32 and Boolean links."""
    comps = [
        Component("ball", tp_fmus[("Ball", 3)], {"e": 0.8}),
        Component("lag", tp_fmus[("Lag", 2)], {"T": 0.1}),
        Component("g", tp_fmus[("Gain", 3)], {"k": 2.0}),
        Component("g2", tp_fmus[("Gain", 2)], {"k": -1.5}),
    ]
    conns = [
        Connection("ball", "h", "lag", "u[1]"),
        Connection("lag", "y[1]", "g", "u"),
        Connection("g", "n", "g2", "offset"),
        Connection("g", "pos", "g2", "invert"),
        Connection("g", "y", "g2", "u"),
    ]
    return comps, conns


def tree(root: Path, skip: Path | None = None) -> dict[str, bytes]:
    return {
        str(p.relative_to(root)): p.read_bytes()
        for p in sorted(root.rglob("*"))
        if p.is_file() and (skip is None or skip not in p.parents)
    }


@pytest.fixture
def isolated(tmp_path, monkeypatch):
    """cwd and TMPDIR in fresh folders, so a test sees every file a run writes."""
    tmp = tmp_path / "tmpdir"
    tmp.mkdir()
    monkeypatch.setenv("TMPDIR", str(tmp))
    monkeypatch.setattr(tempfile, "tempdir", None)
    work = tmp_path / "cwd"
    work.mkdir()
    monkeypatch.chdir(work)
    return work, tmp


@pytest.mark.parametrize("engine", [None, "python"])
@pytest.mark.parametrize("packed", [False, True])
def test_ssp_run_gives_the_master_on_the_same_system(tp_fmus, tmp_path, isolated, packed, engine):
    """FMI 2.0 and 3.0 units, Real, Int32 and Boolean links, event mode: the default engine
    (the compiled core) and the Python engine give the Python master's run to the last bit."""
    work, tmp = isolated
    comps, conns = mixed(tp_fmus)
    folder = write_system(tmp_path / "sys", tp_fmus, comps, conns, stop=2.0, name="mixed")
    system = ssp.pack_ssp(folder, tmp_path / "mixed.ssp") if packed else folder
    before = tree(tmp_path, skip=work)
    args = [] if engine is None else ["--engine", engine]
    # results.csv only when asked for (here with the packed system)
    args += ["--csv"] * packed
    rc = main(["ssp", "run", str(system), "--out", "out", "--no-progress", *args])
    assert rc == 0
    out = work / "out"
    assert sorted(p.name for p in out.iterdir()) == [
        "metrics.json", "metrics.md", *["results.csv"] * packed, "results.parquet", "run.png"
    ]  # fmt: skip
    assert tree(tmp_path, skip=work) == before and not any(tmp.iterdir())
    got = pd.read_parquet(out / "results.parquet").set_index("time")
    # the reference: our master on the in-memory system, every output recorded
    rec = [tuple(c.split(".", 1)) for c in got.columns]
    assert ("g2", "n") in rec and ("ball", "bounces") in rec and ("lag", "y[2]") in rec
    want = Master(comps, conns, step=0.01, engine="python", record=rec).run(2.0)
    np.testing.assert_array_equal(got.to_numpy(), want.data.to_numpy())
    np.testing.assert_array_equal(got.index.to_numpy(), want.data.index.to_numpy())
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["engine"] == (engine or "compiled") and metrics["steps"] == 200
    # one event mode after initialization, one per bounce (FMI 3.0 early return)
    assert metrics["counts"]["ball"]["event_mode"] == 1 + got["ball.bounces"].iloc[-1] > 3


def _edit_ssd(folder: Path, old: str, new: str) -> None:
    p = folder / "SystemStructure.ssd"
    text = p.read_text()
    assert old in text, old
    p.write_text(text.replace(old, new, 1))


def _md_fmu(src: Path, dst: Path, old: str, new: str) -> None:
    """A copy of an FMU with its model description edited (``old`` a regular expression)."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename == "modelDescription.xml":
                text, n = re.subn(old, new, data.decode())
                assert n == 1, old
                data = text.encode()
            zout.writestr(item, data)


def bad_missing_fmu(folder, tmp_path, tp_fmus):
    _edit_ssd(folder, 'source="resources/Gain-fmi3.fmu"', 'source="resources/Nope.fmu"')
    return folder, r"component g: FMU file .*Nope.fmu does not exist"


def bad_unknown_connector(folder, tmp_path, tp_fmus):
    _edit_ssd(folder, 'endConnector="offset"', 'endConnector="ofset"')
    return folder, r"component 'g2' has no connector 'ofset'"


def bad_type_mismatch(folder, tmp_path, tp_fmus):
    _edit_ssd(folder, 'startConnector="pos"', 'startConnector="y"')
    return folder, r"connection g.y -> g2.invert: g2.invert is not a Real \(it is a Boolean\)"


def bad_declared_type(folder, tmp_path, tp_fmus):
    _edit_ssd(folder, '<ssd:Connector name="pos" kind="output">\n            <ssc:Boolean />',
              '<ssd:Connector name="pos" kind="output">\n            <ssc:Real />')  # fmt: skip
    return folder, r"component g: connector 'pos' is declared Real, Gain-fmi3.fmu has a Boolean"


def bad_unit(folder, tmp_path, tp_fmus):
    _edit_ssd(folder, 'startConnector="h"', 'startConnector="v"')
    return folder, r"ball.v -> lag.u\[1\]: the units differ \(ball.v in 'm/s', lag.u\[1\] in 'm'\)"


def bad_loop(folder, tmp_path, tp_fmus):
    _edit_ssd(folder, 'startElement="lag" startConnector="y[1]"',
              'startElement="g2" startConnector="y"')  # fmt: skip
    return folder, r"algebraic loop of zero-delay direct feedthrough through .*g\.y.*g2\.y"


def bad_zip_slip(folder, tmp_path, tp_fmus):
    archive = ssp.pack_ssp(folder, tmp_path / "slip.ssp")
    with zipfile.ZipFile(archive, "a") as zf:
        zf.writestr("../outside.txt", "x")
    return archive, r"member '../outside.txt' would be written outside the archive's folder"


def bad_corrupt_zip(folder, tmp_path, tp_fmus):
    archive = ssp.pack_ssp(folder, tmp_path / "corrupt.ssp")
    data = archive.read_bytes()
    archive.write_bytes(data[: len(data) // 2])
    return archive, r"corrupt.ssp is not a valid SSP archive \(zip\)"


def bad_not_ssp(folder, tmp_path, tp_fmus):
    (folder / "SystemStructure.ssd").write_text('<?xml version="1.0"?>\n<fmiModelDescription/>\n')
    return folder, r"not an SSP system structure description \(root element fmiModelDescription\)"


def bad_model_exchange_only(folder, tmp_path, tp_fmus):
    cs, me = r"<CoSimulation [^>]*/>", '<ModelExchange modelIdentifier="Gain"/>'
    _md_fmu(tp_fmus[("Gain", 2)], folder / "resources" / "Gain-fmi2.fmu", cs, me)
    return (
        folder,
        r"component g2: .*Gain-fmi2.fmu has no Co-Simulation interface \(Model Exchange only\)",
    )


def bad_scheduled_execution(folder, tmp_path, tp_fmus):
    cs, se = r"<CoSimulation [^>]*/>", '<ScheduledExecution modelIdentifier="Gain"/>'
    _md_fmu(tp_fmus[("Gain", 3)], folder / "resources" / "Gain-fmi3.fmu", cs, se)
    return folder, r"component g: .*no Co-Simulation interface \(Scheduled Execution only\)"


def bad_clocks(folder, tmp_path, tp_fmus):
    _md_fmu(tp_fmus[("Gain", 3)], folder / "resources" / "Gain-fmi3.fmu", "  </ModelVariables>",
            '    <Clock name="tick" valueReference="9" causality="input" variability="discrete" '
            'intervalVariability="triggered"/>\n  </ModelVariables>')  # fmt: skip
    return folder, r"component g: .*has clocks \(tick\): clocked FMI 3.0 units are not supported"


def bad_nested_system(folder, tmp_path, tp_fmus):
    _edit_ssd(folder, "<ssd:Elements>", '<ssd:Elements>\n      <ssd:System name="inner"/>')
    return folder, r"nested systems are not supported"


BAD = {f.__name__[4:]: f for f in [
    bad_missing_fmu, bad_unknown_connector, bad_type_mismatch, bad_declared_type, bad_unit,
    bad_loop, bad_zip_slip, bad_corrupt_zip, bad_not_ssp, bad_model_exchange_only,
    bad_scheduled_execution, bad_clocks, bad_nested_system,
]}  # fmt: skip


@pytest.mark.parametrize("what", list(BAD))
def test_a_bad_system_is_one_error_line_exit_2_nothing_written_outside_out(
    tp_fmus, tmp_path, isolated, capsys, what
):
    work, tmp = isolated
    comps, conns = mixed(tp_fmus)
    folder = write_system(tmp_path / "sys", tp_fmus, comps, conns)
    system, message = BAD[what](folder, tmp_path, tp_fmus)
    before = tree(tmp_path, skip=work)
    rc = main(["ssp", "run", str(system), "--out", "out", "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2, err
    assert len(err) == 1 and err[0].startswith("mgcosim: error: "), err
    assert re.search(message, err[0]), err[0]
    assert tree(tmp_path, skip=work) == before and not any(tmp.iterdir())
    assert not (tmp_path / "outside.txt").exists()
    assert [p.name for p in work.iterdir()] == ["out"] and not any((work / "out").iterdir())


# ------------------------------------------------------------- libcosim and Ecos


def compare(ours: pd.DataFrame, ref: pd.DataFrame, until: float = np.inf) -> float:
    """max |a - b| / max(|a|, |b|) over every column, on the points ``ref`` sampled (a
    subset of ours) up to ``until``; NaN in ``ref`` only at t = 0 (libcosim's Booleans)."""
    t_ours = np.rint(ours.index.to_numpy() * 1e9).astype(np.int64)
    t_ref = np.rint(ref.index.to_numpy() * 1e9).astype(np.int64)
    row = {t: k for k, t in enumerate(t_ours)}
    idx = np.array([row[t] for t in t_ref])
    on = ref.index.to_numpy() <= until
    worst = 0.0
    for col in ours.columns:
        b = ref[col].to_numpy()[on]
        a = ours[col].to_numpy()[idx[on]]
        nan = np.isnan(b)
        assert not nan[1:].any()
        a, b = a[~nan], b[~nan]
        scale = np.maximum(np.abs(a), np.abs(b))
        rel = np.where(scale > 0, np.abs(a - b) / np.where(scale > 0, scale, 1.0), 0.0)
        worst = max(worst, float(rel.max()))
    return worst


def fmi2_system(tp_fmus, tmp_path) -> Path:
    """Our test units, FMI 2.0: gain -> lag -> gain -> gain with Real, Int32, Boolean links."""
    comps = [
        Component("src", tp_fmus[("Gain", 2)], {"k": 1.0, "u": 0.8}),
        Component("lag", tp_fmus[("Lag", 2)], {"T": 0.1}),
        Component("g", tp_fmus[("Gain", 2)], {"k": 2.0}),
        Component("g2", tp_fmus[("Gain", 2)], {"k": -1.5}),
    ]
    conns = [
        Connection("src", "y", "lag", "u[1]"),
        Connection("lag", "y[1]", "g", "u"),
        Connection("g", "n", "g2", "offset"),
        Connection("g", "pos", "g2", "invert"),
        Connection("g", "y", "g2", "u"),
    ]
    return write_system(tmp_path / "fmi2", tp_fmus, comps, conns, step=0.01, stop=1.0)


def project_system(tmp_path) -> Path:
    """The project's single-event study exported by ``mgcosim ssp export``, its switch
    operation moved from 5 s to 0.2 s (events.json is ours, not SSP) to keep the test short;
    at the step 0.5 ms, given explicitly (the comparison was measured there)."""
    out = tmp_path / "single_event"
    args = ["ssp", "export", str(out), "--scenario", str(SINGLE_EVENT), "--step", "0.0005"]
    assert main(args) == 0
    events = json.loads((out / "events.json").read_text())
    assert [(e["time"], e["variable"]) for e in events] == [(5.0, "sw[11]"), (15.0, "sw[1]")]
    (out / "events.json").write_text(json.dumps([dict(events[0], time=0.2)]))
    return out


def ours_jacobi(folder, out, stop, record_point, engine="python") -> pd.DataFrame:
    """Our Jacobi run of an SSP, every output recorded."""
    result, _ = ssp_run.run_ssp(folder, out, stop=stop, ordering="jacobi", engine=engine,
                                record_point=record_point)  # fmt: skip
    assert result.ok, result.error
    return result.data


def both_jacobi(folder, out, stop, record_point) -> pd.DataFrame:
    """Our Jacobi run with both engines: the compiled one's, equal to the Python engine's to
    the last bit."""
    py = ours_jacobi(folder, out / "python", stop, record_point)
    co = ours_jacobi(folder, out / "compiled", stop, record_point, engine="compiled")
    pd.testing.assert_frame_equal(py, co, check_exact=True)
    return co


def accumulated_clock(t0, t1, step, event_times):
    """Ecos's communication points: t_{k+1} = t_k + h (ours: k h on an integer-nanosecond
    clock, as libcosim's)."""
    grid = [t0]
    for _ in range(round((t1 - t0) / step)):
        grid.append(grid[-1] + step)
    return np.array(grid)


@pytest.mark.parametrize("which", ["test units", "project"])
def test_jacobi_ssp_run_equals_libcosim_and_ecos(tp_fmus, tmp_path, which, capsys, monkeypatch):
    """Every recorded value (every output of every unit) of our Jacobi run of an SSP
    against libcosim and Ecos running the same SSP file, switch operation included.

    The three share the coupling; where a value is read differs (libcosim samples before
    the inputs at t are set, Ecos after), so our run records at the same point
    (``record_point``), and Ecos's clock differs (t_{k+1} = t_k + h): against Ecos our master
    runs on that clock too (the Python engine's grid replaced; on our own clock both
    engines run, equal to the last bit).  Ecos's sample at an event's own time is taken
    before the event is set (run_ecos), ours after: that one sample is left out."""
    need_libcosim()
    if which == "test units":
        folder, stop, every = fmi2_system(tp_fmus, tmp_path), 1.0, 1
    else:  # libcosim and Ecos sampled every 5 steps (their per-variable reads are slow)
        folder, stop, every = project_system(tmp_path), 0.5, 5
    system = ssp.read_ssd(folder)
    events = interop.read_events(folder) if (folder / "events.json").is_file() else []
    before = both_jacobi(folder, tmp_path / "before", stop, "before-inputs")
    observe = [tuple(c.split(".", 1)) for c in before.columns]
    lc = interop.run_libcosim(folder, stop, system.step, events, observe,
                              sample_every=every * system.step)  # fmt: skip
    e_lc = compare(before, lc)
    ec = interop.run_ecos(folder, stop, system.step, observe, sample_every=every, events=events)
    ec = ec[~np.isin(np.rint(ec.index.to_numpy() * 1e9), [round(e.time * 1e9) for e in events])]
    after_ns = both_jacobi(folder, tmp_path / "after", stop, "after-inputs")
    # Ecos's clock is the Python engine's grid replaced (the compiled core has its own)
    monkeypatch.setattr(master, "time_grid", accumulated_clock)
    after = ours_jacobi(folder, tmp_path / "after-ecos", stop, "after-inputs")
    # (the two clocks round to the same nanosecond: compare() pairs the samples by it)
    e_ec, e_ec_ns = compare(after, ec), compare(after_ns, ec)
    with capsys.disabled():
        print(f"\n{which}: {len(before.columns)} columns, {len(lc)} samples; max relative "
              f"difference to libcosim {e_lc:.3g}, to Ecos {e_ec:.3g} (on our own clock: "
              f"{e_ec_ns:.3g})")  # fmt: skip
    assert e_lc <= 1e-12
    assert e_ec <= 1e-12
    if which == "project":  # the event is inside the compared run and moves the frequency
        assert len(events) == 1 and np.ptp(before["sup.f_coi"][before.index > 0.2]) > 1e-6
    else:
        assert np.ptp(before["g.y"]) > 1.0  # a transient


def test_parameter_bindings_from_an_external_ssv_with_a_prefix(tp_fmus, tmp_path):
    """A component's start values from a ``.ssv`` file (``source``) with the binding's
    ``prefix``, and a system-level binding qualified by the component: the run equals the
    master given the same start values (T = 0.2, x0[2] = 0.3, k = 4)."""
    comps = [Component("lag", tp_fmus[("Lag", 3)]), Component("g", tp_fmus[("Gain", 2)])]
    conns = [Connection("lag", "y[2]", "g", "u")]
    folder = write_system(tmp_path / "sys", tp_fmus, comps, conns, stop=0.5)
    (folder / "lag.ssv").write_text(
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"'
        ' version="1.0" name="lag"><ssv:Parameters>'
        '<ssv:Parameter name="T"><ssv:Real value="0.2"/></ssv:Parameter>'
        '<ssv:Parameter name="[2]"><ssv:Real value="0.3"/></ssv:Parameter>'
        "</ssv:Parameters></ssv:ParameterSet>\n"
    )
    bindings = (
        "<ssd:ParameterBindings>"
        '<ssd:ParameterBinding source="lag.ssv"/>'
        '<ssd:ParameterBinding source="lag.ssv" prefix="x0"/>'
        "</ssd:ParameterBindings>"
    )
    _edit_ssd(
        folder, 'source="resources/Lag-fmi3.fmu">', f'source="resources/Lag-fmi3.fmu">{bindings}'
    )
    system_binding = (
        "<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>"
        f'<ssv:ParameterSet {SSV} version="1.0" name="initial"><ssv:Parameters>'
        '<ssv:Parameter name="g.k"><ssv:Integer value="4"/></ssv:Parameter>'
        "</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding>"
        "</ssd:ParameterBindings><ssd:Elements>"
    )
    _edit_ssd(folder, "<ssd:Elements>", system_binding)
    system = ssp.read_ssd(folder)
    lag = next(c for c in system.components if c.name == "lag")
    # "T" and "[2]" from the first binding, "x0T" and "x0[2]" from the prefixed one
    assert lag.start == {"T": 0.2, "[2]": 0.3, "x0T": 0.2, "x0[2]": 0.3}
    # the system refuses the run naming the first start value the FMU does not have
    with pytest.raises(ValueError, match=r"component lag has no variable '\[2\]'"):
        ssp_run.run_ssp(folder, tmp_path / "out0")
    _edit_ssd(folder, '<ssd:ParameterBinding source="lag.ssv"/>', "")
    (folder / "lag.ssv").write_text((folder / "lag.ssv").read_text().replace(
        '<ssv:Parameter name="T"><ssv:Real value="0.2"/></ssv:Parameter>', ""))  # fmt: skip
    _edit_ssd(folder, 'prefix="x0"/>', 'prefix="x0"/><ssd:ParameterBinding><ssd:ParameterValues>'
              f'<ssv:ParameterSet {SSV} version="1.0" name="initial"><ssv:Parameters>'
              '<ssv:Parameter name="T"><ssv:Real value="0.2"/></ssv:Parameter>'
              "</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues>"
              "</ssd:ParameterBinding>")  # fmt: skip
    result, _ = ssp_run.run_ssp(folder, tmp_path / "out")
    assert result.ok, result.error
    start = [Component("lag", tp_fmus[("Lag", 3)], {"x0[2]": 0.3, "T": 0.2}),
             Component("g", tp_fmus[("Gain", 2)], {"k": 4})]  # fmt: skip
    rec = [tuple(c.split(".", 1)) for c in result.data.columns]
    want = Master(start, conns, step=0.01, engine="python", record=rec).run(0.5)
    np.testing.assert_array_equal(result.data.to_numpy(), want.data.to_numpy())
    assert result.data["g.y"].iloc[0] == 4 * 0.3  # the bound values reached the units
