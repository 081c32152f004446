"""A standard feeder as a user has it, without hand edits (orchestrator/microgrid/feeder.py).

One test per thing a user of ``pandapower.networks`` met: islanding of any external grid,
out-of-service lines as ties, feeders without PV, switches or IGs, the DGs' per-unit filter,
the IGs' voltage-control mode, the results' tables, and one format for every problem of a
microgrid file.  References: pandapower's own tables of the same network, Table II's
per-unit filter computed here from its physical values, the FMUs' own start values.
"""

from __future__ import annotations

import copy
import math
import re
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from orchestrator.cosim.files import loads_toml
from orchestrator.microgrid import feeder
from orchestrator.microgrid import network as nw

ROOT = Path(__file__).resolve().parents[2]
FEEDERS = ROOT / "scenarios" / "feeders"
warnings.filterwarnings("ignore", message=".*numba.*")


def _pn(name, **kw):
    import pandapower.networks as pn

    return getattr(pn, name)(**kw)


# ------------------------------------------------------------------ 1. islanding


def test_an_ext_grid_behind_a_line_is_islanded_with_a_note():
    """case33bw: the external grid sits on bus 0, which feeds bus 1 through line 0; the
    island is buses 1-32 and the note names what was left out."""
    net = _pn("case33bw")
    doc = {"dg": [{"bus": 1, "kind": "SG", "s_rated_mva": 5.5}]}
    mg = feeder.from_pandapower(net, doc, "c33.toml")
    ids = [n.id for n in mg.model.nodes]
    assert ids == [f"b{b}" for b in net.bus.index if b != 0]
    assert "L0" not in {b.name for b in mg.model.branches}
    # the loads of the island are pandapower's (bus 0 carries none)
    p = sum(n.p0 for n in mg.model.nodes) * mg.model.s_base_mva
    assert p == pytest.approx(net.load.p_mw.sum(), rel=1e-12)
    note = " ".join(mg.notes)
    assert "ext_grid 0" in note and "bus 0 (12.66 kV)" in note and "line 0" in note, note


def test_a_dg_on_the_ext_grid_bus_replaces_it():
    net = _pn("case33bw")
    doc = {"dg": [{"name": "SG1", "bus": 0, "kind": "SG", "s_rated_mva": 5.5}]}
    mg = feeder.from_pandapower(net, doc, "c33.toml")
    assert len(mg.model.nodes) == 33 and "L0" in {b.name for b in mg.model.branches}
    assert any("SG1 replaces ext_grid 0" in n for n in mg.notes), mg.notes


def test_an_ext_grid_behind_breakers_and_transformers_is_islanded():
    """CIGRE LV: the 20 kV Bus 0 (external grid) feeds R0, I0, C0 through bus-bus breakers
    and each of them an LV feeder through a transformer: every 20 kV bus goes."""
    mg = feeder.load(FEEDERS / "cigre_lv.toml")
    net = _pn("create_cigre_network_lv")
    lv = [f"b{b}" for b in net.bus.index if net.bus.at[b, "vn_kv"] == 0.4]
    assert [n.id for n in mg.model.nodes] == lv
    note = " ".join(mg.notes)
    assert "trafo 0, 1, 2" in note and "switch 0, 1, 2" in note, note


# ------------------------------------------------------------------ 2. ties


def _cigre_mv_with_s2_out_of_service():
    """CIGRE MV with the tie S2 (line 6-7) as a reconfiguration study has it: the line out
    of service, no switch."""
    net = _pn("create_cigre_network_mv", with_der="pv_wind")
    s2 = net.switch.index[net.switch["name"] == "S2"]
    line = int(net.switch.at[s2[0], "element"])
    net.switch = net.switch[~((net.switch.et == "l") & (net.switch.element == line))]
    net.line.at[line, "in_service"] = False
    return net, line


def _cigre_doc():
    doc = loads_toml((FEEDERS / "cigre_mv.toml").read_text())
    doc["switch"] = [s for s in doc["switch"] if s["name"] != "S2"]
    return doc


def test_an_out_of_service_line_declared_as_a_switch_is_a_tie():
    net, line = _cigre_mv_with_s2_out_of_service()
    doc = _cigre_doc()
    doc["switch"].append({"line": line, "id": "S2", "kind": "tie"})
    model = feeder.from_pandapower(net, doc, "mg.toml").model
    sw = {s.name: s for s in model.switches}
    assert sw["S2"].branch == f"L{line}" and not sw["S2"].initial_closed
    k = [s.name for s in model.switches].index("S2")
    states = list(model.initial_switch_states())
    br = model.branch_index()[f"L{line}"]
    assert not nw.conducting_branches(model, states)[br]
    states[k] = True  # closing the tie puts the line in service
    assert nw.conducting_branches(model, states)[br]


