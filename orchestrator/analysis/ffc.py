"""Feedforward controllers of paper (26)-(29), designed per switch operation.

For an operation with load-demand response p(s) (14)-(16), the FFCs are

    S_g(s) = alpha_g p(s) / ((s T_L + 1) t_hat_g(s)) * 1/(s tau + 1)              (28)
    H_i(s) = (beta_i + s T_L gamma_i / (s T_H + 1)) p(s) / ((s T_L + 1) v_hat_i(s))  (29)

driven by the NR-initiating step.  t_hat_g, v_hat_i are the prime-mover and IG models the
FFC designer believes: T_1g (1 + e), T_Ei (1 + e) for a model error e.  S_g of (28) is
improper by one degree (t_g has relative degree 2, (s T_L + 1) gives one back, p is
biproper), so it gets the roll-off 1/(s tau + 1), tau = T_H, the same time constant the IG
branch uses.

Three load models for p(s):

``network``  the analytical model of the operation (:mod:`orchestrator.analysis.mgmodel`),
             reduced to ``order`` states by balanced truncation (python-control / slycot);
``static``   p(s) = Delta P_L: the difference of two power flows (loads plus losses);
``nominal``  p(s) = the nominal power of the loads the operation restores (or sheds).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from functools import cache
from typing import TYPE_CHECKING

import numpy as np

from orchestrator.analysis import mgmodel, responses
from orchestrator.analysis.mgmodel import OperationModel, operation_model, power_flow_dpl
from orchestrator.cosim import fmus, linearize, timeline
from orchestrator.cosim.cache import (
    ContentCache,
    cache_dir,
    file_digest,
    source_digest,
    versions,
)
from orchestrator.microgrid import builder, network, user_dg

if TYPE_CHECKING:
    import control

__all__ = [
    "run_with_ffcs",
    "sets_for",
    "FfcDesignResult",
    "reduced_p",
    "design",
    "design_for_scenario",
    "operation_states",
    "static_dpl",
    "nominal_dpl",
    "FfcCoefficients",
    "design_coefficients",
    "design_key",
    "prepare",
]


def _one_blas_thread():
    """A context in which the BLAS/LAPACK libraries loaded so far (numpy's, scipy's,
    slycot's OpenBLAS) run on one thread.

    The design's matrices are small (about 100 states): OpenBLAS's threads only cost there,
    and on a loaded 2-core machine a threaded ``control.balred`` measured 1.3 to 2.5 s
    against 0.04 s on one thread (two reductions of a 91-state model).
    """
    import control  # noqa: F401  (loads scipy's and slycot's BLAS before the limit)
    import slycot  # noqa: F401
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1, user_api="blas")


@cache
def _s():
    """The Laplace variable (python-control is imported only when a design is computed)."""
    import control

    return control.tf("s")


def _params():
    sg = fmus.start_values("SynchronousGenerator")
    ig = fmus.start_values("InverterGenerator")
    sup = fmus.start_values("Supervisor")
    return sg, ig, sup


def _array(values: dict, name: str) -> list[float]:
    keys = sorted(
        (k for k in values if k.startswith(name + "[")), key=lambda k: int(k[len(name) + 1 : -1])
    )
    return [values[k] for k in keys]


def _without_rotation(om: OperationModel) -> control.StateSpace:
    """p(s) with the common-angle mode removed (angles relative to the first angle state
    of the COI reference)."""
    import control

    r = om.rotation
    ref = int(np.argmax(om.coi_angle))
    n = len(r)
    m = np.eye(n) - np.outer(r, np.eye(n)[ref])
    keep = [k for k in range(n) if k != ref]
    a = (m @ om.A_MG)[np.ix_(keep, keep)]
    b = (m @ om.B_MG @ om.dI_T)[keep].reshape(-1, 1)
    c = om.K_X[keep].reshape(1, -1)
    d = np.array([[-(om.K_I @ om.dI_T)]])
    return control.ss(a, b, c, d)


def reduced_p(om: OperationModel, order: int = 4) -> tuple[control.StateSpace, float]:
    """p(s) reduced by balanced truncation, with the H-infinity norm of the error.

    Returns
    -------
    (StateSpace, float)
        The reduced p(s) (the DC gain matched) and ||p - p_reduced||_inf.
    """
    import control

    with _one_blas_thread():
        full = _without_rotation(om)
        if order == 0:
            red = control.ss([], [], [], [[float(full.dcgain())]])
        else:
            red = control.balred(full, order, method="matchdc")
        w = np.logspace(-3, 3, 400)
        err = np.max(np.abs(full(1j * w).ravel() - red(1j * w).ravel()))
    return red, float(err)


@dataclass
class FfcDesignResult:
    """The FFCs of one operation and what they were designed from."""

    label: str
    load_model: str
    p: control.StateSpace | control.TransferFunction
    p_reduction_error: float
    dpl_inf: float
    S: list  # S_g(s) per SG (python-control)
    H: list  # H_i(s) per IG


def design(
    p_of_s,
    error: float = 0.0,
    label: str = "",
    load_model: str = "network",
    p_reduction_error: float = 0.0,
    model=None,
) -> FfcDesignResult:
    """The FFC filters (28)-(29) of every DG for a load-demand response p(s).

    ``model``: the network whose DGs get filters (default the test microgrid): its
    participation factors (:func:`orchestrator.microgrid.builder.supervisor_parameters`)
    and each DG's own t_g(s) or v_i(s) (the FMU defaults with the unit's overrides).
    """
    import control

    _s_ = _s()
    sg, ig, sup = _params()
    model = network_model() if model is None else model
    # the participation factors of this network replace the shipped FMU's (sized for the
    # test microgrid's 4 SGs and 4 IGs)
    shared = ("alpha[", "beta[", "gamma[", "M[", "S_rated[")
    sup = {k: v for k, v in sup.items() if not k.startswith(shared)}
    sup |= builder.supervisor_parameters(model)
    alpha, beta, gamma = _array(sup, "alpha"), _array(sup, "beta"), _array(sup, "gamma")
    t_l, t_h = sup["T_L"], sup["T_H"]
    p_tf = control.ss2tf(p_of_s) if isinstance(p_of_s, control.StateSpace) else p_of_s
    if not isinstance(p_tf, control.TransferFunction):
        p_tf = control.tf([float(p_of_s)], [1.0])
    roll = 1 / (t_h * _s_ + 1)
    # the prime mover and the IG as the FFC designer believes them: T_1g, T_Ei (1 + e); a
    # user's DG given by its power response: that response (user_dg.response)
    t_hat, v_hat = [], []
    for d in model.dgs:
        own = user_dg.response(d, _s_, error)
        if d.kind == "synchronous":
            p = {**sg, **dict(d.parameters)}
            tk = (p[f"T{k}"] for k in range(1, 7))
            t_hat.append(responses.prime_mover(_s_, *tk, e=error) if own is None else own)
        else:
            p = {**ig, **dict(d.parameters)}
            v_hat.append(responses.inverter(_s_, p["T_E"], e=error) if own is None else own)
    S = [
        control.minreal(a * (p_tf / ((t_l * _s_ + 1) * t) * roll), verbose=False)
        for a, t in zip(alpha, t_hat, strict=True)
    ]
    H = [
        control.minreal(
            responses.ig_share(_s_, b, g, t_l, t_h) * (p_tf / ((t_l * _s_ + 1) * v)),
            verbose=False,
        )
        for b, g, v in zip(beta, gamma, v_hat, strict=True)
    ]
    dc = float(np.real(control.dcgain(p_tf)))
    return FfcDesignResult(label, load_model, p_of_s, p_reduction_error, dc, S, H)


def operation_states(model, start, operations):
    """(before, after) switch states of every operation of a scenario."""
    names = [s.name for s in model.switches]
    state = list(start)
    out = []
    for op in operations:
        before = tuple(state)
        state[names.index(op.switch)] = op.action == "close"
        out.append((before, tuple(state)))
    return out


def static_dpl(model, before, after, case: int = 2) -> float:
    """Delta P_L (loads plus losses) from the power flows before and after the operation,
    with the DG controls of the model (:func:`orchestrator.analysis.mgmodel.power_flow_dpl`)."""
    return float(power_flow_dpl(model, before, after, case)["dpl"])


def nominal_dpl(model, before, after) -> float:
    """The nominal power of the loads the operation energizes (minus those it de-energizes)."""
    en_b = network.energized_nodes(model, before)
    en_a = network.energized_nodes(model, after)
    p0 = np.array([n.p0 for n in model.nodes])
    return float(p0[en_a & ~en_b].sum() - p0[en_b & ~en_a].sum())


def network_model():
    """The test microgrid's network model (shared with :mod:`orchestrator.microgrid.builder`)."""
    return builder.test_microgrid()


