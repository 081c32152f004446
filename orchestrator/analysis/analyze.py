"""The ``mgcosim analyze`` job: Table I analog, Figs. 3-5 analogs, dP_L check, FFC load models.

:func:`analyze` computes and writes into a folder:

``table_i.csv``, ``table_i.md``
    H2 and H-infinity norms of G_conv (25) and of G_prop (35) at dT_d = 0.01, 0.05, 0.2 and
    0.5 s, and dT_d,max (the largest delay with ||G_prop||_inf <= ||G_conv||_inf), beside
    the paper's Table I, for the two readings of the aggregate model of
    :mod:`orchestrator.analysis.table_i`.
``fig3_bode.png``, ``fig4_param_error.png``, ``fig5_delay.png``
    |Delta f / Delta P_L| of G_conv and G_prop and a pole-zero map (Fig. 3), with FFC model
    errors e on T_1g, T_Ei and both (Fig. 4), with FFC delays (Fig. 5).
``dpl_operations.csv``
    For each of the 10 switch operations of the restoration scenario: the linear model's
    Delta P_L(inf) = p(0) (:mod:`orchestrator.analysis.mgmodel`), the difference of two power
    flows (:func:`power_flow_dpl`), their relative and absolute difference, ffc's
    ``static_dpl`` for reference, and the H-infinity error of the order-4 reduced p(s).
``load_models.csv``
    Co-simulations of the TSW4 operation (single-event study): case 2, and case 1 with the
    network, static and nominal load models; df_pk and df_rms over the TSW4 window and the
    cut of each against case 2, ranked.
``analysis.json``
    Every number above.
"""

from __future__ import annotations

import csv
import json
import time
from pathlib import Path

import numpy as np

from orchestrator.analysis import aggregate as ag
from orchestrator.analysis import mgmodel
from orchestrator.analysis.mgmodel import check_operation, droop_shares, power_flow_dpl
from orchestrator.analysis.table_i import (
    BAND,
    _fmt,
    g_prop0_tf,
    microgrid_params,
    norm_rows,
    table_i_markdown,
    table_i_notes,
)
from orchestrator.cosim.cache import digest
from orchestrator.cosim.files import json_ready, markdown_table

__all__ = [
    "LOOP_OPERATIONS",
    "FFC_LOAD_MODELS",
    "droop_shares",
    "power_flow_dpl",
    "check_operation",
    "operation_model",
    "operation_rows",
    "load_model_study",
    "analyze",
    "summary",
    "tsw4_run",
]

#: operations of the restoration scenario that close or open a loop (no load changes)
LOOP_OPERATIONS = ("close TSW1", "open SSW3", "close TSW3", "open SSW4")
_W_PLOT = np.logspace(-3, 3, 1200)


def _say(progress, msg):
    if progress:
        print(msg, flush=True)


# ---------------------------------------------------------------------------------------
# Delta P_L(inf): the linear model against two power flows


#: operation models by the digest of what they are computed from (the network's content,
#: never its identity: an id is reused once its object is gone)
_OM_CACHE: dict[str, mgmodel.OperationModel] = {}


def operation_model(model, before, after, case: int = 2, label: str = ""):
    """:func:`orchestrator.analysis.mgmodel.operation_model` after :func:`check_operation`
    (cached in the process by the network data, the switch states and the case).

    Raises
    ------
    OperationError
        No change of topology, a DG islanded, or no power-flow solution before the operation.
    """
    key = digest((model, [bool(x) for x in before], [bool(x) for x in after], int(case)))
    if key not in _OM_CACHE:
        check_operation(model, before, after, label)
        _OM_CACHE[key] = mgmodel.operation_model(model, before, after, case=case, label=label)
    return _OM_CACHE[key]


def _short(label: str) -> str:
    """'S2 t=40 s: close TSW4' -> 'close TSW4'."""
    return label.split(": ", 1)[-1]