def test_the_feeders_own_tie_lines_become_its_ties():
    """Undeclared normally-open points (an out-of-service line, an open line switch) are
    open tie switches named after the line or the pandapower switch."""
    net, line = _cigre_mv_with_s2_out_of_service()
    model = feeder.from_pandapower(net, _cigre_doc(), "mg.toml").model
    sw = {s.branch: s for s in model.switches}
    name = net.line.at[line, "name"].replace(" ", "_")
    assert sw[f"L{line}"].name == name and sw[f"L{line}"].kind == "tie"
    assert not sw[f"L{line}"].initial_closed
    c33 = feeder.load(FEEDERS / "case33bw.toml").model
    assert {s.branch for s in c33.switches} == {f"L{k}" for k in range(32, 37)}
    assert {s.name for s in c33.switches} == {"L32", "L33", "TIE", "L35", "L36"}
    # an open pandapower switch: named after it (S2, not its closed unnamed partner)
    net = _pn("create_cigre_network_mv", with_der="pv_wind")
    doc = _cigre_doc()
    model = feeder.from_pandapower(net, doc, "mg.toml").model
    assert {s.name: s.initial_closed for s in model.switches}["S2"] is False


# ------------------------------------------------------------------ 3. sizes of 0


def test_a_feeder_without_pv_switch_area_or_ig_runs(tmp_path):
    """One SG on a four-load LV branch, from a file of five lines: no PV site, no switch,
    no load area, no IG.  A 1 s flat run stays at f0."""
    from orchestrator.analysis import ffc
    from orchestrator.microgrid import builder, scenario

    (tmp_path / "p4.toml").write_text(
        '[network]\npandapower = "panda_four_load_branch"\n'
        '[[dg]]\nbus = 1\nkind = "SG"\ns_rated_mva = 0.2\n'
    )
    scn = scenario.Scenario(
        name="flat", case=2, stop_time=1.0, record=("sup.df",), microgrid=str(tmp_path / "p4.toml")
    )
    model = builder.microgrid_of(scn)
    assert not model.pv and not model.switches and not model.areas
    assert [d.kind for d in model.dgs] == ["synchronous"]
    r = ffc.run_with_ffcs(scn)
    assert r.ok, r.error
    assert float(np.max(np.abs(r.data["sup.df"].to_numpy()))) < 1e-9


def test_fmus_of_a_size_of_0_have_no_such_variables_in_either_fmi_version(tmp_path):
    """The Network without switches, PV sites and load areas and the Supervisor without IGs,
    built as FMI 2.0 and FMI 3.0: no sw, P_pv, energized, beta, gamma or H_* variable (not
    an empty one); both versions valid; the Network's voltages are the power flow's and the
    Supervisor's SG outputs equal in both versions."""
    from fmi_driver import OK, driver
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    from orchestrator.cosim import fmubuild
    from orchestrator.microgrid import builder

    doc = {"dg": [{"bus": 1, "kind": "SG", "s_rated_mva": 0.2}]}
    model = feeder.from_pandapower(_pn("panda_four_load_branch"), doc, "p4.toml").model
    pf = builder.operating_point(model, ())
    g, b = nw.default_norton_admittances(model)
    i_n = nw.norton_currents(model, pf, g, b)
    res = {"network.txt": nw.format_resource(model).encode()}
    dims = {"N_NODE": len(model.nodes), "N_SW": 0, "N_DG": 1, "N_AREA": 0, "N_PV": 0}
    sup_in = {"alpha[1]": 1.0, "M[1]": 2.0, "S_rated[1]": 0.2, "omega[1]": 1.001}
    out = {}
    for v in (2, 3):
        net_fmu = fmubuild.build_variant("Network", dims, res, fmi_version=v)
        sup_fmu = fmubuild.build_variant("Supervisor", {"G": 1, "I": 0}, fmi_version=v)
        for fmu, gone in (
            (net_fmu, ("sw", "P_pv", "energized")),
            (sup_fmu, ("beta", "gamma", "H_num", "H_den", "xH", "dFR_ig", "sfc_ig")),
        ):
            assert validate_fmu(str(fmu)) == [], fmu
            names = {x.name.split("[")[0] for x in read_model_description(str(fmu)).modelVariables}
            assert not names & set(gone), names & set(gone)
        d = driver(v, net_fmu)
        try:
            start = {"G_N[1]": float(g[0]), "B_N[1]": float(b[0])}
            start |= {"I_re[1]": float(i_n[0].real), "I_im[1]": float(i_n[0].imag)}
            assert d.init(start) == OK, d.last_error()
            vmag = [d.get(f"Vmag[{k + 1}]") for k in range(len(model.nodes))]
        finally:
            d.free()
        np.testing.assert_allclose(vmag, np.abs(pf.v), atol=1e-9)
        d = driver(v, sup_fmu)
        try:
            assert d.init(sup_in) == OK, d.last_error()
            for k in range(50):  # 0.5 s: a few SFC samples
                assert d.step(k * 1e-2, 1e-2) == OK, d.last_error()
            out[v] = [d.get(n) for n in ("f_coi", "sfc_sg[1]", "dFR_sg[1]")]
        finally:
            d.free()
    assert out[2] == out[3] and out[2][1] < 0, out