@dataclass(frozen=True)
class FfcCoefficients:
    """The FFCs of one operation as the Supervisor takes them, and what they came from.

    ``S`` and ``H`` hold one ``(num, den)`` pair per SG and per IG: the coefficients (in
    descending powers of s) of the python-control designs of :func:`design`, bit for bit.
    """

    load_model: str
    dpl_inf: float
    p_reduction_error: float
    S: list  # (num, den) per SG
    H: list  # (num, den) per IG


def _coefficient_pairs(systems) -> list[tuple[np.ndarray, np.ndarray]]:
    import control

    out = []
    for sys_ in systems:
        tf = control.ss2tf(sys_) if isinstance(sys_, control.StateSpace) else sys_
        out.append(
            (
                np.array(tf.num[0][0], dtype=float).ravel(),
                np.array(tf.den[0][0], dtype=float).ravel(),
            )
        )
    return out


def _coefficients_to_plain(c: FfcCoefficients) -> dict:
    return {
        "load_model": c.load_model,
        "dpl_inf": c.dpl_inf,
        "p_reduction_error": c.p_reduction_error,
        "S": [list(pair) for pair in c.S],
        "H": [list(pair) for pair in c.H],
    }


def _coefficients_from_plain(d: dict) -> FfcCoefficients:
    def pairs(items, what):
        out = []
        for pair in items:
            num, den = pair
            for a in (num, den):
                if not (isinstance(a, np.ndarray) and a.ndim == 1 and a.dtype == float):
                    raise ValueError(f"{what}: coefficients must be 1-D float arrays")
                if not np.all(np.isfinite(a)):
                    raise ValueError(f"{what}: coefficients must be finite")
            if den.size == 0:
                raise ValueError(f"{what}: empty denominator")
            out.append((num, den))
        return out

    if not isinstance(d["load_model"], str):
        raise ValueError("load_model must be a string")
    return FfcCoefficients(
        d["load_model"],
        float(d["dpl_inf"]),
        float(d["p_reduction_error"]),
        pairs(d["S"], "S"),
        pairs(d["H"], "H"),
    )