def operation_rows(
    model=None,
    only: tuple[str, ...] | None = None,
    case: int = 2,
    progress: bool = False,
    extras: bool = True,
) -> list[dict]:
    """dP_L(inf) of the linear model against the power-flow difference, per operation.

    Parameters
    ----------
    model : NetworkModel, optional
    only : tuple of str, optional
        Short labels (``"close TSW4"``) of the operations to take; default all 10.
    case : int
    progress : bool
    extras : bool
        Also ffc's ``static_dpl`` and the order-4 reduction error (NaN without).

    Returns
    -------
    list of dict
        ``label``, ``kind`` (``load`` or ``loop``), ``dpl_linear``, ``dpl_power_flow``,
        ``rel_diff``, ``abs_diff`` (linear minus power flow), ``dpl_static_ffc``,
        ``p_reduction_error_order4`` [pu], ``pf_residual``.
    """
    from orchestrator.analysis import ffc
    from orchestrator.microgrid import network

    model = model or ffc.network_model()
    tops = network.topologies(model)
    rows = []
    for k in range(1, len(tops)):
        label = tops[k].label
        if only is not None and _short(label) not in only:
            continue
        t0 = time.time()
        b, a = tops[k - 1].closed, tops[k].closed
        om = operation_model(model, b, a, case, label)
        lin = om.dpl_inf()
        pf = power_flow_dpl(model, b, a, case)
        red_err = ffc.reduced_p(om, 4)[1] if extras else float("nan")
        rows.append(
            {
                "label": label,
                "kind": "loop" if _short(label) in LOOP_OPERATIONS else "load",
                "dpl_linear": lin,
                "dpl_power_flow": pf["dpl"],
                "abs_diff": lin - pf["dpl"],
                "rel_diff": (lin - pf["dpl"]) / abs(pf["dpl"]),
                "dpl_static_ffc": ffc.static_dpl(model, b, a) if extras else float("nan"),
                "p_reduction_error_order4": red_err,
                "pf_residual": pf["residual"],
            }
        )
        _say(progress, f"  {label}: {time.time() - t0:.1f} s")
    return rows


# ---------------------------------------------------------------------------------------
# the FFC load models in the co-simulation

_RUN_CACHE: dict = {}


def _single_event(quick: bool):
    from orchestrator.microgrid import scenario

    scn = scenario.shipped("single_event")
    if quick:  # TSW4 only, stopped at 12 s
        return scn.with_changes(stop_time=12.0, operations=scn.operations[:1]), (5.0, 12.0)
    t_op = scn.operations[0].time
    t_next = scn.operations[1].time if len(scn.operations) > 1 else scn.stop_time
    return scn, (t_op, t_next)


def tsw4_run(case: int, load_model: str = "network", quick: bool = True):
    """One co-simulation of the single-event study (cached); returns (data, window).

    ``quick``: TSW4 only, stopped at 12 s, window [5, 12] s; otherwise the whole study
    (TSW4 at 5 s, SSW1 at 15 s, 25 s) with the TSW4 window [5, 15] s.
    """
    from orchestrator.analysis import ffc

    scn, window = _single_event(quick)
    key = (case, load_model if case == 1 else None, quick)
    if key not in _RUN_CACHE:
        res = ffc.run_with_ffcs(scn.with_changes(case=case, ffc__load_model=load_model))
        if not res.ok:
            raise RuntimeError(f"co-simulation case {case} ({load_model}) failed: {res.error}")
        _RUN_CACHE[key] = res.data
    return _RUN_CACHE[key], window