# ------------------------------------------------------------------ 4. per-unit filter


def test_an_igs_filter_is_table_ii_per_unit_on_its_own_rating():
    """IGs without R_f, L_f of their own on a 20 kV, 50 Hz feeder: the FMU's own per-unit
    filter (X_fpu, R_fpu) is Table II's, 0.05 H and 1.22 ohm at 0.31 MVA, 4.8 kV, 60 Hz."""
    from fmi_driver import OK, Driver

    from orchestrator.cosim import fmus
    from orchestrator.microgrid import builder

    doc = loads_toml((FEEDERS / "cigre_mv.toml").read_text())
    for d in doc["dg"]:
        d.pop("parameters", None)
    net = _pn("create_cigre_network_mv", with_der="pv_wind")
    model = feeder.from_pandapower(net, doc, "mg.toml").model
    pf = builder.operating_point(model, model.initial_switch_states())
    z_b = 4.8**2 / 0.31
    x_ref, r_ref = 2 * math.pi * 60 * 0.05 / z_b, 1.22 / z_b
    igs = [u for u in builder.dg_units(model, pf) if u[1] == "InverterGenerator"]
    assert len(igs) == 2
    for _, kind, start in igs:
        d = Driver(fmus.fmu_path(kind), "CS")
        try:
            assert d.init(start) == OK, d.last_error()
            assert d.get("X_fpu") == pytest.approx(x_ref, rel=1e-12)
            assert d.get("R_fpu") == pytest.approx(r_ref, rel=1e-12)
        finally:
            d.free()
    # ohms and henries only as an override
    doc["dg"][2]["parameters"] = {"R_f": 2.0}
    model = feeder.from_pandapower(net, doc, "mg.toml").model
    ig1 = next(u for u in builder.dg_units(model, pf) if u[0] == "ig1")
    assert ig1[2]["R_f"] == 2.0


# ------------------------------------------------------------------ 5. voltage control


def test_an_ig_in_mode_pv_holds_its_voltage_after_a_switching(tmp_path):
    """CIGRE MV, S3 closes at 0.5 s (Bus 4-6 restored, the voltages fall): IG1 in mode PV
    gets the PI voltage control (Table II's K_pV, and K_iV = 200 /s: with Table II's 10 /s
    the loop takes about 7 s on this stiff feeder, docs/feeders.md) and brings its |V| back;
    IG2 in mode PQ holds its Q and its |V| stays low."""
    from orchestrator.analysis import ffc
    from orchestrator.cosim import fmus
    from orchestrator.microgrid import builder, scenario

    text = (FEEDERS / "cigre_mv.toml").read_text()
    text = text.replace(
        'bus = "Bus 7"', 'bus = "Bus 7"\nmode = "PV"\nparameters = { K_iV = 200.0 }'
    )
    (tmp_path / "mg.toml").write_text(text)
    model = feeder.load(tmp_path / "mg.toml").model
    table = fmus.start_values("InverterGenerator", "parameter")
    pf = builder.operating_point(model, model.initial_switch_states())
    units = {u[0]: u[2] for u in builder.dg_units(model, pf)}
    assert (units["ig1"]["K_pV"], units["ig1"]["K_iV"]) == (table["K_pV"], 200.0)
    assert (units["ig2"]["K_pV"], units["ig2"]["K_iV"]) == (0.0, 0.0)
    scn = scenario.Scenario(
        name="pv",
        case=2,
        stop_time=4.0,
        operations=(scenario.Operation(0.5, "S3", "close"),),
        record=("ig1.V_t", "ig2.V_t", "ig2.Q_IG"),
        microgrid=str(tmp_path / "mg.toml"),
    )
    r = ffc.run_with_ffcs(scn)
    assert r.ok, r.error
    d = r.data
    dv1 = d["ig1.V_t"].iloc[-1] - d["ig1.V_t"].iloc[0]
    dv2 = d["ig2.V_t"].iloc[-1] - d["ig2.V_t"].iloc[0]
    print(f"|V| change at 4 s: IG1 (PV) {dv1:.2e}, IG2 (PQ) {dv2:.2e} pu")
    assert abs(dv1) < 2e-4 and abs(dv2) > 2e-3
    q2 = d["ig2.Q_IG"].to_numpy()
    assert abs(q2[-1] - q2[0]) < 1e-4 * abs(q2[0])


