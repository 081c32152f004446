"""Any pandapower feeder as the microgrid (orchestrator/microgrid/feeder.py).

References: pandapower's own network data (per-unit conversion of lines and loads checked
against pandapower's results of the same net), pandapower power flows of every topology of
each shipped example against the Network FMU built for that feeder (max |dV| <= 1e-6 pu),
and one-line errors naming the element for what the FMUs cannot represent
(``FILE: ELEMENT: PROBLEM (WHAT TO DO)``).
"""

from __future__ import annotations

import copy
import warnings
from pathlib import Path

import numpy as np
import pytest

from orchestrator.cosim import fmubuild
from orchestrator.cosim.files import loads_toml
from orchestrator.microgrid import feeder
from orchestrator.microgrid import network as nw

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = {
    "cigre_mv": ROOT / "scenarios" / "feeders" / "cigre_mv.toml",
    "mv_oberrhein": ROOT / "scenarios" / "feeders" / "mv_oberrhein.toml",
}
warnings.filterwarnings("ignore", message=".*numba.*")


def _doc(name: str) -> dict:
    return loads_toml(EXAMPLES[name].read_text())


@pytest.fixture(scope="module")
def cigre_net():
    return feeder.pandapower_net(_doc("cigre_mv")["network"], EXAMPLES["cigre_mv"].parent)


@pytest.fixture(scope="module")
def microgrids():
    return {k: feeder.load(p) for k, p in EXAMPLES.items()}


# ------------------------------------------------------------------ the conversion


def test_examples_convert(microgrids):
    cigre, obr = microgrids["cigre_mv"].model, microgrids["mv_oberrhein"].model
    # CIGRE MV: 15 buses minus the 110 kV one; 15 lines; 3 declared switches
    assert (len(cigre.nodes), len(cigre.branches), len(cigre.switches)) == (14, 15, 3)
    assert (len(obr.nodes), len(obr.branches), len(obr.switches)) == (177, 181, 7)
    assert cigre.f_hz == 50.0 and cigre.v_base_kv == 20.0
    assert cigre.s_base_mva == pytest.approx(56.0)  # the sum of the DG ratings
    # the fault de-energizes Bus 4-6 of CIGRE, areas R1 and R2 (16 buses) of mv_oberrhein
    assert (~nw.energized_nodes(cigre, cigre.initial_switch_states())).sum() == 3
    assert (~nw.energized_nodes(obr, obr.initial_switch_states())).sum() == 16


def test_loads_and_lines_are_pandapower_s_own(cigre_net, microgrids):
    """Per-unit loads and line impedances recomputed from pandapower's tables."""
    m = microgrids["cigre_mv"].model
    net = cigre_net
    idx = m.node_index()
    p_pp = net.load.groupby("bus").p_mw.sum()
    for bus, p in p_pp.items():
        assert m.nodes[idx[f"b{bus}"]].p0 * m.s_base_mva == pytest.approx(p, rel=1e-12)
    z_base = m.v_base_kv**2 / m.s_base_mva
    ln = net.line.loc[0]
    br = m.branches[m.branch_index()["L0"]]
    assert br.r * z_base == pytest.approx(ln.r_ohm_per_km * ln.length_km, rel=1e-12)
    assert br.x * z_base == pytest.approx(ln.x_ohm_per_km * ln.length_km, rel=1e-12)
    b_siemens = 2 * np.pi * 50.0 * ln.c_nf_per_km * 1e-9 * ln.length_km
    assert br.b / z_base == pytest.approx(b_siemens, rel=1e-12)
    # PV: the static generators not replaced by a DG (WKA 7 is replaced by IG1)
    assert len(m.pv) == 8
    assert sum(pv.p_nom for pv in m.pv) * m.s_base_mva == pytest.approx(0.21)


def test_resource_file_round_trips(microgrids):
    for mg in microgrids.values():
        text = nw.format_resource(mg.model)
        back = nw.parse_resource(text.encode())
        assert nw.format_resource(back) == text


# ------------------------------------------------------------------ bad input


def _with(doc: dict, **changes) -> dict:
    d = copy.deepcopy(doc)
    for k, v in changes.items():
        d[k] = v
    return d


