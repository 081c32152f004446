"""What a run's results folder says about its network: nodes by bus, operating points.

Beside the recorded variables (``results.parquet``, ``results.csv``), a run of a scenario
writes:

``nodes.csv``
    one row per node: the results' column (``net.Vmag[k]``, k counted from 1), the node id
    in the Network FMU's resource file, the feeder's own bus (its pandapower index, or the
    IEEE node number of the test microgrid) and the bus name.
``operating_points.csv``
    one row per topology and DG: the topology (0 = the start, then one per operation, with
    the operation and its time), the DG, its bus, and the shared power flow of that topology
    (``V_pu``, ``angle_deg`` against the first DG, ``P_pu``, ``Q_pu`` on S_base, and in MW,
    Mvar), which is the operating point the analysis and the FFC design take; then what the
    run reached at the end of that topology's interval (``t_run``, ``V_run``, ``P_run``,
    ``Q_run``), where the DGs' voltage controls have left it (``docs/feeders.md``).
``microgrid.md``
    for a feeder from a microgrid file: what its conversion changed (the upstream grid left
    out at islanding, the elements DGs replace, the normally-open points made ties).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from orchestrator.microgrid import builder

__all__ = ["node_table", "operating_points", "write_tables"]


def node_table(model) -> pd.DataFrame:
    """The results' ``net.Vmag[k]`` columns mapped to the feeder's buses (one row a node).

    Examples
    --------
    >>> from orchestrator.microgrid import network
    >>> node_table(network.build_test_microgrid()).iloc[0].to_dict()["column"]
    'net.Vmag[1]'
    """
    rows = []
    for k, n in enumerate(model.nodes):
        bus, name = model.bus_of(k)
        rows.append(
            {"column": f"net.Vmag[{k + 1}]", "node": k + 1, "id": n.id, "bus": bus, "name": name}
        )
    return pd.DataFrame(rows, columns=["column", "node", "id", "bus", "name"])


def _unit_columns(model) -> list[tuple[str, str, str]]:
    """(V, P, Q) result columns of each DG, ``model.dgs`` order (names of ``dg_units``)."""
    idx = model.node_index()
    out, n_sg, n_ig = [], 0, 0
    for d in model.dgs:
        v = f"net.Vmag[{idx[d.node] + 1}]"
        if d.kind == "synchronous":
            n_sg += 1
            out.append((v, f"sg{n_sg}.P_e", f"sg{n_sg}.Q_e"))
        else:
            n_ig += 1
            out.append((v, f"ig{n_ig}.P_IG", f"ig{n_ig}.Q_IG"))
    return out


def operating_points(scn, model=None, data=None) -> pd.DataFrame:
    """The operating point of every topology of a scenario, per DG (see the module
    docstring for the columns); ``data``, a run's results (a DataFrame, or a
    :class:`~orchestrator.cosim.system.Result` read a chunk at a time), adds what the run
    reached."""
    model = builder.microgrid_of(scn) if model is None else model
    start = builder.start_topology(model, scn.start_topology)
    seq = builder.topology_sequence(model, start, scn.operations)
    idx = model.node_index()
    cols = _unit_columns(model)
    if data is not None and not isinstance(data, pd.DataFrame):
        data = _interval_ends(data, [t0 for _, t0, _ in seq], cols)
    t = None if data is None or not len(data) else data.index.to_numpy(dtype=float)
    rows = []
    for k, (label, t0, states) in enumerate(seq):
        try:
            pf, note = builder.operating_point(model, states), ""
        except RuntimeError as exc:
            pf, note = None, str(exc)
        v_ref = None if pf is None else pf.v[idx[model.dgs[0].node]]
        t1 = seq[k + 1][1] if k + 1 < len(seq) else scn.stop_time
        sample = None
        if t is not None:
            before = np.flatnonzero((t >= t0) & (t < t1 if k + 1 < len(seq) else t <= t1))
            sample = int(before[-1]) if before.size else None
        for j, d in enumerate(model.dgs):
            bus, name = model.bus_of(idx[d.node])
            row = {
                "topology": k,
                "operation": label,
                "time_s": t0,
                "dg": d.name,
                "kind": "SG" if d.kind == "synchronous" else "IG",
                "bus": bus,
                "bus_name": name,
            }
            if pf is not None:
                v = pf.v[idx[d.node]]
                ang = np.angle(v / v_ref, deg=True) if v != 0 and v_ref else np.nan
                row |= {
                    "V_pu": abs(v),
                    "angle_deg": float(ang),
                    "P_pu": pf.p_dg[j],
                    "Q_pu": pf.q_dg[j],
                    "P_MW": pf.p_dg[j] * model.s_base_mva,
                    "Q_Mvar": pf.q_dg[j] * model.s_base_mva,
                }
            if sample is not None:
                row["t_run"] = float(t[sample])
                for key, col in zip(("V_run", "P_run", "Q_run"), cols[j], strict=True):
                    row[key] = float(data[col].iloc[sample]) if col in data else np.nan
            row["note"] = note
            rows.append(row)
    order = ["topology", "operation", "time_s", "dg", "kind", "bus", "bus_name", "V_pu"]
    order += ["angle_deg", "P_pu", "Q_pu", "P_MW", "Q_Mvar", "t_run", "V_run", "P_run", "Q_run"]
    df = pd.DataFrame(rows)
    return df[[c for c in order + ["note"] if c in df]]


def _interval_ends(result, starts, cols) -> pd.DataFrame:
    """The rows of a run that :func:`operating_points` reads: the last one of each
    topology's interval (beginning at ``starts``), in the DGs' columns ``cols`` only, taken
    from the run's chunks (a long run's results file is never read whole)."""
    t0 = np.asarray(starts, dtype=float)
    wanted = [c for trio in cols for c in trio if c in result.columns]
    last: dict[int, pd.DataFrame] = {}
    for chunk in result.chunks(wanted):
        if not len(chunk):
            continue
        t = chunk.index.to_numpy(dtype=float)
        # interval k holds t0[k] <= t < t0[k + 1]; the last one holds up to the stop time
        k = np.searchsorted(t0, t, side="right") - 1
        for j in np.unique(k[k >= 0]):
            last[int(j)] = chunk.iloc[[int(np.flatnonzero(k == j)[-1])]]
    if not last:
        return pd.DataFrame(columns=wanted)
    return pd.concat([last[j] for j in sorted(last)])


def write_tables(scn, result, out: str | Path) -> list[Path]:
    """Write ``nodes.csv``, ``operating_points.csv`` (and ``microgrid.md`` for a feeder
    with notes) of a run into ``out``; returns the paths."""
    out = Path(out)
    model = builder.microgrid_of(scn)
    paths = [out / "nodes.csv", out / "operating_points.csv"]
    node_table(model).to_csv(paths[0], index=False)
    operating_points(scn, model, result).to_csv(paths[1], index=False)
    if model.notes:
        lines = [f"# {model.name}", ""]
        lines += [
            f"{model.v_base_kv:g} kV, {model.f_hz:g} Hz, S_base {model.s_base_mva:g} MVA; "
            f"{len(model.nodes)} nodes, {len(model.branches)} branches, "
            f"{len(model.switches)} switches, {len(model.dgs)} DGs, {len(model.pv)} PV sites.",
            "",
        ]
        lines += [f"- {n}" for n in model.notes]
        paths.append(out / "microgrid.md")
        paths[-1].write_text("\n".join(lines) + "\n")
    return paths
