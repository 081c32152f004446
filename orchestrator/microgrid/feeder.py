"""Any pandapower feeder as the microgrid: a microgrid file says where the DGs are.

A *microgrid file* (TOML) names a pandapower network (a ``pandapower.to_json`` file or a
``pandapower.networks`` function) and says what makes it a self-healing microgrid: the buses
that host DGs (kind SG or IG, rating), the faulted lines, and optionally the switches the
restoration operates, tie lines of its own and load areas.  :func:`load` reads it, checks
everything and turns it into the :class:`~orchestrator.microgrid.network.NetworkModel` that
the Network FMU reads as its resource file.  The smallest file::

    [network]
    pandapower = "case33bw"
    [[dg]]
    bus = 0                                  # the substation: the SG replaces the ext_grid
    kind = "SG"
    s_rated_mva = 5.0
    [[dg]]
    bus = 17
    kind = "IG"
    s_rated_mva = 1.0
    [[fault]]
    line = 7

Every field::

    name = "cigre_mv"                        # optional: default the file's stem
    description = "..."                      # optional
    [network]
    pandapower = "create_cigre_network_mv"   # or: file = "feeder.json" (beside this file)
    kwargs = { with_der = "pv_wind" }        # optional: arguments of that function
    seed = 0                                 # optional: of Python's random for that function
    zip = [1.4, -2.0, 1.6]                   # optional: ZIP (Z, I, P) of every load
    s_base_mva = 50.0                        # optional: default the sum of the DG ratings

    [[dg]]
    name = "SG1"                             # optional: default DG1, DG2, ... (file order)
    bus = "Bus 1"                            # a bus name, or its pandapower index (an integer)
    kind = "SG"                              # SG or IG
    s_rated_mva = 25.0
    mode = "PV"                              # optional: IG "PQ" (default) or "PV"; SG "PV"
    parameters = { H = 4.0 }                 # optional FMU parameter overrides
    # fmu = "my_dg.fmu"                      # a DG FMU of your own beside the kind (or with
    #                                        # role and response instead), variables = {...}:
    #                                        # orchestrator/microgrid/user_dg.py

    [[switch]]
    name = "S1"                              # a pandapower switch by name, or
    # element = 14                           # the switch(es) on that line (line index), or
    # line = "Line 14-8"                     # a line: it gets a switch here, or
    # from_bus = 17, to_bus = 32, length_km = 0.5, std_type = "NAYY 4x150 SE"  # (or
    #                                        # like = <line>): a new tie line of its own
    id = "S1"                                # optional: its name in the model
    kind = "tie"                             # optional: tie (default) or sectionalizing
    closed = false                           # optional: the state at t = 0

    [[fault]]
    line = "Line 2-3"                        # out of service (the faulted segment)

    [[area]]                                 # optional: load areas, reported per area
    name = "A1"
    critical = false
    buses = ["Bus 3", "Bus 4"]

Islanding, ties and defaults
----------------------------
The islanding is the loss of the upstream grid.  It is left out: every ``ext_grid`` bus
(unless a DG sits on it: that DG replaces the external grid), and every bus reached from one
through lines, transformers or bus-bus switches without reaching the DGs' voltage level,
with every element joined to them (the transformers of the substation, the line that feeds
the feeder from a slack bus); :attr:`Microgrid.notes` (and the model's ``notes``) say what
was removed.  A declared DG also replaces the static generators and ``gen`` of its bus.

The feeder's normally-open points become the microgrid's ties: every line that is out of
service or has an open line switch, unless the file faults it, is a tie switch (open at
t = 0; closing it puts the line in service) named after its pandapower switch, or the line
(``L<line index>`` for a line without a name).  A ``[[switch]]`` table gives one of them, or
any other line, another id, kind or initial state.  A radial feeder's ties are tie lines of
the file's own (``from_bus``, ``to_bus``).  DG parameters are the FMUs' Table II values in
per unit on each DG's own rating (the builder refers an IG's filter ``R_f``, ``L_f`` to the
feeder's voltage and frequency); ``parameters`` override them in the FMU's units.

What the Network FMU represents, and what is an error
-----------------------------------------------------
Balanced positive-sequence networks at one voltage level: lines (pi model, series r + jx,
shunt charging, no shunt conductance), loads (balanced, ZIP from the file's ``zip`` or from
each load's own ``const_z_*`` / ``const_i_*`` percentages, ``scaling`` applied), static
generators at unity power factor (PV injections ``P_pv``), line switches.  Anything else in
the island is an error that names the element, never an approximation: a transformer, a
three-winding transformer, an unbalanced element (``asymmetric_load``, ``asymmetric_sgen``),
a shunt, ward, impedance, storage, DC line, motor or voltage-controlled ``gen`` without a DG,
a controller, a bus-bus switch, a line with shunt conductance, a static generator with
reactive power, a second voltage level, a bus that no DG can reach even with every switch
closed, a DG on a bus with no line or outside the first DG's island at t = 0, no SG (the IGs
are grid-following: they need an SG's voltage), DG ratings the load exceeds at t = 0,
overlapping load areas, and unknown buses, lines, switches or fields.

Every message reads ``FILE: ELEMENT: PROBLEM (WHAT TO DO)``: the file as named, the file's
table by its ordinal (``2nd [[dg]] (IG1)``, counted from 1 in file order) or the network's
element by its pandapower table, index and name (``line 7 'Line 7-8'``).  Node ids in the
resource file are ``b<bus index>`` in pandapower bus-index order, branch names
``L<line index>``; ``NetworkModel.buses`` maps each node to its bus index and name.
"""

from __future__ import annotations

import copy
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from orchestrator.cosim.files import TOMLDecodeError, read_toml
from orchestrator.microgrid import user_dg
from orchestrator.microgrid.network import (
    DG,
    Branch,
    LoadArea,
    NetworkModel,
    Node,
    PVSite,
    Switch,
    dg_loading,
    energized_nodes,
    island_labels,
    shared_power_flow,
)

__all__ = ["FeederError", "Microgrid", "load", "from_pandapower", "pandapower_net", "KINDS"]