BAD = [
    (
        "unknown bus",
        lambda d: d["dg"][0].update(bus="Bus 99"),
        "1st [[dg]] (SG1) bus: 'Bus 99' is not a bus of the feeder",
    ),
    (
        "unknown switch",
        lambda d: d["switch"][0].update(name="S9"),
        "1st [[switch]] (S9) name: 0 pandapower switches",
    ),
    (
        "unknown line",
        lambda d: d["fault"][0].update(line="Line 7-1"),
        "1st [[fault]] line: 'Line 7-1' is not a line of the feeder",
    ),
    (
        "overlapping areas",
        lambda d: d["area"][1]["buses"].append("Bus 3"),
        "2nd [[area]] (F1S) buses: bus 3 'Bus 3' is already in area F1",
    ),
    (
        "DG on an isolated bus",
        lambda d: (
            d["fault"].extend([{"line": "Line 13-14"}, {"line": "Line 14-8"}]) or d["switch"].pop(0)
        ),
        "4th [[dg]] (IG2) bus: bus 14 'Bus 14' is isolated",
    ),
    (
        "bus with no path to a DG",
        lambda d: (
            d["fault"].append({"line": "Line 9-10"}) or d["fault"].append({"line": "Line 10-11"})
        ),
        "bus 10 'Bus 10': has no path to a DG",
    ),
    (
        "kind",
        lambda d: d["dg"][0].update(kind="PV"),
        "1st [[dg]] (SG1) kind: 'PV' is not a DG kind",
    ),
    (
        "rating",
        lambda d: d["dg"][0].update(s_rated_mva=-1.0),
        "1st [[dg]] (SG1) s_rated_mva: -1.0 is not a positive number",
    ),
    ("field", lambda d: d["dg"][0].update(rating=2.0), "1st [[dg]] (SG1): unknown field 'rating'"),
    ("no DG", lambda d: d.update(dg=[]), "[[dg]]: no DG"),
    (
        "switch kind",
        lambda d: d["switch"][0].update(kind="fuse"),
        "1st [[switch]] (S1) kind: 'fuse' is not a switch kind",
    ),
]


@pytest.mark.parametrize("what, change, message", BAD, ids=[b[0] for b in BAD])
def test_bad_microgrid_file_names_the_element(cigre_net, what, change, message):
    doc = copy.deepcopy(_doc("cigre_mv"))
    change(doc)
    with pytest.raises(feeder.FeederError) as exc:
        feeder.from_pandapower(copy.deepcopy(cigre_net), doc, "cigre_mv.toml")
    assert message in str(exc.value), str(exc.value)
    assert "\n" not in str(exc.value)


def _trafo_inside(net):  # a transformer between two buses of the island
    net.trafo.loc[0, "hv_bus"] = 2


def _asymmetric_load(net):
    import pandapower as pp

    pp.create_asymmetric_load(net, 3, p_a_mw=0.1)


def _shunt(net):
    import pandapower as pp

    pp.create_shunt(net, 3, q_mvar=0.1)


def _gen(net):
    import pandapower as pp

    pp.create_gen(net, 3, p_mw=0.1)


def _sgen_q(net):
    net.sgen["q_mvar"] = 0.01


def _bus_bus_switch(net):
    import pandapower as pp

    pp.create_switch(net, 3, 4, et="b")


UNSUPPORTED = [
    ("transformer", _trafo_inside, "trafo 0 'Trafo 0-1': the Network FMU cannot represent"),
    ("unbalanced load", _asymmetric_load, "asymmetric_load 0"),
    ("shunt", _shunt, "shunt 0"),
    ("voltage-controlled gen", _gen, "declare a DG at its bus"),
    ("sgen with Q", _sgen_q, "sgen 0 'PV 3' at bus 3 'Bus 3': reactive"),
    ("bus-bus switch", _bus_bus_switch, "switch 8: a bus-bus switch at bus 3 'Bus 3'"),
]


