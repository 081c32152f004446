"""The test microgrid as a co-simulation: 4 SGs, 4 IGs, the Network and the Supervisor.

:func:`build` turns a :class:`~orchestrator.microgrid.scenario.Scenario` into the master's
components, connections and events:

* the network data (``orchestrator/microgrid/data``) and an islanded pandapower power flow of the
  start topology (generation shared in proportion to rating) give every DG its P0, Q0, V0,
  theta0, so every unit starts in equilibrium;
* the Norton admittances G_N, B_N that the Network folds into its admittance matrix are read
  from the DG FMUs themselves (calculatedParameters), not retyped;
* switch operations become Boolean events on the Network at their exact times;
* in case 1, each operation's FFC coefficient sets and its NR-initiating signal are
  delivered to the Supervisor through the scenario's communication link (delay, jitter,
  loss), following the Supervisor's slot protocol (``fmus/Supervisor/README.md``).

:func:`run` runs it with the master and writes results.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import numpy as np

from orchestrator.cosim import fmus
from orchestrator.cosim.delays import LinkModel
from orchestrator.cosim.master import (
    Component,
    Connection,
    Delivery,
    Event,
    Master,
    Result,
    RotatingInput,
    Signal,
)
from orchestrator.microgrid import network
from orchestrator.microgrid.scenario import Scenario, ScenarioError

__all__ = ["System", "build", "run", "CASE_PARAMETERS", "DEFAULT_RECORD", "start_topology"]

#: Settings of the test microgrid that are not Table II defaults of the FMUs.  The IGs run
#: with constant reactive power (PQ mode) and the SGs' AVRs hold the voltages: with integral
#: voltage control in the IGs as well, closing TSW1 (a 0.04 pu tie between IG1 at 742 and
#: IG2 at 736, whose set points differ by 0.008 pu) makes a power flow holding both voltages
#: circulate 0.42 and 0.49 pu of reactive power (4 to 5 times the IG ratings).
MICROGRID_PARAMETERS = {"InverterGenerator": {"K_pV": 0.0, "K_iV": 0.0}}

#: Table IV: parameters that differ from Table II, per case and FMU kind
CASE_PARAMETERS = {
    1: {},
    2: {},
    3: {"Supervisor": {"P_f": 3.0, "I_f": 6.0}},
    4: {"SynchronousGenerator": {"m": 0.30}, "InverterGenerator": {"n": 0.05, "K": 15.0}},
}


@dataclass
class System:
    """Everything the master needs for one run, plus what built it."""

    components: list[Component]
    connections: list[Connection]
    events: list[Event]
    signals: list[Signal]
    record: list[tuple[str, str]]
    model: network.NetworkModel
    power_flow: network.PowerFlowResult
    switch_states: tuple[bool, ...]
    sg: list[str] = field(default_factory=list)
    ig: list[str] = field(default_factory=list)
    #: the FFC deliveries over the scenario's link that were not lost (also those that
    #: arrive after the stop time), and how many of them arrive after it (dropped)
    deliveries: list[Delivery] = field(default_factory=list)
    dropped_deliveries: int = 0


def operating_point(
    model: network.NetworkModel, states: tuple[bool, ...], v_ref: float = 1.0, tol: float = 1e-7
) -> network.PowerFlowResult:
    """Power flow with active AND reactive generation shared in proportion to rating.

    The first DG holds ``|V| = v_ref`` and the angle reference; every other DG holds the
    |V| that makes its reactive output its rating's share of the total (a chord iteration
    on the voltage set points with a finite-difference dQ/d|V|), and its active output its
    rating's share.  Pandapower solves each power flow.  The DGs' AVRs then hold these
    voltages, as the paper's local voltage control does.

    The shares are met to ``tol`` (pu on S_base; pandapower's own solution noise in Q is
    about 1e-8 pu here); the returned flow is one consistent power-flow solution, so the
    units start in exact equilibrium whatever the sharing residual.
    """
    key = (id(model), tuple(bool(x) for x in states), v_ref, tol)
    if key not in _OP_CACHE:
        _OP_CACHE[key] = _operating_point(model, key[1], v_ref, tol)
    return _OP_CACHE[key]


_OP_CACHE: dict = {}


def _operating_point(model, states, v_ref, tol) -> network.PowerFlowResult:
    dgs = model.dgs
    share = np.array([d.s_rated_mva for d in dgs])
    share = share / share.sum()
    v = np.full(len(dgs), v_ref)
    # first guess of the total output: the nominal demand of the energized nodes
    energized = network.energized_nodes(model, states)
    p_guess = float(sum(n.p0 for n, e in zip(model.nodes, energized, strict=True) if e))
    # one pandapower net for the whole iteration: only the set points change (building a
    # net costs far more than solving it)
    net = network.to_pandapower(
        model, states, {d.name: (share[k] * p_guess, v[k]) for k, d in enumerate(dgs)}
    )

    def solve(vset, p_total):
        net.gen["p_mw"] = share * p_total * model.s_base_mva
        net.gen["vm_pu"] = vset
        res = network.solve_pandapower(model, net, distributed_slack=False)
        return _dg_outputs_from_voltages(model, states, res)

    def q_error(res):
        return res.q_dg[1:] - share[1:] * res.q_dg.sum()

    res = solve(v, p_guess)
    res = solve(v, res.p_dg.sum())
    # dQ/d|V| of the non-reference DGs, once (chord method)
    jac = np.zeros((len(dgs) - 1, len(dgs) - 1))
    e0 = q_error(res)
    for k in range(1, len(dgs)):
        dv = v.copy()
        dv[k] += 1e-4
        jac[:, k - 1] = (q_error(solve(dv, res.p_dg.sum())) - e0) / 1e-4
    e = q_error(res)
    for _ in range(30):
        if np.max(np.abs(e)) < tol and abs(res.p_dg[0] - share[0] * res.p_dg.sum()) < tol:
            return res
        step = -np.linalg.solve(jac, e)
        v[1:] += step
        res = solve(v, res.p_dg.sum())
        e_new = q_error(res)
        # Broyden's update keeps the Jacobian current at no extra power flows
        jac += np.outer(e_new - e - jac @ step, step) / (step @ step)
        e = e_new
    raise RuntimeError(
        f"reactive power sharing did not converge: largest error {np.max(np.abs(q_error(res)))}"
    )


def _dg_outputs_from_voltages(
    model, states, pf: network.PowerFlowResult
) -> network.PowerFlowResult:
    """Recompute each DG's P and Q from the solved voltages (S = V conj(Y V - I_load)).

    pandapower 3.5 reports the reactive output of a PV generator at a bus that also has a
    ZIP load with an error of up to 4e-5 pu here (the bus balance with the reported values
    does not close, while the voltages solve the network to 5e-8); the DGs are initialized
    from the voltages, so their outputs must be the ones those voltages imply.
    """
    n = len(model.nodes)
    v = pf.v[:n]
    i_net = network.admittance_matrix(model, states) @ v - network.load_current(model, v)
    idx = model.node_index()
    s = np.array([v[idx[d.node]] * np.conj(i_net[idx[d.node]]) for d in model.dgs])
    pf.p_dg = s.real.copy()
    pf.q_dg = s.imag.copy()
    return pf


@cache
def test_microgrid() -> network.NetworkModel:
    """The test microgrid's network model, built once per process (runs share its power
    flows through :func:`operating_point`'s cache)."""
    return network.build_test_microgrid()


