"""Network FMU: steady state against pandapower, topology, load scaling and PV, bad resources.

References: the pandapower power flow of the same network built from the same data by
``orchestrator.microgrid.network`` (an independent solver and network model: pandapower's own
line, ZIP-load and generator models), scipy's connected components for the topology, and
``orchestrator.microgrid.network.parse_resource`` (the format's Python reader) as the oracle of
which resource files are valid.  Run with ``-s`` to see the figures.
"""

from __future__ import annotations

import ctypes
import random
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmi_driver import ERROR, OK, Driver, declared_dependencies, outputs_across_a_set
from fmpy import extract
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from orchestrator.cosim import fmus
from orchestrator.microgrid import network as nw

ROOT = Path(__file__).resolve().parents[2]
COMMITTED = ROOT / "fmus" / "Network" / "resources" / "network.txt"
TOL = 1e-6  # pu: the agreement the issue asks for
DIMS = {"nodes": 35, "switches": 11, "dgs": 8, "areas": 3, "pv": 4}


# ------------------------------------------------------------------ harness


class Net:
    """One Network FMU instance with vectorized access (raw fmi2 calls through fmi_driver)."""

    def __init__(self, interface="CS", resource_location=None, unzip=None, start=None):
        self.d = Driver(
            fmus.fmu_path("Network"), interface, resource_location=resource_location, unzip=unzip
        )
        if not self.d.ok:
            raise RuntimeError(f"instantiate failed: {self.d.messages}")
        st_ = self.d.init(start or {})
        if st_ != OK:
            raise RuntimeError(f"init failed: {self.d.last_error()}")
        md = self.d.md
        self.n_node = sum(1 for v in md.modelVariables if v.name.startswith("Vmag["))
        self.n_dg = sum(1 for v in md.modelVariables if v.name.startswith("V_re["))
        self.n_sw = sum(1 for v in md.modelVariables if v.name.startswith("sw["))
        self.n_area = sum(1 for v in md.modelVariables if v.name.startswith("energized["))
        self.n_pv = sum(1 for v in md.modelVariables if v.name.startswith("P_pv["))

    def _refs(self, names):
        return (ctypes.c_uint * len(names))(*[self.d.vr[n] for n in names])

    def set_reals(self, values: dict) -> int:
        return self.d.set_reals(values)

    def get_reals(self, names) -> np.ndarray:
        out = (ctypes.c_double * len(names))()
        st_ = self.d.raw["fmi2GetReal"](self.d.c, self._refs(names), len(names), out)
        if st_ != OK:
            raise RuntimeError(f"fmi2GetReal: status {st_}: {self.d.last_error()}")
        return np.array(out[:])

    def set_switches(self, closed) -> int:
        names = [f"sw[{k + 1}]" for k in range(self.n_sw)]
        vals = (ctypes.c_int * len(names))(*[int(bool(c)) for c in closed])
        return self.d.raw["fmi2SetBoolean"](self.d.c, self._refs(names), len(names), vals)

    def set_sources(self, i_n) -> int:
        vals = {f"I_re[{k + 1}]": float(np.real(c)) for k, c in enumerate(i_n)}
        vals |= {f"I_im[{k + 1}]": float(np.imag(c)) for k, c in enumerate(i_n)}
        return self.set_reals(vals)

    def vmag(self) -> np.ndarray:
        return self.get_reals([f"Vmag[{i + 1}]" for i in range(self.n_node)])

    def v_dg(self) -> np.ndarray:
        re = self.get_reals([f"V_re[{k + 1}]" for k in range(self.n_dg)])
        im = self.get_reals([f"V_im[{k + 1}]" for k in range(self.n_dg)])
        return re + 1j * im

    def scalar(self, name: str) -> float:
        return float(self.get_reals([name])[0])

    def p_dg(self) -> np.ndarray:
        return self.get_reals([f"P_dg[{k + 1}]" for k in range(self.n_dg)])

    def q_dg(self) -> np.ndarray:
        return self.get_reals([f"Q_dg[{k + 1}]" for k in range(self.n_dg)])

    def energized(self) -> list[bool]:
        return [bool(self.d.get(f"energized[{a + 1}]")) for a in range(self.n_area)]

    def free(self):
        self.d.free()