# ------------------------------------------------------------------ 6. results


def test_the_results_map_nodes_to_buses_record_hz_and_each_operating_point(tmp_path):
    from orchestrator.microgrid import builder, scenario
    from orchestrator.studies import runner

    base = scenario.load(FEEDERS / "cigre_mv_restoration.toml")
    scn = base.with_changes(
        case=2, stop_time=1.0, operations=(scenario.Operation(0.5, "S3", "close"),)
    )
    runner.run_to_folder(scn, tmp_path, progress=False)
    net = _pn("create_cigre_network_mv", with_der="pv_wind")
    nodes = pd.read_csv(tmp_path / "nodes.csv")
    kept = [b for b in net.bus.index if net.bus.at[b, "vn_kv"] == 20.0]
    assert list(nodes["bus"]) == kept
    assert list(nodes["name"]) == [net.bus.at[b, "name"] for b in kept]
    assert list(nodes["column"]) == [f"net.Vmag[{k}]" for k in range(1, len(kept) + 1)]
    res = pd.read_parquet(tmp_path / "results.parquet").set_index("time")
    assert set(nodes["column"]) <= set(res.columns)
    np.testing.assert_allclose(res["sup.f_coi_Hz"], res["sup.f_coi"] * 50.0, rtol=1e-15)
    ops = pd.read_csv(tmp_path / "operating_points.csv")
    model = builder.microgrid_of(scn)
    assert len(ops) == 2 * len(model.dgs)
    states = [model.initial_switch_states()]
    k = [s.name for s in model.switches].index("S3")
    states.append(tuple(c or j == k for j, c in enumerate(states[0])))
    for topo, closed in enumerate(states):
        pf = nw.shared_power_flow(model, closed)
        rows = ops[ops["topology"] == topo]
        idx = model.node_index()
        np.testing.assert_allclose(
            rows["V_pu"], [abs(pf.v[idx[d.node]]) for d in model.dgs], rtol=1e-9
        )
        np.testing.assert_allclose(rows["P_MW"], pf.p_dg * model.s_base_mva, rtol=1e-9)
        np.testing.assert_allclose(rows["Q_Mvar"], pf.q_dg * model.s_base_mva, rtol=1e-9)
        assert list(rows["bus_name"]) == ["Bus 1", "Bus 12", "Bus 7", "Bus 14"]
    assert list(ops["operation"].unique()) == ["start", "close S3"]
    # the run's values at the end of each topology: the Vmag column of the DG's node
    start_rows = ops[ops["topology"] == 0]
    col = nodes.loc[nodes["name"] == "Bus 7", "column"].iloc[0]
    t_run = start_rows["t_run"].iloc[2]
    assert t_run < 0.5 and start_rows["V_run"].iloc[2] == pytest.approx(res.loc[t_run, col])


# ------------------------------------------------------------------ 7. messages

#: one line: the file, the element, the problem, then what to do in parentheses
MESSAGE = re.compile(r"^mg\.toml: [^:]+: [^\n]+ \([^\n]+\)$")

