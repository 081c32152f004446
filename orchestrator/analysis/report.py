"""The ``analyze`` job: Table I analog, Figs. 3-5 analogs, dP_L check, FFC load models.

:func:`analyze` computes and writes into a folder:

``table_i.csv``, ``table_i.md``
    H2 and H-infinity norms of G_conv (25) and of G_prop (35) at dT_d = 0.01, 0.05, 0.2 and
    0.5 s, and dT_d,max (the largest delay with ||G_prop||_inf <= ||G_conv||_inf), beside
    the paper's Table I, for two readings of the aggregate model:

    ``paper``      one SG and one IG with the Table II values (alpha = sum of alpha_g, ...),
                   as :class:`~orchestrator.analysis.aggregate.AggregateParams` reads them from
                   the FMUs;
    ``microgrid``  the test microgrid's own totals on the system base (:func:`microgrid_params`).

    Each row has the true norms (on the whole frequency axis) and, as an interpretation of
    the paper's "average and peak values of |Delta f / Delta P_L|", the mean and the peak of
    |G(jw)| over w in [0.01, 10] rad/s (log-spaced grid, :data:`BAND`).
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
import math
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from orchestrator.analysis import aggregate as ag
from orchestrator.analysis.mgmodel import check_operation, droop_shares, power_flow_dpl

__all__ = [
    "BAND",
    "DELAYS",
    "LOOP_OPERATIONS",
    "microgrid_params",
    "droop_shares",
    "power_flow_dpl",
    "check_operation",
    "operation_model",
    "operation_rows",
    "norm_rows",
    "g_prop0_tf",
    "load_model_study",
    "analyze",
    "summary",
    "table_i_notes",
    "table_i_markdown",
    "tsw4_run",
]

#: the frequency band [rad/s] of the band-average interpretation of Table I
BAND = (0.01, 10.0)
#: the FFC delays of Table I [s]
DELAYS = (0.01, 0.05, 0.20, 0.50)
#: operations of the restoration scenario that close or open a loop (no load changes)
LOOP_OPERATIONS = ("close TSW1", "open SSW3", "close TSW3", "open SSW4")
_W_BAND = np.logspace(math.log10(BAND[0]), math.log10(BAND[1]), 3001)
_W_PLOT = np.logspace(-3, 3, 1200)


def _say(progress, msg):
    if progress:
        print(msg, flush=True)


# ---------------------------------------------------------------------------------------
# aggregate readings and norms


def microgrid_params(model=None) -> ag.AggregateParams:
    """The aggregate model with the test microgrid's own totals on the system base.

    Starting from :meth:`AggregateParams.from_fmus` (time constants, SFC gains, the
    participation factors alpha, beta, gamma summed over the Supervisor's arrays), with
    ``r_g = S_rated,g / S_base``:

    * M = sum_g M r_g, D = sum_g D r_g (the SGs' inertia and damping);
    * 1/m = sum_g r_g / m (the SG droop gains), 1/n = sum_i r_i / n, K = sum_i K r_i (the IGs'
      droop and inertia-emulation gains).

    Parameters
    ----------
    model : NetworkModel, optional
        Default: :func:`orchestrator.microgrid.network.build_test_microgrid`.

    Returns
    -------
    AggregateParams
    """
    from orchestrator.microgrid import network

    model = model or network.build_test_microgrid()
    p = ag.AggregateParams.from_fmus()
    r_sg = [d.s_rated_mva / model.s_base_mva for d in model.dgs if d.kind == "synchronous"]
    r_ig = [d.s_rated_mva / model.s_base_mva for d in model.dgs if d.kind != "synchronous"]
    return replace(
        p,
        M=p.M * sum(r_sg),
        D=p.D * sum(r_sg),
        m=1.0 / (sum(r_sg) / p.m),
        n=1.0 / (sum(r_ig) / p.n),
        K=p.K * sum(r_ig),
        extra={"sg_base_share": sum(r_sg), "ig_base_share": sum(r_ig)},
    )


def g_prop0_tf(p: ag.AggregateParams):
    """(30): G_prop with exact models and no delay.

    G_conv s^2 T_L T_H / ((s T_L + 1)(s T_H + 1)), as a rational transfer function.
    """
    import control

    s = control.tf("s")
    return control.minreal(
        ag.g_conv(p) * s**2 * p.T_L * p.T_H / ((p.T_L * s + 1) * (p.T_H * s + 1)), verbose=False
    )


def _band(response) -> tuple[float, float]:
    mag = np.abs(response(_W_BAND))
    return float(np.mean(mag)), float(np.max(mag))


def norm_rows(p: ag.AggregateParams, reading: str, delays=DELAYS) -> list[dict]:
    """Table I analog rows for one aggregate reading.

    Returns
    -------
    list of dict
        One row for G_conv and one per delay for G_prop, with ``H2``, ``Hinf`` (true norms),
        ``band_mean``, ``band_peak`` (mean and peak of |G(jw)| over :data:`BAND`) and the
        paper's ``paper_H2``, ``paper_Hinf``; a last row ``dT_d_max`` (``paper_delay_s``).
        The paper's values belong to the ``"paper"`` reading only: for any other reading
        they are None (the paper has no counterpart).
    """
    rows = []
    ours = reading == "paper"
    for r in ag.table_i(p, delays):
        d = r["delay_s"]
        if d is None:
            resp = lambda w: ag.g_conv_freq(p, w)  # noqa: E731
        else:
            resp = lambda w, d=d: ag.g_prop_freq(p, w, d)  # noqa: E731
        mean, peak = _band(resp)
        row = dict(r, reading=reading, band_mean=mean, band_peak=peak)
        if not ours:
            row["paper_H2"] = row["paper_Hinf"] = None
        rows.append(row)
    rows.append(
        {
            "reading": reading,
            "system": "dT_d_max",
            "delay_s": ag.delay_max(p),
            "paper_delay_s": ag.PAPER_TABLE_I["dT_d_max"] if ours else None,
        }
    )
    return rows


# ---------------------------------------------------------------------------------------
# Delta P_L(inf): the linear model against two power flows


_OM_CACHE: dict = {}


def operation_model(model, before, after, case: int = 2, label: str = ""):
    """:func:`orchestrator.analysis.mgmodel.operation_model` after :func:`check_operation`
    (cached per model, switch states and case).

    Raises
    ------
    OperationError
        No change of topology, a DG islanded, or no power-flow solution before the operation.
    """
    from orchestrator.analysis import mgmodel

    key = (id(model), tuple(before), tuple(after), case)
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
        res = ffc.simulate(scn.with_changes(case=case, ffc__load_model=load_model))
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
    ax[0].set(xlabel="w [rad/s]", ylabel="|Delta f / Delta P_L| [pu/pu]", title="Magnitude")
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
    fig.suptitle("Fig. 3 analog: Delta f / Delta P_L, conventional vs proposed (exact FFC)")
    fig.tight_layout()
    paths.append(out / "fig3_bode.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)

    # Fig. 4: FFC model errors
    p = readings["paper"]
    errs = (-0.8, -0.4, 0.0, 0.4, 0.8)
    fig, ax = plt.subplots(1, 3, figsize=(16, 4.8), sharey=True)
    titles = ("error e on T_1g", "error e on T_Ei", "error e on T_1g and T_Ei")
    for a, title, which in zip(ax, titles, ("g", "i", "both"), strict=True):
        a.loglog(w, np.abs(ag.g_conv_freq(p, w)), "k--", label="G_conv")
        for k, e in enumerate(errs):
            eg = e if which in ("g", "both") else 0.0
            ei = e if which in ("i", "both") else 0.0
            g = ag.g_prop_freq(p, w, 0.0, eg, ei)
            a.loglog(w, np.abs(g), color=f"C{k}", label=f"e = {e:+.1f}")
        a.set(xlabel="w [rad/s]", title=title)
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=8)
    ax[0].set_ylabel("|Delta f / Delta P_L| [pu/pu]")
    fig.suptitle("Fig. 4 analog: G_prop with FFC model errors (31)-(32), paper reading, dT_d = 0")
    fig.tight_layout()
    paths.append(out / "fig4_param_error.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)

    # Fig. 5: FFC delay
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.8), sharey=True)
    for a, (name, p) in zip(ax, readings.items(), strict=True):
        a.loglog(w, np.abs(ag.g_conv_freq(p, w)), "k--", label="G_conv")
        for k, d in enumerate((0.01, 0.05, 0.1, 0.2, 0.5)):
            a.loglog(w, np.abs(ag.g_prop_freq(p, w, d)), color=f"C{k}", label=f"dT_d = {d:g} s")
        a.set(xlabel="w [rad/s]", title=f"{name} reading")
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=8)
    ax[0].set_ylabel("|Delta f / Delta P_L| [pu/pu]")
    fig.suptitle("Fig. 5 analog: G_prop with FFC delay dT_d (35)")
    fig.tight_layout()
    paths.append(out / "fig5_delay.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)
    return paths


# ---------------------------------------------------------------------------------------
# output


def _fmt(x, spec=".3g", missing="-"):
    if x is None or (isinstance(x, float | np.floating) and math.isnan(x)):
        return missing
    if isinstance(x, str):
        return x
    return format(float(x) if isinstance(x, np.floating) else x, spec)


def _write_csv(path: Path, rows: list[dict]) -> None:
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    with path.open("w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=keys)
        wr.writeheader()
        for r in rows:
            wr.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in keys})


def _md_table(header: list[str], rows: list[list]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def table_i_markdown(rows: list[dict]) -> str:
    """Table I analog (both readings) as Markdown; a reading without a paper counterpart
    (``paper_*`` None, see :func:`norm_rows`) has its paper cells empty."""
    out = []
    for reading in dict.fromkeys(r["reading"] for r in rows):
        rs = [r for r in rows if r["reading"] == reading and r["system"] != "dT_d_max"]
        dmax = next(r for r in rows if r["reading"] == reading and r["system"] == "dT_d_max")
        body = [
            [
                r["system"] + ("" if r["delay_s"] is None else f", dT_d = {r['delay_s']:g} s"),
                _fmt(r["H2"]),
                _fmt(r["Hinf"]),
                _fmt(r["band_mean"]),
                _fmt(r["band_peak"]),
                _fmt(r.get("paper_H2"), missing=""),
                _fmt(r.get("paper_Hinf"), missing=""),
            ]
            for r in rs
        ]
        body.append(
            [
                "dT_d,max [s]",
                "",
                _fmt(dmax["delay_s"], ".3f"),
                "",
                "",
                "",
                _fmt(dmax.get("paper_delay_s"), ".3f", missing=""),
            ]
        )
        out.append(f"**{reading} reading**\n")
        out.append(
            _md_table(
                [
                    "system",
                    "H2 (true)",
                    "Hinf (true)",
                    "band mean (0.01-10 rad/s)",
                    "band peak (0.01-10 rad/s)",
                    "paper 'H2'",
                    "paper 'Hinf'",
                ],
                body,
            )
        )
        out.append("")
    return "\n".join(out)


def table_i_notes(rows: list[dict]) -> list[str]:
    """One sentence per difference between our Table I analog and the paper's (numbers filled
    in from ``rows``, the output of :func:`norm_rows`)."""
    paper = ag.PAPER_TABLE_I
    by = {(r["reading"], r["system"], r.get("delay_s")): r for r in rows}
    conv = by[("paper", "G_conv", None)]
    dmax = next(r for r in rows if r["reading"] == "paper" and r["system"] == "dT_d_max")
    notes = [
        f"G_conv, Hinf: ours {conv['Hinf']:.3g} against {paper['G_conv']['Hinf']:.3g}, the peak "
        "of (25) with the Table II values read literally (one SG with M, D, m, one IG with n, K, "
        "T_E, T_f, alpha = 0.6, beta = 0.4, gamma = 1); the paper does not say how its "
        "one-SG/one-IG aggregate was formed (base, totals), so which value differs cannot be "
        "told from the paper.",
        f"G_conv, H2: ours {conv['H2']:.3g} against {paper['G_conv']['H2']:.3g}; our band mean "
        f"|G| over 0.01-10 rad/s is {conv['band_mean']:.3g}: the paper's value is neither, "
        "which fits its text calling the rows 'average and peak values' rather than norms.",
    ]
    for d in DELAYS:
        r = by[("paper", "G_prop", d)]
        pp = paper[d]
        where = "above 10 rad/s" if r["Hinf"] > 1.001 * r["band_peak"] else "inside 0.01-10 rad/s"
        notes.append(
            f"G_prop, dT_d = {d:g} s: true H2 {r['H2']:.3g} (paper {pp['H2']:.2g}) is dominated "
            "by high frequencies, where |G_prop| -> |G_conv| above 1/T_H and the FFC does "
            f"nothing; the band mean {r['band_mean']:.2g} is of the paper's order "
            f"({r['band_mean'] / pp['H2']:.2g} x); true Hinf {r['Hinf']:.3g} (peak {where}) "
            f"against {pp['Hinf']:.2g}, band peak {r['band_peak']:.2g}."
        )
    p_last = paper[max(DELAYS)]["Hinf"]
    notes.append(
        f"dT_d,max: ours {dmax['delay_s']:.3f} s against {paper['dT_d_max']:.3f} s; our "
        f"||G_conv||_inf is {conv['Hinf'] / paper['G_conv']['Hinf']:.2f} x the paper's (the "
        f"paper's own table has ||G_prop({max(DELAYS):g} s)||_inf = {p_last:.2g} against "
        f"||G_conv||_inf = {paper['G_conv']['Hinf']:.2g}"
        + (
            f", consistent with {paper['dT_d_max']:.3f} s)."
            if math.isclose(p_last, paper["G_conv"]["Hinf"])
            else ")."
        )
    )
    mg_rows = [r for r in rows if r["reading"] == "microgrid"]
    if mg_rows:
        mg = by[("microgrid", "G_conv", None)]
        mgd = next(r for r in mg_rows if r["system"] == "dT_d_max")
        pairs = [
            (r, by[("paper", r["system"], r.get("delay_s"))])
            for r in mg_rows
            if r["system"] != "dT_d_max"
        ]
        larger = sum(a[k] > b[k] for a, b in pairs for k in ("H2", "Hinf"))
        notes.append(
            "Microgrid reading (no paper counterpart): the test microgrid's own totals on "
            f"S_base; ||G_conv||_inf is {mg['Hinf']:.3g} ({mg['Hinf'] / conv['Hinf']:.2f} x "
            f"the paper reading's), {larger} of its {2 * len(pairs)} norms are larger than "
            f"the paper reading's, and dT_d,max is {mgd['delay_s']:.3f} s."
        )
    return notes


def _json_safe(x):
    if isinstance(x, dict):
        return {str(k): _json_safe(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_json_safe(v) for v in x]
    if isinstance(x, np.floating | np.integer):
        return x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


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
    (out / "analysis.json").write_text(json.dumps(_json_safe(result), indent=2) + "\n")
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
        _md_table(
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
        _md_table(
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