def instantiate_status(d: Driver, location: str) -> tuple[bool, str]:
    """Call fmi2Instantiate of the loaded library with another resource location.

    Returns (instance created, the last error message); a created instance is freed again.
    """
    n0 = len(d.messages)
    c = d.raw["fmi2Instantiate"](
        b"x", 1, d.md.guid.encode(), location.encode(), ctypes.byref(d._cb), 0, 0
    )
    msgs = [m for s, _, m in d.messages[n0:] if s >= ERROR]
    if c:
        d.raw["fmi2FreeInstance"](c)
    return bool(c), msgs[-1] if msgs else ""


def zip_load(
    model: nw.NetworkModel, vmag: np.ndarray, live: np.ndarray, scale: float, v_lo: float = 0.7
) -> tuple[float, float]:
    """Total load by the documented formula, evaluated at the given voltages (reference)."""
    p = q = 0.0
    for n, m, e in zip(model.nodes, vmag, live, strict=True):
        if not e:
            continue
        mm, f = (m, 1.0) if m >= v_lo else (v_lo, (m / v_lo) ** 2)
        p += scale * n.p0 * (n.zip_p[0] * mm**2 + n.zip_p[1] * mm + n.zip_p[2]) * f
        q += scale * n.q0 * (n.zip_q[0] * mm**2 + n.zip_q[1] * mm + n.zip_q[2]) * f
    return p, q


# ------------------------------------------------------------------ fixtures


@pytest.fixture(scope="module")
def mg() -> nw.NetworkModel:
    return nw.build_test_microgrid()


@pytest.fixture(scope="module")
def tops(mg):
    return nw.topologies(mg)


@pytest.fixture(scope="module")
def pfs(mg, tops):
    """The pandapower solution of each scenario topology (generation shared by rating)."""
    return [nw.run_power_flow(mg, t.closed) for t in tops]


@pytest.fixture(scope="module")
def unzipped(tmp_path_factory) -> str:
    return extract(str(fmus.fmu_path("Network")), str(tmp_path_factory.mktemp("net_unzip")))


@pytest.fixture()
def net(unzipped):
    n = Net(unzip=unzipped)
    yield n
    n.free()


# ------------------------------------------------------------------ the data in the FMU


def test_committed_resource_is_what_the_builder_writes(mg):
    assert COMMITTED.read_text() == nw.format_resource(mg)


def test_fmu_packs_the_resource_file():
    with zipfile.ZipFile(fmus.fmu_path("Network")) as zf:
        assert "resources/network.txt" in zf.namelist()
        assert zf.read("resources/network.txt").decode() == COMMITTED.read_text()


def test_start_values_are_the_post_fault_operating_point(mg, pfs):
    sv = fmus.start_values("Network")
    g, b = nw.default_norton_admittances(mg)
    i_n = nw.norton_currents(mg, pfs[0], g, b)
    for k in range(len(mg.dgs)):
        assert sv[f"G_N[{k + 1}]"] == pytest.approx(g[k], abs=1e-15)
        assert sv[f"B_N[{k + 1}]"] == pytest.approx(b[k], abs=1e-15)
        assert abs(sv[f"I_re[{k + 1}]"] + 1j * sv[f"I_im[{k + 1}]"] - i_n[k]) < 1e-9
    for k, s in enumerate(mg.switches):
        assert sv[f"sw[{k + 1}]"] in ("true", "false", True, False)
        assert sv[f"sw[{k + 1}]"] in (("true", True) if s.initial_closed else ("false", False))


# ------------------------------------------------------------------ against pandapower