def load_model_study(quick: bool = False, progress: bool = False) -> list[dict]:
    """df_pk and df_rms of the TSW4 operation: case 2, and case 1 per FFC load model.

    ``quick``: case 2 and case 1 with the network load model only, 12-s runs.

    Returns
    -------
    list of dict
        Case 2 first, then the case-1 rows ranked by their cut of df_pk (largest first):
        ``case``, ``load_model``, ``df_pk_hz``, ``df_rms_hz``, ``cut_df_pk_pct``,
        ``cut_df_rms_pct``, ``rank``, ``stop_time_s``, ``window``.
    """
    from orchestrator.microgrid import metrics

    runs = [(2, "-")] + [(1, lm) for lm in (("network",) if quick else FFC_LOAD_MODELS)]
    rows = []
    for case, lm in runs:
        t0 = time.time()
        data, window = tsw4_run(case, "network" if lm == "-" else lm, quick)
        m = metrics.compute(data, window=window)
        rows.append(
            {
                "case": case,
                "load_model": lm,
                "df_pk_hz": m["df_pk"],
                "df_rms_hz": m["df_rms"],
                "stop_time_s": float(data.index[-1]),
                "window": f"{window[0]:g}-{window[1]:g} s",
            }
        )
        _say(progress, f"  case {case} {lm}: {time.time() - t0:.1f} s")
    ref = rows[0]
    for r in rows:
        r["cut_df_pk_pct"] = 100.0 * (1 - r["df_pk_hz"] / ref["df_pk_hz"])
        r["cut_df_rms_pct"] = 100.0 * (1 - r["df_rms_hz"] / ref["df_rms_hz"])
    ranked = sorted(rows[1:], key=lambda r: -r["cut_df_pk_pct"])
    for k, r in enumerate(ranked, start=1):
        r["rank"] = k
    ref["rank"] = None
    return [ref, *ranked]


FFC_LOAD_MODELS = ("network", "static", "nominal")


# ---------------------------------------------------------------------------------------
# figures


_MAGNITUDE = "|Delta f / Delta P_L| [pu/pu]"


def _g_prop_panel(a, w, p: ag.AggregateParams, curves, title: str) -> None:
    """One panel of Figs. 4-5: |G_conv| dashed, and |G_prop| for each ``(label, args)`` of
    ``curves`` (``args``: the delay, e_g, e_i of :func:`.aggregate.g_prop_freq`)."""
    a.loglog(w, np.abs(ag.g_conv_freq(p, w)), "k--", label="G_conv")
    for k, (label, args) in enumerate(curves):
        a.loglog(w, np.abs(ag.g_prop_freq(p, w, *args)), color=f"C{k}", label=label)
    a.set(xlabel="w [rad/s]", title=title)
    a.grid(True, which="both", alpha=0.3)
    a.legend(fontsize=8)