_DESIGN_CACHE = ContentCache(
    "ffc-design", encode=_coefficients_to_plain, decode=_coefficients_from_plain
)


def _code_version() -> dict:
    """The code a design is computed by: this package's modules on its path and the
    numerical libraries (part of every design's cache key)."""
    return {
        "source": source_digest(
            sys.modules[__name__], responses, mgmodel, builder, network, user_dg, linearize, fmus
        ),
        "versions": versions("control", "slycot", "numpy", "scipy", "fmpy"),
    }


def design_key(model, before, after, case: int, load_model: str, order: int, error: float):
    """Everything an operation's FFC design is computed from (its cache key parts).

    The network data, the switch states before and after, the DG parameters of the case
    (Table IV and the microgrid's settings) and those of its load model (``order``), the
    model error ``e``, the FMUs the design reads (the DGs it linearizes, the Supervisor
    whose SFC parameters enter (28)-(29)) by the digest of their files (binaries and GUIDs
    included), and the code (:func:`_code_version`).
    """
    return (
        "ffc design",
        _code_version(),
        model,
        tuple(bool(x) for x in before),
        tuple(bool(x) for x in after),
        {
            "case": builder.CASE_PARAMETERS[case],
            "microgrid": builder.MICROGRID_PARAMETERS,
        },
        str(load_model),
        int(order),
        float(error),
        {
            kind: file_digest(fmus.fmu_path(kind))
            for kind in ("SynchronousGenerator", "InverterGenerator", "Supervisor")
        },
    )


def design_coefficients(
    model,
    before,
    after,
    case: int = 1,
    load_model: str = "network",
    order: int = 4,
    error: float = 0.0,
    label: str = "",
) -> FfcCoefficients:
    """The FFC coefficients of one operation, cached by content (memory and disk).

    The design is :func:`design` of the operation's p(s) (``load_model`` ``"network"``:
    :func:`reduced_p` of :func:`orchestrator.analysis.mgmodel.operation_model`;
    ``"static"``: :func:`static_dpl`; ``"nominal"``: :func:`nominal_dpl`), computed once
    for its :func:`design_key` and then read from :mod:`orchestrator.cosim.cache`.
    ``label`` names the operation in error messages only.

    Raises
    ------
    ValueError
        For an unknown ``load_model``.
    orchestrator.analysis.mgmodel.OperationError
        For an operation the analysis cannot take.
    """
    if load_model not in ("network", "static", "nominal"):
        raise ValueError(f"load_model = {load_model!r} must be network, static or nominal")
    parts = design_key(model, before, after, case, load_model, order, error)

    def compute() -> FfcCoefficients:
        res = _design(model, tuple(before), tuple(after), case, load_model, order, error, label)
        return FfcCoefficients(
            load_model,
            float(res.dpl_inf),
            float(res.p_reduction_error),
            _coefficient_pairs(res.S),
            _coefficient_pairs(res.H),
        )

    return _DESIGN_CACHE.get_or_compute(parts, compute)


def _design(model, before, after, case, load_model, order, error, label) -> FfcDesignResult:
    with _one_blas_thread():
        return _design_in(model, before, after, case, load_model, order, error, label)


def _design_in(model, before, after, case, load_model, order, error, label) -> FfcDesignResult:
    import control

    if load_model == "network":
        om = operation_model(model, before, after, case=case, label=label)
        p, err = reduced_p(om, order)
        return design(p, error, label, load_model, err, model=model)
    if load_model == "static":
        dpl = static_dpl(model, before, after, case)
        return design(control.tf([dpl], [1.0]), error, label, load_model, model=model)
    dpl = nominal_dpl(model, before, after)
    return design(control.tf([dpl], [1.0]), error, label, load_model, model=model)