def _compare(net: Net, mg, pf, label: str) -> dict[str, float]:
    idx = mg.node_index()
    vm = net.vmag()
    v_dg = net.v_dg()
    diffs = {
        "Vmag": float(np.max(np.abs(vm - np.abs(pf.v)))),
        "V_dg": float(np.max(np.abs(v_dg - np.array([pf.v[idx[d.node]] for d in mg.dgs])))),
        "P_load": abs(net.scalar("P_load") - pf.p_load),
        "Q_load": abs(net.scalar("Q_load") - pf.q_load),
        "P_loss": abs(net.scalar("P_loss") - pf.p_loss),
        "P_dg": float(np.max(np.abs(net.p_dg() - pf.p_dg))),
        "Q_dg": float(np.max(np.abs(net.q_dg() - pf.q_dg))),
    }
    live = [bool(pf.energized[[idx[n] for n in a.nodes]].all()) for a in mg.areas]
    assert net.energized() == live, label
    assert np.all((vm > 0) == pf.energized), label
    bad = {k: v for k, v in diffs.items() if not v < TOL}
    assert not bad, f"{label}: differences above {TOL}: {bad}"
    return diffs


def test_scenario_topologies_match_pandapower(mg, tops, pfs, net):
    """All 11 topologies, in scenario order and back, in one instance (warm starts)."""
    g, b = nw.default_norton_admittances(mg)
    print("\ntopology                            max|dVmag|  max|dV_dg|  |dP_load|   |dP_loss|")
    order = list(range(len(tops))) + list(range(len(tops) - 2, -1, -1))
    worst = 0.0
    for k in order:
        assert net.set_switches(tops[k].closed) == OK
        assert net.set_sources(nw.norton_currents(mg, pfs[k], g, b)) == OK
        dd = _compare(net, mg, pfs[k], tops[k].label)
        worst = max(worst, dd["Vmag"], dd["V_dg"])
        print(
            f"{tops[k].label:34s}  {dd['Vmag']:.2e}    {dd['V_dg']:.2e}    "
            f"{dd['P_load']:.2e}    {dd['P_loss']:.2e}"
        )
    print(f"largest voltage difference over all topologies: {worst:.2e} pu")


@pytest.mark.parametrize("k", [0, 4, 10])
def test_fresh_instance_matches_pandapower(mg, tops, pfs, unzipped, k):
    """A cold start (first solve of an instance) in a non-default topology."""
    g, b = nw.default_norton_admittances(mg)
    i_n = nw.norton_currents(mg, pfs[k], g, b)
    start = {f"sw[{j + 1}]": c for j, c in enumerate(tops[k].closed)}
    start |= {f"I_re[{j + 1}]": float(c.real) for j, c in enumerate(i_n)}
    start |= {f"I_im[{j + 1}]": float(c.imag) for j, c in enumerate(i_n)}
    n = Net(unzip=unzipped, start=start)
    try:
        _compare(n, mg, pfs[k], tops[k].label)
    finally:
        n.free()


def test_post_fault_dg_output(mg, pfs, net):
    """S0: the DGs' total output (paper Table III: 0.62 pu of the 2.92 MVA rating)."""
    total_fmu = float(net.p_dg().sum())
    print(
        f"\nS0 total DG output: FMU {total_fmu:.4f} pu, pandapower {pfs[0].p_dg_total:.4f} pu "
        f"(paper 0.62 pu); load {net.scalar('P_load'):.4f} pu, loss "
        f"{net.scalar('P_loss'):.5f} pu"
    )
    assert abs(total_fmu - pfs[0].p_dg_total) < TOL
    assert abs(total_fmu - 0.62) < 0.02  # the paper's two digits; the data README says ~0.61


def test_power_balance_and_loss_trend(mg, tops, pfs, net):
    g, b = nw.default_norton_admittances(mg)
    losses = []
    for t, pf in zip(tops, pfs, strict=True):
        net.set_switches(t.closed)
        net.set_sources(nw.norton_currents(mg, pf, g, b))
        gen = net.p_dg().sum() + net.scalar("P_pv_inj")
        assert abs(gen - net.scalar("P_load") - net.scalar("P_loss")) < 1e-9, t.label
        losses.append(net.scalar("P_loss"))
    # closing the loops TSW1 (S1) and TSW3 (S3) lowers the loss, as the paper says
    assert losses[1] < losses[0] and losses[6] < losses[5]


