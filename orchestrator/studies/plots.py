"""Figures of runs and studies (PNG, matplotlib Agg): one run, cases side by side, Fig. 12.

A run's figure draws a decimated view of it (:func:`decimated`: a min/max envelope with one
bin per pixel column, computed a chunk at a time from a streamed run's file), so a long run
loses no peak and is never held in memory whole; the data are untouched."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from orchestrator.cosim import results

__all__ = ["decimated", "plot_run", "plot_cases", "plot_fig12"]


def _pyplot():
    """matplotlib's pyplot on the Agg backend, imported when a figure is drawn (a run pays
    for it after its last step, not before its first)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


#: the figures' resolution (dots per inch)
DPI = 110
#: the width of the figures of runs [in]
RUN_WIDTH_IN = 9


def _cols(data: pd.DataFrame, suffix: str) -> list[str]:
    return [c for c in data.columns if c.endswith(suffix)]


def _save(fig, ax, title: str, path) -> Path:
    """Title the first panel, lay out, write the PNG and free the figure.

    The panels' margins are fixed (tight_layout would draw every line of a run once more
    to measure the labels: half the time of a run's figure)."""
    if title:
        ax[0].set_title(title)
    fig.subplots_adjust(left=0.09, right=0.98, bottom=0.05, top=0.96, hspace=0.12)
    path = Path(path)
    fig.savefig(path, dpi=DPI)
    _pyplot().close(fig)
    return path


def _run_columns(columns) -> list[str]:
    """The columns :func:`plot_run` draws."""
    return [
        c
        for c in columns
        if c == "sup.f_coi" or c.startswith("net.Vmag[") or c.endswith((".P_m", ".P_e", ".P_IG"))
    ]


def decimated(run, columns=None) -> pd.DataFrame:
    """What a figure of a run draws: the min/max envelope of ``columns`` with one bin per
    pixel column of the figure (:func:`orchestrator.cosim.results.envelope`), so a long run
    loses no peak and is never held whole.

    Parameters
    ----------
    run : Result or DataFrame
        A run's result (a streamed one is read from its file a chunk at a time) or a frame.
    columns : sequence of str, optional
        Default all.
    """
    bins = RUN_WIDTH_IN * DPI
    if isinstance(run, pd.DataFrame):
        d = run if columns is None else run[list(columns)]
        return results.envelope([d], len(d), bins)
    return run.decimated(columns, bins)


def plot_run(
    data,
    path: str | Path,
    title: str = "",
    f0: float = 60.0,
    operations: list[float] | None = None,
) -> Path:
    """Four panels: f (Hz), |V| at every node, SG and IG powers; dashed lines at operations.

    ``data`` is a run's :class:`~orchestrator.cosim.system.Result` or its frame; the figure
    draws its :func:`decimated` view."""
    data = decimated(data, _run_columns(data.columns))
    plt = _pyplot()
    fig, ax = plt.subplots(4, 1, figsize=(RUN_WIDTH_IN, 10), sharex=True)
    t = data.index.to_numpy()
    if "sup.f_coi" in data:
        ax[0].plot(t, data["sup.f_coi"] * f0, color="k")
    ax[0].set_ylabel("COI frequency f [Hz]")
    vm = [c for c in data.columns if c.startswith("net.Vmag[")]
    for c in vm:
        # de-energized nodes (|V| = 0) are left out of the panel
        ax[1].plot(t, data[c].where(data[c] > 0.05), lw=0.6)
    ax[1].set_ylabel("|V| at every energized node [pu]")
    for c in _cols(data, ".P_m"):
        ax[2].plot(t, data[c], label=c.split(".")[0] + " P_m")
    for c in _cols(data, ".P_e"):
        ax[2].plot(t, data[c], ls=":", lw=0.8, label=c.split(".")[0] + " P_e")
    ax[2].set_ylabel("SG power [pu on S_base]")
    ax[2].legend(ncol=4, fontsize=7)
    for c in _cols(data, ".P_IG"):
        ax[3].plot(t, data[c], label=c.split(".")[0])
    ax[3].set_ylabel("IG power P_IG [pu on S_base]")
    ax[3].legend(ncol=4, fontsize=7)
    ax[3].set_xlabel("time [s]")
    for a in ax:
        a.grid(alpha=0.3)
        for t_op in operations or []:
            a.axvline(t_op, color="grey", ls="--", lw=0.7)
    return _save(fig, ax, title, path)


