"""Every distribution feeder of pandapower.networks as a microgrid, against pandapower itself.

Each microgrid file of ``scenarios/feeders/`` (one per distribution network that
``pandapower.networks`` ships, docs/feeders.md) is read by the builder; the Network FMU
built for it, given the DGs' Norton sources of the shared power flow of a topology, is
compared with pandapower's ``runpp`` of the same islanded network built here from the
pandapower network itself (not from the microgrid's model): the upstream grid dropped with
pandapower's own ``toolbox.drop_buses`` (every external-grid bus and every bus off the DGs'
voltage level), the file's faults and tie lines applied to pandapower's lines, a generator
at each DG bus holding the P and |V| of that power flow.  Topologies: the start and the
state after closing, in file order, each ``[[switch]]`` that is open.  Tolerance: 1e-8 pu.

Each pandapower network is built once per session (the Kerber networks take seconds); each
feeder's Network FMU is compiled once and cached by content.
"""

from __future__ import annotations

import copy
import random
import warnings
from functools import cache
from pathlib import Path

import numpy as np
import pytest

from orchestrator.cosim.files import loads_toml
from orchestrator.microgrid import builder, feeder
from orchestrator.microgrid import network as nw

ROOT = Path(__file__).resolve().parents[2]
FEEDERS = ROOT / "scenarios" / "feeders"
#: the microgrid files (the scenario files beside them have no [network])
FILES = sorted(p for p in FEEDERS.glob("*.toml") if "[network]" in p.read_text())
warnings.filterwarnings("ignore", message=".*numba.*")


@cache
def _doc(path: Path) -> dict:
    return loads_toml(path.read_text())


@cache
def _source_net(path: Path):
    """The pandapower network of a microgrid file; the Kerber networks draw their branch-out
    cables with Python's random, seeded as the file says (default 0)."""
    import pandapower.networks as pn

    spec = _doc(path)["network"]
    state = random.getstate()
    random.seed(spec.get("seed", 0))
    try:
        return getattr(pn, spec["pandapower"])(**spec.get("kwargs", {}))
    finally:
        random.setstate(state)


def _index(table, ref) -> int:
    """A file's reference to a bus or line: its pandapower index, or its unique name."""
    if isinstance(ref, int):
        return ref
    hits = table.index[table["name"] == ref]
    assert len(hits) == 1, ref
    return int(hits[0])


def _bus(net, ref) -> int:
    return _index(net.bus, ref)


def _line(net, ref) -> int:
    return _index(net.line, ref)


@cache
def _user_net(path: Path):
    """The source network with the file's own tie lines added (out of service), and the
    pandapower line of each [[switch]] table in file order."""
    import pandapower as pp

    net = copy.deepcopy(_source_net(path))
    lines = []
    for s in _doc(path).get("switch", []):
        if "from_bus" in s:
            a, b = _bus(net, s["from_bus"]), _bus(net, s["to_bus"])
            if "std_type" in s:
                ln = pp.create_line(net, a, b, s["length_km"], s["std_type"], in_service=False)
            else:
                src = net.line.loc[_line(net, s["like"])]
                ln = pp.create_line_from_parameters(
                    net, a, b, s["length_km"], src.r_ohm_per_km, src.x_ohm_per_km,
                    src.c_nf_per_km, src.max_i_ka, in_service=False,
                )  # fmt: skip
        elif "line" in s:
            ln = _line(net, s["line"])
        elif "element" in s:
            ln = int(s["element"])
        else:
            hits = net.switch[(net.switch.et == "l") & (net.switch["name"] == s["name"])]
            assert len(hits) == 1, s["name"]
            ln = int(hits.element.iloc[0])
        lines.append(int(ln))
    return net, tuple(lines)


@cache
def _model(path: Path) -> nw.NetworkModel:
    doc = {"name": path.stem, **_doc(path)}
    return feeder.from_pandapower(copy.deepcopy(_source_net(path)), doc, path.name).model