@pytest.mark.parametrize("what, change, message", UNSUPPORTED, ids=[u[0] for u in UNSUPPORTED])
def test_unsupported_elements_are_errors_not_approximations(cigre_net, what, change, message):
    net = copy.deepcopy(cigre_net)
    change(net)
    doc = _doc("cigre_mv")
    with pytest.raises(feeder.FeederError, match=".") as exc:
        feeder.from_pandapower(net, doc, "cigre_mv.toml")
    assert message in str(exc.value), str(exc.value)


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(feeder.FeederError, match="does not exist"):
        feeder.load(tmp_path / "none.toml")
    (tmp_path / "bad.toml").write_text("name = \n")
    with pytest.raises(feeder.FeederError, match="not valid TOML"):
        feeder.load(tmp_path / "bad.toml")
    (tmp_path / "fn.toml").write_text('[network]\npandapower = "no_such_net"\n')
    with pytest.raises(feeder.FeederError, match="'no_such_net' is not a function"):
        feeder.load(tmp_path / "fn.toml")
    (tmp_path / "both.toml").write_text('[network]\npandapower = "x"\nfile = "y.json"\n')
    with pytest.raises(feeder.FeederError, match="exactly one of"):
        feeder.load(tmp_path / "both.toml")


def test_json_file_gives_the_same_microgrid(tmp_path, cigre_net, microgrids):
    import pandapower as pp

    pp.to_json(cigre_net, str(tmp_path / "cigre.json"))
    doc = (
        EXAMPLES["cigre_mv"]
        .read_text()
        .replace(
            'pandapower = "create_cigre_network_mv"\nkwargs = { with_der = "pv_wind" }',
            'file = "cigre.json"',
        )
    )
    (tmp_path / "mg.toml").write_text(doc)
    a, b = feeder.load(tmp_path / "mg.toml").model, microgrids["cigre_mv"].model
    # the JSON file rounds the last digit of some numbers
    assert [n.id for n in a.nodes] == [n.id for n in b.nodes]
    np.testing.assert_allclose([n.p0 for n in a.nodes], [n.p0 for n in b.nodes], rtol=1e-12)
    np.testing.assert_allclose([n.q0 for n in a.nodes], [n.q0 for n in b.nodes], rtol=1e-12)
    np.testing.assert_allclose([br.x for br in a.branches], [br.x for br in b.branches], rtol=1e-12)
    assert a.switches == b.switches and a.dgs == b.dgs and a.areas == b.areas


# ------------------------------------------------------------------ the FMU sized for a feeder


def test_variant_build_is_cached_by_content(tmp_path, monkeypatch):
    monkeypatch.setenv("MGCOSIM_CACHE_DIR", str(tmp_path))
    res = {"network.txt": b"x"}
    dims = {"N_NODE": 3}
    a = fmubuild.build_variant("Supervisor", {"G": 2, "I": 1})
    b = fmubuild.build_variant("Supervisor", {"G": 2, "I": 1})
    c = fmubuild.build_variant("Supervisor", {"G": 3, "I": 1})
    assert a == b and a != c
    with pytest.raises(fmubuild.BuildError, match="unknown size 'N_X'"):
        fmubuild.build_variant("Network", {"N_X": 3}, res)
    with pytest.raises(fmubuild.BuildError, match="N_NODE = 0 must be an integer >= 1"):
        fmubuild.build_variant("Network", {**dims, "N_NODE": 0}, res)
    # a feeder may have no PV site (a size of 0), not fewer
    with pytest.raises(fmubuild.BuildError, match="N_PV = -1 must be an integer >= 0"):
        fmubuild.build_variant("Network", {**dims, "N_PV": -1}, res)


# ------------------------------------------------------------------ against pandapower

SCENARIOS = {
    "cigre_mv": ROOT / "scenarios" / "feeders" / "cigre_mv_restoration.toml",
    "mv_oberrhein": ROOT / "scenarios" / "feeders" / "mv_oberrhein_restoration.toml",
}


def _topologies(name):
    from orchestrator.analysis import ffc
    from orchestrator.microgrid import builder, scenario

    scn = scenario.load(SCENARIOS[name])
    model = builder.microgrid_of(scn)
    start = builder.start_topology(model, scn.start_topology)
    states = [start] + [a for _, a in ffc.operation_states(model, start, scn.operations)]
    return scn, model, states