# ------------------------------------------------------------------ topology


def test_energized_exactly_when_linked_to_a_dg(mg, net):
    """Random switch states: energized nodes = scipy connected components with a DG node."""
    rng = random.Random(4)
    i_n = nw.norton_currents(mg, nw.run_power_flow(mg))
    assert net.set_sources(i_n) == OK
    n_islands = 0
    for trial in range(150):
        closed = [rng.random() < 0.6 for _ in mg.switches]
        assert net.set_switches(closed) == OK
        live = nw.energized_nodes(mg, closed)
        vm = net.vmag()
        assert np.all(vm[~live] == 0.0), trial
        assert np.all(vm[live] > 0.1), trial
        assert net.energized() == [
            bool(live[[mg.node_index()[n] for n in a.nodes]].all()) for a in mg.areas
        ]
        p, q = zip_load(mg, vm, live, 1.0)
        assert abs(net.scalar("P_load") - p) < 1e-12 and abs(net.scalar("Q_load") - q) < 1e-12
        assert int(net.d.get("n_energized")) == int(live.sum())
        gen = net.p_dg().sum()
        assert abs(gen - net.scalar("P_load") - net.scalar("P_loss")) < 1e-9
        n_islands += len(mg.nodes) - int(live.sum()) > 0
    assert n_islands > 50  # the draw did exercise de-energized sections


def test_faulted_segments_never_conduct(mg, net):
    names = [s.name for s in mg.switches]
    closed = [True] * len(names)  # every switch closed, SSW5 and SSW7 sit on the faults
    closed[names.index("TSW4")] = False
    closed[names.index("TSW2")] = False
    closed[names.index("SSW6")] = False
    net.set_switches(closed)
    vm = dict(zip([n.id for n in mg.nodes], net.vmag(), strict=True))
    for nid in ("707", "722", "724", "711", "740", "741", "737", "738"):
        assert vm[nid] == 0.0, nid
    assert vm["720"] > 0.9


def test_closing_onto_a_dead_section_picks_up_its_load(mg, tops, pfs, net):
    """TSW4 closes at t = 40 s: in the same doStep the downstream part of LA1 is live."""
    g, b = nw.default_norton_admittances(mg)
    before, after = tops[3], tops[4]  # after SSW2 closes; after TSW4 closes
    net.set_switches(before.closed)
    net.set_sources(nw.norton_currents(mg, pfs[3], g, b))
    t, h = 0.0, 1e-3
    assert net.d.step(t, h) == OK
    t += h
    p_before = net.scalar("P_load")
    assert net.energized()[0] is False
    dead = [i for i, n in enumerate(mg.nodes) if n.id in ("707", "722", "724")]
    assert np.all(net.vmag()[dead] == 0.0)
    assert net.set_switches(after.closed) == OK
    # read at the communication point (direct feedthrough) and after the step
    assert np.all(net.vmag()[dead] > 0.9)
    assert net.d.step(t, h) == OK
    vm = net.vmag()
    assert np.all(vm[dead] > 0.9)
    assert net.energized()[0] is True
    picked = sum(mg.nodes[i].p0 for i in dead)
    p, _ = zip_load(mg, vm, vm > 0, 1.0)
    assert abs(net.scalar("P_load") - p) < 1e-12
    mask = np.zeros(len(mg.nodes), bool)
    mask[dead] = True
    p_picked, _ = zip_load(mg, vm, mask, 1.0)  # drawn by the picked-up nodes now
    assert p_picked > 0.9 * picked
    # the Norton sources are held, so the other loads' voltages sag a little: the total
    # rises by most of the picked-up load
    assert p_before + 0.5 * picked < net.scalar("P_load") < p_before + picked
    # opening it again drops the load at once
    net.set_switches(before.closed)
    assert net.scalar("P_load") == pytest.approx(p_before, abs=1e-3)
    assert np.all(net.vmag()[dead] == 0.0)


def test_me_interface_solves_on_input_change(mg, tops, unzipped):
    n = Net("ME", unzip=unzipped)
    try:
        p0 = n.scalar("P_load")
        n.set_switches(tops[-1].closed)
        assert n.scalar("P_load") > p0 + 0.2
    finally:
        n.free()