def _reference(path: Path, model, closed, pf):
    """pandapower's power flow of the islanded network of ``path`` in one topology."""
    import pandapower as pp

    doc = _doc(path)
    net = copy.deepcopy(_user_net(path)[0])
    dg_buses = [_bus(net, d["bus"]) for d in doc["dg"]]
    level = float(net.bus.at[dg_buses[0], "vn_kv"])
    upstream = set(net.ext_grid.bus) - set(dg_buses)
    upstream |= set(net.bus.index[net.bus.vn_kv != level])
    pp.toolbox.drop_buses(net, sorted(upstream))
    for tab in ("ext_grid", "sgen", "gen"):
        net[tab] = net[tab][~net[tab].bus.isin(dg_buses)]
    faulted = {_line(net, f["line"]) for f in doc.get("fault", [])}
    # the switch states: each model switch is on line L<index>
    for s, c in zip(model.switches, closed, strict=True):
        ln = int(s.branch[1:])
        net.line.at[ln, "in_service"] = bool(c)
        net.switch.loc[(net.switch.et == "l") & (net.switch.element == ln), "closed"] = True
    for ln in faulted:
        net.line.at[ln, "in_service"] = False
    if "zip" in doc["network"]:
        z, i, _ = doc["network"]["zip"]
        for col, v in (("const_z", z), ("const_i", i)):
            net.load[f"{col}_p_percent"] = 100 * v
            net.load[f"{col}_q_percent"] = 100 * v
    # pandapower applies a bus's ZIP shares to its net load: each PV on a bus of its own,
    # behind 1e-6 pu of pandapower's base (its loss |I|^2 z moves the voltages by about 1e-9
    # pu on an LV feeder; a z of 1e-9 pu leaves a rounding of 1e-7 MVA in the mismatch, over
    # the tolerance)
    z_aux = 1e-6 * level**2 / net.sn_mva
    for sg in net.sgen.index:
        aux = pp.create_bus(net, vn_kv=level)
        bus = net.sgen.at[sg, "bus"]
        pp.create_line_from_parameters(net, bus, aux, 1.0, z_aux, z_aux, 0, 1)
        net.sgen.at[sg, "bus"] = aux
    idx = model.node_index()
    for k, d in enumerate(model.dgs):
        v = abs(pf.v[idx[d.node]])
        pp.create_gen(
            net, int(d.node[1:]), p_mw=pf.p_dg[k] * model.s_base_mva, vm_pu=v, slack=k == 0
        )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pp.runpp(net, numba=False, init="flat", tolerance_mva=1e-9, max_iteration=50)
    return net


def _network_fmu(model, closed, pf) -> np.ndarray:
    """The Network FMU of the feeder, given the DGs' Norton sources of the power flow ``pf``
    of a topology: its node voltages (pu)."""
    from fmi_driver import OK, Driver

    g, b = nw.default_norton_admittances(model)
    i_n = nw.norton_currents(model, pf, g, b)
    n_dg = len(model.dgs)
    start = {f"G_N[{k + 1}]": float(g[k]) for k in range(n_dg)}
    start |= {f"B_N[{k + 1}]": float(b[k]) for k in range(n_dg)}
    start |= {f"I_re[{k + 1}]": float(i_n[k].real) for k in range(n_dg)}
    start |= {f"I_im[{k + 1}]": float(i_n[k].imag) for k in range(n_dg)}
    start |= {f"P_pv[{k + 1}]": site.p_nom for k, site in enumerate(model.pv)}
    start |= {f"sw[{k + 1}]": bool(c) for k, c in enumerate(closed)}
    d = Driver(builder.unit_fmu(model, "Network"), "CS")
    try:
        assert d.ok, d.messages
        assert d.init(start) == OK, d.last_error()
        return np.array([d.get(f"Vmag[{k + 1}]") for k in range(len(model.nodes))])
    finally:
        d.free()


def _topologies(path: Path, model):
    """The start, then each [[switch]] of the file that is open closed in turn."""
    k_of_line = {int(s.branch[1:]): k for k, s in enumerate(model.switches)}
    states = [model.initial_switch_states()]
    for ln in _user_net(path)[1]:
        k = k_of_line[ln]
        if not states[-1][k]:
            states.append(tuple(c or j == k for j, c in enumerate(states[-1])))
    return states


def _pandapower_voltages(ref, model) -> np.ndarray:
    """pandapower's |V| at the model's nodes (node b<k> is bus k); NaN where de-energized."""
    return ref.res_bus.vm_pu.reindex([int(n.id[1:]) for n in model.nodes]).to_numpy()


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_the_network_fmu_of_every_shipped_feeder_matches_pandapower(path):
    model = _model(path)
    worst = 0.0
    states = _topologies(path, model)
    assert len(states) >= 2, "each file closes at least one tie"
    for closed in states:
        pf = builder.operating_point(model, closed)
        vmag = _network_fmu(model, closed, pf)
        v_pp = _pandapower_voltages(_reference(path, model, closed, pf), model)
        live = np.isfinite(v_pp)
        # de-energized in pandapower (NaN) exactly where the FMU has 0
        np.testing.assert_array_equal(live, vmag > 0)
        dv = float(np.max(np.abs(vmag[live] - v_pp[live])))
        worst = max(worst, dv)
        assert dv <= 1e-8, f"{path.stem}: topology {closed}: max |dV| = {dv:.3g} pu"
    print(f"{path.stem}: {len(model.nodes)} nodes, {len(states)} topologies, max |dV| {worst:.2g}")


