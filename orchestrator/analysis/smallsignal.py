"""The closed-loop small-signal model of one operation against the co-simulation (Fig. 8).

The plant is the analytical model of the operation (:mod:`orchestrator.analysis.mgmodel`,
DG models from the FMUs, network in the COI frame).  The secondary control is the
Supervisor FMU's own linearization (continuous, from its Model Exchange interface), whose
outputs are sampled and held every T_s exactly as the FMU does in the co-simulation.  The
hybrid system is simulated with the zero-order-hold discretization of the continuous part
(matrix exponential) at step h.

Outputs (deviations from the operating point before the operation, system pu):
``df`` (COI frequency), ``P_M`` (sum of SG mechanical powers), ``P_IG`` (sum of IG powers),
``P_L`` (load demand: loads plus losses, the DGs' total terminal output).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.linalg import expm

from orchestrator.analysis.mgmodel import OperationModel
from orchestrator.cosim import fmus
from orchestrator.cosim.linearize import linearize

__all__ = ["supervisor_linearization", "closed_loop", "nrmse"]


def supervisor_linearization(n_sg: int, n_ig: int, s_rated: list[float], case_params: dict):
    """The Supervisor's SFC (sampling off) linearized: omega[g] -> dFR_sg[g], dFR_ig[i]."""
    start = {"sampled": False, **case_params}
    for g, s in enumerate(s_rated, start=1):
        start[f"S_rated[{g}]"] = s
    inputs = [f"omega[{g}]" for g in range(1, n_sg + 1)]
    outputs = [f"dFR_sg[{g}]" for g in range(1, n_sg + 1)] + [
        f"dFR_ig[{i}]" for i in range(1, n_ig + 1)
    ]
    return linearize(fmus.fmu_path("Supervisor"), inputs=inputs, outputs=outputs, start=start)


def closed_loop(
    om: OperationModel,
    t_end: float,
    h: float = 1e-3,
    case_params: dict | None = None,
    sampled: bool = True,
) -> pd.DataFrame:
    """Simulate the linear closed loop after a unit NR step at t = 0.

    Parameters
    ----------
    om : OperationModel
    t_end : float
        Length of the response [s].
    h : float
        Step of the discretization [s].
    case_params : dict, optional
        Supervisor parameters of the case (Table IV).
    sampled : bool
        Hold the SFC outputs every T_s (as the Supervisor FMU does by default).
    """
    sup_start = fmus.start_values("Supervisor")
    t_s = sup_start["T_s"]
    sg = [k for k, n in enumerate(om.dg_names) if n.startswith("sg")]
    ig = [k for k, n in enumerate(om.dg_names) if n.startswith("ig")]
    from orchestrator.analysis.ffc import network_model

    model = network_model()
    s_rated = [model.dgs[k].s_rated_mva for k in sg]
    sup = supervisor_linearization(len(sg), len(ig), s_rated, case_params or {})
    n = om.A_MG.shape[0]
    r, coi_angle = om.rotation, om.coi_angle
    # outputs of the DGs as functions of x: y = C_y x + D_y dV, dV = Z (C x - dI_T u)
    zc = om.Z @ om.C_DG
    zi = -(om.Z @ om.dI_T)

    def out_rows(k, row):
        lin = om.dg_lin[k]
        sl = om.dg_slices[k]
        node_rows = _node_rows(om, model, k)
        c = np.zeros(n)
        c[sl] = lin.C[row]
        c += lin.D[row, :2] @ zc[node_rows]
        d = float(lin.D[row, :2] @ zi[node_rows])
        c -= (c @ r) * coi_angle  # angles from the COI
        return c, d

    omega_rows = np.array([out_rows(k, 2)[0] for k in sg])
    pm = [out_rows(k, 3) for k in sg]
    pig = [out_rows(k, 3) for k in ig]
    # continuous part: [x; x_sfc], inputs [u; dFR(held) per DG]
    n_s = sup.A.shape[0]
    n_dg = len(om.dg_names)
    A = np.zeros((n + n_s, n + n_s))
    A[:n, :n] = om.A_MG
    A[n:, :n] = sup.B @ omega_rows
    A[n:, n:] = sup.A
    B = np.zeros((n + n_s, 1 + n_dg))
    B[:n, 0] = om.B_MG @ om.dI_T
    B[:n, 1:] = om.B_FR
    # dFR order of the Supervisor outputs: SGs then IGs; map to DG order
    order = sg + ig
    C_fr = np.zeros((n_dg, n + n_s))
    C_fr[order, n:] = sup.C
    C_fr[order, :n] += sup.D @ omega_rows
    if not sampled:
        A = A + B[:, 1:] @ C_fr
        B = B[:, :1]
    # zero-order-hold discretization
    m = np.zeros((A.shape[0] + B.shape[1],) * 2)
    m[: A.shape[0], : A.shape[0]] = A * h
    m[: A.shape[0], A.shape[0] :] = B * h
    e = expm(m)
    ad, bd = e[: A.shape[0], : A.shape[0]], e[: A.shape[0], A.shape[0] :]
    steps = int(round(t_end / h))
    every = int(round(t_s / h))
    x = np.zeros(A.shape[0])
    u = np.zeros(B.shape[1])
    u[0] = 1.0
    rows = np.zeros((steps + 1, 4))
    for k in range(steps + 1):
        if sampled and k % every == 0:
            u[1:] = C_fr @ x  # the Supervisor samples and holds
        xs = x[:n]
        rows[k] = (
            om.coi @ xs - (om.coi @ r) * (coi_angle @ xs),
            sum(c @ xs + d for c, d in pm),
            sum(c @ xs + d for c, d in pig),
            om.K_X @ xs - om.K_I @ om.dI_T,
        )
        x = ad @ x + bd @ u
    return pd.DataFrame(rows, columns=["df", "P_M", "P_IG", "P_L"], index=np.arange(steps + 1) * h)


