"""The test microgrid as a co-simulation: 4 SGs, 4 IGs, the Network and the Supervisor.

:func:`build` turns a :class:`~orchestrator.microgrid.scenario.Scenario` into the master's
components, connections and events:

* the network data (``orchestrator/microgrid/data``) and an islanded power flow of the start
  topology (active and reactive generation shared in proportion to rating, one Newton solve
  checked against pandapower in the tests) give every DG its P0, Q0, V0, theta0, so every
  unit starts in equilibrium; it is cached by content (:mod:`orchestrator.cosim.cache`);
* the Norton admittances G_N, B_N that the Network folds into its admittance matrix are read
  from the DG FMUs themselves (calculatedParameters), not retyped;
* switch operations become Boolean events on the Network at their exact times;
* in case 1, each operation's FFC coefficient sets and its NR-initiating signal are
  delivered to the Supervisor through the scenario's communication link (delay, jitter,
  loss), following the Supervisor's slot protocol (``fmus/Supervisor/README.md``).

:func:`build_and_run` builds and runs it with the master and writes results.
"""

from __future__ import annotations

import shutil
import sys
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import numpy as np

from orchestrator.cosim import fmubuild, fmus, timeline
from orchestrator.cosim.cache import ContentCache, file_digest, source_digest, versions
from orchestrator.cosim.delays import LinkModel
from orchestrator.cosim.master import (
    Component,
    Connection,
    Delivery,
    Event,
    ExtrapolatedInput,
    Master,
    Result,
    RotatingInput,
    Signal,
)
from orchestrator.cosim.results import ColumnMap
from orchestrator.cosim.units import unit_info
from orchestrator.microgrid import network, user_dg
from orchestrator.microgrid.scenario import Scenario, ScenarioError

__all__ = [
    "System",
    "build",
    "build_and_run",
    "make_master",
    "master_arguments",
    "coupling",
    "EVENT_SUBSTEPS",
    "CASE_PARAMETERS",
    "DEFAULT_RECORD",
    "start_topology",
    "microgrid_of",
    "unit_fmu",
    "supervisor_parameters",
    "filter_parameters",
    "topology_sequence",
    "F_COI_HZ",
]

#: the results' column of the COI frequency in Hz (``sup.f_coi`` times the network's f0),
#: added by :func:`build_and_run` beside the recorded per-unit ``sup.f_coi``
F_COI_HZ = "sup.f_coi_Hz"
#: the parts of a step that starts at an event point, with the ``"derotated"`` coupling
#: (docs/convergence.md: the first step after a switching holds what the restarted
#: extrapolation cannot give yet; in halves, case 1's peak error at 2.5 ms is 0.5636 mHz
#: against 1.669 mHz with that step whole)
EVENT_SUBSTEPS = 2

#: Settings of every microgrid that are not Table II defaults of the FMUs.  The IGs run
#: with constant reactive power (PQ mode) and the SGs' AVRs control the voltages: with
#: integral voltage control in the IGs as well, closing TSW1 of the test microgrid (a 0.04 pu
#: tie between IG1 at 742 and IG2 at 736, whose set points differ by 0.008 pu) makes a power
#: flow holding both voltages circulate 0.42 and 0.49 pu of reactive power (4 to 5 times the
#: IG ratings).  A microgrid file's ``mode = "PV"`` gives an IG its voltage control back
#: (``DG.parameters``, which come after these).
#: The DGs' RK4 sub-step ``h_int`` is 1.25 ms (the FMUs' own default is 0.5 ms): at the
#: default step of 2.5 ms two sub-steps per step, one in each half of the step after an
#: event, as accurate as 0.5 ms at these steps and within their RK4 bound of about 2.8 ms
#: (docs/convergence.md, "The DG sub-step").
MICROGRID_PARAMETERS = {
    "SynchronousGenerator": {"h_int": 1.25e-3},
    "InverterGenerator": {"K_pV": 0.0, "K_iV": 0.0, "h_int": 1.25e-3},
}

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
    #: the DGs whose unit is a user's FMU: component name -> its UserDG
    user_dgs: dict = field(default_factory=dict)