# ------------------------------------------------------------------ load scaling and PV


@pytest.mark.parametrize("scale, p_pv", [(0.5, 0.0), (0.8, 0.02), (1.0, 0.05), (1.3, 0.01)])
def test_load_scale_and_pv_match_pandapower(mg, net, scale, p_pv):
    pv = [p_pv * (k + 1) for k in range(len(mg.pv))]
    pf = nw.run_power_flow(mg, load_scale=scale, p_pv=pv)
    g, b = nw.default_norton_admittances(mg)
    assert net.set_sources(nw.norton_currents(mg, pf, g, b)) == OK
    assert (
        net.set_reals({"load_scale": scale} | {f"P_pv[{k + 1}]": p for k, p in enumerate(pv)}) == OK
    )
    _compare(net, mg, pf, f"load_scale {scale}, P_pv {pv}")
    assert abs(net.scalar("P_pv_inj") - sum(pv)) < 1e-12  # every PV site is live in S0
    assert abs(pf.p_pv - sum(pv)) < 1e-9
    vm = net.vmag()
    p, q = zip_load(mg, vm, vm > 0, scale)
    assert abs(net.scalar("P_load") - p) < 1e-12 and abs(net.scalar("Q_load") - q) < 1e-12


def test_load_scale_multiplies_the_nominal_load(mg, net):
    """At fixed voltages the load is proportional to load_scale; 0 means no load."""
    vm1 = net.vmag()
    p1 = net.scalar("P_load")
    net.set_reals({"load_scale": 0.0})
    assert net.scalar("P_load") == 0.0 and net.scalar("Q_load") == 0.0
    # S0 holds |V| within 0.4 % of 1 pu: the load is the nominal total of the live nodes
    live = vm1 > 0
    nominal = sum(n.p0 for n, e in zip(mg.nodes, live, strict=True) if e)
    assert p1 == pytest.approx(nominal, rel=1e-3)
    for scale in (0.25, 2.0):
        net.set_reals({"load_scale": scale})
        p, q = zip_load(mg, net.vmag(), live, scale)
        assert abs(net.scalar("P_load") - p) < 1e-12 and abs(net.scalar("Q_load") - q) < 1e-12


def test_pv_on_a_dead_node_injects_nothing(mg, tmp_path, unzipped):
    """Another feeder data set through the resource location: PV sites in LA1 (dead at S0)."""
    other = nw.build_feeder(
        nw.DATA_DIR / "ieee37",
        nw.DATA_DIR / "test_mg",
        name="pv-in-la1",
        exclude_nodes=("799", "775"),
        load_total_mva=(2.5, 0.8),
        pv_nodes=("725", "722", "735", "714"),
    )
    nw.write_resource(other, tmp_path / "network.txt")
    n = Net(unzip=unzipped, resource_location=tmp_path.as_uri())
    try:
        ref = n.vmag()
        n.set_reals({"P_pv[1]": 0.05, "P_pv[2]": 0.03})
        assert n.scalar("P_pv_inj") == 0.0
        assert np.array_equal(n.vmag(), ref)
        names = [s.name for s in other.switches]
        closed = list(other.initial_switch_states())
        closed[names.index("SSW2")] = True  # energizes 720, 706, 725 (PV1), not 722 (PV2)
        n.set_switches(closed)
        assert n.scalar("P_pv_inj") == pytest.approx(0.05, abs=1e-3)
        gen = n.p_dg().sum() + n.scalar("P_pv_inj")
        assert abs(gen - n.scalar("P_load") - n.scalar("P_loss")) < 1e-9
    finally:
        n.free()