def _save(fig, path: Path, title: str, wspace: float = 0.06) -> Path:
    """Give a figure its title, write it to ``path`` and close it.

    The margins are fixed (``wspace``: between the panels, wider for panels with their own
    y labels): tight_layout measured 0.5 to 0.7 s a figure, as long as drawing it."""
    import matplotlib.pyplot as plt

    fig.suptitle(title)
    fig.subplots_adjust(left=0.055, right=0.99, bottom=0.11, top=0.87, wspace=wspace)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _figures(out: Path, readings: dict) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import control
    import matplotlib.pyplot as plt

    w = _W_PLOT
    paths = []
    styles = {"paper": "-", "microgrid": "--"}

    # Fig. 3: Bode of G_conv and G_prop, pole-zero map of G_prop (30)
    fig, ax = plt.subplots(1, 3, figsize=(16, 4.8))
    for name, p in readings.items():
        ls = styles[name]
        gc, gp = ag.g_conv_freq(p, w), ag.g_prop_freq(p, w)
        gp05 = ag.g_prop_freq(p, w, 0.05)
        ax[0].loglog(w, np.abs(gc), "k" + ls, label=f"G_conv ({name})")
        ax[0].loglog(w, np.abs(gp), "C0" + ls, label=f"G_prop, dT_d = 0 ({name})")
        ax[0].loglog(w, np.abs(gp05), "C1" + ls, label=f"G_prop, dT_d = 0.05 s ({name})")
        for g, c in ((gc, "k"), (gp, "C0"), (gp05, "C1")):
            ax[1].semilogx(w, np.degrees(np.unwrap(np.angle(g))), c + ls)
    ax[0].set(xlabel="w [rad/s]", ylabel=_MAGNITUDE, title="Magnitude")
    ax[1].set(xlabel="w [rad/s]", ylabel="phase [deg]", title="Phase")
    ax[0].legend(fontsize=7)
    for name, p in readings.items():
        mk = "o" if name == "paper" else "s"
        gp0 = g_prop0_tf(p)
        po, ze = control.poles(gp0), control.zeros(gp0)
        ax[2].plot(po.real, po.imag, "x", ms=8, label=f"poles ({name})")
        ax[2].plot(ze.real, ze.imag, mk, mfc="none", ms=7, label=f"zeros ({name})")
    ax[2].set_xscale("symlog", linthresh=1.0)
    ax[2].axvline(0, color="0.6", lw=0.8)
    ax[2].set(
        xlabel="Re s [1/s] (symlog)", ylabel="Im s [rad/s]", title="Pole-zero map, G_prop (30)"
    )
    ax[2].legend(fontsize=7)
    for a in ax:
        a.grid(True, which="both", alpha=0.3)
    title = "Fig. 3 analog: Delta f / Delta P_L, conventional vs proposed (exact FFC)"
    paths.append(_save(fig, out / "fig3_bode.png", title, wspace=0.2))

    # Fig. 4: FFC model errors
    p = readings["paper"]
    errs = (-0.8, -0.4, 0.0, 0.4, 0.8)
    fig, ax = plt.subplots(1, 3, figsize=(16, 4.8), sharey=True)
    titles = ("error e on T_1g", "error e on T_Ei", "error e on T_1g and T_Ei")
    for a, title, which in zip(ax, titles, ("g", "i", "both"), strict=True):
        curves = [
            (
                f"e = {e:+.1f}",
                (0.0, e if which in ("g", "both") else 0.0, e if which in ("i", "both") else 0.0),
            )
            for e in errs
        ]
        _g_prop_panel(a, w, p, curves, title)
    ax[0].set_ylabel(_MAGNITUDE)
    title = "Fig. 4 analog: G_prop with FFC model errors (31)-(32), paper reading, dT_d = 0"
    paths.append(_save(fig, out / "fig4_param_error.png", title))

    # Fig. 5: FFC delay
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.8), sharey=True)
    for a, (name, p) in zip(ax, readings.items(), strict=True):
        curves = [(f"dT_d = {d:g} s", (d,)) for d in (0.01, 0.05, 0.1, 0.2, 0.5)]
        _g_prop_panel(a, w, p, curves, f"{name} reading")
    ax[0].set_ylabel(_MAGNITUDE)
    paths.append(
        _save(fig, out / "fig5_delay.png", "Fig. 5 analog: G_prop with FFC delay dT_d (35)")
    )
    return paths


# ---------------------------------------------------------------------------------------
# output


def _write_csv(path: Path, rows: list[dict]) -> None:
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    with path.open("w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=keys)
        wr.writeheader()
        for r in rows:
            wr.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in keys})