def operating_point(
    model: network.NetworkModel, states: tuple[bool, ...], v_ref: float = 1.0, tol: float = 1e-10
) -> network.PowerFlowResult:
    """Power flow with active AND reactive generation shared in proportion to rating.

    The first DG holds ``|V| = v_ref`` and the angle reference; every DG supplies its
    rating's share of the total active and of the total reactive output, each DG's |V|
    being what makes it so (one Newton solve,
    :func:`orchestrator.microgrid.network.shared_power_flow`; pandapower is its independent
    check in the tests).  Each unit starts at these values: an SG's AVR takes the |V| as its
    reference, an IG its P and Q (and, in mode PV, its |V|).  After a switching the SGs'
    proportional AVRs keep their |V| close to it and IGs in mode PQ keep their Q, so the
    voltages move (``docs/feeders.md``).  The DG outputs are those the solved voltages
    imply, so the units start in exact equilibrium.

    The result is cached by content (:mod:`orchestrator.cosim.cache`): the network data, the
    switch states, ``v_ref``, ``tol`` and the code of this module and of ``network``; runs
    in one process share it, and other processes read it from the disk cache.  Treat it as
    read-only.

    Raises
    ------
    RuntimeError
        If the power flow has no solution, or if its solution asks a DG for more than its
        rating (no operating point the DGs can hold).
    """
    states = tuple(bool(x) for x in states)
    parts = operating_point_key(model, states, v_ref, tol)
    return _OP_CACHE.get_or_compute(parts, lambda: _operating_point(model, states, v_ref, tol))


def operating_point_key(model, states, v_ref: float = 1.0, tol: float = 1e-10) -> tuple:
    """Everything :func:`operating_point` is computed from (its cache key parts): the
    network data, the switch states, ``v_ref``, ``tol`` and the code
    (:func:`_code_version`)."""
    states = tuple(bool(x) for x in states)
    return ("operating point", _code_version(), model, states, float(v_ref), float(tol))


def _code_version() -> dict:
    """What the set-up results of this module are computed by (part of every cache key)."""
    return {
        "source": source_digest(network, sys.modules[__name__]),
        "versions": versions("numpy", "scipy"),
    }


def _operating_point(model, states, v_ref, tol) -> network.PowerFlowResult:
    pf = network.shared_power_flow(model, states, v_ref=v_ref, tol=tol)
    loading = network.dg_loading(model, pf)
    over = np.flatnonzero(loading > 1)
    if over.size:
        k = int(over[0])
        rating = model.dgs[k].s_rated_mva / model.s_base_mva
        raise RuntimeError(
            f"no operating point within the DG ratings: {model.dgs[k].name} would supply "
            f"|S| = {loading[k] * rating:.4g} pu, its rating is {rating:.4g} pu (on S_base = "
            f"{model.s_base_mva:g} MVA)"
        )
    return pf


def _pf_to_plain(pf: network.PowerFlowResult) -> dict:
    return {
        "v": pf.v,
        "energized": pf.energized,
        "p_dg": pf.p_dg,
        "q_dg": pf.q_dg,
        "p_load": pf.p_load,
        "q_load": pf.q_load,
        "p_loss": pf.p_loss,
        "p_pv": pf.p_pv,
    }


def _pf_from_plain(d: dict) -> network.PowerFlowResult:
    pf = network.PowerFlowResult(**d)
    n = len(pf.v)
    if pf.v.dtype != complex or pf.energized.dtype != bool or pf.energized.shape != (n,):
        raise ValueError("an operating point with arrays of the wrong type or size")
    if pf.p_dg.shape != pf.q_dg.shape or not all(
        isinstance(getattr(pf, f), float) for f in ("p_load", "q_load", "p_loss", "p_pv")
    ):
        raise ValueError("an operating point with bad DG outputs or totals")
    return pf


_OP_CACHE = ContentCache("operating-point", encode=_pf_to_plain, decode=_pf_from_plain)


@cache
def test_microgrid() -> network.NetworkModel:
    """The test microgrid's network model, built once per process (runs share its power
    flows through :func:`operating_point`'s cache)."""
    return network.build_test_microgrid()


test_microgrid.__test__ = False  # not a pytest test


def microgrid_of(scn: Scenario) -> network.NetworkModel:
    """The network model a scenario runs on: its ``microgrid`` file, or the test microgrid.

    A microgrid file is read once per process and content (file bytes and modification time
    are its key), so the runs of a sweep share one model.

    Raises
    ------
    ScenarioError
        For a microgrid file the FMUs cannot represent (the message names the element).
    """
    if not scn.microgrid:
        return test_microgrid()
    path = Path(scn.microgrid)
    try:
        stat = path.stat()
    except OSError as exc:
        raise ScenarioError(f"microgrid = {scn.microgrid!r}: {exc.strerror}") from exc
    return _feeder_model(str(path.resolve()), stat.st_mtime_ns, stat.st_size)


