"""The network's own power flow, and which branches conduct and which nodes are energized.

The admittance matrix, ZIP load currents, conducting branches, islands and energized nodes
of a switch state, Norton currents, and the islanded Newton solve that shares P and Q by
rating."""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence

import numpy as np

from orchestrator.microgrid.network.model import NetworkModel, PowerFlowResult

__all__ = [
    "admittance_matrix",
    "admittance_matrix_sparse",
    "load_current",
    "conducting_branches",
    "island_labels",
    "energized_nodes",
    "default_norton_admittances",
    "norton_currents",
    "shared_power_flow",
    "dg_loading",
]


# SG parameters of paper Table II used for the default Norton admittances
_SG_RS = 0.04
_SG_XPPD = 0.12


def conducting_branches(model: NetworkModel, closed: Sequence[bool]) -> list[bool]:
    """Whether each branch conducts: in service, and its switch (if any) closed in ``closed``
    (switch states in ``model.switches`` order).

    Raises
    ------
    ValueError
        If ``closed`` does not have one state per switch.
    """
    if len(closed) != len(model.switches):
        raise ValueError(f"{len(closed)} switch states for {len(model.switches)} switches")
    sw_of = {s.branch: k for k, s in enumerate(model.switches)}
    return [
        b.in_service and (b.name not in sw_of or bool(closed[sw_of[b.name]]))
        for b in model.branches
    ]