def test_low_voltage_loads_become_constant_impedance(mg, pfs, net):
    """Heavy overload drives voltages below V_lo: the solve converges, loads follow Z; back at
    load_scale 1 the instance returns to the pandapower solution of the post-fault case."""
    v_lo = 0.7
    vm0 = net.vmag()
    for scale in (2.0, 4.0, 6.0, 8.0, 12.0):
        assert net.set_reals({"load_scale": scale}) == OK
        vm = net.vmag()
        p, q = zip_load(mg, vm, vm > 0, scale, v_lo)
        assert abs(net.scalar("P_load") - p) < 1e-12 and abs(net.scalar("Q_load") - q) < 1e-12
        assert abs(net.p_dg().sum() - net.scalar("P_load") - net.scalar("P_loss")) < 1e-9
    assert np.min(vm[vm > 0]) < v_lo  # the regime was reached
    # back to the base case: the solution before the overloads, which is pandapower's
    net.set_reals({"load_scale": 1.0})
    assert np.max(np.abs(net.vmag() - vm0)) < 1e-9
    assert abs(net.scalar("P_load") - pfs[0].p_load) < TOL
    assert abs(net.scalar("Q_load") - pfs[0].q_load) < TOL


def test_dg_currents_feed_through_to_the_voltages(mg, net):
    """Direct feedthrough in the C code, as declared: a change of one DG's current between
    two fmi2GetReal calls, without a step, moves every DG terminal voltage and node voltage
    of its island (the master evaluates the Network this way)."""
    before, after = outputs_across_a_set(net.d, {"I_re[1]": net.d.get("I_re[1]") + 0.02})
    moved = [n for n in before if after[n] != before[n]]
    assert "V_re[1]" in moved and "V_im[1]" in moved, moved
    assert sum(n.startswith("Vmag[") for n in moved) >= 5, moved
    deps = declared_dependencies(net.d)
    assert all(deps[n] is None or "I_re[1]" in deps[n] for n in moved), moved


# ------------------------------------------------------------------ parameters and solver


@pytest.mark.parametrize(
    "name, value",
    [
        ("G_N[1]", -0.1),
        ("V_lo", 0.0),
        ("V_lo", 1.5),
        ("tol", 0.0),
        ("load_scale", -1.0),
        ("P_pv[2]", -0.01),
        ("I_re[3]", float("nan")),
        ("B_N[2]", float("inf")),
        ("max_iter", 0),
    ],
)
def test_bad_parameter_or_input_is_an_error(unzipped, name, value):
    d = Driver(fmus.fmu_path("Network"), unzip=unzipped)
    try:
        assert d.raw["fmi2SetupExperiment"](d.c, 0, 0.0, 0.0, 0, 0.0) == OK
        assert d.set(name, value) == ERROR
        assert name in d.last_error()
    finally:
        d.free()


def test_non_convergence_is_an_error_not_a_crash(unzipped):
    d = Driver(fmus.fmu_path("Network"), unzip=unzipped)
    try:
        st_ = d.init({"max_iter": 1})
        assert st_ == ERROR
        assert "did not converge" in d.last_error()
    finally:
        d.free()


def test_unchanged_inputs_do_not_solve_again(net):
    assert net.d.step(0.0, 1e-3) == OK
    net.set_reals({"load_scale": 1.01})
    assert int(net.d.get("n_iter")) > 0
    for k in range(3):
        assert net.d.step((k + 1) * 1e-3, 1e-3) == OK
    assert int(net.d.get("n_iter")) > 0  # the value of the last real solve is kept
    before = net.vmag()
    net.set_reals({"load_scale": 1.01})  # the same value: no change
    assert np.array_equal(net.vmag(), before)


# ------------------------------------------------------------------ bad resource files


@pytest.fixture(scope="module")
def loaded(unzipped):
    d = Driver(fmus.fmu_path("Network"), unzip=unzipped)
    assert d.ok, d.messages
    yield d
    d.free()


@pytest.fixture(scope="module")
def case_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("bad_resources")


def _check_bad(d: Driver, folder: Path, data: bytes) -> str:
    (folder / "network.txt").write_bytes(data)
    created, msg = instantiate_status(d, folder.as_uri())
    try:
        nw.parse_resource(data, expect_counts=DIMS)
        valid = True
    except nw.ResourceError:
        valid = False
    assert created == valid, (created, valid, msg, data[:200])
    if not valid:
        assert "network.txt: line " in msg and ", field " in msg, msg
    return msg