def design_for_scenario(scn):
    """The ``ffc_sets(system, k, op)`` callback that
    :func:`orchestrator.microgrid.builder.build` takes: each operation's filters as
    ``(num, den)`` pairs from :func:`design_coefficients` (cached by content), on the
    scenario's network (:func:`orchestrator.microgrid.builder.microgrid_of`)."""
    model = builder.microgrid_of(scn)
    start = builder.start_topology(model, scn.start_topology)
    states = operation_states(model, start, scn.operations)

    def ffc_sets(system, k, op):
        before, after = states[k]
        res = design_coefficients(
            model,
            before,
            after,
            scn.case,
            scn.ffc.load_model,
            scn.ffc.order,
            scn.ffc.error,
            f"{op.action} {op.switch} at {op.time:g} s",
        )
        timeline.mark("ffc designed")
        return res.S, res.H

    return ffc_sets


def prepare(scenarios, workers: int = 1) -> dict[str, int]:
    """Compute (or find in the cache) the set-up of many runs before they start.

    For a sweep's parent process: each run's operating point, Norton admittances and
    case-1 FFC designs are computed once here and then read from the disk cache by the
    workers (:mod:`orchestrator.cosim.cache`, shared by the processes of one machine, or
    of many when ``MGCOSIM_CACHE_DIR`` is on a shared folder), so no worker computes a
    design or imports python-control.  A scenario the builder refuses is skipped (its run
    reports the error).

    Parameters
    ----------
    scenarios : iterable of orchestrator.microgrid.scenario.Scenario
    workers : int
        Processes that share the work: the scenarios in this many consecutive slices, the
        first in this process, the others in as many spawned processes (a sweep's grid
        varies its first field slowest, so consecutive runs share their designs and each
        design is computed in one process); fewer when there are fewer than two scenarios
        per process that differ in more than their link.  1 (the default): all here.

    Returns
    -------
    dict
        ``{"scenarios": n, "refused": k}``.
    """
    import concurrent.futures
    import dataclasses
    import multiprocessing

    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers = {workers!r} must be a positive integer")
    scns = list(scenarios)
    # what a design depends on: the scenario but its link (a run's delays and losses) and
    # its labels.  A process costs its start and its import of python-control (a fresh
    # process's first design measured 2.92 s), so it is worth it only with two of those or
    # more to prepare; the processes share designs through the disk cache only
    distinct = {
        dataclasses.replace(scn, communication=None, name="", description="") for scn in scns
    }
    n = min(workers, len(distinct) // 2) if cache_dir() is not None else 1
    if n <= 1:
        return _prepare(scns)
    slices = [scns[k * len(scns) // n : (k + 1) * len(scns) // n] for k in range(n)]
    ctx = multiprocessing.get_context("spawn")  # no fork of a process with threads
    with concurrent.futures.ProcessPoolExecutor(n - 1, mp_context=ctx) as pool:
        others = [pool.submit(_prepare, part) for part in slices[1:]]
        counts = [_prepare(slices[0])] + [f.result() for f in others]
    return {k: sum(c[k] for c in counts) for k in ("scenarios", "refused")}


def _prepare(scenarios) -> dict[str, int]:
    """:func:`prepare` in this process."""
    from orchestrator.microgrid.scenario import ScenarioError

    n = refused = 0
    for scn in scenarios:
        n += 1
        try:
            builder.build(scn, sets_for(scn))
        except (ScenarioError, ValueError, RuntimeError):
            refused += 1
    return {"scenarios": n, "refused": refused}


def run_with_ffcs(scn, out=None, progress: bool = False):
    """Build and run one scenario with the FFC sets of :func:`sets_for` (case 1).

    The microgrid builder takes the FFC sets as data (it does not import the analysis): every
    user of a scenario's system (this run, the SSP export, the system FMU, :func:`prepare`)
    gets them from :func:`sets_for`, which designs them with :func:`design_for_scenario`.

    Parameters
    ----------
    scn : orchestrator.microgrid.scenario.Scenario
    out : path, optional
        Receives results.parquet (and error.json if an FMU failed).
    progress : bool
        Progress bar on the terminal.

    Returns
    -------
    orchestrator.cosim.master.Result
    """
    timeline.mark("modules imported")
    return builder.build_and_run(scn, out=out, progress=progress, ffc_sets=sets_for(scn))


def sets_for(scn):
    """The ``ffc_sets`` argument of :func:`orchestrator.microgrid.builder.build` for a
    scenario: :func:`design_for_scenario` in case 1, None (no FFC) otherwise."""
    return design_for_scenario(scn) if scn.case == 1 else None