def island_labels(model: NetworkModel, closed: Sequence[bool]) -> np.ndarray:
    """The island (connected component) of every node over the conducting branches.

    Returns
    -------
    numpy.ndarray
        One integer label per node, in ``model.nodes`` order: two nodes carry the same
        label when conducting branches join them.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    idx = model.node_index()
    conducting = conducting_branches(model, closed)
    rows = [idx[b.from_node] for b, c in zip(model.branches, conducting, strict=True) if c]
    cols = [idx[b.to_node] for b, c in zip(model.branches, conducting, strict=True) if c]
    n = len(model.nodes)
    graph = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    return connected_components(graph, directed=False)[1]


def energized_nodes(model: NetworkModel, closed: Sequence[bool]) -> np.ndarray:
    """Boolean mask of the nodes linked to a DG node by closed, in-service branches."""
    labels = island_labels(model, closed)
    idx = model.node_index()
    live = {labels[idx[d.node]] for d in model.dgs}
    return np.array([labels[i] in live for i in range(len(model.nodes))])


def default_norton_admittances(model: NetworkModel) -> tuple[np.ndarray, np.ndarray]:
    """Norton admittances G_N, B_N per DG (system pu), the Network FMU's defaults.

    A synchronous generator gets ``(S_rated / S_base) / (R_s + j X''_d)`` with Table II's
    R_s = 0.04 and X''_d = 0.12 (the SynchronousGenerator FMU's ``G_N``, ``B_N``); an
    inverter gets none (0).
    """
    y = np.array(
        [
            (d.s_rated_mva / model.s_base_mva) / complex(_SG_RS, _SG_XPPD)
            if d.kind == "synchronous"
            else 0j
            for d in model.dgs
        ]
    )
    return y.real.copy(), y.imag.copy()


def norton_currents(
    model: NetworkModel,
    pf: PowerFlowResult,
    g_n: Sequence[float] | None = None,
    b_n: Sequence[float] | None = None,
) -> np.ndarray:
    """Norton currents that make DG sources hold a power-flow solution.

    For DG k at a node with voltage V, terminal injection ``I_t = conj(S_k / V)`` and
    Norton admittance ``Y_N = G_N + j B_N``: ``I_N = I_t + Y_N V``.  With the same ``Y_N`` in
    the Network FMU, these currents reproduce the power-flow voltages.

    Returns
    -------
    numpy.ndarray
        Complex ``I_N`` per DG (system pu), 0 for a DG at a de-energized node.
    """
    if g_n is None or b_n is None:
        g0, b0 = default_norton_admittances(model)
        g_n = g0 if g_n is None else g_n
        b_n = b0 if b_n is None else b_n
    idx = model.node_index()
    out = np.zeros(len(model.dgs), dtype=complex)
    for k, d in enumerate(model.dgs):
        v = pf.v[idx[d.node]]
        if v == 0:
            continue
        s = complex(pf.p_dg[k], pf.q_dg[k])
        out[k] = np.conj(s / v) + complex(g_n[k], b_n[k]) * v
    return out


def admittance_matrix(model: NetworkModel, closed) -> np.ndarray:
    """Complex bus admittance matrix of every node for a switch state (lines, charging)."""
    return admittance_matrix_sparse(model, closed).toarray()


def admittance_matrix_sparse(model: NetworkModel, closed):
    """:func:`admittance_matrix` as a scipy CSR matrix (its size grows with the branches)."""
    from scipy.sparse import csr_matrix

    idx = model.node_index()
    rows, cols, vals = [], [], []
    for b, c in zip(model.branches, conducting_branches(model, closed), strict=True):
        if not c:
            continue
        i, j = idx[b.from_node], idx[b.to_node]
        ys = 1.0 / complex(b.r, b.x)
        ysh = 0.5j * b.b
        rows += [i, j, i, j]
        cols += [i, j, j, i]
        vals += [ys + ysh, ys + ysh, -ys, -ys]
    n = len(model.nodes)
    return csr_matrix((np.array(vals, dtype=complex), (rows, cols)), shape=(n, n))


def load_current(model: NetworkModel, v: np.ndarray, scale: float = 1.0) -> np.ndarray:
    """ZIP load currents as injections (negative of consumption), per node."""
    out = np.zeros(len(model.nodes), dtype=complex)
    for k, n in enumerate(model.nodes):
        if v[k] == 0 or (n.p0 == 0 and n.q0 == 0):
            continue
        m = abs(v[k])
        zp, ip, pp = n.zip_p
        zq, iq, pq = n.zip_q
        s = scale * complex(n.p0 * (zp * m * m + ip * m + pp), n.q0 * (zq * m * m + iq * m + pq))
        out[k] = -np.conj(s / v[k])
    return out


# ------------------------------------------------------- the project's own power flow


def shared_power_flow(
    model: NetworkModel,
    switch_states: Sequence[bool] | None = None,
    *,
    v_ref: float = 1.0,
    load_scale: float = 1.0,
    tol: float = 1e-10,
    max_iter: int = 25,
) -> PowerFlowResult:
    """Islanded power flow in which the DGs share active AND reactive power by rating.

    One sparse Newton solve (analytic Jacobian, flat start; the cost grows about linearly
    with the nodes of a feeder) of the island of the first DG:
    unknowns the node voltages (real and imaginary parts) and the total DG output
    P + jQ; equations the complex power balance of every node of the island (ZIP loads,
    ``P(V) = p0 (zp |V|^2 + ip |V| + pp)``, lines with charging, DG k injecting
    ``w_k (P + jQ)`` with ``w_k = S_rated,k / sum S_rated``, PV sites injecting their
    ``p_nom`` at unity power factor) and the reference
    ``V = v_ref + 0j`` at the first DG's node.  A conventional power flow (pandapower with
    distributed slack) shares only P and holds every DG's |V|; here each DG's |V| is what
    makes its Q its share: the operating point each DG starts from (after a switching the
    units' own controls decide what is held: docs/feeders.md).

    Parameters
    ----------
    model : NetworkModel
    switch_states : sequence of bool, optional
        True = closed, in ``model.switches`` order (default: the initial states).
    v_ref : float
        |V| at the first DG (its angle is the reference, 0).
    load_scale : float
        Multiplies every load (the Network FMU's ``load_scale``).
    tol : float
        Largest complex power mismatch of any node at the solution (pu on S_base).
    max_iter : int
        Newton iterations before giving up.

    Returns
    -------
    PowerFlowResult
        Voltages 0 (and DG outputs 0) outside the first DG's island; ``p_dg``, ``q_dg``
        from the solved voltages (``S = V conj(Y V) + S_load - P_pv`` at each DG node, split
        by rating between DGs on one node); ``p_pv`` the PV injection of the island.

    Raises
    ------
    RuntimeError
        If Newton does not converge (no solution near the flat start, e.g. too much load).

    Examples
    --------
    >>> from orchestrator.microgrid import network
    >>> mg = network.build_test_microgrid()
    >>> pf = network.shared_power_flow(mg)
    >>> import numpy as np
    >>> w = np.array([d.s_rated_mva for d in mg.dgs])
    >>> bool(np.abs(pf.q_dg / pf.q_dg.sum() - w / w.sum()).max() < 1e-9)
    True
    """
    closed = model.initial_switch_states() if switch_states is None else tuple(switch_states)
    labels = island_labels(model, closed)
    idx = model.node_index()
    ref_node = idx[model.dgs[0].node]
    sel = np.flatnonzero(labels == labels[ref_node])
    pos = {int(k): i for i, k in enumerate(sel)}
    n = len(sel)
    from scipy import sparse
    from scipy.sparse.linalg import spsolve

    y = admittance_matrix_sparse(model, closed)[sel][:, sel].tocsr()
    yc = y.conj()
    nodes = [model.nodes[k] for k in sel]
    p0 = load_scale * np.array([nd.p0 for nd in nodes])
    q0 = load_scale * np.array([nd.q0 for nd in nodes])
    zp, ip, pp = np.array([nd.zip_p for nd in nodes]).T
    zq, iq, pq = np.array([nd.zip_q for nd in nodes]).T
    live = [k for k, d in enumerate(model.dgs) if int(idx[d.node]) in pos]
    rating = np.array([model.dgs[k].s_rated_mva for k in live])
    w_dg = rating / rating.sum()
    gw = np.zeros(n)
    for k, w in zip(live, w_dg, strict=True):
        gw[pos[int(idx[model.dgs[k].node])]] += w
    r = pos[int(ref_node)]
    p_inj = np.zeros(n)
    for site in model.pv:
        if int(idx[site.node]) in pos:
            p_inj[pos[int(idx[site.node])]] += site.p_nom

    def diag(x):
        return sparse.diags(x, format="csr")

    col_p = sparse.csr_matrix(-gw.reshape(-1, 1))
    zero = sparse.csr_matrix((n, 1))
    ref = sparse.csr_matrix(([1.0, 1.0], ([0, 1], [r, n + r])), shape=(2, 2 * n + 2))

    def loads(m):
        s = p0 * (zp * m * m + ip * m + pp) + 1j * q0 * (zq * m * m + iq * m + pq)
        ds = p0 * (2 * zp * m + ip) + 1j * q0 * (2 * zq * m + iq)
        return s, ds

    x = np.concatenate([np.full(n, float(v_ref)), np.zeros(n), [p0.sum(), q0.sum()]])
    mismatch = math.inf
    for _ in range(max_iter + 1):
        v = x[:n] + 1j * x[n : 2 * n]
        cur = y @ v
        m = np.abs(v)
        s_l, ds_l = loads(m)
        res = v * np.conj(cur) + s_l - p_inj - gw * complex(x[2 * n], x[2 * n + 1])
        f = np.concatenate([res.real, res.imag, [x[r] - v_ref, x[n + r]]])
        mismatch = float(np.max(np.abs(f))) if np.all(np.isfinite(f)) else math.inf
        if mismatch < tol:
            break
        if not math.isfinite(mismatch) or np.any(m == 0):
            break
        vyc = diag(v) @ yc
        d_e = diag(np.conj(cur)) + vyc + diag(ds_l * x[:n] / m)
        d_f = 1j * diag(np.conj(cur)) - 1j * vyc + diag(ds_l * x[n : 2 * n] / m)
        jac = sparse.vstack(
            [
                sparse.hstack([d_e.real, d_f.real, col_p, zero]),
                sparse.hstack([d_e.imag, d_f.imag, zero, col_p]),
                ref,
            ],
            format="csc",
        )
        with warnings.catch_warnings():  # a singular Jacobian: SuperLU warns and gives nan
            warnings.simplefilter("ignore")
            dx = spsolve(jac, f)
        if not np.all(np.isfinite(dx)):
            break
        x = x - dx
    if not mismatch < tol:
        raise RuntimeError(
            f"power flow did not converge in {max_iter} Newton iterations: largest "
            f"mismatch {mismatch:.3g} pu"
        )
    v_all = np.zeros(len(model.nodes), dtype=complex)
    v_all[sel] = v
    s_gen = v * np.conj(cur) + s_l - p_inj  # DG generation at each node of the island
    p_dg = np.zeros(len(model.dgs))
    q_dg = np.zeros(len(model.dgs))
    for k, w in zip(live, w_dg, strict=True):
        i = pos[int(idx[model.dgs[k].node])]
        p_dg[k] = s_gen[i].real * w / gw[i]
        q_dg[k] = s_gen[i].imag * w / gw[i]
    # line losses (the series resistances) of the conducting branches
    loss = 0.0
    for b, c in zip(model.branches, conducting_branches(model, closed), strict=True):
        i, j = idx[b.from_node], idx[b.to_node]
        if c and v_all[i] != 0:
            loss += abs(v_all[i] - v_all[j]) ** 2 * b.r / (b.r * b.r + b.x * b.x)
    energized = np.zeros(len(model.nodes), dtype=bool)
    energized[sel] = True
    return PowerFlowResult(
        v=v_all,
        energized=energized,
        p_dg=p_dg,
        q_dg=q_dg,
        p_load=float(s_l.real.sum()),
        q_load=float(s_l.imag.sum()),
        p_loss=float(loss),
        p_pv=float(p_inj.sum()),
    )


def dg_loading(model: NetworkModel, pf: PowerFlowResult) -> np.ndarray:
    """Each DG's apparent power in a power flow as a fraction of its rating (1 = full).

    Examples
    --------
    >>> from orchestrator.microgrid import network
    >>> mg = network.build_test_microgrid()
    >>> float(dg_loading(mg, network.shared_power_flow(mg)).max()) < 1
    True
    """
    rating = np.array([d.s_rated_mva for d in model.dgs]) / model.s_base_mva
    return np.abs(pf.p_dg + 1j * pf.q_dg) / rating