_NAME_RE = re.compile(r"[A-Za-z0-9_.:+\-]{1,31}")
#: element tables the conversion reads (any other must be empty or left out at islanding)
_READ = {"bus", "line", "load", "sgen", "switch", "ext_grid", "measurement"}
#: element tables that must be empty beside pandapower's own list of elements
_ALSO_CHECKED = ("svc", "tcsc", "vsc", "b2b_vsc", "bus_dc", "line_dc", "load_dc")
#: the file's DG kinds -> the network model's
KINDS = {"SG": "synchronous", "IG": "inverter"}
_FMU_KIND = {"SG": "SynchronousGenerator", "IG": "InverterGenerator"}
#: parameters the builder sets from the feeder and the operating point, not the file
_BUILDER_SET = ("S_rated", "S_base", "P0", "Q0", "V0", "theta0", "f0", "V_base", "V_re", "V_im")
_TOP_KEYS = {"name", "description", "network", "dg", "switch", "fault", "area"}
_NETWORK_KEYS = {"file", "pandapower", "kwargs", "seed", "zip", "s_base_mva"}
_DG_KEYS = {"name", "bus", "kind", "s_rated_mva", "mode", "parameters"} | user_dg.FIELDS
_SWITCH_KEYS = {"name", "id", "element", "line", "from_bus", "to_bus", "length_km", "std_type"}
_SWITCH_KEYS |= {"like", "kind", "closed"}
_NEW_LINE_KEYS = ("from_bus", "to_bus", "length_km", "std_type", "like")


class FeederError(ValueError):
    """A microgrid file or pandapower network the FMUs cannot represent.

    The message is one line, ``FILE: ELEMENT: PROBLEM (WHAT TO DO)``.
    """


@dataclass
class Microgrid:
    """A feeder as the microgrid.

    Attributes
    ----------
    model : NetworkModel
        What the Network FMU reads (its resource file), with each DG's parameter overrides
        (``DG.parameters``), each PV site's injection (``PVSite.p_nom``), each node's bus
        (``buses``) and the notes.
    source : str
        Where the network came from (file or pandapower function), for reports.
    notes : list of str
        What the conversion changed: the upstream grid left out at islanding, the elements
        a DG replaces, the normally-open points made ties (also ``model.notes``).
    switch_ids : tuple of str
        The model's switch of each ``[[switch]]`` table, in file order: the name a
        scenario's operations give it (a pandapower name made valid: ``Switch 14`` is
        ``Switch_14``).
    """

    model: NetworkModel
    source: str = ""
    notes: list[str] = field(default_factory=list)
    switch_ids: tuple[str, ...] = ()


def _fail(element: str, problem: str, todo: str) -> FeederError:
    return FeederError(f"{element}: {problem} ({todo})")


def _ordinal(k: int) -> str:
    """1st, 2nd, 3rd, 4th, ..., 11th, 12th, 13th, 21st (k counted from 1)."""
    suffix = "th" if 10 <= k % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(k % 10, "th")
    return f"{k}{suffix}"


def _entry(table: str, k: int, name: str | None = None) -> str:
    """The file's ``k``-th (0-based position) table of ``table``: ``2nd [[dg]] (IG1)``."""
    return f"{_ordinal(k + 1)} [[{table}]]" + (f" ({name})" if name else "")