EDITS = [
    (
        "DG on a de-energized bus",
        lambda t: t.replace('bus = "Bus 14"', 'bus = "Bus 5"'),
        "4th [[dg]] (IG2) bus: bus 5 'Bus 5' is not connected to SG1's island",
    ),
    (
        "unknown bus, 2nd DG",
        lambda t: t.replace('bus = "Bus 12"', 'bus = "Bus 99"'),
        "2nd [[dg]] (SG2) bus: 'Bus 99' is not a bus of the feeder",
    ),
    (
        "TOML syntax",
        lambda t: t.replace('name = "S2"', 'name = "S2'),
        "mg.toml: not valid TOML",
    ),
    (
        "unknown switch",
        lambda t: t.replace('name = "S3"', 'name = "S9"'),
        "3rd [[switch]] (S9) name: 0 pandapower switches are named 'S9'",
    ),
    (
        "unknown field",
        lambda t: t.replace('kind = "SG"', 'knd = "SG"', 1),
        "1st [[dg]] (SG1): unknown field 'knd'",
    ),
    (
        "unknown FMU parameter",
        lambda t: t.replace("s_rated_mva = 25.0", "s_rated_mva = 25.0\nparameters = { H = 4 }", 1),
        "1st [[dg]] (SG1) parameters.H: is not a parameter of the SynchronousGenerator FMU",
    ),
    (
        "ratings too small",
        lambda t: t.replace("s_rated_mva = 25.0", "s_rated_mva = 2.0"),
        "its share of the island's load at t = 0 is",
    ),
    (
        "no SG",
        lambda t: t.replace('kind = "SG"', 'kind = "IG"'),
        "[[dg]]: no SG",
    ),
    (
        "name too long",
        lambda t: t.replace('name = "cigre_mv"', f'name = "cigre_mv_{"x" * 30}"'),
        f"top level name: 'cigre_mv_{'x' * 30}' is not a valid name",
    ),
    (
        "seed not an integer",
        lambda t: t.replace("[network]\n", "[network]\nseed = 1.5\n"),
        "[network] seed: 1.5 is not an integer from 0 to 2**32 - 1",
    ),
]


@pytest.mark.parametrize("what, edit, message", EDITS, ids=[e[0] for e in EDITS])
def test_every_problem_is_found_when_the_file_is_read_in_one_format(tmp_path, what, edit, message):
    text = (FEEDERS / "cigre_mv.toml").read_text()
    bad = edit(text)
    assert bad != text
    (tmp_path / "mg.toml").write_text(bad)
    with pytest.raises(feeder.FeederError) as exc:
        feeder.load(tmp_path / "mg.toml")
    msg = str(exc.value)
    assert message in msg, msg
    assert MESSAGE.match(msg), msg


def test_a_file_stem_that_is_no_valid_name_needs_a_name_field(tmp_path):
    """The model's name defaults to the file's stem; one the Network FMU cannot carry is
    found when the file is read, not when the FMU starts."""
    text = (FEEDERS / "cigre_mv.toml").read_text().replace('name = "cigre_mv"\n', "")
    path = tmp_path / f"cigre_mv_{'x' * 30}.toml"
    path.write_text(text)
    with pytest.raises(feeder.FeederError) as exc:
        feeder.load(path)
    msg = str(exc.value)
    assert msg.startswith(f"{path.name}: top level name: 'cigre_mv_{'x' * 30}' (the file's stem"), (
        msg
    )
    assert 'write name = "..."' in msg


def test_a_scenario_names_its_microgrid_file_as_the_other_messages_do(tmp_path):
    """Through a scenario (which holds the file's absolute path) a syntax error names the
    file as every other problem does, not by its absolute path."""
    from orchestrator.microgrid import builder, scenario

    text = (FEEDERS / "cigre_mv.toml").read_text().replace('name = "S2"', 'name = "S2')
    (tmp_path / "mg.toml").write_text(text)
    (tmp_path / "scn.toml").write_text('name = "x"\nmicrogrid = "mg.toml"\n')
    scn = scenario.load(tmp_path / "scn.toml")
    with pytest.raises(scenario.ScenarioError) as exc:
        builder.microgrid_of(scn)
    assert str(exc.value).startswith("mg.toml: not valid TOML"), str(exc.value)
    assert str(tmp_path) not in str(exc.value)


def test_a_network_element_is_named_by_its_pandapower_table_index_and_name():
    net = copy.deepcopy(_pn("create_cigre_network_mv", with_der="pv_wind"))
    net.sgen.loc[0, "q_mvar"] = 0.01
    doc = loads_toml((FEEDERS / "cigre_mv.toml").read_text())
    with pytest.raises(feeder.FeederError) as exc:
        feeder.from_pandapower(net, doc, "mg.toml")
    msg = str(exc.value)
    assert msg.startswith("mg.toml: sgen 0 'PV 3' at bus 3 'Bus 3': reactive power"), msg
    assert MESSAGE.match(msg), msg