@cache
def _feeder_model(path: str, _mtime_ns: int, _size: int) -> network.NetworkModel:
    from orchestrator.microgrid import feeder

    try:
        return feeder.load(path).model
    except feeder.FeederError as exc:
        raise ScenarioError(str(exc)) from exc


def unit_fmu(model: network.NetworkModel, kind: str, fmi_version: int = 2) -> Path:
    """The FMU of ``kind`` for a network: the shipped one for the test microgrid; for another
    feeder, the Network with its sizes and resource file and the Supervisor with its numbers
    of SGs and IGs, compiled from the bundled sources once and cached by content
    (:mod:`orchestrator.cosim.fmubuild`).  ``fmi_version`` 3: the shipped FMI 3.0 builds
    (the same element names; feeder variants are compiled as FMI 2.0 only)."""
    if model == test_microgrid() or kind in ("SynchronousGenerator", "InverterGenerator"):
        return fmus.fmu_path(kind, fmi_version)
    if fmi_version == 3:
        raise ScenarioError(
            f"fmi_version = 3: {model.name} needs a {kind} FMU of its own size, and those are "
            "compiled as FMI 2.0 only (fmi_version = 2 runs it)"
        )
    n_sg = sum(d.kind == "synchronous" for d in model.dgs)
    n_ig = len(model.dgs) - n_sg
    if kind == "Supervisor":
        if n_sg == 0:
            raise ScenarioError(
                f"{model.name}: no SG; the Supervisor FMU needs one (an SG holds the voltage "
                "and its inertia is the COI's)"
            )
        return fmubuild.build_variant("Supervisor", {"G": n_sg, "I": n_ig})
    if kind == "Network":
        # a size of 0 (no switch, load area or PV site) is an FMU without those arrays
        dims = {
            "N_NODE": len(model.nodes),
            "N_SW": len(model.switches),
            "N_DG": len(model.dgs),
            "N_AREA": len(model.areas),
            "N_PV": len(model.pv),
        }
        res = {"network.txt": network.format_resource(model).encode()}
        return fmubuild.build_variant("Network", dims, res)
    raise ValueError(f"unknown FMU kind {kind!r}")


def supervisor_parameters(model: network.NetworkModel) -> dict[str, float]:
    """The Supervisor's participation factors and COI weights for a network.

    The test microgrid keeps Table II's (the shipped FMU's start values: alpha_g = 0.15,
    beta_i = 0.10, gamma_i = 0.30/0.30/0.20/0.20, M_g = 2 s); another feeder shares the SFC
    by rating (alpha_g = S_g / S_DG, beta_i = S_i / S_DG over all DGs; gamma_i = S_i / S_IG
    over the IGs) and weighs the COI with each SG's own M.  Every SG's ``S_rated`` is set.
    """
    sgs = [d for d in model.dgs if d.kind == "synchronous"]
    igs = [d for d in model.dgs if d.kind != "synchronous"]
    out = {_indexed("S_rated", g): d.s_rated_mva for g, d in enumerate(sgs, start=1)}
    if model == test_microgrid():
        table = fmus.start_values("Supervisor")
        for name in ("alpha", "beta", "gamma", "M"):
            out |= {k: v for k, v in table.items() if k.startswith(name + "[")}
        return out
    total = sum(d.s_rated_mva for d in model.dgs)
    s_ig = sum(d.s_rated_mva for d in igs)
    m_default = fmus.start_values("SynchronousGenerator")["M"]
    for g, d in enumerate(sgs, start=1):
        out[_indexed("alpha", g)] = d.s_rated_mva / total
        out[_indexed("M", g)] = dict(d.parameters).get("M", m_default)
    for i, d in enumerate(igs, start=1):
        out[_indexed("beta", i)] = d.s_rated_mva / total
        out[_indexed("gamma", i)] = d.s_rated_mva / s_ig
    return out


def start_topology(model: network.NetworkModel, ops: tuple[str, ...]) -> tuple[bool, ...]:
    """Switch states after the faults with the named switches toggled in order."""
    names = [s.name for s in model.switches]
    state = list(model.initial_switch_states())
    for name in ops:
        if name not in names:
            raise ScenarioError(
                f"start_topology: unknown switch {name!r} (known: {', '.join(names)})"
            )
        k = names.index(name)
        state[k] = not state[k]
    return tuple(state)


