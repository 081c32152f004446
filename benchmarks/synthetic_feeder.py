"""Synthetic radial MV feeders of any size, as pandapower nets with a microgrid description.

Used by ``bench_scaling.py``: a seeded random tree of ``n`` buses at 20 kV (each new bus hangs
off one of the last few buses, so the feeder has long laterals like a real one), a cable per
segment (pandapower's standard type ``NA2XS2Y 1x185 RM/25 12/20 kV``, 0.1-0.4 km), a balanced
load on every bus but the first, a 50 kW PV site per 100 buses, about one open tie per 100
buses between two buses of different laterals, and a DG every ~50 buses (every third one an
SG, the first one an SG at the head), rated so that the DGs carry the load at about 80 %.
"""

from __future__ import annotations

import random

__all__ = ["synthetic_feeder"]

CABLE = "NA2XS2Y 1x185 RM/25 12/20 kV"


def synthetic_feeder(n: int, seed: int = 1, dg_every: int = 50):
    """A pandapower net of ``n`` buses and its microgrid description (as a parsed TOML dict).

    Parameters
    ----------
    n : int
        Number of buses (>= 10).
    seed : int
        Seed of the random tree, loads and ties.
    dg_every : int
        One DG per this many buses.

    Returns
    -------
    (pandapowerNet, dict)
        The net and the microgrid file's content for
        :func:`orchestrator.microgrid.feeder.from_pandapower`.
    """
    import pandapower as pp

    rng = random.Random(seed)
    net = pp.create_empty_network(name=f"synthetic_{n}", f_hz=50.0)
    # batch creation: one pandapower call per element kind (per-element calls take a minute
    # for 5000 buses)
    buses = list(pp.create_buses(net, n, vn_kv=20.0, name=[f"B{k}" for k in range(n)]))
    parent = [rng.randrange(max(0, k - 4), k) for k in range(1, n)]
    pp.create_lines(
        net,
        [buses[a] for a in parent],
        buses[1:],
        [rng.uniform(0.1, 0.4) for _ in parent],
        CABLE,
        name=[f"L{k}" for k in range(1, n)],
    )
    p = [rng.uniform(0.05, 0.3) for _ in range(1, n)]
    p_load = sum(p)
    pp.create_loads(net, buses[1:], p_mw=p, q_mvar=[0.3 * x for x in p])
    # rooftop PV, one site per 100 buses, 50 kW each at unity power factor
    pv_buses = list(range(5, n, 100))
    pp.create_sgens(net, [buses[b] for b in pv_buses], p_mw=[0.05] * len(pv_buses), type="PV")
    ties = []
    for t in range(max(1, n // 100)):
        a, b = rng.randrange(1, n), rng.randrange(1, n)
        while abs(a - b) < 10:
            b = rng.randrange(1, n)
        line = pp.create_line(net, buses[a], buses[b], 0.5, CABLE, name=f"T{t}")
        pp.create_switch(net, buses[a], line, et="l", closed=False, name=f"TIE{t}")
        ties.append(f"TIE{t}")
    sites = list(range(0, n, dg_every))
    rating = p_load / 0.8 / len(sites)
    dgs = [
        {
            "name": f"DG{j + 1}",
            "bus": f"B{b}",
            "kind": "SG" if j % 3 == 0 else "IG",
            "s_rated_mva": round(rating * (1.5 if j % 3 == 0 else 0.75), 6),
        }
        for j, b in enumerate(sites)
    ]
    doc = {
        "name": f"synthetic_{n}",
        "network": {"zip": [1.4, -2.0, 1.6]},
        "dg": dgs,
        "switch": [{"name": t, "kind": "tie"} for t in ties],
        "area": [{"name": "A1", "buses": [f"B{k}" for k in range(1, min(n, 11))]}],
    }
    return net, doc