def test_missing_resource_file(loaded, tmp_path):
    created, msg = instantiate_status(loaded, tmp_path.as_uri())
    assert not created
    assert "cannot open the resource file" in msg and str(tmp_path) in msg


def test_no_resource_location(loaded):
    created, msg = instantiate_status(loaded, "")
    assert not created and "fmuResourceLocation" in msg


BAD_CASES = [
    # (what, the line that starts with, token index (-1: append, None: drop the last),
    #  new token, the field the message must name)
    ("wrong node count", "counts", 1, "36", "counts.nodes"),
    ("wrong DG count", "counts", 4, "7", "counts.dgs"),
    ("unknown node id in a branch", "branch L701-702", 2, "799", "branch.from"),
    ("unknown node id of a DG", "dg SG2", 2, "775", "dg.node"),
    ("unknown node id in an area", "area LA2", 5, "7444", "area.node2"),
    ("negative r", "branch L702-705", 4, "-0.01", "branch.r"),
    ("NaN x", "branch L702-713", 5, "nan", "branch.x"),
    ("infinite b", "branch L703-727", 6, "inf", "branch.b"),
    ("overflowing b", "branch L703-730", 6, "1e999", "branch.b"),
    ("negative b", "branch L703-730", 6, "-1e-9", "branch.b"),
    ("not a number", "node 713", 2, "0,03", "node.p0"),
    ("zero impedance", "branch L713-704", 5, "0.0", "branch.x"),
    ("bad in_service", "branch L713-704", 7, "2", "branch.in_service"),
    ("unknown branch of a switch", "switch SSW1", 2, "L703-999", "switch.branch"),
    ("bad switch state", "switch TSW1", 5, "ajar", "switch.initial"),
    ("ZIP not summing to 1", "node 701", 5, "1.7", "node.pp"),
    ("duplicate node", "node 702", 1, "701", "node.id"),
    ("wrong version", "mgcosim-network", 1, "2", "version"),
    ("bad name", "dg IG2", 1, "IG/2", "dg.name"),
    ("a comment cuts the record", "dg IG2", 1, "IG#2", "dg.node"),
    ("missing field", "pv PV4", None, None, "pv.node"),
    ("extra field", "dg IG1", -1, "7", "dg.5"),
    ("bad DG rating", "dg IG1", 4, "0", "dg.s_rated_mva"),
]


@pytest.mark.parametrize("case", BAD_CASES, ids=[c[0] for c in BAD_CASES])
def test_bad_resource_names_line_and_field(loaded, case_dir, case):
    what, start, k, new, field = case
    lines = COMMITTED.read_text().split("\n")
    ln = next(i for i, s in enumerate(lines, 1) if s.startswith(start))
    toks = lines[ln - 1].split(" ")
    if k is None:
        toks.pop()
    elif k == -1:
        toks.append(new)
    else:
        if what == "zero impedance":
            toks[4] = "0.0"
        toks[k] = new
    lines[ln - 1] = " ".join(toks)
    msg = _check_bad(loaded, case_dir, "\n".join(lines).encode())
    assert f"line {ln}, field {field}:" in msg, msg


def test_truncated_files(loaded, case_dir):
    data = COMMITTED.read_bytes()
    cuts = sorted({i for i, c in enumerate(data) if c == 10} | set(range(0, len(data), 97)))
    for cut in cuts[:-1]:
        msg = _check_bad(loaded, case_dir, data[:cut])
        assert "line " in msg


_TEXT = COMMITTED.read_bytes() if COMMITTED.exists() else b""
_LINES = _TEXT.split(b"\n")