def _named(value) -> str | None:
    """A pandapower name, or None for a missing one."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return None
    text = str(value)
    return None if text in ("", "None", "nan") else text


def _elem(net, table: str, idx) -> str:
    """A pandapower element as messages name it: ``line 7 'Line 7-8'``."""
    df = net[table]
    name = _named(df.at[idx, "name"]) if "name" in df else None
    return f"{table} {idx}" + (f" {name!r}" if name else "")


def _bus(net, b) -> str:
    return _elem(net, "bus", b)


def _check_keys(d: dict, allowed: set[str], where: str) -> None:
    extra = sorted(set(d) - allowed)
    if extra:
        raise _fail(where, f"unknown field {extra[0]!r}", f"known: {', '.join(sorted(allowed))}")


def _table(doc: dict, key: str) -> list[dict]:
    val = doc.get(key, [])
    if not isinstance(val, list) or not all(isinstance(x, dict) for x in val):
        raise _fail(f"[[{key}]]", "must be a list of tables", f"write each entry as [[{key}]]")
    return val


def _number(value, where: str, what: str, positive: bool = True) -> float:
    ok = isinstance(value, int | float) and not isinstance(value, bool)
    if not ok or not math.isfinite(value) or (positive and not value > 0):
        raise _fail(where, f"{value!r} is not a {'positive ' if positive else ''}number", what)
    return float(value)


def pandapower_net(spec: dict, base_dir: Path, where: str = "[network]"):
    """The pandapower network a microgrid file's ``[network]`` table names.

    Parameters
    ----------
    spec : dict
        ``file`` (a ``pandapower.to_json`` file, relative to ``base_dir``) or ``pandapower``
        (a function of ``pandapower.networks``) with optional ``kwargs`` and ``seed`` (default
        0): the function runs with Python's ``random`` seeded so and restored after, because
        the Kerber networks draw each branch-out cable's type from it: a file gives the same
        network on every read.
    base_dir : Path
        Folder of the microgrid file.
    where : str
        The element of error messages.

    Raises
    ------
    FeederError
        If neither or both are given, the file is missing, the function unknown or the seed
        not an integer.
    """
    import random

    import pandapower as pp
    import pandapower.networks as pn

    if not isinstance(spec, dict):
        raise _fail(where, "must be a table", "write [network] with file = or pandapower =")
    if ("file" in spec) == ("pandapower" in spec):
        raise _fail(
            where,
            "give exactly one of file = ... or pandapower = ...",
            "a pandapower.to_json file beside this one, or a pandapower.networks function",
        )
    if "file" in spec:
        if "seed" in spec:
            raise _fail(
                f"{where} seed",
                "is for a pandapower.networks function, not a file",
                "leave seed out",
            )
        path = base_dir / str(spec["file"])
        if not path.is_file():
            raise _fail(f"{where} file", f"{path} does not exist", "give a path beside this file")
        try:
            return pp.from_json(str(path))
        except Exception as exc:  # pandapower raises many kinds on a broken file
            raise _fail(
                f"{where} file",
                f"{path} is not a pandapower JSON file ({type(exc).__name__}: {exc})",
                "write it with pandapower.to_json",
            ) from exc
    name = str(spec["pandapower"])
    fn = getattr(pn, name, None)
    if not callable(fn) or name.startswith("_"):
        raise _fail(
            f"{where} pandapower",
            f"{name!r} is not a function of pandapower.networks",
            "see dir(pandapower.networks)",
        )
    kwargs = spec.get("kwargs", {})
    if not isinstance(kwargs, dict):
        raise _fail(f"{where} kwargs", "must be a table", "kwargs = { name = value }")
    seed = spec.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**32:
        raise _fail(f"{where} seed", f"{seed!r} is not an integer from 0 to 2**32 - 1", "seed = 0")
    state = random.getstate()
    random.seed(seed)
    try:
        return fn(**kwargs)
    except (TypeError, ValueError, KeyError) as exc:
        raise _fail(
            f"{where} kwargs",
            f"pandapower.networks.{name}: {exc}",
            f"see help(pandapower.networks.{name})",
        ) from exc
    finally:
        random.setstate(state)


def _lookup(table) -> dict[Any, int]:
    """Reference (index, or a name that is unique in the table) -> index, of buses or lines."""
    out: dict[Any, int] = {int(i): int(i) for i in table.index}
    names = table["name"].map(_named)
    counts = names.value_counts()
    for i, nm in names.items():
        if nm is not None and counts[nm] == 1:
            out[nm] = int(i)
    return out


def _ref(lookup: dict, value, what: str, where: str, table) -> int:
    key = value if isinstance(value, int) and not isinstance(value, bool) else str(value)
    if key not in lookup:
        lo, hi = int(table.index.min()), int(table.index.max())
        raise _fail(
            where,
            f"{value!r} is not a {what} of the feeder",
            f"give a unique {what} name, or a pandapower {what} index from {lo} to {hi}",
        )
    return lookup[key]


def _sanitized(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.:+\-]", "_", text)[:31]


def _listed(items: list[str], limit: int = 8) -> str:
    if len(items) <= limit:
        return ", ".join(items)
    return ", ".join(items[:limit]) + f" and {len(items) - limit} more"


# ------------------------------------------------------------------ the island


def _buses_of(df, idx) -> list[int]:
    """The buses an element row connects (its ``bus`` and ``*_bus`` columns)."""
    out = []
    for col in df.columns:
        if col == "bus" or col.endswith("_bus"):
            v = df.at[idx, col]
            if v is not None and not (isinstance(v, float) and math.isnan(v)):
                out.append(int(v))
    return out


def _upstream(net, level: float, dg_buses: set[int]) -> set[int]:
    """The buses left out at islanding: every ext_grid bus without a DG, and every bus
    reached from them through in-service lines, transformers or closed bus-bus switches
    without reaching the DGs' voltage ``level``."""
    seeds = {int(b) for b in net.ext_grid.loc[net.ext_grid["in_service"], "bus"]} - dg_buses
    edges: dict[int, set[int]] = {}

    def link(a: int, b: int) -> None:
        edges.setdefault(a, set()).add(b)
        edges.setdefault(b, set()).add(a)

    for tab, cols in (
        ("line", ("from_bus", "to_bus")),
        ("trafo", ("hv_bus", "lv_bus")),
        ("trafo3w", ("hv_bus", "mv_bus", "lv_bus")),
        ("impedance", ("from_bus", "to_bus")),
    ):
        df = net.get(tab)
        if df is None or not len(df):
            continue
        for ends in df.loc[df["in_service"].astype(bool), list(cols)].to_numpy(dtype=int):
            for a in ends[1:]:
                link(int(ends[0]), int(a))
    bb = net.switch[(net.switch.et == "b") & net.switch.closed]
    for a, b in bb[["bus", "element"]].to_numpy(dtype=int):
        link(int(a), int(b))
    out = set(seeds)
    todo = list(seeds)
    while todo:
        b = todo.pop()
        for n in edges.get(b, ()):
            if n not in out and float(net.bus.at[n, "vn_kv"]) != level:
                out.add(n)
                todo.append(n)
    return out


def _islanding_notes(net, removed: set[int], keep: set[int]) -> list[str]:
    """What islanding leaves out, element by element (for the notes)."""
    if not removed:
        return []
    parts = []
    ext = [str(i) for i in net.ext_grid.index if int(net.ext_grid.at[i, "bus"]) in removed]
    if ext:
        parts.append("ext_grid " + ", ".join(ext))
    parts.append(
        "bus " + _listed([f"{b} ({net.bus.at[b, 'vn_kv']:g} kV)" for b in sorted(removed)])
    )
    for tab in ("line", "trafo", "trafo3w", "impedance"):
        df = net.get(tab)
        if df is None or not len(df):
            continue
        cols = [c for c in df.columns if c.endswith("_bus")]
        touches = df[cols].isin(removed).any(axis=1)
        if touches.any():
            joining = touches & df[cols].isin(keep).any(axis=1)
            text = f"{tab} " + _listed([str(i) for i in df.index[touches]])
            if joining.any():
                text += f" ({tab} {_listed([str(i) for i in df.index[joining]])} fed the island)"
            parts.append(text)
    sw = net.switch
    hit = sw.index[(sw.et != "l") & sw.bus.isin(removed)]  # (line switches go with lines)
    if len(hit):
        parts.append("switch " + _listed([str(i) for i in hit]))
    for tab in ("load", "sgen", "shunt", "gen", "ward", "xward", "storage"):
        df = net.get(tab)
        if df is None or not len(df):
            continue
        hit = df[df["bus"].isin(removed)]
        if len(hit):
            mw = float((hit["p_mw"] * hit.get("scaling", 1.0)).sum()) if "p_mw" in hit else 0.0
            parts.append(f"{tab} {_listed([str(i) for i in hit.index])} ({mw:g} MW)")
    return ["islanding left out the upstream grid: " + "; ".join(parts)]


def _switch_buses(net, s) -> set[int]:
    """The buses a switch touches (its bus and, for a bus-bus switch, its element)."""
    row = net.switch.loc[s]
    out = {int(row.bus)}
    table = {"b": "bus", "l": "line", "t": "trafo", "t3": "trafo3w"}.get(row.et)
    if table == "bus":
        out.add(int(row.element))
    elif table is not None and row.element in net[table].index:
        out |= set(_buses_of(net[table], row.element))
    return out