def _node_rows(om: OperationModel, model, k: int) -> list[int]:
    n = om.nodes.index(model.dgs[k].node)
    return [2 * n, 2 * n + 1]


def nrmse(a: np.ndarray, b: np.ndarray) -> float:
    """rms(a - b) relative to the peak of |b| (b is the reference)."""
    return float(np.sqrt(np.mean((a - b) ** 2)) / np.max(np.abs(b)))


#: the two operations of Fig. 8: switch, start topology (switches toggled after the faults)
FIG8_OPERATIONS = {
    "TSW4 closes": ("TSW4", "close", ("TSW1", "SSW3", "SSW2")),
    "SSW1 opens": ("SSW1", "open", ("TSW1", "SSW3", "SSW2", "TSW4")),
}


def compare_operation(
    switch: str,
    action: str,
    start: tuple[str, ...],
    case: int = 2,
    t_op: float = 1.0,
    length: float = 10.0,
    step: float | None = None,
) -> tuple[pd.DataFrame, pd.DataFrame, dict]:
    """Co-simulate one operation from its power-flow equilibrium and compare with the linear
    closed loop.

    Returns
    -------
    (cosim, linear, figures)
        Deviations from the state just before the operation, on the time after it
        (``df``, ``P_M``, ``P_IG``, ``P_L``), and per signal the NRMSE and the extreme
        values (nadir or peak) of both with their relative difference.
    """
    from orchestrator.analysis import ffc
    from orchestrator.analysis.mgmodel import operation_model
    from orchestrator.microgrid import builder as microgrid
    from orchestrator.microgrid import scenario

    model = ffc.network_model()
    step = scenario.DEFAULT_STEP if step is None else step
    scn = scenario.Scenario.from_dict(
        {
            "name": f"{action} {switch}",
            "case": case,
            "stop_time": t_op + length,
            "step": step,
            "decimation": 1,
            "start_topology": list(start),
            "operation": [{"time": t_op, "switch": switch, "action": action, "ffc": False}],
        }
    )
    res = ffc.run_with_ffcs(scn)
    if not res.ok:
        raise RuntimeError(f"co-simulation of {action} {switch} failed: {res.error}")
    d = res.data
    base = d.loc[d.index < t_op - 1e-9].iloc[-1]
    after = d.loc[d.index >= t_op - 1e-9]

    def total(frame, suffix):
        cols = [c for c in d.columns if c.endswith(suffix)]
        return frame[cols].sum(axis=1) if isinstance(frame, pd.DataFrame) else frame[cols].sum()

    cosim = pd.DataFrame(
        {
            "df": after["sup.df"] - base["sup.df"],
            "P_M": total(after, ".P_m") - total(base, ".P_m"),
            "P_IG": total(after, ".P_IG") - total(base, ".P_IG"),
            "P_L": after["net.P_load"]
            + after["net.P_loss"]
            - base["net.P_load"]
            - base["net.P_loss"],
        }
    )
    cosim.index = cosim.index - t_op
    before_state, after_state = ffc.operation_states(
        model, microgrid.start_topology(model, tuple(start)), scn.operations
    )[0]
    om = operation_model(model, before_state, after_state, case=case, label=f"{action} {switch}")
    case_sup = microgrid.CASE_PARAMETERS[case].get("Supervisor", {})
    lin = closed_loop(om, length, step, case_params=case_sup).iloc[: len(cosim)]
    lin.index = cosim.index[: len(lin)]
    figures = {}
    for col in cosim.columns:
        c, lv = cosim[col].to_numpy()[: len(lin)], lin[col].to_numpy()
        k = int(np.argmax(np.abs(c)))
        kl = int(np.argmax(np.abs(lv)))
        figures[col] = {
            "nrmse": nrmse(lv, c),
            "extreme_cosim": float(c[k]),
            "extreme_linear": float(lv[kl]),
            "extreme_rel_diff": float(abs(lv[kl] / c[k] - 1)),
        }
    return cosim, lin, figures


def plot_fig8(results: dict, path, f0: float = 60.0):
    """Fig. 8 analog: co-simulation against the small-signal model, per operation."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(4, len(results), figsize=(6 * len(results), 10), squeeze=False)
    labels = {
        "df": "Delta f [Hz]",
        "P_M": "sum Delta P_M [pu]",
        "P_IG": "sum Delta P_IG [pu]",
        "P_L": "Delta P_L [pu]",
    }
    for j, (name, (cosim, lin, _)) in enumerate(results.items()):
        for i, col in enumerate(["df", "P_M", "P_IG", "P_L"]):
            scale = f0 if col == "df" else 1.0
            ax[i, j].plot(cosim.index, cosim[col] * scale, label="co-simulation")
            ax[i, j].plot(lin.index, lin[col] * scale, "--", label="small-signal model")
            ax[i, j].set_ylabel(labels[col])
            ax[i, j].grid(alpha=0.3)
        ax[0, j].set_title(name)
        ax[0, j].legend()
        ax[-1, j].set_xlabel("time after the operation [s]")
    # fixed margins: with tight_layout the figure measured 0.78-1.55 s, without 0.61-1.27 s
    fig.subplots_adjust(left=0.09, right=0.98, bottom=0.05, top=0.96, hspace=0.2, wspace=0.25)
    fig.savefig(path, dpi=110)
    plt.close(fig)