def analyze(out: Path, quick: bool = False, progress: bool = True) -> dict:
    """Run the whole analysis and write its tables, figures and JSON into ``out``.

    Parameters
    ----------
    out : Path
        Destination folder (created if missing).
    quick : bool
        Only the TSW4 operation in the dP_L table, and the load-model study reduced to
        case 2 and case 1 (network load model) on 12-s runs of the TSW4 operation.
    progress : bool
        Print the summary tables (and progress lines) to stdout.

    Returns
    -------
    dict
        Everything written to ``analysis.json``.
    """
    from orchestrator.analysis import ffc

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    model = ffc.network_model()
    readings = {"paper": ag.AggregateParams.from_fmus(), "microgrid": microgrid_params(model)}
    _say(progress, "aggregate model: norms ...")
    norms = [row for name, p in readings.items() for row in norm_rows(p, name)]
    _write_csv(out / "table_i.csv", norms)
    table_md = table_i_markdown(norms)
    (out / "table_i.md").write_text(
        "# Table I analog\n\nTrue norms on the whole frequency axis; the band columns are an "
        "interpretation of the paper's 'average and peak values of |Delta f/Delta P_L|'.\n\n"
        + table_md
        + "\n\nDifferences from the paper:\n\n"
        + "\n".join(f"- {n}" for n in table_i_notes(norms))
        + "\n"
    )
    _say(progress, "figures ...")
    figs = _figures(out, readings)
    _say(progress, "switch operations: dP_L(inf) ...")
    ops = operation_rows(model, only=("close TSW4",) if quick else None, progress=progress)
    _write_csv(out / "dpl_operations.csv", ops)
    _say(progress, "co-simulations of the TSW4 operation ...")
    loads = load_model_study(quick, progress)
    _write_csv(out / "load_models.csv", loads)
    result = {
        "quick": quick,
        "band_rad_s": list(BAND),
        "readings": {
            k: {f: getattr(p, f) for f in p.__dataclass_fields__ if f != "extra"} | p.extra
            for k, p in readings.items()
        },
        "table_i": norms,
        "table_i_notes": table_i_notes(norms),
        "paper_table_i": {str(k): v for k, v in ag.PAPER_TABLE_I.items()},
        "dpl_operations": ops,
        "load_models": loads,
        "figures": [str(p.name) for p in figs],
        "wall_time_s": time.time() - t0,
    }
    (out / "analysis.json").write_text(json.dumps(json_ready(result), indent=2) + "\n")
    if progress:
        print(summary(result))
    return result


def summary(result: dict) -> str:
    """The printed summary: Table I analog, dP_L per operation, load-model ranking."""
    lines = ["", "Table I analog (Delta f / Delta P_L, pu/pu)", table_i_markdown(result["table_i"])]
    lines.append("Differences from the paper:")
    lines += [f"- {n}" for n in result["table_i_notes"]]
    lines.append("")
    lines.append("dP_L(inf) per switch operation [pu on S_base]")
    lines.append(
        markdown_table(
            ["operation", "kind", "linear", "power flow", "rel. diff", "abs. diff", "p err (4)"],
            [
                [
                    r["label"],
                    r["kind"],
                    _fmt(r["dpl_linear"], "+.6f"),
                    _fmt(r["dpl_power_flow"], "+.6f"),
                    _fmt(100 * r["rel_diff"], "+.2f") + " %",
                    _fmt(r["abs_diff"], "+.2e"),
                    _fmt(r["p_reduction_error_order4"], ".1e"),
                ]
                for r in result["dpl_operations"]
            ],
        )
    )
    lines.append("")
    lines.append("TSW4 operation in the co-simulation: FFC load models ranked by df_pk cut")
    lines.append(
        markdown_table(
            [
                "rank",
                "case",
                "load model",
                "df_pk [Hz]",
                "df_rms [Hz]",
                "cut df_pk",
                "cut df_rms",
                "window",
            ],
            [
                [
                    _fmt(r["rank"], "d") if r["rank"] else "-",
                    r["case"],
                    r["load_model"],
                    _fmt(r["df_pk_hz"], ".5f"),
                    _fmt(r["df_rms_hz"], ".5f"),
                    _fmt(r["cut_df_pk_pct"], ".2f") + " %",
                    _fmt(r["cut_df_rms_pct"], ".2f") + " %",
                    r["window"],
                ]
                for r in result["load_models"]
            ],
        )
    )
    lines.append(f"\n({result['wall_time_s']:.0f} s)")
    return "\n".join(lines)