def _check_elements(net, keep: set[int], dg_of_bus: dict[int, str]) -> list[str]:
    """Every element table the model does not read must be empty, out of service or left
    out at islanding; a DG replaces the ``gen`` at its bus.  Returns the notes."""
    import pandapower as pp

    notes = []
    for tab in sorted((set(pp.toolbox.pp_elements()) - _READ) | set(_ALSO_CHECKED)):
        df = net.get(tab)
        if df is None or not hasattr(df, "index") or len(df) == 0:
            continue
        live = df[df["in_service"]] if "in_service" in df else df
        for idx in live.index:
            buses = _buses_of(live, idx)
            if tab.endswith("_dc") or tab == "bus_dc" or not buses:
                inside = True  # DC elements: none is represented
            else:
                inside = bool(set(buses) & keep)
            if not inside:
                continue  # left out with the upstream grid
            if tab == "gen" and buses[0] in dg_of_bus:
                notes.append(f"{dg_of_bus[buses[0]]} replaces {_elem(net, tab, idx)}")
                continue
            if tab == "trafo" and not set(buses) <= keep:
                continue  # the substation's transformer: left out at islanding
            what = {
                "trafo": "a transformer inside the island (one voltage level only)",
                "gen": "a voltage-controlled generator",
            }.get(tab, "unbalanced (three-phase) data" if tab.startswith("asymmetric") else tab)
            todo = {
                "gen": "declare a DG at its bus: the DG replaces it",
                "trafo": "choose DG buses on one side of it: the other side is then left out "
                "with the upstream grid only if it leads to an ext_grid",
            }.get(tab, "take it out of the network (in_service = False) or model it otherwise")
            raise _fail(
                _elem(net, tab, idx)
                + (f" at {_bus(net, buses[0])}" if tab not in ("trafo", "trafo3w") else ""),
                f"the Network FMU cannot represent {what}",
                todo,
            )
    ctrl = net.get("controller")
    if ctrl is not None and len(ctrl):
        raise _fail(
            f"controller {ctrl.index[0]}",
            "pandapower controllers are not represented",
            "delete net.controller: the DGs' own controls act in the co-simulation",
        )
    sw = net.switch
    for s in sw.index[(sw.et == "b")]:
        if _switch_buses(net, s) <= keep:  # (one joining the upstream grid is left out)
            raise _fail(
                _elem(net, "switch", s),
                f"a bus-bus switch at {_bus(net, int(sw.at[s, 'bus']))} is not represented",
                "merge its buses in the network, or use line switches",
            )
    return notes


# ------------------------------------------------------------------ the file's tables


@dataclass
class _DGSpec:
    name: str
    bus: int
    kind: str  # SG or IG
    s_rated: float
    parameters: dict[str, float]
    where: str
    fmu: user_dg.UserDG | None = None  # a user's DG FMU


def _dgs(doc: dict, net, buses: dict, base_dir: Path) -> list[_DGSpec]:
    from orchestrator.cosim import fmus

    out: list[_DGSpec] = []
    for k, d in enumerate(_table(doc, "dg")):
        name = str(d.get("name", f"DG{k + 1}"))
        w = _entry("dg", k, name)
        _check_keys(d, _DG_KEYS, w)
        for req in ("bus", "kind", "s_rated_mva"):
            if req not in d and not (req == "kind" and "fmu" in d):
                raise _fail(w, f"{req} is missing", "every DG needs bus, kind and s_rated_mva")
        if not _NAME_RE.fullmatch(name):
            raise _fail(
                f"{w} name", f"{name!r} is not a valid name", "1-31 of A-Z a-z 0-9 _ . : + -"
            )
        if any(o.name == name for o in out):
            raise _fail(f"{w} name", f"{name!r} is used twice", "give each DG its own name")
        bus = _ref(buses, d["bus"], "bus", f"{w} bus", net.bus)
        if not bool(net.bus.at[bus, "in_service"]):
            raise _fail(
                f"{w} bus", f"{_bus(net, bus)} is out of service", "choose a bus in service"
            )
        if "kind" in d and str(d["kind"]) not in KINDS:
            raise _fail(f"{w} kind", f"{d['kind']!r} is not a DG kind", "SG or IG")
        user = _user_dg(d, base_dir, w)
        kind = user.role if user else str(d["kind"])
        s = _number(d["s_rated_mva"], f"{w} s_rated_mva", "the rating in MVA, > 0")
        params = d.get("parameters", {})
        if not isinstance(params, dict):
            raise _fail(f"{w} parameters", "must be a table", "parameters = { name = number }")
        known = fmus.start_values(_FMU_KIND[kind], "parameter")
        if user is not None:
            known = dict.fromkeys(user.declared)
        clean: dict[str, float] = {}
        for p, v in params.items():
            if p in _BUILDER_SET or (user and p in map(user.name, user_dg.BUILDER_SET)):
                raise _fail(
                    f"{w} parameters.{p}",
                    "is set by the builder from the feeder and the operating point",
                    "give the rating as s_rated_mva; leave the others out",
                )
            if p not in known and user is not None:
                raise _fail(
                    f"{w} parameters.{p}",
                    f"is not a parameter of {d['fmu']}",
                    "see its modelDescription.xml",
                )
            if p not in known:
                raise _fail(
                    f"{w} parameters.{p}",
                    f"is not a parameter of the {_FMU_KIND[kind]} FMU",
                    f"see fmus/{_FMU_KIND[kind]}/model.toml",
                )
            clean[p] = _number(v, f"{w} parameters.{p}", "a number", positive=False)
        if user is not None and "mode" in d:
            raise _fail(
                f"{w} mode",
                "is a setting of the built-in SG and IG FMUs",
                "set the FMU's own parameters in parameters = { ... }",
            )
        mode = d.get("mode", "PV" if kind == "SG" else "PQ")
        if kind == "SG" and mode != "PV":
            raise _fail(
                f"{w} mode",
                f"{mode!r}: an SG's AVR always controls its terminal voltage",
                "leave mode out or write PV",
            )
        if kind == "IG":
            if mode not in ("PQ", "PV"):
                raise _fail(
                    f"{w} mode",
                    f"{mode!r} is not an IG mode",
                    "PQ: constant reactive power; PV: the PI voltage control holds |V|",
                )
            gains = {g: clean.get(g) for g in ("K_pV", "K_iV")}
            if mode == "PQ" and any(v not in (None, 0.0) for v in gains.values()):
                raise _fail(
                    f"{w} parameters",
                    "K_pV or K_iV is not 0 in mode PQ (constant reactive power)",
                    'write mode = "PV" for voltage control',
                )
            if mode == "PV":  # Table II's voltage-control gains unless the file gives them
                clean |= {g: clean.get(g, known[g]) for g in ("K_pV", "K_iV")}
                if clean["K_iV"] == 0.0:
                    raise _fail(
                        f"{w} parameters.K_iV",
                        "is 0: without the integral the PI does not hold |V| in mode PV",
                        "leave K_iV out (Table II's 10 /s) or give it > 0",
                    )
        out.append(_DGSpec(name, bus, kind, s, clean, w, user))
    if not out:
        raise _fail("[[dg]]", "no DG", "a microgrid needs at least one SG")
    if not any(d.kind == "SG" for d in out):
        raise _fail(
            "[[dg]]",
            "no SG: the IGs are grid-following (PLL and current control) and need an SG's "
            "voltage and frequency; the Supervisor's COI is that of the SGs",
            'declare at least one DG with kind = "SG"',
        )
    return out


