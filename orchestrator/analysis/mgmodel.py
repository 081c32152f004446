"""The analytical model of a reconfigurable microgrid (paper Sec. II-B, eqs. (1)-(16)).

For one switch operation (topology B -> topology A) around the power flow of B:

* ``Y_B``, ``Y_A``: bus admittance matrices (positive-sequence pi lines with charging) of
  the energized nodes, in the real 2N form of (2) (``[[G, -B], [B, G]]`` blocks);
* ``dI_T`` (4): the step of injection the topology change causes, ``Y_A V0 - Y_B V0``
  restricted to the nodes energized after, minus the current that loads of newly energized
  nodes draw at V0 (their voltage is taken as that of the live side of the closing switch);
* the DG models A_DG, B_DG, C_DG, D_DG (5)-(6) from the DG FMUs' Model Exchange interface
  (:func:`orchestrator.cosim.linearize.linearize`): inputs the terminal voltage, outputs the Norton
  current (D_DG is the Norton admittance the Network folds in);
* ``D_L`` (7): the ZIP loads' current Jacobian at V0;
* ``Z`` (8), ``K_X``, ``K_I`` (10)-(11), ``A_MG``, ``B_MG`` (12), the COI row (13) and
  p(s) (14)-(16): the response of the load demand (loads plus losses, that is the DGs'
  total terminal output) to the NR-initiating step.

The DGs' local PFC/IRE/AVR loops are inside their FMUs and so inside A_MG; the SFC/FFC
references (dFR) are held at zero for p(s) and closed separately for the closed-loop model.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cache

import numpy as np

from orchestrator.cosim import fmus
from orchestrator.cosim.linearize import Linearization, linearize
from orchestrator.microgrid import builder as microgrid
from orchestrator.microgrid import network
from orchestrator.microgrid.network import admittance_matrix, load_current

__all__ = [
    "droop_shares",
    "power_flow_dpl",
    "OperationModel",
    "operation_model",
    "admittance_matrix",
    "load_current",
    "load_jacobian",
    "to_real",
    "OperationError",
    "check_operation",
]


class OperationError(ValueError):
    """A switch operation the analysis cannot take (no change, islands a DG, ...)."""


def to_real(y: np.ndarray) -> np.ndarray:
    """Complex N x N matrix -> real 2N x 2N with [[G, -B], [B, G]] blocks (paper (2))."""
    n = y.shape[0]
    out = np.zeros((2 * n, 2 * n))
    out[0::2, 0::2] = y.real
    out[0::2, 1::2] = -y.imag
    out[1::2, 0::2] = y.imag
    out[1::2, 1::2] = y.real
    return out


def _vec(v: np.ndarray) -> np.ndarray:
    out = np.empty(2 * len(v))
    out[0::2], out[1::2] = v.real, v.imag
    return out


def _live_side_voltages(v: np.ndarray, nodes, y: np.ndarray) -> np.ndarray:
    """``v`` with each of ``nodes`` that has no voltage (0) given a neighbour's in ``y``.

    A node that an operation energizes takes the voltage of the live side of the closing
    switch, spreading node by node through the newly energized part.
    """
    v = v.copy()
    for _ in range(len(v)):
        todo = [k for k in nodes if v[k] == 0]
        if not todo:
            break
        for k in todo:
            nb = [j for j in np.flatnonzero(y[k]) if j != k and v[j] != 0]
            if nb:
                v[k] = v[nb[0]]
    return v


def load_jacobian(model: network.NetworkModel, v: np.ndarray, scale: float = 1.0) -> np.ndarray:
    """D_L of (7): d(load injection)/dV in real 2N form, central differences per node."""
    n = len(model.nodes)
    d = np.zeros((2 * n, 2 * n))
    h = 1e-7
    for k in range(n):
        if v[k] == 0:
            continue
        for part, dv in ((0, h), (1, 1j * h)):
            vp, vm = v.copy(), v.copy()
            vp[k] += dv
            vm[k] -= dv
            di = (load_current(model, vp, scale)[k] - load_current(model, vm, scale)[k]) / (2 * h)
            d[2 * k, 2 * k + part] = di.real
            d[2 * k + 1, 2 * k + part] = di.imag
    return d


@cache
def _linearized_dg(kind: str, items: tuple) -> Linearization:
    start = dict(items)
    if kind == "SynchronousGenerator":
        outs = ["I_re", "I_im", "omega", "P_m", "P_e"]
    else:
        outs = ["I_re", "I_im", "f_meas", "P_IG", "P_IG"]
    return linearize(fmus.fmu_path(kind), inputs=["V_re", "V_im", "dFR"], outputs=outs, start=start)


@dataclass
class OperationModel:
    """The linear model of one switch operation; see the module docstring."""

    label: str
    nodes: list[str]  # energized after the operation, the order of every 2N vector
    V0: np.ndarray  # complex, at those nodes (newly energized: live-side voltage)
    Y_B: np.ndarray
    Y_A: np.ndarray
    D_DG: np.ndarray
    D_L: np.ndarray
    dI_T: np.ndarray
    Z: np.ndarray
    K_X: np.ndarray
    K_I: np.ndarray
    A_MG: np.ndarray
    B_MG: np.ndarray
    C_DG: np.ndarray
    coi: np.ndarray  # row: Delta f = coi @ X (13)
    dg_names: list[str]
    dg_lin: list[Linearization]
    dg_slices: list[slice]
    B_FR: np.ndarray  # columns: d(state)/d(dFR of each DG)
    P_out: np.ndarray  # rows: P_m of SGs / P_IG of IGs (system pu) from the states
    rotation: np.ndarray = field(repr=False, default=None)  # the common-angle direction r
    coi_angle: np.ndarray = field(repr=False, default=None)  # row: theta_coi = coi_angle @ x
    pf_before: network.PowerFlowResult = field(repr=False, default=None)

    def p_freq(self, s) -> np.ndarray:
        """p(s) evaluated at complex frequencies ``s``."""
        b = self.B_MG @ self.dI_T
        n = self.A_MG.shape[0]
        s = np.atleast_1d(np.asarray(s, dtype=complex))
        return (
            np.array([self.K_X @ np.linalg.solve(si * np.eye(n) - self.A_MG, b) for si in s])
            - self.K_I @ self.dI_T
        )

    def dpl_inf(self) -> float:
        """Delta P_L(inf) = p(0).

        A_MG has the zero eigenvalue of the common angle (the phasor frame is fixed at f0,
        and with the SFC open the frequency settles off nominal); P_L does not see that
        mode, so p(0) is finite and taken as p(s) at s = 1e-6 1/s.
        """
        return float(self.p_freq(1e-6).real[0])


def check_operation(model, before, after, label: str = "") -> None:
    """Refuse an operation the analysis cannot take, with a clear message.

    Raises
    ------
    OperationError
        If the operation does not change the switch states, or if after it the DGs are not
        all in one island (a DG, or a group of DGs, is cut off from the others).
    """
    before, after = tuple(bool(x) for x in before), tuple(bool(x) for x in after)
    if before == after:
        raise OperationError(f"operation {label!r} does not change the topology")
    idx = model.node_index()
    labels = network.island_labels(model, after)
    islands: dict[int, list[str]] = {}
    for d in model.dgs:
        islands.setdefault(int(labels[idx[d.node]]), []).append(d.name)
    if len(islands) > 1:
        main = max(islands.values(), key=len)
        cut = [name for group in islands.values() if group is not main for name in group]
        raise OperationError(
            f"operation {label!r} would island {', '.join(cut)} (cut off from "
            f"{', '.join(main)}): the DGs must stay in one island"
        )


def operation_model(
    model: network.NetworkModel,
    before,
    after,
    case: int = 2,
    label: str = "",
) -> OperationModel:
    """Build the analytical model of the operation ``before -> after`` (switch states).

    Raises
    ------
    OperationError
        If the operation does not change the topology, or leaves a DG de-energized.
    """
    before, after = tuple(bool(x) for x in before), tuple(bool(x) for x in after)
    check_operation(model, before, after, label)
    en_b = network.energized_nodes(model, before)
    en_a = network.energized_nodes(model, after)
    try:
        pf = microgrid.operating_point(model, before)
    except RuntimeError as exc:
        raise OperationError(f"operation {label!r}: no power-flow solution: {exc}") from exc
    v_all = pf.v.copy()
    new = en_a & ~en_b
    if new.any():
        v_all = _live_side_voltages(v_all, np.flatnonzero(new), admittance_matrix(model, after))
    sel = np.flatnonzero(en_a)
    nodes = [model.nodes[k].id for k in sel]
    v0 = v_all[sel]
    y_b_full = admittance_matrix(model, before)
    y_a_full = admittance_matrix(model, after)
    # (4): dI_T = Y_A V0 - (currents before), on the nodes energized after
    i_before = y_b_full @ np.where(en_b, pf.v, 0)
    i_after = y_a_full[np.ix_(sel, sel)] @ v0
    i_load_new = load_current(model, np.where(new, v_all, 0))[sel]
    di_t = _vec(i_after - i_before[sel] - i_load_new)
    Y_B = to_real(y_b_full[np.ix_(sel, sel)])
    Y_A = to_real(y_a_full[np.ix_(sel, sel)])
    D_L = load_jacobian(model, np.where(en_a, v_all, 0))
    keep = np.ravel(np.column_stack([2 * sel, 2 * sel + 1]))
    D_L = D_L[np.ix_(keep, keep)]

    units = microgrid.dg_units(model, pf, case)
    for d in model.dgs:
        if d.fmu is not None and not d.fmu.kind_model:
            raise OperationError(
                f"operation {label!r}: {d.name} is a user's FMU given by its power response; "
                "the network load model linearizes every DG as its kind (give the DG a kind, "
                'or use ffc.load_model = "static" or "nominal")'
            )
    lins = [_linearized_dg(kind, tuple(sorted(start.items()))) for _, kind, start in units]
    nx = [lin.A.shape[0] for lin in lins]
    n_x, n_v = sum(nx), 2 * len(sel)
    A = np.zeros((n_x, n_x))
    B = np.zeros((n_x, n_v))
    C = np.zeros((n_v, n_x))
    D = np.zeros((n_v, n_v))
    B_FR = np.zeros((n_x, len(units)))
    P_out = np.zeros((len(units), n_x))
    coi = np.zeros(n_x)
    slices = []
    pos = {nid: k for k, nid in enumerate(nodes)}
    m_total = 0.0
    o = 0
    for k, ((_, kind, start), lin) in enumerate(zip(units, lins, strict=True)):
        sl = slice(o, o + nx[k])
        slices.append(sl)
        n = pos[model.dgs[k].node]
        rows = [2 * n, 2 * n + 1]
        A[sl, sl] = lin.A
        B[sl, rows[0] : rows[1] + 1] = lin.B[:, :2]
        B_FR[sl, k] = lin.B[:, 2]
        C[rows[0] : rows[1] + 1, sl] += lin.C[:2]
        # the Norton admittance: I_DG = C x - D_DG V (6)
        D[rows[0] : rows[1] + 1, rows[0] : rows[1] + 1] -= lin.D[:2, :2]
        P_out[k, sl] = lin.C[3]
        if kind == "SynchronousGenerator":
            w = start["S_rated"] * fmus.start_values(kind)["M"]
            coi[sl] += w * lin.C[2]
            m_total += w
        o += nx[k]
    coi /= m_total
    # the Norton admittances of the SGs as the Network sees them (the FMU's own G_N, B_N)
    d_dg = np.zeros((n_v, n_v))
    for k, (_, kind, _start) in enumerate(units):
        g, b = microgrid._norton(kind, model.dgs[k], model.s_base_mva)
        n = pos[model.dgs[k].node]
        d_dg[2 * n : 2 * n + 2, 2 * n : 2 * n + 2] += to_real(np.array([[complex(g, b)]]))
    # the DG linearization's D block (d I_N / dV) must be zero: Norton current from states only
    if np.max(np.abs(D)) > 1e-8:
        raise OperationError("a DG's Norton current depends on its terminal voltage")
    Z = np.linalg.inv(Y_A + d_dg - D_L)
    # (9)-(11): Delta P_DG = V0^T dI_DG + I_DG0^T dV with dI_DG = C x - D_DG dV
    i_dg0 = np.zeros(n_v)
    for k, (_, _, start) in enumerate(units):
        n = pos[model.dgs[k].node]
        v = complex(start["V_re"], start["V_im"])
        s = complex(start["P0"], start["Q0"])
        i_t = np.conj(s / v)
        i_dg0[2 * n], i_dg0[2 * n + 1] = i_t.real, i_t.imag
    v0r = _vec(v0)
    dg_rows = np.zeros(n_v, dtype=bool)
    for k in range(len(units)):
        n = pos[model.dgs[k].node]
        dg_rows[2 * n : 2 * n + 2] = True
    v0_dg = np.where(dg_rows, v0r, 0.0)
    i0_dg = i_dg0
    K_X = (v0_dg @ C) + (i0_dg - v0_dg @ d_dg) @ Z @ C
    K_I = (i0_dg - v0_dg @ d_dg) @ Z
    A_MG = A + B @ Z @ C
    B_MG = -B @ Z
    # The phasors are in a frame fixed at f0, so the DG angles (rotor angles, PLL angles)
    # drift with any frequency deviation, by several radians over a frequency excursion.
    # The microgrid after the operation only sees relative angles, but a model linearized
    # about the state before the operation (not an equilibrium of the new topology) is not
    # exactly invariant to a common rotation r of all angles.  Measuring the angles from
    # the centre of inertia (theta_coi = coi_angle @ x) makes it so: the rotation direction
    # is removed from A_MG and K_X (A_MG r = 0, K_X r = 0), which is the model in the COI
    # frame.
    names = [st for lin in lins for st in lin.states]
    kinds = [kind for (_, kind, _), lin in zip(units, lins, strict=True) for _ in lin.states]
    r = np.array([1.0 if st in ("delta", "theta") else 0.0 for st in names])
    coi_angle = np.array(
        [
            1.0 if (st == "delta" and kd == "SynchronousGenerator") else 0.0
            for st, kd in zip(names, kinds, strict=True)
        ]
    )
    if not coi_angle.any():
        coi_angle = r.copy()
    coi_angle /= coi_angle @ r
    A_MG = A_MG - np.outer(A_MG @ r, coi_angle)
    K_X = K_X - (K_X @ r) * coi_angle
    return OperationModel(
        label=label,
        nodes=nodes,
        V0=v0,
        Y_B=Y_B,
        Y_A=Y_A,
        D_DG=d_dg,
        D_L=D_L,
        dI_T=di_t,
        Z=Z,
        K_X=K_X,
        K_I=K_I,
        A_MG=A_MG,
        B_MG=B_MG,
        C_DG=C,
        coi=coi,
        dg_names=[u[0] for u in units],
        dg_lin=lins,
        dg_slices=slices,
        B_FR=B_FR,
        P_out=P_out,
        rotation=r,
        coi_angle=coi_angle,
        pf_before=pf,
    )


def droop_shares(model, case: int = 2) -> np.ndarray:
    """Each DG's share of a steady load change with the SFC open: its PFC droop gain.

    SG g: r_g / m_g, IG i: r_i / n_i (r = S_rated / S_base), normalized; m_g and n_i are
    the FMU defaults, then the unit's own overrides (``DG.parameters``), then the case's;
    the inertia emulation K s / (T_f s + 1) has no steady-state gain.
    """
    gains = []
    for d in model.dgs:
        if d.fmu is not None and not d.fmu.kind_model:  # a user's DG: the file's droop
            if d.fmu.droop is None:
                raise OperationError(
                    f"{d.name}: the power flows after an operation share the load by droop: "
                    "give its response a droop (response = { ..., droop = ... })"
                )
            gains.append(d.s_rated_mva / d.fmu.droop)
            continue
        kind, name = (
            ("SynchronousGenerator", "m") if d.kind == "synchronous" else ("InverterGenerator", "n")
        )
        value = (
            microgrid.CASE_PARAMETERS[case]
            .get(kind, {})
            .get(name, dict(d.parameters).get(name, fmus.start_values(kind)[name]))
        )
        gains.append(d.s_rated_mva / value)
    g = np.array(gains)
    return g / g.sum()


def power_flow_dpl(model, before, after, case: int = 2) -> dict:
    """Delta P_L(inf) as the difference of two power flows, with the DG controls of the model.

    Before: :func:`orchestrator.microgrid.builder.operating_point` (the co-simulation's start).
    After: a power flow of the topology after the operation in which every SG holds the
    |V| of the flow before (its AVR), every IG its reactive output Q0 (the IGs run in PQ
    mode in the microgrid, ``microgrid.MICROGRID_PARAMETERS``) and the DGs share the change
    of total output by their droop gains (:func:`droop_shares`); the first SG keeps its
    angle.  Solved with ``scipy.optimize.root`` on the node voltages and the change of total
    output.  Delta P_L (loads plus losses) is that change.

    (ffc's ``static_dpl`` holds every DG's |V| instead; for an operation that closes a loop
    between two IGs that circulates reactive power the co-simulation does not have.)

    Raises
    ------
    OperationError
        If either power flow has no solution.
    """
    from scipy import optimize

    check_operation(model, before, after)
    try:
        pf0 = microgrid.operating_point(model, tuple(before))
    except RuntimeError as exc:
        raise OperationError(f"no power-flow solution before the operation: {exc}") from exc
    idx = model.node_index()
    sel = np.flatnonzero(network.energized_nodes(model, after))
    ya_full = admittance_matrix(model, after)
    y = ya_full[np.ix_(sel, sel)]
    v_init = _live_side_voltages(pf0.v, sel, ya_full)
    pos = {k: i for i, k in enumerate(sel)}
    dg_pos = [pos[idx[d.node]] for d in model.dgs]
    share = droop_shares(model, case)
    ang0 = float(np.angle(pf0.v[idx[model.dgs[0].node]]))
    n = len(sel)

    def residual(x):
        v, dp = x[:n] + 1j * x[n : 2 * n], x[2 * n]
        vf = np.zeros(len(model.nodes), dtype=complex)
        vf[sel] = v
        inet = y @ v - load_current(model, vf)[sel]
        r = np.concatenate([inet.real, inet.imag])
        for k, d in enumerate(model.dgs):
            i = dg_pos[k]
            s = v[i] * np.conj(inet[i])
            r[i] = s.real - (pf0.p_dg[k] + share[k] * dp)
            if d.kind == "synchronous":
                r[n + i] = abs(v[i]) - abs(pf0.v[idx[d.node]])
            else:
                r[n + i] = s.imag - pf0.q_dg[k]
        return np.concatenate([r, [np.angle(v[dg_pos[0]]) - ang0]])

    x0 = np.concatenate([v_init[sel].real, v_init[sel].imag, [0.0]])
    sol = optimize.root(residual, x0, method="hybr", options={"xtol": 1e-13})
    res = float(np.max(np.abs(residual(sol.x))))
    if not sol.success or res > 1e-8:
        raise OperationError(
            f"no power-flow solution after the operation (residual {res:.1e}): {sol.message}"
        )
    return {"dpl": float(sol.x[2 * n]), "residual": res}