def topology_sequence(
    model: network.NetworkModel, start: tuple[bool, ...], operations
) -> list[tuple[str, float, tuple[bool, ...]]]:
    """The topologies of a scenario: (label, time it begins, switch states) of the start and
    of the state after each operation.

    Raises
    ------
    ScenarioError
        If an operation names no switch of the model or does not change the topology.
    """
    names = [s.name for s in model.switches]
    state = list(start)
    out = [("start", 0.0, tuple(state))]
    for k, op in enumerate(operations):
        if op.switch not in names:
            raise ScenarioError(
                f"operation[{k}].switch = {op.switch!r} is not a switch ({', '.join(names)})"
            )
        j = names.index(op.switch)
        want = op.action == "close"
        if state[j] == want:
            raise ScenarioError(
                f"operation[{k}]: {op.switch} is already {'closed' if want else 'open'} at "
                f"t = {op.time}: the operation does not change the topology"
            )
        state[j] = want
        out.append((f"{op.action} {op.switch}", float(op.time), tuple(state)))
    return out


def _norton(kind: str, dg: network.DG, s_base: float) -> tuple[float, float]:
    """G_N, B_N (pu on ``s_base``) of a DG, read from its FMU after initialization with the
    unit's rating, the system base and its parameter overrides (cached by the FMU file's
    content and those values)."""
    path = fmus.fmu_path(kind)
    params = {"S_rated": float(dg.s_rated_mva), "S_base": float(s_base), **_own(dg, kind)}
    g, b = _NORTON_CACHE.get_or_compute(
        _norton_key(kind, params), lambda: _read_norton(path, params)
    )
    return g, b


def _norton_key(kind: str, params: dict) -> tuple:
    """The FMU file (binaries and GUID), the parameters set and the code."""
    path = fmus.fmu_path(kind)
    return ("norton", _code_version(), file_digest(path), kind, sorted(params.items()))


def _read_norton(path: Path, params: dict) -> list[float]:
    from fmpy import extract, instantiate_fmu, read_model_description

    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzip = extract(str(path))
    fmu = instantiate_fmu(unzip, md, fmi_type="CoSimulation")
    try:
        # at no load: the FMU defaults' P0, Q0 are the test microgrid's and may not fit
        # another rating (G_N, B_N do not depend on the operating point)
        values = {"P0": 0.0, "Q0": 0.0, **params}
        fmu.setReal([vr[k] for k in values], list(values.values()))
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        g, b = fmu.getReal([vr["G_N"], vr["B_N"]])
    finally:
        fmu.terminate()
        fmu.freeInstance()
        shutil.rmtree(unzip, ignore_errors=True)
    return [float(g), float(b)]


def _norton_from_plain(d) -> tuple[float, float]:
    if not (isinstance(d, list) and len(d) == 2 and all(isinstance(x, float) for x in d)):
        raise ValueError(f"a Norton admittance must be two floats, got {d!r}")
    return d[0], d[1]


_NORTON_CACHE = ContentCache("norton-admittance", encode=list, decode=_norton_from_plain)


def _own(dg: network.DG, kind: str) -> dict[str, float]:
    """The DG's parameter overrides that the kind's FMU has (all of them for a built-in DG;
    a user's FMU modelled as the kind may have others)."""
    own = dict(dg.parameters)
    if dg.fmu is None:
        return own
    known = fmus.start_values(kind, "parameter")
    return {k: v for k, v in own.items() if k in known}


def filter_parameters(model: network.NetworkModel, dg: network.DG) -> dict[str, float]:
    """An IG's filter ``R_f``, ``L_f`` (ohm, henry referred to the network's voltage) that
    keep Table II's per-unit impedance on the unit's own rating at the network's frequency.

    Table II's values (the InverterGenerator FMU's start values: 1.22 ohm and 0.05 H for
    0.31 MVA at 4.8 kV and 60 Hz, i.e. R_f = 0.01641 pu, X_f = 0.2536 pu) scaled by the
    impedance base ``V_base^2 / S_rated`` of the unit and, for L_f, by the frequency; the
    test microgrid's IGs get Table II's values exactly.  A DG's own ``R_f``, ``L_f``
    (``DG.parameters``) override these.  An SG's machine parameters are per unit on its
    rating already: nothing to refer.
    """
    if dg.kind == "synchronous":
        return {}
    table = fmus.start_values("InverterGenerator", "parameter")
    scale = (model.v_base_kv**2 / dg.s_rated_mva) / (table["V_base"] ** 2 / table["S_rated"])
    return {
        "R_f": table["R_f"] * scale,
        "L_f": table["L_f"] * (scale * table["f0"] / model.f_hz),
    }