def _user_dg(d: dict, base_dir: Path, where: str) -> user_dg.UserDG | None:
    """A ``[[dg]]``'s own FMU checked against the terminal contract, or None."""
    if "fmu" not in d:
        if any(key in d for key in user_dg.FIELDS):
            key = next(k for k in sorted(user_dg.FIELDS) if k in d)
            raise _fail(f"{where} {key}", "belongs to a DG with an fmu", 'give fmu = "path.fmu"')
        return None
    try:
        return user_dg.read(d, base_dir, where)
    except user_dg.UserDGError as exc:
        raise FeederError(str(exc)) from exc


def _new_tie_lines(doc: dict, net, buses: dict, lines: dict) -> dict[int, int]:
    """Create the file's own tie lines (``from_bus``, ``to_bus``) in ``net``, out of service;
    returns switch table position -> the new line's index."""
    import pandapower as pp

    out = {}
    for k, d in enumerate(_table(doc, "switch")):
        if not any(key in d for key in _NEW_LINE_KEYS):
            continue
        w = _entry("switch", k, d.get("id"))
        for req in ("from_bus", "to_bus", "length_km"):
            if req not in d:
                raise _fail(
                    w,
                    f"{req} is missing",
                    "a new tie line needs from_bus, to_bus, length_km and std_type or like",
                )
        if ("std_type" in d) == ("like" in d):
            raise _fail(
                w,
                "give exactly one of std_type and like",
                "std_type: a pandapower line type; like: a line whose cable it copies",
            )
        if any(key in d for key in ("name", "element", "line")):
            raise _fail(w, "a new tie line takes no name, element or line", "give id = ...")
        a = _ref(buses, d["from_bus"], "bus", f"{w} from_bus", net.bus)
        b = _ref(buses, d["to_bus"], "bus", f"{w} to_bus", net.bus)
        if a == b:
            raise _fail(f"{w} to_bus", "is from_bus", "a tie line joins two buses")
        length = _number(d["length_km"], f"{w} length_km", "the length in km, > 0")
        name = str(d.get("id", f"T{k + 1}"))
        if "std_type" in d:
            st = str(d["std_type"])
            if not pp.std_type_exists(net, st, element="line"):
                raise _fail(
                    f"{w} std_type",
                    f"{st!r} is not a pandapower line standard type",
                    "see pandapower.available_std_types(net, 'line')",
                )
            ln = pp.create_line(net, a, b, length, st, name=name, in_service=False)
        else:
            src = net.line.loc[_ref(lines, d["like"], "line", f"{w} like", net.line)]
            ln = pp.create_line_from_parameters(
                net,
                a,
                b,
                length,
                r_ohm_per_km=float(src.r_ohm_per_km),
                x_ohm_per_km=float(src.x_ohm_per_km),
                c_nf_per_km=float(src.c_nf_per_km),
                g_us_per_km=float(src.g_us_per_km),
                max_i_ka=float(src.max_i_ka),
                name=name,
                in_service=False,
            )
        out[k] = int(ln)
    return out


def _switch_id(net, s) -> str:
    """The default model name of pandapower switch ``s``: its name, else ``SW<index>``."""
    name = _named(net.switch.at[s, "name"])
    return _sanitized(name) if name else f"SW{s}"


def _line_switch_id(net, on) -> str:
    """The default model name of the switch of a line with pandapower switches ``on``
    (often one at each end, one of them named): the first named one, open ones first."""
    ordered = sorted(on, key=lambda s: (bool(net.switch.at[s, "closed"]), s))
    named = [s for s in ordered if _named(net.switch.at[s, "name"])]
    return _switch_id(net, (named or ordered)[0])


def _line_id(net, ln) -> str:
    """The default model name of a switch on line ``ln`` without a pandapower switch: the
    line's name, else ``L<index>``."""
    name = _named(net.line.at[ln, "name"])
    return _sanitized(name) if name else f"L{ln}"