def _network_steady_state(model, states):
    """The Network FMU of the feeder, given the DG Norton sources of the shared power flow
    of a topology: its node voltages (pu)."""
    from fmi_driver import OK, Driver

    from orchestrator.microgrid import builder

    path = builder.unit_fmu(model, "Network")
    pf = builder.operating_point(model, states)
    g, b = nw.default_norton_admittances(model)
    i_n = nw.norton_currents(model, pf, g, b)
    start = {f"G_N[{k + 1}]": float(g[k]) for k in range(len(model.dgs))}
    start |= {f"B_N[{k + 1}]": float(b[k]) for k in range(len(model.dgs))}
    start |= {f"I_re[{k + 1}]": float(i_n[k].real) for k in range(len(model.dgs))}
    start |= {f"I_im[{k + 1}]": float(i_n[k].imag) for k in range(len(model.dgs))}
    start |= {f"P_pv[{k + 1}]": site.p_nom for k, site in enumerate(model.pv)}
    start |= {f"sw[{k + 1}]": bool(c) for k, c in enumerate(states)}
    d = Driver(path, "CS")
    try:
        assert d.ok, d.messages
        assert d.init(start) == OK, d.last_error()
        vmag = np.array([d.get(f"Vmag[{k + 1}]") for k in range(len(model.nodes))])
    finally:
        d.free()
    return vmag, pf


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_network_fmu_matches_pandapower_on_every_topology(name):
    """The Network FMU built for the feeder against pandapower's power flow of the same
    topology, the DGs holding the |V| and P of the shared power flow (max |dV| <= 1e-6)."""
    scn, model, states = _topologies(name)
    worst = 0.0
    for closed in states:
        vmag, pf = _network_steady_state(model, closed)
        setpoints = {
            d.name: (float(pf.p_dg[k]), float(abs(pf.v[model.node_index()[d.node]])))
            for k, d in enumerate(model.dgs)
        }
        net = nw.to_pandapower(model, closed, setpoints, p_pv=[s.p_nom for s in model.pv])
        # pandapower's mismatch tolerance is in MVA: 1e-9 pu of this feeder's base
        ref = nw.solve_pandapower(model, net, False, tolerance_mva=1e-9 * model.s_base_mva)
        dv = float(np.max(np.abs(vmag - np.abs(ref.v))))
        worst = max(worst, dv)
        assert dv <= 1e-6, f"{name}: topology {closed}: max |dV| = {dv:.3g} pu"
    print(f"{name}: {len(states)} topologies, max |dV| FMU vs pandapower {worst:.3g} pu")


# ------------------------------------------------------------------ co-simulation


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_flat_run_stays_flat(name):
    """No operation for 20 s: the COI frequency stays within 1e-6 Hz of f0."""
    from orchestrator.analysis import ffc
    from orchestrator.microgrid import scenario

    scn = scenario.load(SCENARIOS[name]).with_changes(
        case=2, operations=(), stop_time=20.0, record=("sup.df",)
    )
    r = ffc.run_with_ffcs(scn)
    assert r.ok, r.error
    f0 = 50.0
    worst = float(np.max(np.abs(r.data["sup.df"].to_numpy()))) * f0
    print(f"{name}: flat 20 s, max |df| = {worst:.3g} Hz")
    assert worst < 1e-6


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_the_ffc_cuts_the_frequency_deviation(name):
    """The first restoring operation of each example (a tie closing that picks load up),
    case 1 against case 2: the FFC cuts df_pk (run to 7 s after the operation)."""
    from orchestrator.analysis import ffc
    from orchestrator.microgrid import metrics, scenario

    base = scenario.load(SCENARIOS[name])
    op = base.operations[0]
    out = {}
    for case in (1, 2):
        scn = base.with_changes(case=case, operations=(op,), stop_time=op.time + 7.0)
        r = ffc.run_with_ffcs(scn)
        assert r.ok, r.error
        out[case] = metrics.compute(r.data, f0=50.0, operations=[op.time])["df_pk"]
    cut = 1 - out[1] / out[2]
    print(f"{name}: df_pk case 2 {out[2]:.4g} Hz, case 1 {out[1]:.4g} Hz, cut {cut:.1%}")
    assert cut > 0.5