def plot_cases(
    runs: dict[str, pd.DataFrame], path: str | Path, title: str = "", f0: float = 60.0
) -> Path:
    """Compare runs (e.g. cases 1-4): f, |V| at one node, total P_m and total P_IG (each
    run's :func:`decimated` view)."""
    plt = _pyplot()
    fig, ax = plt.subplots(4, 1, figsize=(RUN_WIDTH_IN, 10), sharex=True)
    for label, d in runs.items():
        vm = [c for c in d.columns if c.startswith("net.Vmag[")]
        pm, pig = _cols(d, ".P_m"), _cols(d, ".P_IG")
        # the sums are taken before the envelope (an envelope of a sum, not a sum of them)
        view = pd.DataFrame({"f": d["sup.f_coi"]}, index=d.index)
        if vm:
            view["vm"] = d[vm[0]]
        if pm:
            view["pm"] = d[pm].sum(axis=1)
        if pig:
            view["pig"] = d[pig].sum(axis=1)
        view = decimated(view)
        t = view.index.to_numpy()
        ax[0].plot(t, view["f"] * f0, label=label)
        if vm:
            ax[1].plot(t, view["vm"].where(view["vm"] > 0.05), label=f"{label} ({vm[0]})")
        if pm:
            ax[2].plot(t, view["pm"], label=label)
        if pig:
            ax[3].plot(t, view["pig"], label=label)
    ax[0].set_ylabel("f [Hz]")
    ax[1].set_ylabel("|V| (one node) [pu]")
    ax[2].set_ylabel("sum P_M [pu]")
    ax[3].set_ylabel("sum P_IG [pu]")
    ax[3].set_xlabel("time [s]")
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    return _save(fig, ax, title, path)


def plot_fig12(ratios: pd.DataFrame, e_values, d_values, path: str | Path) -> list[dict]:
    """Fig. 12 analog: ratios of case 1 to cases 2, 3 and 4 over the (e, dT_d) grid.

    One row of panels per reference case, one column per metric (df_pk, df_rms); a failed
    run (NaN) is left blank; the red contour marks ratio 1 where the grid has values on
    both sides of it.

    Parameters
    ----------
    ratios : DataFrame
        ``e``, ``dT_d`` and the columns ``"df_pk / case 2"``, ... ``"df_rms / case 4"``.
    e_values, d_values : sequence of float
        The grid (rows: e, columns: dT_d).
    path : path-like
        The PNG to write.

    Returns
    -------
    list of dict
        Per panel: ``ratio`` (the column) and ``contour`` (whether the ratio-1 contour is
        drawn).
    """
    keys = [f"{k} / case {c}" for c in (2, 3, 4) for k in ("df_pk", "df_rms")]
    plt = _pyplot()
    fig, axes = plt.subplots(3, 2, figsize=(11, 12), squeeze=False)
    panels = []
    d = np.asarray(d_values, dtype=float)
    e = np.asarray(e_values, dtype=float)
    for a, key in zip(axes.ravel(), keys, strict=True):
        grid = ratios.pivot_table(index="e", columns="dT_d", values=key, dropna=False)
        z = grid.reindex(index=list(e_values), columns=list(d_values)).to_numpy(dtype=float)
        # cells centred on the grid points (the grid need not be uniform)
        im = a.pcolormesh(d, e, np.ma.masked_invalid(z), shading="nearest", cmap="viridis")
        finite = z[np.isfinite(z)]
        contour = bool(min(z.shape) >= 2 and finite.size and finite.min() < 1.0 < finite.max())
        if contour:
            a.contour(d, e, np.ma.masked_invalid(z), levels=[1.0], colors="r")
        metric, case = key.split(" / ")
        a.set_xlabel("FFC delay dT_d [s]")
        a.set_ylabel("model error e on T_1g and T_Ei")
        a.set_title(
            f"{metric} of case 1 / {case}"
            + (" (red: ratio 1)" if contour else " (ratio 1 not inside the grid)")
        )
        fig.colorbar(im, ax=a)
        panels.append({"ratio": key, "contour": contour})
    # fixed margins: with tight_layout the figure measured 1.11-1.62 s, without 0.67-1.13 s
    fig.subplots_adjust(left=0.08, right=0.97, bottom=0.05, top=0.97, hspace=0.3, wspace=0.3)
    fig.savefig(Path(path), dpi=DPI)
    plt.close(fig)
    return panels