def _declared_switches(doc: dict, net, lines: dict, new_lines: dict[int, int]):
    """The file's [[switch]] tables: line -> (id, kind, closed or None, where)."""
    sw = net.switch
    declared: dict[int, tuple[str, str, bool | None, str]] = {}
    for k, d in enumerate(_table(doc, "switch")):
        w = _entry("switch", k, d.get("id") or d.get("name"))
        _check_keys(d, _SWITCH_KEYS, w)
        kind = str(d.get("kind", "tie"))
        if kind not in ("tie", "sectionalizing"):
            raise _fail(f"{w} kind", f"{kind!r} is not a switch kind", "tie or sectionalizing")
        refs = [key for key in ("name", "element", "line") if key in d] + (
            ["from_bus"] if k in new_lines else []
        )
        if len(refs) != 1:
            raise _fail(
                w,
                "give exactly one of name, element, line and from_bus/to_bus"
                + (f" (it has {', '.join(refs)})" if refs else ""),
                "name: a pandapower switch; element/line: a line; from_bus: a new tie line",
            )
        if k in new_lines:
            line = new_lines[k]
            default = _line_id(net, line)
        elif "line" in d:
            line = _ref(lines, d["line"], "line", f"{w} line", net.line)
            on = sw.index[(sw.et == "l") & (sw.element == line)]
            default = _line_switch_id(net, on) if len(on) else _line_id(net, line)
        else:
            if "name" in d:
                hits = sw.index[sw["name"].map(_named) == str(d["name"])]
                if len(hits) != 1:
                    raise _fail(
                        f"{w} name",
                        f"{len(hits)} pandapower switches are named {d['name']!r}",
                        "name one switch, or give its line as element = <line index>",
                    )
            else:
                line = _ref(lines, d["element"], "line", f"{w} element", net.line)
                hits = sw.index[(sw.et == "l") & (sw.element == line)]
                if len(hits) == 0:
                    raise _fail(
                        f"{w} element",
                        f"{_elem(net, 'line', line)} has no switch",
                        "write line = ... to give it one",
                    )
            s = hits[0]
            if sw.at[s, "et"] != "l":
                raise _fail(
                    f"{w} name",
                    f"{_elem(net, 'switch', s)} is not a line switch (et = {sw.at[s, 'et']!r})",
                    "name a switch of a line: the Network FMU switches lines",
                )
            line = int(sw.at[s, "element"])
            default = _switch_id(net, s) if "name" in d else _line_switch_id(net, hits)
        name = str(d.get("id", default))
        if not _NAME_RE.fullmatch(name):
            raise _fail(f"{w} id", f"{name!r} is not a valid name", "1-31 of A-Z a-z 0-9 _ . : + -")
        if line in declared:
            raise _fail(
                w,
                f"{_elem(net, 'line', line)} already carries switch {declared[line][0]}",
                "one switch per line",
            )
        closed = d.get("closed")
        if closed is not None and not isinstance(closed, bool):
            raise _fail(f"{w} closed", f"{closed!r} is not true or false", "closed = true")
        declared[line] = (name, kind, closed, w)
    return declared


def _faults(doc: dict, net, lines: dict) -> set[int]:
    faulted: set[int] = set()
    for k, f in enumerate(_table(doc, "fault")):
        w = _entry("fault", k)
        _check_keys(f, {"line"}, w)
        if "line" not in f:
            raise _fail(w, "line is missing", "line = <line name or index>")
        faulted.add(_ref(lines, f["line"], "line", f"{w} line", net.line))
    return faulted


def _areas(doc: dict, net, buses: dict, keep: set[int]) -> list[LoadArea]:
    areas: list[LoadArea] = []
    owner: dict[int, str] = {}
    for k, a in enumerate(_table(doc, "area")):
        name = str(a.get("name", f"A{k + 1}"))
        w = _entry("area", k, name)
        _check_keys(a, {"name", "critical", "buses"}, w)
        if not _NAME_RE.fullmatch(name):
            raise _fail(
                f"{w} name", f"{name!r} is not a valid name", "1-31 of A-Z a-z 0-9 _ . : + -"
            )
        crit = a.get("critical", False)
        if not isinstance(crit, bool):
            raise _fail(f"{w} critical", f"{crit!r} is not true or false", "critical = true")
        members = []
        for b in a.get("buses", []):
            bus = _ref(buses, b, "bus", f"{w} buses", net.bus)
            if bus not in keep:
                raise _fail(
                    f"{w} buses",
                    f"{_bus(net, bus)} is left out at islanding",
                    "list buses of the island only",
                )
            if bus in owner:
                raise _fail(
                    f"{w} buses",
                    f"{_bus(net, bus)} is already in area {owner[bus]}",
                    "areas must not overlap",
                )
            owner[bus] = name
            members.append(f"b{bus}")
        if not members:
            raise _fail(f"{w} buses", "an area needs at least one bus", "buses = [...]")
        areas.append(LoadArea(name, crit, tuple(members)))
    return areas


# ------------------------------------------------------------------ the conversion


def from_pandapower(
    net, doc: dict, where: str = "microgrid", base_dir: str | Path = "."
) -> Microgrid:
    """Turn a pandapower network and a microgrid description into the microgrid.

    Parameters
    ----------
    net : pandapowerNet
        Not modified (a file's own tie lines go into a copy).
    doc : dict
        The parsed microgrid file (see the module docstring).
    where : str
        The file's name, the first part of every message.
    base_dir : path-like
        The file's folder: a DG's ``fmu`` path is relative to it.

    Returns
    -------
    Microgrid

    Raises
    ------
    FeederError
        For anything the FMUs cannot represent or the file gets wrong:
        ``WHERE: ELEMENT: PROBLEM (WHAT TO DO)``.
    """
    try:
        return _convert(net, doc, Path(base_dir))
    except FeederError as exc:
        raise FeederError(f"{where}: {exc}") from exc