@pytest.mark.parametrize(
    "edit, message",
    [
        (
            lambda t: t.replace('bus = "Bus 14"', 'bus = "Bus 99"'),
            "'Bus 99' is not a bus of the feeder",
        ),
        (lambda t: t.replace('name = "S3"', 'name = "S9"'), "0 pandapower switches are named 'S9'"),
        (
            lambda t: t.replace(
                'buses = ["Bus 4", "Bus 5", "Bus 6"]', 'buses = ["Bus 4", "Bus 3"]'
            ),
            "bus 3 'Bus 3' is already in area F1",
        ),
        (
            lambda t: t.replace('bus = "Bus 14"', 'bus = "Bus 5"').replace(
                'line = "Line 3-4"', 'line = "Line 4-5"\n[[fault]]\nline = "Line 5-6"'
            ),
            "4th [[dg]] (IG2) bus: bus 5 'Bus 5' is isolated",
        ),
    ],
    ids=["unknown bus", "unknown switch", "overlapping areas", "isolated DG"],
)
def test_cli_names_the_element_of_a_bad_microgrid_file(tmp_path, capsys, edit, message):
    """``mgcosim run`` on a scenario whose microgrid file is bad: one line naming the
    element, exit code 2."""
    from orchestrator.cli import main as cli_main

    text = EXAMPLES["cigre_mv"].read_text()
    bad = edit(text)
    assert bad != text
    (tmp_path / "mg.toml").write_text(bad)
    scn = tmp_path / "scn.toml"
    scn.write_text(
        'name = "bad"\nmicrogrid = "mg.toml"\nstop_time = 1.0\n'
        '[[operation]]\ntime = 0.5\nswitch = "S3"\naction = "close"\n'
    )
    assert cli_main(["run", str(scn), "--out", str(tmp_path / "o"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and message in err and "mg.toml" in err, err


def test_ssp_export_of_a_feeder_runs_as_mgcosim_run(tmp_path):
    """The SSP export of a feeder scenario carries the FMUs sized for that feeder: our master
    on the exported SSD (Jacobi, no extrapolation, as an SSP importer runs it) gives the COI
    frequency of ``mgcosim run`` with the same algorithm, bit for bit."""
    from orchestrator.analysis import ffc
    from orchestrator.cosim import interop
    from orchestrator.microgrid import scenario
    from orchestrator.studies import export

    base = scenario.load(SCENARIOS["cigre_mv"])
    scn = base.with_changes(
        case=2,
        stop_time=6.0,
        operations=base.operations[:1],
        ordering="jacobi",
        extrapolation="none",
        decimation=1,
        record=("sup.f_coi",),
    )
    ssd = export.export_ssp(scn, tmp_path / "ssp")
    comps, conns, step = interop.load_ssp(ssd)
    assert {c.name for c in comps} >= {"net", "sup"}
    events = interop.read_events(tmp_path / "ssp" / interop.EVENTS_FILE)
    ours = interop.run_master(comps, conns, step, scn.stop_time, events)
    run = ffc.run_with_ffcs(scn)
    assert ours.ok and run.ok, (ours.error, run.error)
    np.testing.assert_array_equal(
        ours.data["sup.f_coi"].to_numpy(), run.data["sup.f_coi"].to_numpy()
    )


def test_a_sweep_runs_a_feeder_scenario(tmp_path):
    """``mgcosim sweep`` over a feeder scenario: cases 1 and 2 of the CIGRE MV restoration
    (cut to its first operation); the summary's df_pk (in Hz of the feeder's 50 Hz) is that
    of the same runs made one by one."""
    from orchestrator.analysis import ffc
    from orchestrator.microgrid import metrics, scenario
    from orchestrator.studies.sweep import SweepSpec, run_sweep

    base = scenario.load(SCENARIOS["cigre_mv"])
    base = base.with_changes(operations=base.operations[:1], stop_time=8.0)
    summary = run_sweep(SweepSpec(base, grid={"case": [1, 2]}), tmp_path / "out", workers=2)
    assert list(summary["status"]) == ["ok", "ok"]
    for case, df_pk in zip(summary["case"], summary["df_pk"], strict=True):
        r = ffc.run_with_ffcs(base.with_changes(case=int(case)))
        ops = [op.time for op in base.operations]
        assert df_pk == pytest.approx(
            metrics.compute(r.data, f0=50.0, operations=ops)["df_pk"], rel=1e-12
        )