def dg_units(model: network.NetworkModel, pf: network.PowerFlowResult, case: int = 2):
    """(component name, FMU kind, start values) of every DG at a power-flow operating point.

    Names are ``sg1..sgG`` and ``ig1..igI`` in ``model.dgs`` order; the start values put
    each unit in equilibrium at the power flow (P0, Q0, V0, theta0, and the matching
    terminal voltage inputs) at the network's frequency ``f0`` (and, for an IG, its voltage
    base ``V_base``, to which its filter R_f, L_f are referred), with the unit's own
    parameter overrides (``DG.parameters``, from a microgrid file) and then the case's
    parameters (Table IV).  An IG's filter keeps Table II's per-unit impedance on its
    rating (:func:`filter_parameters`) unless the unit's overrides give it.  A user's DG
    FMU (``DG.fmu``) modelled as a kind gets these values of the kind (its FMU takes those
    it declares, :func:`orchestrator.microgrid.user_dg.unit_start`); one with its own
    response gets the contract's values and its overrides only.

    Raises
    ------
    ScenarioError
        If a DG is de-energized in the power flow's topology.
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
            bus, label = model.bus_of(idx[dg.node])
            raise ScenarioError(
                f"{model.name}: {dg.name} at bus {bus}"
                + (f" {label!r}" if label and label != bus else "")
                + f": de-energized in the start topology, not in {model.dgs[0].name}'s island "
                "(start from a topology that connects it: start_topology)"
            )
        start = {
            "S_rated": dg.s_rated_mva,
            "S_base": model.s_base_mva,
            "P0": float(pf.p_dg[k]),
            "Q0": float(pf.q_dg[k]),
            "V0": float(abs(v)),
            "theta0": float(np.angle(v)),
            "V_re": float(v.real),
            "V_im": float(v.imag),
            "f0": model.f_hz,
        }
        if dg.fmu is not None and not dg.fmu.kind_model:
            out.append((name, kind, start | dict(dg.parameters)))
            continue
        start |= {
            **({"V_base": model.v_base_kv} if kind == "InverterGenerator" else {}),
            **filter_parameters(model, dg),
            **MICROGRID_PARAMETERS.get(kind, {}),
            **_own(dg, kind),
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
        S_g(s), H_i(s) of operation ``k`` (python-control systems or ``(num, den)``
        coefficient pairs, as :mod:`orchestrator.microgrid.supervisor` takes them), used in
        case 1.  Required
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
    model = microgrid_of(scn)
    states = start_topology(model, scn.start_topology)
    pf = operating_point(model, states)
    timeline.mark("operating point")
    case = CASE_PARAMETERS[scn.case]
    comps: list[Component] = []
    conns: list[Connection] = []
    sg: list[str] = []
    ig: list[str] = []
    g_n, b_n = [], []
    users: dict[str, user_dg.UserDG] = {}
    unit_of: dict[str, network.DG] = {}
    for k, (name, kind, start) in enumerate(dg_units(model, pf, scn.case)):
        dg = unit_of[name] = model.dgs[k]
        (sg if kind == "SynchronousGenerator" else ig).append(name)
        if dg.fmu is None:
            comps.append(Component(name, unit_fmu(model, kind, scn.fmi_version), start))
            g, b = _norton(kind, dg, model.s_base_mva)
        else:  # a user's FMU: its own names, the start values it declares, its G_N, B_N
            users[name] = dg.fmu
            comps.append(Component(name, Path(dg.fmu.path), user_dg.unit_start(dg, start)))
            g, b = user_dg.norton(dg.fmu, comps[-1].start)
        g_n.append(g)
        b_n.append(b)
        for part in ("re", "im"):
            i_k, v_k = user_dg.terminal(dg, f"I_{part}"), user_dg.terminal(dg, f"V_{part}")
            conns.append(Connection(name, i_k, "net", _indexed(f"I_{part}", k + 1)))
            conns.append(Connection("net", _indexed(f"V_{part}", k + 1), name, v_k))
    i_n = network.norton_currents(model, pf, g_n, b_n)
    net_start = {}
    for k in range(len(model.dgs)):
        net_start[_indexed("G_N", k + 1)] = g_n[k]
        net_start[_indexed("B_N", k + 1)] = b_n[k]
        net_start[_indexed("I_re", k + 1)] = float(i_n[k].real)
        net_start[_indexed("I_im", k + 1)] = float(i_n[k].imag)
    for s, closed in enumerate(states):
        net_start[_indexed("sw", s + 1)] = bool(closed)
    for k, site in enumerate(model.pv):
        if site.p_nom:
            net_start[_indexed("P_pv", k + 1)] = site.p_nom
    comps.append(Component("net", unit_fmu(model, "Network", scn.fmi_version), net_start))

    sup_start: dict = {**supervisor_parameters(model), **case.get("Supervisor", {})}
    for g, name in enumerate(sg, start=1):
        omega, dfr = (user_dg.terminal(unit_of[name], v) for v in ("omega", "dFR"))
        conns.append(Connection(name, omega, "sup", _indexed("omega", g)))
        conns.append(Connection("sup", _indexed("dFR_sg", g), name, dfr))
    for i, name in enumerate(ig, start=1):
        dfr = user_dg.terminal(unit_of[name], "dFR")
        conns.append(Connection("sup", _indexed("dFR_ig", i), name, dfr))
    comps.append(Component("sup", unit_fmu(model, "Supervisor", scn.fmi_version), sup_start))

    # switch operations: exact-time Boolean events on the Network
    names = [s.name for s in model.switches]
    topology_sequence(model, states, scn.operations)  # (checks every operation)
    events = [
        Event(op.time, "net", _indexed("sw", names.index(op.switch) + 1), op.action == "close")
        for op in scn.operations
    ]

    signals = _disturbance_signals(scn, model)
    system = System(comps, conns, events, signals, [], model, pf, states, sg, ig)
    system.user_dgs = users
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
    # a user's DG: its FMU's names; the default record leaves out what the FMU lacks
    system.record = user_dg.mapped_record(system.record, users, keep_missing=bool(scn.record))
    timeline.mark("system built")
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
    size = sup.sizes(next(c.fmu for c in system.components if c.name == "sup"))
    n_op = size["NOP"]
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
            for _kind, values in sup.delivery_steps(
                slot, op_no, sg_f, ig_f, n_sg=size["G"], n_ig=size["I"], nc=size["NC"]
            )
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

        # (t may be an array of times: the compiled engine evaluates the signals up front)
        def load_scale(t, t_data=t_data, v_data=v_data):
            return 1.0 + d.regd_scale * np.interp(
                d.regd_offset_s + d.time_compression * t, t_data, v_data
            )

        out.append(Signal("net", "load_scale", load_scale, vectorized=True))
    if d.pv_scale > 0:
        from orchestrator.microgrid.signals import pv

        t_data, v_data = pv()
        v_norm = v_data / v_data.max()
        for k in range(len(model.pv)):

            def p_pv(t, t_data=t_data, v_norm=v_norm):
                return d.pv_scale * np.interp(
                    d.pv_offset_s + d.time_compression * t, t_data, v_norm
                )

            out.append(Signal("net", _indexed("P_pv", k + 1), p_pv, vectorized=True))
    return out


def rotating_inputs(system: System) -> list[RotatingInput]:
    """Every DG's terminal voltage turns with the COI frequency deviation within a step (at
    the network's nominal frequency); a user's DG FMU only if it can take it
    (``UserDG.rotating``)."""
    out = []
    for name in system.sg + system.ig:
        user = system.user_dgs.get(name)
        if user is not None and not user.rotating:
            continue  # a user's FMU that takes no input derivatives: its inputs are held
        v_re, v_im = (user.name(v) if user else v for v in ("V_re", "V_im"))
        out.append(RotatingInput(name, v_re, v_im, ("sup", "df"), 2 * np.pi * system.model.f_hz))
    return out


def supervisor_sample_period(system: System) -> float | None:
    """The Supervisor's sampling period T_s of its SFC outputs in seconds (None when it
    runs continuous: ``sampled = false``)."""
    start = {
        **fmus.start_values("Supervisor"),
        **next(c.start for c in system.components if c.name == "sup"),
    }
    sampled = start.get("sampled", True)
    if isinstance(sampled, str):
        sampled = sampled.strip().lower() in ("true", "1")
    return float(start["T_s"]) if sampled else None


def extrapolated_inputs(system: System) -> list[ExtrapolatedInput]:
    """The scalar inputs the second-order coupling extrapolates besides the DG voltages
    (docs/convergence.md): the SG speeds into the Supervisor (its SFC integrates the COI
    frequency) and the Supervisor's references dFR into the DGs, restarted at its sample
    instants t_0 + j T_s (the SFC part of dFR is sampled and held); a user's DG FMU only
    if it can take them (``UserDG.rotating``)."""
    t_s = supervisor_sample_period(system)
    out = []
    for c in system.connections:
        user = system.user_dgs.get(c.dst)
        if c.dst == "sup" and c.dst_var.startswith("omega["):
            out.append(ExtrapolatedInput(c.dst, c.dst_var))
        elif c.src == "sup" and c.dst_var == (user.name("dFR") if user else "dFR"):
            if user is not None and not user.rotating:
                continue  # a user's FMU that takes no input derivatives: dFR is held
            out.append(ExtrapolatedInput(c.dst, c.dst_var, sample_period=t_s))
    return out


def coupling(system: System, scn: Scenario) -> dict:
    """The master's input extrapolation for a scenario's ``extrapolation``: the keywords
    ``rotating_inputs``, ``extrapolation`` and ``extrapolated_inputs`` of
    :class:`~orchestrator.cosim.master.Master` (and of a system FMU).

    ``"derotated"`` (the default): the DG voltages, the SG speeds into the Supervisor and
    its references into the DGs from their last two points (second order in h), the
    step after each event point in :data:`EVENT_SUBSTEPS` parts;
    ``"phasor"``: the DG voltages turn with the COI frequency only (first order);
    ``"none"``: every input held over the step."""
    if scn.extrapolation == "none":
        return {"rotating_inputs": (), "extrapolation": "rotation", "extrapolated_inputs": ()}
    if scn.extrapolation == "phasor":
        return {
            "rotating_inputs": rotating_inputs(system),
            "extrapolation": "rotation",
            "extrapolated_inputs": (),
        }
    # a user's FMU that cannot vary its step takes the step after an event whole
    variable = all(unit_info(c.name, c.fmu).caps.variable_step for c in system.components)
    return {
        "rotating_inputs": rotating_inputs(system),
        "extrapolation": "derotated",
        "extrapolated_inputs": extrapolated_inputs(system),
        "event_substeps": EVENT_SUBSTEPS if variable else 1,
    }


def make_master(system: System, scn: Scenario, progress: bool = False) -> Master:
    """The master for a built system, with the scenario's engine and input extrapolation
    (:func:`coupling`); its results carry the COI frequency in Hz beside ``sup.f_coi``
    (:data:`F_COI_HZ`, when that is recorded) and note the FFC deliveries dropped because
    they would arrive after the stop time (``dropped_deliveries``)."""
    return Master(**master_arguments(system, scn, progress))


def master_arguments(system: System, scn: Scenario, progress: bool = False) -> dict:
    """The keyword arguments of :class:`~orchestrator.cosim.master.Master` that
    :func:`make_master` gives it (for a master with some of them changed, as the convergence
    benchmark's candidates)."""
    f_coi = ("sup", "f_coi") in [tuple(r) for r in system.record]
    derived = [(F_COI_HZ, "sup.f_coi", system.model.f_hz)] if f_coi else []
    return dict(
        components=system.components,
        connections=system.connections,
        step=scn.step,
        ordering=scn.ordering,
        record=system.record,
        decimation=scn.decimation,
        signals=system.signals,
        progress=progress,
        notes={"dropped_deliveries": system.dropped_deliveries},
        engine=scn.engine,
        # a user's DG's columns by the contract's names
        column_map=ColumnMap(rename=user_dg.result_columns(system.user_dgs), derived=derived),
        **coupling(system, scn),
    )


def build_and_run(
    scn: Scenario, out: Path | None = None, progress: bool = False, ffc_sets=None
) -> Result:
    """Build one scenario (:func:`build`) and run it with its master (:func:`make_master`);
    ``out`` receives results.parquet as the run goes (and error.json)."""
    system = build(scn, ffc_sets)
    timeline.mark("master start")
    return make_master(system, scn, progress).run(scn.stop_time, system.events, out=out)