def _convert(net, doc: dict, base_dir: Path) -> Microgrid:
    _check_keys(doc, _TOP_KEYS, "top level")
    name = doc.get("name", "feeder")
    if not isinstance(name, str) or not _NAME_RE.fullmatch(name):
        raise _fail(
            "top level name",
            f"{name!r} is not a valid name of the Network FMU's resource file",
            'write name = "..." with 1-31 of A-Z a-z 0-9 _ . : + -',
        )
    netspec = doc.get("network", {})
    _check_keys(netspec, _NETWORK_KEYS, "[network]")
    buses = _lookup(net.bus)
    lines = _lookup(net.line)
    if any(any(key in d for key in _NEW_LINE_KEYS) for d in _table(doc, "switch")):
        net = copy.deepcopy(net)
    new_lines = _new_tie_lines(doc, net, buses, lines)
    lines = _lookup(net.line)
    dg_specs = _dgs(doc, net, buses, base_dir)

    # the island: the DGs' voltage level without the upstream grid
    first = dg_specs[0]
    level = float(net.bus.at[first.bus, "vn_kv"])
    for d in dg_specs:
        if float(net.bus.at[d.bus, "vn_kv"]) != level:
            raise _fail(
                f"{d.where} bus",
                f"{_bus(net, d.bus)} is at {net.bus.at[d.bus, 'vn_kv']:g} kV, "
                f"{first.name} at {level:g} kV",
                "put every DG on one voltage level: the Network FMU has no transformers",
            )
    dg_of_bus: dict[int, str] = {}
    for d in dg_specs:
        dg_of_bus.setdefault(d.bus, d.name)
    removed = _upstream(net, level, set(dg_of_bus))
    removed |= {int(b) for b in net.bus.index[~net.bus["in_service"].astype(bool)]}
    for d in dg_specs:
        if d.bus in removed:
            raise _fail(
                f"{d.where} bus",
                f"{_bus(net, d.bus)} is in the upstream grid left out at islanding",
                "choose a bus of the feeder",
            )
    kept = [int(b) for b in net.bus.index if int(b) not in removed]
    keep = set(kept)
    notes = _islanding_notes(net, removed, keep)
    for b in kept:
        if float(net.bus.at[b, "vn_kv"]) != level:
            raise _fail(
                _bus(net, b),
                f"{net.bus.at[b, 'vn_kv']:g} kV beside the DGs' {level:g} kV; the Network "
                "FMU has one voltage level (no transformers)",
                "leave that part out of the network, or put the DGs at its level",
            )
    notes += _check_elements(net, keep, dg_of_bus)
    notes += [user_dg.note(d.name, d.fmu) for d in dg_specs if d.fmu is not None]
    for i in net.ext_grid.index[net.ext_grid["in_service"]]:
        b = int(net.ext_grid.at[i, "bus"])
        if b in dg_of_bus:
            notes.append(f"{dg_of_bus[b]} replaces {_elem(net, 'ext_grid', i)} at {_bus(net, b)}")

    dgs = [
        DG(
            d.name,
            f"b{d.bus}",
            KINDS[d.kind],
            d.s_rated,
            tuple(sorted(d.parameters.items())),
            fmu=d.fmu,
        )
        for d in dg_specs
    ]
    s_base = float(netspec.get("s_base_mva", sum(d.s_rated_mva for d in dgs)))
    s_base = _number(s_base, "[network] s_base_mva", "the system power base in MVA, > 0")
    z_base = level**2 / s_base
    f_hz = float(net.f_hz)

    faulted = _faults(doc, net, lines)
    declared = _declared_switches(doc, net, lines, new_lines)

    # lines and switches: the feeder's normally-open points (out of service, or an open
    # line switch) are ties unless faulted
    sw = net.switch
    on_line = sw[sw.et == "l"].groupby("element").groups
    all_closed = sw[sw.et == "l"].groupby("element")["closed"].all().to_dict()
    branches: list[Branch] = []
    switches: list[Switch] = []
    auto: list[str] = []
    for row in net.line.itertuples():
        ln = int(row.Index)
        ends = (int(row.from_bus), int(row.to_bus))
        if not set(ends) <= keep:
            if ln in declared or ln in faulted:
                w = declared[ln][3] if ln in declared else "[[fault]]"
                raise _fail(
                    w,
                    f"{_elem(net, 'line', ln)} is left out at islanding (it joins the upstream "
                    "grid)",
                    "choose a line of the feeder",
                )
            continue
        on = list(on_line.get(ln, ()))
        normally_open = not bool(row.in_service) or not bool(all_closed.get(ln, True))
        if ln in faulted:
            if ln in declared:
                raise _fail(
                    declared[ln][3],
                    f"{_elem(net, 'line', ln)} is faulted (a [[fault]])",
                    "a faulted line stays out of service: drop its switch or its fault",
                )
            branches.append(_branch(row, ln, z_base, f_hz, in_service=False))
            continue
        if float(row.g_us_per_km) != 0.0:
            raise _fail(
                _elem(net, "line", ln),
                "shunt conductance (g_us_per_km) is not represented",
                "set g_us_per_km = 0 or fault the line",
            )
        branches.append(_branch(row, ln, z_base, f_hz, in_service=True))
        if ln in declared:
            name, kind, closed, _w = declared[ln]
            state = not normally_open if closed is None else closed
            switches.append(Switch(name, f"L{ln}", kind, not normally_open, state))
        elif normally_open:
            name = _line_switch_id(net, on) if len(on) else _line_id(net, ln)
            switches.append(Switch(name, f"L{ln}", "tie", False, False))
            auto.append(f"{name} ({_elem(net, 'line', ln)})")
    if auto:
        notes.append("the feeder's normally-open points are tie switches: " + _listed(auto))
    seen: dict[str, str] = {}
    for s in switches:
        if s.name in seen:
            raise _fail(
                f"switch {s.name}",
                f"names the switches of both branch {seen[s.name]} and branch {s.branch}",
                "give one of them another id in a [[switch]] table",
            )
        seen[s.name] = s.branch

    # loads per bus (ZIP weighted by power), PV injections
    zip_all = netspec.get("zip")
    if zip_all is not None:
        ok = isinstance(zip_all, list) and len(zip_all) == 3
        ok = ok and all(isinstance(c, int | float) and not isinstance(c, bool) for c in zip_all)
        if not ok or abs(sum(zip_all) - 1) > 1e-9:
            raise _fail(
                "[network] zip", f"{zip_all!r} is not 3 numbers that sum to 1", "zip = [Z, I, P]"
            )
    nodes = _nodes(net, kept, s_base, zip_all)
    pv = []
    for sg, row in net.sgen[net.sgen["in_service"]].iterrows():
        bus = int(row.bus)
        if bus not in keep:
            continue
        if bus in dg_of_bus:
            notes.append(f"{dg_of_bus[bus]} replaces {_elem(net, 'sgen', sg)} ({row.p_mw:g} MW)")
            continue
        if float(row.q_mvar) != 0.0:
            raise _fail(
                f"{_elem(net, 'sgen', sg)} at {_bus(net, bus)}",
                f"reactive power {row.q_mvar:g} Mvar; PV sites run at unity power factor",
                "set its q_mvar to 0, or declare a DG at its bus: the DG replaces it",
            )
        pv.append(PVSite(f"PV{sg}", f"b{bus}", float(row.p_mw) * float(row.scaling) / s_base))

    model = NetworkModel(
        name=name,
        s_base_mva=s_base,
        v_base_kv=level,
        f_hz=f_hz,
        nodes=nodes,
        branches=branches,
        switches=switches,
        dgs=dgs,
        areas=_areas(doc, net, buses, keep),
        pv=pv,
        buses=tuple((str(b), _named(net.bus.at[b, "name"]) or "") for b in kept),
        notes=tuple(notes),
    )
    _check_reach(model, net, dg_specs)
    _check_start(model, net, dg_specs)
    # (one table per line, in file order: _declared_switches refuses a second one)
    ids = tuple(sid for sid, _kind, _closed, _w in declared.values())
    return Microgrid(model, notes=list(notes), switch_ids=ids)