@st.composite
def mutated(draw):
    """A valid file with one random edit (may or may not stay valid)."""
    lines = list(_LINES)
    op = draw(st.sampled_from(["delete", "duplicate", "token", "bytes", "swap"]))
    i = draw(st.integers(0, len(lines) - 1))
    if op == "delete":
        del lines[i]
    elif op == "duplicate":
        lines.insert(i, lines[i])
    elif op == "swap":
        j = draw(st.integers(0, len(lines) - 1))
        lines[i], lines[j] = lines[j], lines[i]
    elif op == "token":
        toks = lines[i].split(b" ")
        k = draw(st.integers(0, len(toks) - 1))
        toks[k] = draw(
            st.sampled_from(
                [
                    b"nan",
                    b"inf",
                    b"-1",
                    b"0",
                    b"1e999",
                    b"-0.0",
                    b"x",
                    b"",
                    b"701",
                    b"775",
                    b"1.5e-3",
                    b"closed",
                    b"tie",
                    b"yes",
                    b"99999999999",
                    b"0x10",
                    b"1,5",
                    b"+.5",
                    b"5.",
                ]
            )
            | st.binary(max_size=8)
        )
        lines[i] = b" ".join(toks)
    else:
        pos = draw(st.integers(0, len(lines[i])))
        lines[i] = lines[i][:pos] + draw(st.binary(min_size=1, max_size=12)) + lines[i][pos:]
    return b"\n".join(lines)


random_files = st.one_of(
    st.binary(max_size=3000),
    st.builds(
        lambda k, tail: b"\n".join(_LINES[:k]) + b"\n" + tail,
        st.integers(0, len(_LINES) - 2),
        st.binary(max_size=300),
    ),
)


@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=random_files)
def test_random_bytes_are_rejected(loaded, case_dir, data):
    msg = _check_bad(loaded, case_dir, data)
    assert msg, "a random file was accepted"


@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=mutated())
def test_mutated_files_agree_with_the_python_reader(loaded, case_dir, data):
    _check_bad(loaded, case_dir, data)


SANITIZED_SCRIPT = """
import sys, random
sys.path[:0] = [{tests!r}, {helpers!r}]
from pathlib import Path
import numpy as np
from test_network import Net, instantiate_status, COMMITTED, _check_bad, BAD_CASES
from fmi_driver import OK
from orchestrator.microgrid import network as nw
folder = Path({folder!r})
mg = nw.build_test_microgrid()
n = Net()
# every topology of the scenario, a load sweep into the constant-impedance regime, steps
for t in nw.topologies(mg):
    assert n.set_switches(t.closed) == OK
    assert n.vmag().shape == (35,)
for s in (0.0, 1.0, 6.0, 12.0, 1.0):
    assert n.set_reals({{"load_scale": s}}) == OK
    n.scalar("P_load")
for k in range(20):
    assert n.d.step(k * 1e-3, 1e-3) == OK
rng = random.Random(1)
for k in range(40):
    n.set_switches([rng.random() < 0.5 for _ in range(11)])
    n.vmag()
d = n.d
# bad files: missing, truncated, random bytes, mutations
assert not instantiate_status(d, (folder / "empty").as_uri())[0]
data = COMMITTED.read_bytes()
for cut in range(0, len(data), 211):
    _check_bad(d, folder, data[:cut])
for k in range(60):
    _check_bad(d, folder, bytes(rng.randrange(256) for _ in range(rng.randrange(2000))))
lines = data.split(b"\\n")
for k in range(60):
    ls = list(lines)
    i = rng.randrange(len(ls))
    pos = rng.randrange(len(ls[i]) + 1)
    junk = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 9)))
    ls[i] = ls[i][:pos] + junk + ls[i][pos:]
    _check_bad(d, folder, b"\\n".join(ls))
big = b"mgcosim-network 1\\n" + b"x" * 5000 + b"\\n"
_check_bad(d, folder, big)
n.free()
print("sanitized Network run ok")
"""


def test_network_is_sanitizer_clean(tmp_path):
    from sanitize import run_sanitized, sanitized_fmu

    fmu_dir = sanitized_fmu("Network", tmp_path)
    folder = tmp_path / "cases"
    (folder / "empty").mkdir(parents=True)
    script = SANITIZED_SCRIPT.format(
        tests=str(Path(__file__).parent), helpers=str(Path(__file__).parents[1]), folder=str(folder)
    )
    res = run_sanitized(script, fmu_dir)
    assert "sanitized Network run ok" in res.stdout