test_microgrid.__test__ = False  # not a pytest test


def start_topology(model: network.NetworkModel, ops: tuple[str, ...]) -> tuple[bool, ...]:
    """Switch states after the faults with the named switches toggled in order."""
    names = [s.name for s in model.switches]
    state = list(model.initial_switch_states())
    for name in ops:
        if name not in names:
            raise ScenarioError(f"start_topology: unknown switch {name!r} (known: {names})")
        k = names.index(name)
        state[k] = not state[k]
    return tuple(state)


@cache
def _norton(kind: str, s_rated: float) -> tuple[float, float]:
    """G_N, B_N of a DG FMU with rating ``s_rated``, read from the FMU after initialization."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    path = str(fmus.fmu_path(kind))
    md = read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(
        guid=md.guid,
        unzipDirectory=extract(path),
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="norton",
    )
    fmu.instantiate()
    try:
        fmu.setReal([vr["S_rated"]], [s_rated])
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        g, b = fmu.getReal([vr["G_N"], vr["B_N"]])
    finally:
        fmu.terminate()
        fmu.freeInstance()
    return float(g), float(b)


def dg_units(model: network.NetworkModel, pf: network.PowerFlowResult, case: int = 2):
    """(component name, FMU kind, start values) of every DG at a power-flow operating point.

    Names are ``sg1..sgG`` and ``ig1..igI`` in ``model.dgs`` order; the start values put
    each unit in equilibrium at the power flow (P0, Q0, V0, theta0, and the matching
    terminal voltage inputs) with the case's parameters (Table IV).
    """
    idx = model.node_index()
    out = []
    n_sg = n_ig = 0
    for k, dg in enumerate(model.dgs):
        if dg.kind == "synchronous":
            kind, n_sg = "SynchronousGenerator", n_sg + 1
            name = f"sg{n_sg}"
        else:
            kind, n_ig = "InverterGenerator", n_ig + 1
            name = f"ig{n_ig}"
        v = pf.v[idx[dg.node]]
        if v == 0:
            raise ScenarioError(f"{dg.name} at node {dg.node} is de-energized in the topology")
        start = {
            "S_rated": dg.s_rated_mva,
            "S_base": model.s_base_mva,
            "P0": float(pf.p_dg[k]),
            "Q0": float(pf.q_dg[k]),
            "V0": float(abs(v)),
            "theta0": float(np.angle(v)),
            "V_re": float(v.real),
            "V_im": float(v.imag),
            **MICROGRID_PARAMETERS.get(kind, {}),
            **CASE_PARAMETERS[case].get(kind, {}),
        }
        out.append((name, kind, start))
    return out


def _indexed(name: str, k: int) -> str:
    return f"{name}[{k}]"


#: what a run records unless the scenario says otherwise
def DEFAULT_RECORD(model: network.NetworkModel, sg: list[str], ig: list[str]):  # noqa: N802
    rec = [("sup", "f_coi"), ("sup", "df")]
    rec += [("net", v) for v in ("P_load", "Q_load", "P_loss")]
    rec += [("net", _indexed("Vmag", i + 1)) for i in range(len(model.nodes))]
    for g, name in enumerate(sg, start=1):
        rec += [(name, "omega"), (name, "P_m"), (name, "P_e"), (name, "Q_e")]
        rec += [("sup", _indexed("sfc_sg", g)), ("sup", _indexed("ffc_sg", g))]
    for i, name in enumerate(ig, start=1):
        rec += [(name, "P_IG"), (name, "Q_IG"), (name, "f_meas")]
        rec += [("sup", _indexed("sfc_ig", i)), ("sup", _indexed("ffc_ig", i))]
    return rec


def build(scn: Scenario, ffc_sets=None) -> System:
    """Assemble the microgrid co-simulation of a scenario.

    Parameters
    ----------
    scn : Scenario
    ffc_sets : callable, optional
        ``ffc_sets(system, k, op) -> (sg_filters, ig_filters)``: the FFC transfer functions
        S_g(s), H_i(s) of operation ``k`` (python-control systems), used in case 1.  Required
        when an operation of a case-1 scenario has an FFC: the layer above designs them
        (:func:`orchestrator.analysis.ffc.design_for_scenario`), this layer does not.

    Raises
    ------
    ScenarioError
        For a scenario the test microgrid cannot run, or FFC operations without ``ffc_sets``.

    Returns
    -------
    System
    """
    model = test_microgrid()
    states = start_topology(model, scn.start_topology)
    pf = operating_point(model, states)
    case = CASE_PARAMETERS[scn.case]
    comps: list[Component] = []
    conns: list[Connection] = []
    sg: list[str] = []
    ig: list[str] = []
    g_n, b_n = [], []
    for k, (name, kind, start) in enumerate(dg_units(model, pf, scn.case)):
        dg = model.dgs[k]
        (sg if kind == "SynchronousGenerator" else ig).append(name)
        comps.append(Component(name, fmus.fmu_path(kind), start))
        g, b = _norton(kind, dg.s_rated_mva)
        g_n.append(g)
        b_n.append(b)
        for part in ("re", "im"):
            conns.append(Connection(name, f"I_{part}", "net", _indexed(f"I_{part}", k + 1)))
            conns.append(Connection("net", _indexed(f"V_{part}", k + 1), name, f"V_{part}"))
    i_n = network.norton_currents(model, pf, g_n, b_n)
    net_start = {}
    for k in range(len(model.dgs)):
        net_start[_indexed("G_N", k + 1)] = g_n[k]
        net_start[_indexed("B_N", k + 1)] = b_n[k]
        net_start[_indexed("I_re", k + 1)] = float(i_n[k].real)
        net_start[_indexed("I_im", k + 1)] = float(i_n[k].imag)
    for s, closed in enumerate(states):
        net_start[_indexed("sw", s + 1)] = bool(closed)
    comps.append(Component("net", fmus.fmu_path("Network"), net_start))

    sup_start: dict = dict(case.get("Supervisor", {}))
    for g, name in enumerate(sg, start=1):
        dg = [d for d in model.dgs if d.kind == "synchronous"][g - 1]
        sup_start[_indexed("S_rated", g)] = dg.s_rated_mva
        conns.append(Connection(name, "omega", "sup", _indexed("omega", g)))
        conns.append(Connection("sup", _indexed("dFR_sg", g), name, "dFR"))
    for i, name in enumerate(ig, start=1):
        conns.append(Connection("sup", _indexed("dFR_ig", i), name, "dFR"))
    comps.append(Component("sup", fmus.fmu_path("Supervisor"), sup_start))

    # switch operations: exact-time Boolean events on the Network
    names = [s.name for s in model.switches]
    events: list[Event] = []
    state = list(states)
    for k, op in enumerate(scn.operations):
        if op.switch not in names:
            raise ScenarioError(f"operation[{k}].switch = {op.switch!r} is not a switch ({names})")
        j = names.index(op.switch)
        want = op.action == "close"
        if state[j] == want:
            raise ScenarioError(
                f"operation[{k}]: {op.switch} is already {'closed' if want else 'open'} at "
                f"t = {op.time}: the operation does not change the topology"
            )
        state[j] = want
        events.append(Event(op.time, "net", _indexed("sw", j + 1), want))

    signals = _disturbance_signals(scn, model)
    system = System(comps, conns, events, signals, [], model, pf, states, sg, ig)
    if scn.case == 1:
        if ffc_sets is None and any(op.ffc for op in scn.operations):
            raise ScenarioError(
                "case 1 needs its FFC sets: build(scn, ffc_sets) with the sets of "
                "orchestrator.analysis.ffc.design_for_scenario(scn)"
            )
        system.events += _ffc_deliveries(scn, system, ffc_sets)
    system.events.sort()
    if scn.record:
        system.record = [tuple(r.split(".", 1)) for r in scn.record]
    else:
        system.record = DEFAULT_RECORD(model, sg, ig)
    return system


def _ffc_deliveries(scn: Scenario, system: System, ffc_sets) -> list[Event]:
    """Events that deliver each FFC operation over the scenario's link (slot protocol).

    The link's seeded draws (loss, jitter) are made here, one per FFC operation in order;
    every delivery that is not lost is kept in ``system.deliveries`` (with its draws, so a
    system FMU can move it with a tunable delay).  A delivery that would arrive after
    ``scn.stop_time`` is not part of the run: it gives no events and is counted in
    ``system.dropped_deliveries``.
    """
    from orchestrator.microgrid import supervisor as sup

    link = scn.communication
    model = LinkModel(
        delay=link.delay, jitter=link.jitter, loss=link.loss, seed=link.seed, quantum=scn.step
    )
    rng = np.random.default_rng(link.seed)
    n_op = sup.sizes()["NOP"]
    events: list[Event] = []
    op_no = 0
    for k, op in enumerate(scn.operations):
        if not op.ffc:
            continue
        sg_f, ig_f = ffc_sets(system, k, op)
        op_no += 1
        slot = (op_no - 1) % n_op + 1
        lost, extra = model.draw(rng)
        if lost:  # the delivery was lost: this operation has no FFC
            continue
        arrival = model.arrive(op.time, extra)
        items = [
            Event(arrival, "sup", values, None)
            for _kind, values in sup.delivery_steps(slot, op_no, sg_f, ig_f)
        ]
        items.append(Event(arrival, "sup", f"nr[{slot}]", 1.0))
        system.deliveries.append(Delivery(model, op.time, extra, items))
        if arrival > scn.stop_time:
            system.dropped_deliveries += 1
            continue
        events += items
    return events


def _disturbance_signals(scn: Scenario, model: network.NetworkModel) -> list[Signal]:
    d = scn.disturbance
    out = []
    if d.regd_scale > 0:
        from orchestrator.microgrid.signals import regd

        t_data, v_data = regd()

        def load_scale(t, t_data=t_data, v_data=v_data):
            return 1.0 + d.regd_scale * float(
                np.interp(d.regd_offset_s + d.time_compression * t, t_data, v_data)
            )

        out.append(Signal("net", "load_scale", load_scale))
    if d.pv_scale > 0:
        from orchestrator.microgrid.signals import pv

        t_data, v_data = pv()
        v_norm = v_data / v_data.max()
        for k in range(len(model.pv)):

            def p_pv(t, t_data=t_data, v_norm=v_norm):
                return d.pv_scale * float(
                    np.interp(d.pv_offset_s + d.time_compression * t, t_data, v_norm)
                )

            out.append(Signal("net", _indexed("P_pv", k + 1), p_pv))
    return out


def rotating_inputs(system: System, f0: float = 60.0) -> list[RotatingInput]:
    """Every DG's terminal voltage turns with the COI frequency deviation within a step."""
    return [
        RotatingInput(name, "V_re", "V_im", ("sup", "df"), 2 * np.pi * f0)
        for name in system.sg + system.ig
    ]


def make_master(system: System, scn: Scenario, progress: bool = False) -> Master:
    """The master for a built system (with phasor extrapolation unless the scenario says
    ``extrapolation = "none"``); its results note the FFC deliveries dropped because they
    would arrive after the stop time (``dropped_deliveries``)."""
    return Master(
        system.components,
        system.connections,
        step=scn.step,
        ordering=scn.ordering,
        record=system.record,
        decimation=scn.decimation,
        signals=system.signals,
        progress=progress,
        rotating_inputs=rotating_inputs(system) if scn.extrapolation == "phasor" else (),
        notes={"dropped_deliveries": system.dropped_deliveries},
    )


def run(scn: Scenario, out: Path | None = None, progress: bool = False, ffc_sets=None) -> Result:
    """Build and run one scenario; ``out`` receives results.parquet (and error.json)."""
    system = build(scn, ffc_sets)
    return make_master(system, scn, progress).run(scn.stop_time, system.events, out=out)