def _branch(row, ln: int, z_base: float, f_hz: float, in_service: bool) -> Branch:
    par = float(row.parallel)
    length = float(row.length_km)
    r = float(row.r_ohm_per_km) * length / par / z_base
    x = float(row.x_ohm_per_km) * length / par / z_base
    b = 2 * math.pi * f_hz * float(row.c_nf_per_km) * 1e-9 * length * par * z_base
    return Branch(f"L{ln}", f"b{row.from_bus}", f"b{row.to_bus}", r, x, b, in_service)


def _nodes(net, kept: list[int], s_base: float, zip_all) -> list[Node]:
    """One node per kept bus with its loads summed (ZIP shares weighted by power)."""
    acc: dict[int, list[float]] = {}
    keep = set(kept)
    for row in net.load[net.load["in_service"]].itertuples():
        bus = int(row.bus)
        if bus not in keep:
            continue
        p = float(row.p_mw) * float(row.scaling) / s_base
        q = float(row.q_mvar) * float(row.scaling) / s_base
        a = acc.setdefault(bus, [0.0] * 6)
        zp, ip = float(row.const_z_p_percent) / 100, float(row.const_i_p_percent) / 100
        zq, iq = float(row.const_z_q_percent) / 100, float(row.const_i_q_percent) / 100
        a[0] += p
        a[1] += q
        a[2] += p * zp
        a[3] += p * ip
        a[4] += q * zq
        a[5] += q * iq
    nodes = []
    for bus in kept:
        p, q, pz, pi_, qz, qi = acc.get(bus, [0.0] * 6)
        if zip_all is not None:
            zp_ = tuple(float(c) for c in zip_all)
            zq_ = zp_
        else:
            zp_ = (pz / p, pi_ / p, 1 - (pz + pi_) / p) if p else (0.0, 0.0, 1.0)
            zq_ = (qz / q, qi / q, 1 - (qz + qi) / q) if q else (0.0, 0.0, 1.0)
        nodes.append(Node(f"b{bus}", p, q, zp_, zq_))
    return nodes


def _check_reach(model: NetworkModel, net, specs: list[_DGSpec]) -> None:
    """Every DG bus has a line; every bus can be reached from a DG with every switch closed."""
    ends = {b.from_node for b in model.branches if b.in_service}
    ends |= {b.to_node for b in model.branches if b.in_service}
    for d, spec in zip(model.dgs, specs, strict=True):
        if d.node not in ends:
            raise _fail(
                f"{spec.where} bus",
                f"{_bus(net, spec.bus)} is isolated (no line in service after the faults)",
                "move the DG, or give its bus a line",
            )
    reach = energized_nodes(model, [True] * len(model.switches))
    for k, ok in enumerate(reach):
        if not ok:
            bus = int(model.nodes[k].id[1:])
            raise _fail(
                _bus(net, bus),
                "has no path to a DG after the faults, even with every switch closed",
                "add a tie line to it ([[switch]] with from_bus, to_bus), or drop a fault",
            )


def _check_start(model: NetworkModel, net, specs: list[_DGSpec]) -> None:
    """At t = 0 every DG is in the first DG's island, and the shared power flow of that
    topology exists within the DG ratings."""
    closed = model.initial_switch_states()
    labels = island_labels(model, closed)
    idx = model.node_index()
    ref = labels[idx[model.dgs[0].node]]
    for d, spec in zip(model.dgs, specs, strict=True):
        if labels[idx[d.node]] != ref:
            raise _fail(
                f"{spec.where} bus",
                f"{_bus(net, spec.bus)} is not connected to {model.dgs[0].name}'s island after "
                "the faults with the initial switch states",
                f"close a switch that joins them with closed = true in its [[switch]], or "
                f"move {d.name}",
            )
    try:
        pf = shared_power_flow(model, closed)
    except RuntimeError as exc:
        raise _fail(
            "[[dg]]",
            f"no power flow of the island at t = 0 ({exc})",
            "raise the DG ratings or lower the load (the DGs share it by rating)",
        ) from exc
    loading = dg_loading(model, pf)
    k = int(loading.argmax())
    if loading[k] > 1:
        raise _fail(
            specs[k].where,
            f"its share of the island's load at t = 0 is {loading[k]:.3g} times its rating "
            f"(|S| = {loading[k] * model.dgs[k].s_rated_mva:.4g} MVA; the DGs share P and Q "
            "by rating)",
            "raise s_rated_mva of the DGs",
        )


def load(path: str | Path) -> Microgrid:
    """Read a microgrid file (TOML), check it and build its microgrid.

    Parameters
    ----------
    path : path-like

    Returns
    -------
    Microgrid

    Raises
    ------
    FeederError
        For a missing or malformed file, or anything :func:`from_pandapower` rejects; every
        message starts with the file's name.
    """
    path = Path(path)
    label = path.name
    try:
        doc = read_toml(path, FeederError, "microgrid file")
    except FeederError as exc:  # name the file as the other messages do
        cause = exc.__cause__
        if isinstance(cause, TOMLDecodeError | UnicodeDecodeError):
            raise _fail(label, f"not valid TOML: {cause}", "fix the syntax there") from exc
        raise
    if "name" not in doc and not _NAME_RE.fullmatch(path.stem):
        raise _fail(
            f"{label}: top level name",
            f"{path.stem!r} (the file's stem, the default name) is not a valid name",
            'write name = "..." with 1-31 of A-Z a-z 0-9 _ . : + -',
        )
    try:
        net = pandapower_net(doc.get("network", {}), path.parent)
    except FeederError as exc:
        raise FeederError(f"{label}: {exc}") from exc
    doc = {"name": path.stem, **doc}
    mg = from_pandapower(net, doc, label, path.parent)
    spec = doc["network"]
    mg.source = str(spec.get("file") or f"pandapower.networks.{spec['pandapower']}")
    return mg