def test_closing_a_normally_open_tie_line_restores_its_area():
    """case33bw: the fault on line 7 (branch 8-9 of Baran and Wu, 1-based) de-energizes
    buses 8-17 (9-18 in the paper's numbering); TIE, the feeder's own out-of-service line 34
    (12-22 in the paper's numbering), restores exactly those, as pandapower finds with the
    same line put in service."""
    path = FEEDERS / "case33bw.toml"
    mg = feeder.load(path)
    model = mg.model
    idx = model.node_index()
    before = model.initial_switch_states()
    k = [s.name for s in model.switches].index("TIE")
    assert mg.switch_ids == ("TIE",) and model.switches[k].branch == "L34"
    assert not before[k]
    after = tuple(c or j == k for j, c in enumerate(before))
    area = [idx[f"b{b}"] for b in range(8, 18)]
    for closed, restored in ((before, False), (after, True)):
        pf = builder.operating_point(model, closed)
        v_pp = _pandapower_voltages(_reference(path, model, closed, pf), model)
        vmag = _network_fmu(model, closed, pf)
        live = np.isfinite(v_pp)
        # pandapower: the area is de-energized before and energized after, nothing else moves
        assert live[area].all() == restored and (~live[area]).all() == (not restored)
        assert live.sum() == len(model.nodes) - (0 if restored else len(area))
        np.testing.assert_array_equal(vmag > 0, live)
        assert np.max(np.abs(vmag[live] - v_pp[live])) <= 1e-8
        if restored:
            assert vmag[area].min() > 0.9


def test_a_kerber_feeder_is_the_same_network_on_every_read(tmp_path):
    """The Kerber networks draw each branch-out cable at random: a microgrid file gives the
    network of its seed (default 0) on every read, whatever the caller's random state, and
    leaves that state alone."""
    import pandapower.networks as pn

    def built_with(seed):
        random.seed(seed)
        return pn.create_kerber_landnetz_kabel_1()

    path = FEEDERS / "kerber_landnetz_kabel_1.toml"
    doc = loads_toml(path.read_text())
    random.seed(12345)
    state = random.getstate()
    first = feeder.load(path).model
    assert random.getstate() == state
    assert first == feeder.load(path).model
    assert first == feeder.from_pandapower(built_with(0), doc).model
    seeded = tmp_path / "k7.toml"
    seeded.write_text(path.read_text().replace("[network]\n", "[network]\nseed = 7\n"))
    other = feeder.load(seeded).model
    assert other == feeder.from_pandapower(built_with(7), doc).model
    assert other != first  # (the seed changes the cables: the comparison can fail)


def test_a_20_s_run_of_cases_1_and_2_of_a_small_feeder_completes():
    """kerber_landnetz_freileitung_2 (9 nodes): TIE closes at 5 s; 20 s of cases 1 and 2
    (benchmarks/bench_feeders.py runs every feeder).  Flat before the operation, a frequency
    excursion after it, and the FFC of case 1 cuts df_pk."""
    from orchestrator.analysis import ffc
    from orchestrator.microgrid import metrics, scenario

    path = FEEDERS / "kerber_landnetz_freileitung_2.toml"
    df_pk = {}
    for case in (1, 2):
        scn = scenario.Scenario.from_dict(
            {
                "name": f"k2_case{case}",
                "case": case,
                "stop_time": 20.0,
                "microgrid": str(path),
                "record": ["sup.df"],
                "operation": [{"time": 5.0, "switch": "TIE", "action": "close"}],
            }
        )
        r = ffc.run_with_ffcs(scn)
        assert r.ok, r.error
        t = r.data.index.to_numpy()
        assert t[-1] == pytest.approx(20.0)
        df_hz = r.data["sup.df"].to_numpy() * 50.0
        assert np.max(np.abs(df_hz[t < 5.0])) < 1e-6
        df_pk[case] = metrics.compute(r.data, f0=50.0, operations=[5.0])["df_pk"]
    print(f"df_pk case 1 {df_pk[1] * 1e3:.2f} mHz, case 2 {df_pk[2] * 1e3:.2f} mHz")
    assert df_pk[2] > 0.01
    assert df_pk[1] < df_pk[2]
