"""The test microgrid as data: network model, Network FMU resource file, pandapower twin.

This module builds the balanced positive-sequence model of a feeder from CSV tables (the
IEEE 37-node feeder in ``orchestrator/microgrid/data/ieee37/`` and the microgrid additions in
``orchestrator/microgrid/data/test_mg/``), writes the resource file that the Network FMU reads at
instantiation (``resources/network.txt``, format below), and builds the same network in
pandapower for the initialization power flow and as the independent reference of the tests.

Units: everything in the model is in system per unit on ``s_base_mva`` (2.92 MVA for the
test microgrid, the sum of the DG ratings) and ``v_base_kv`` (4.8 kV line to line); the
impedance base is ``v_base_kv**2 / s_base_mva`` ohm.

The model
---------
* Nodes: the feeder's nodes minus the excluded ones (for the test microgrid the substation
  node 799, with the regulator and the 799-701 segment, and node 775 behind transformer
  XFM-1, which carries no load and is left out).  Each node holds one balanced load: the sum
  of its three delta branches, all loads scaled together so that the nominal total is the
  target (2.5 + j0.8 MVA), ZIP with the same coefficients for every node (Z = 1.4, I = -2.0,
  P = 1.6 for P and Q): ``P(V) = p0 (zp |V|^2 + ip |V| + pp)``.
* Branches: pi-model cable segments with the positive-sequence series impedance
  ``r1 + j x1`` and total shunt susceptance ``b1`` of their configuration times the length.
  Tie switches bring new segments (config and length in ``switches.csv``).  Faulted
  segments (``faults.csv``) are out of service.
* Switches: each sits on one branch; a branch conducts when it is in service and its switch
  (if any) is closed.
* DGs, load areas and PV sites by node.

Resource file format (version 1)
--------------------------------
A line-oriented ASCII text file.  ``#`` starts a comment that runs to the end of the line;
blank lines are ignored; fields are separated by spaces or tabs; CRLF line ends are
accepted.  Names (node ids, branch, switch, DG, area and PV names) are 1-31 characters from
``A-Z a-z 0-9 _ . : + -``.  Numbers are decimal, ``[+-]?(d+(.d*)?|.d+)([eE][+-]?d+)?``
(no ``nan``/``inf``), integers ``d+``.  The records come in this order::

    mgcosim-network 1                       format name and version
    name <name>                             feeder name
    base <s_base_mva> <v_base_kv> <f_hz>    the per-unit base (all > 0)
    counts <nodes> <branches> <switches> <dgs> <areas> <pv>
    node <id> <p0> <q0> <zp> <ip> <pp> <zq> <iq> <pq>      x nodes
    branch <name> <from> <to> <r> <x> <b> <in_service>     x branches
    switch <name> <branch> <kind> <normal> <initial>        x switches
    dg <name> <node> <kind> <s_rated_mva>                   x dgs
    area <name> <critical> <n> <node_1> ... <node_n>        x areas
    pv <name> <node>                                        x pv
    end

``p0``, ``q0``: nominal load at |V| = 1 pu (system pu); ``zp + ip + pp = 1`` and
``zq + iq + pq = 1`` (within 1e-9).  ``r``, ``x``: series impedance (pu, finite, >= 0, not
both 0); ``b``: total shunt susceptance of the pi model (pu, >= 0, half at each end);
``in_service``: 1, or 0 for a faulted segment.  ``kind`` of a switch: ``sectionalizing`` or
``tie``; ``normal``/``initial``: ``open`` or ``closed`` (the normal state and the state at the
start of the scenario; the FMU takes the actual states as inputs).  ``kind`` of a DG:
``synchronous`` or ``inverter``, ``s_rated_mva`` > 0.  ``critical``: ``yes`` or ``no``.
Every reference must name a defined node or branch; names are unique per record type; a
branch carries at most one switch.  The FMU checks the counts against its structural sizes
(N_NODE, N_SW, N_DG, N_AREA, N_PV) and rejects any violation with a message that names the
file, line and field.  The order of the records defines the FMU's array indices:
``Vmag[n]`` is node n, ``sw[s]`` switch s, ``I_re[k]`` DG k, ``energized[a]`` area a and
``P_pv[k]`` PV site k (1-based in FMI names).

Examples
--------
>>> from orchestrator.microgrid import network
>>> mg = network.build_test_microgrid()
>>> len(mg.nodes), len(mg.branches), len(mg.switches), len(mg.dgs)
(35, 38, 11, 8)
>>> round(sum(n.p0 for n in mg.nodes) * mg.s_base_mva, 9)
2.5
"""

from __future__ import annotations

import csv
import math
import re
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = [
    "admittance_matrix",
    "load_current",
    "DATA_DIR",
    "S_BASE_MVA",
    "V_BASE_KV",
    "F0_HZ",
    "ZIP_TEST_MG",
    "PV_NODES_TEST_MG",
    "RESOURCE_FORMAT",
    "RESOURCE_VERSION",
    "DataError",
    "ResourceError",
    "Node",
    "Branch",
    "Switch",
    "DG",
    "LoadArea",
    "PVSite",
    "NetworkModel",
    "Topology",
    "PowerFlowResult",
    "build_feeder",
    "build_test_microgrid",
    "format_resource",
    "write_resource",
    "parse_resource",
    "read_resource",
    "default_norton_admittances",
    "topologies",
    "energized_nodes",
    "to_pandapower",
    "run_power_flow",
    "norton_currents",
    "shared_power_flow",
]

#: Folder with the project's copy of the feeder data.
DATA_DIR = Path(__file__).parent / "data"
#: System power base (MVA): the sum of the DG ratings of the test microgrid.
S_BASE_MVA = 2.92
#: System voltage base (kV, line to line).
V_BASE_KV = 4.8
#: Nominal frequency (Hz).
F0_HZ = 60.0
#: ZIP coefficients (Z, I, P) of every load of the test microgrid, for P and for Q (paper).
ZIP_TEST_MG = (1.4, -2.0, 1.6)
#: PV sites of the test microgrid: load nodes in the part of the network that stays energized
#: through the whole restoration scenario, one in each main branch of the feeder.
PV_NODES_TEST_MG = ("712", "730", "735", "714")
#: Name and version written in the first line of the resource file.
RESOURCE_FORMAT = "mgcosim-network"
RESOURCE_VERSION = 1
#: Largest count (of any record kind, and of the nodes of one area) in a resource file.
MAX_COUNT = 10000

# SG parameters of paper Table II used for the default Norton admittances
_SG_RS = 0.04
_SG_XPPD = 0.12

_NAME_RE = re.compile(r"[A-Za-z0-9_.:+\-]{1,31}")
_NUM_RE = re.compile(r"[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?")
_INT_RE = re.compile(r"\d{1,9}")


class DataError(ValueError):
    """Bad CSV input data; the message names the file, row and column.

    Rows are counted as lines of the file: the header is row 1.
    """

    def __init__(self, file: str, row: int, column: str, message: str):
        self.file, self.row, self.column = file, row, column
        super().__init__(f"{file}, row {row}, column {column!r}: {message}")


class ResourceError(ValueError):
    """A resource file that breaks the format; the message names the line and field."""

    def __init__(self, line: int, field_name: str, message: str):
        self.line, self.field = line, field_name
        super().__init__(f"line {line}, field {field_name}: {message}")


@dataclass(frozen=True)
class Node:
    """A node with its balanced ZIP load (system pu at |V| = 1 pu)."""

    id: str
    p0: float = 0.0
    q0: float = 0.0
    zip_p: tuple[float, float, float] = (0.0, 0.0, 1.0)
    zip_q: tuple[float, float, float] = (0.0, 0.0, 1.0)


@dataclass(frozen=True)
class Branch:
    """A pi-model segment: series r + jx, total shunt susceptance b (system pu)."""

    name: str
    from_node: str
    to_node: str
    r: float
    x: float
    b: float
    in_service: bool = True


@dataclass(frozen=True)
class Switch:
    """A switch on a branch (``closed`` states: normal and at the start of the scenario)."""

    name: str
    branch: str
    kind: str
    normal_closed: bool
    initial_closed: bool


@dataclass(frozen=True)
class DG:
    """A distributed generator: ``kind`` is ``synchronous`` or ``inverter``."""

    name: str
    node: str
    kind: str
    s_rated_mva: float
    #: FMU parameter overrides (name, value) of this unit, e.g. from a microgrid file; not
    #: network data, so the resource file does not carry them
    parameters: tuple[tuple[str, float], ...] = ()


@dataclass(frozen=True)
class LoadArea:
    """A load area (the nodes whose loads are restored or shed together)."""

    name: str
    critical: bool
    nodes: tuple[str, ...]


@dataclass(frozen=True)
class PVSite:
    """A PV injection point (unity power factor).

    ``p_nom``: its steady injection (system pu), the start of the Network's ``P_pv`` input
    and part of the operating point (0 for the test microgrid, whose PV runs only as a
    disturbance profile); not in the resource file (the FMU takes P_pv as an input).
    """

    name: str
    node: str
    p_nom: float = 0.0


@dataclass
class NetworkModel:
    """A balanced network in system per unit, as the Network FMU sees it."""

    name: str
    s_base_mva: float
    v_base_kv: float
    f_hz: float
    nodes: list[Node]
    branches: list[Branch]
    switches: list[Switch]
    dgs: list[DG]
    areas: list[LoadArea]
    pv: list[PVSite] = field(default_factory=list)

    @property
    def z_base(self) -> float:
        """Impedance base in ohm."""
        return self.v_base_kv**2 / self.s_base_mva

    def node_index(self) -> dict[str, int]:
        """Map node id -> position (the FMU's ``Vmag`` index minus 1)."""
        return {n.id: i for i, n in enumerate(self.nodes)}

    def branch_index(self) -> dict[str, int]:
        """Map branch name -> position."""
        return {b.name: i for i, b in enumerate(self.branches)}

    def initial_switch_states(self) -> tuple[bool, ...]:
        """Switch states at the start of the scenario (True = closed)."""
        return tuple(s.initial_closed for s in self.switches)

    def normal_switch_states(self) -> tuple[bool, ...]:
        """Normal switch states (True = closed)."""
        return tuple(s.normal_closed for s in self.switches)


# ---------------------------------------------------------------- CSV reading


class _Table:
    """A CSV file read as rows of strings with file/row/column error reporting."""

    def __init__(self, path: Path, required: Sequence[str]):
        self.path = Path(path)
        self.file = self.path.name
        if not self.path.is_file():
            raise DataError(self.file, 0, "", f"file {self.path} does not exist")
        with self.path.open(newline="", encoding="utf-8") as fh:
            try:
                reader = csv.reader(fh)
                # (line number where the row starts, fields): rows are counted as file lines
                rows, start = [], 1
                for fields in reader:
                    rows.append((start, fields))
                    start = reader.line_num + 1
            except (csv.Error, UnicodeDecodeError) as exc:
                raise DataError(self.file, 0, "", f"not a readable CSV file: {exc}") from exc
        if not rows:
            raise DataError(self.file, 1, "", "the file is empty (no header)")
        self.header = [h.strip() for h in rows[0][1]]
        for col in required:
            if col not in self.header:
                raise DataError(self.file, 1, col, "required column is missing from the header")
        self.rows: list[tuple[int, dict[str, str]]] = []
        for lineno, row in rows[1:]:
            if not row or all(not c.strip() for c in row):
                continue
            if len(row) != len(self.header):
                raise DataError(
                    self.file,
                    lineno,
                    self.header[min(len(row), len(self.header)) - 1],
                    f"{len(row)} fields, the header has {len(self.header)}",
                )
            self.rows.append(
                (lineno, {h: c.strip() for h, c in zip(self.header, row, strict=False)})
            )

    def err(self, row: int, col: str, msg: str) -> DataError:
        return DataError(self.file, row, col, msg)

    def text(self, row: int, rec: dict[str, str], col: str, allow_empty: bool = False) -> str:
        v = rec[col]
        if not v and not allow_empty:
            raise self.err(row, col, "empty value")
        return v

    def name(self, row: int, rec: dict[str, str], col: str) -> str:
        v = self.text(row, rec, col)
        if not _NAME_RE.fullmatch(v):
            raise self.err(row, col, f"{v!r} is not a valid name (1-31 of A-Z a-z 0-9 _ . : + -)")
        return v

    def number(
        self,
        row: int,
        rec: dict[str, str],
        col: str,
        minimum: float | None = None,
        positive: bool = False,
    ) -> float:
        v = self.text(row, rec, col)
        try:
            x = float(v)
        except ValueError:
            raise self.err(row, col, f"{v!r} is not a number") from None
        if not math.isfinite(x):
            raise self.err(row, col, f"{v!r} is not a finite number")
        if positive and not x > 0:
            raise self.err(row, col, f"{v} must be > 0")
        if minimum is not None and x < minimum:
            raise self.err(row, col, f"{v} must be >= {minimum}")
        return x

    def choice(self, row: int, rec: dict[str, str], col: str, options: Sequence[str]) -> str:
        v = self.text(row, rec, col)
        if v not in options:
            raise self.err(row, col, f"{v!r} is not one of {', '.join(options)}")
        return v


def _segment_key(a: str, b: str) -> frozenset[str]:
    return frozenset((a, b))


def build_feeder(
    feeder_dir: str | Path,
    mg_dir: str | Path,
    *,
    name: str = "feeder",
    exclude_nodes: Sequence[str] = (),
    s_base_mva: float = S_BASE_MVA,
    v_base_kv: float = V_BASE_KV,
    f_hz: float = F0_HZ,
    load_total_mva: tuple[float, float] | None = None,
    zip_coefficients: tuple[float, float, float] = ZIP_TEST_MG,
    pv_nodes: Sequence[str] = (),
) -> NetworkModel:
    """Build a balanced network model from the CSV tables of a feeder and its microgrid.

    Parameters
    ----------
    feeder_dir : path
        Folder with ``nodes.csv`` (``node, kv_ll_base``), ``lines.csv`` (``from_node,
        to_node, length_ft, config``), ``line_configs.csv`` (``config, r1, x1, b1`` in
        ohm/mile and uS/mile) and ``loads.csv`` (``node, P_a, Q_a, P_b, Q_b, P_c, Q_c`` in kW
        and kVAr), as in ``orchestrator/microgrid/data/ieee37/``.
    mg_dir : path
        Folder with ``switches.csv``, ``faults.csv``, ``dgs.csv`` and ``load_areas.csv`` as in
        ``orchestrator/microgrid/data/test_mg/``.
    name : str
        Feeder name written into the resource file.
    exclude_nodes : sequence of str
        Nodes that are not part of the network (with every segment that touches them).
    s_base_mva, v_base_kv, f_hz : float
        Per-unit base and nominal frequency.
    load_total_mva : (float, float), optional
        Scale all loads (P and Q separately) so the nominal total is this P (MW), Q (MVAr).
    zip_coefficients : (float, float, float)
        Z, I, P shares of every load, the same for P and for Q; they must sum to 1.
    pv_nodes : sequence of str
        PV sites (nodes), named ``PV1``, ``PV2``, ... in this order.

    Returns
    -------
    NetworkModel

    Raises
    ------
    DataError
        For bad data, naming the file, the row (the header is row 1) and the column.
    """
    feeder_dir, mg_dir = Path(feeder_dir), Path(mg_dir)
    for what, val in (("s_base_mva", s_base_mva), ("v_base_kv", v_base_kv), ("f_hz", f_hz)):
        if not (math.isfinite(val) and val > 0):
            raise ValueError(f"{what} = {val} must be finite and > 0")
    zp, ip, pp = (float(c) for c in zip_coefficients)
    if not all(math.isfinite(c) for c in (zp, ip, pp)) or abs(zp + ip + pp - 1.0) > 1e-9:
        raise ValueError(f"ZIP coefficients {zip_coefficients} must be finite and sum to 1")
    excluded = set(exclude_nodes)
    z_base = v_base_kv**2 / s_base_mva

    # nodes
    t = _Table(feeder_dir / "nodes.csv", ["node", "kv_ll_base"])
    node_ids: list[str] = []
    seen: set[str] = set()
    for row, rec in t.rows:
        nid = t.name(row, rec, "node")
        if nid in seen:
            raise t.err(row, "node", f"node {nid} is listed twice")
        seen.add(nid)
        kv = t.number(row, rec, "kv_ll_base", positive=True)
        if nid in excluded:
            continue
        if abs(kv - v_base_kv) > 1e-9 * v_base_kv:
            raise t.err(
                row,
                "kv_ll_base",
                f"node {nid} is at {kv} kV but the network has one voltage level "
                f"({v_base_kv} kV) and no transformers; exclude the node",
            )
        node_ids.append(nid)
    if not node_ids:
        raise t.err(1, "node", "no nodes")
    known = set(node_ids)
    all_nodes = known | excluded

    # line configurations
    t = _Table(feeder_dir / "line_configs.csv", ["config", "r1", "x1", "b1"])
    configs: dict[str, tuple[float, float, float]] = {}
    for row, rec in t.rows:
        cfg = t.name(row, rec, "config")
        if cfg in configs:
            raise t.err(row, "config", f"config {cfg} is listed twice")
        r1 = t.number(row, rec, "r1", minimum=0.0)
        x1 = t.number(row, rec, "x1", minimum=0.0)
        if r1 == 0.0 and x1 == 0.0:
            raise t.err(row, "x1", "r1 and x1 are both zero (a zero-impedance segment)")
        configs[cfg] = (r1, x1, t.number(row, rec, "b1", minimum=0.0))

    def segment(tab: _Table, row: int, rec: dict[str, str], a: str, b: str) -> Branch:
        length = tab.number(row, rec, "length_ft", positive=True)
        cfg = tab.text(row, rec, "config")
        if cfg not in configs:
            raise tab.err(row, "config", f"unknown line configuration {cfg!r}")
        r1, x1, b1 = configs[cfg]
        miles = length / 5280.0
        return Branch(
            name=f"L{a}-{b}",
            from_node=a,
            to_node=b,
            r=r1 * miles / z_base,
            x=x1 * miles / z_base,
            b=b1 * 1e-6 * miles * z_base,
        )

    # lines
    t = _Table(feeder_dir / "lines.csv", ["from_node", "to_node", "length_ft", "config"])
    branches: list[Branch] = []
    seg_of: dict[frozenset[str], int] = {}
    for row, rec in t.rows:
        a = t.name(row, rec, "from_node")
        b = t.name(row, rec, "to_node")
        for col, nid in (("from_node", a), ("to_node", b)):
            if nid not in all_nodes:
                raise t.err(row, col, f"unknown node {nid} (not in nodes.csv)")
        if a == b:
            raise t.err(row, "to_node", f"segment {a}-{b} connects a node to itself")
        if a in excluded or b in excluded:
            continue
        key = _segment_key(a, b)
        if key in seg_of:
            raise t.err(row, "to_node", f"segment {a}-{b} is listed twice")
        seg_of[key] = len(branches)
        branches.append(segment(t, row, rec, a, b))

    # loads: the three delta branches summed into one balanced load
    t = _Table(feeder_dir / "loads.csv", ["node", "P_a", "Q_a", "P_b", "Q_b", "P_c", "Q_c"])
    loads: dict[str, list[float]] = {}
    for row, rec in t.rows:
        nid = t.name(row, rec, "node")
        if nid not in known:
            why = "excluded from the network" if nid in excluded else "not in nodes.csv"
            raise t.err(row, "node", f"load at node {nid}, which is {why}")
        if nid in loads:
            raise t.err(row, "node", f"node {nid} has a second load row")
        p = sum(t.number(row, rec, c) for c in ("P_a", "P_b", "P_c"))
        q = sum(t.number(row, rec, c) for c in ("Q_a", "Q_b", "Q_c"))
        loads[nid] = [p, q]
    p_tot = sum(v[0] for v in loads.values())
    q_tot = sum(v[1] for v in loads.values())
    fp = fq = 1.0
    if load_total_mva is not None:
        if p_tot == 0 or q_tot == 0:
            raise t.err(1, "P_a", "cannot scale loads that sum to zero")
        fp = load_total_mva[0] * 1000.0 / p_tot
        fq = load_total_mva[1] * 1000.0 / q_tot
    nodes = [
        Node(
            id=nid,
            p0=loads.get(nid, [0.0, 0.0])[0] * fp / 1000.0 / s_base_mva,
            q0=loads.get(nid, [0.0, 0.0])[1] * fq / 1000.0 / s_base_mva,
            zip_p=(zp, ip, pp),
            zip_q=(zp, ip, pp),
        )
        for nid in node_ids
    ]

    # switches
    t = _Table(
        mg_dir / "switches.csv",
        [
            "switch",
            "kind",
            "from_node",
            "to_node",
            "length_ft",
            "config",
            "normal_state",
            "state_after_faults",
        ],
    )
    switches: list[Switch] = []
    switched: set[int] = set()
    for row, rec in t.rows:
        sname = t.name(row, rec, "switch")
        if any(s.name == sname for s in switches):
            raise t.err(row, "switch", f"switch {sname} is listed twice")
        kind = t.choice(row, rec, "kind", ("sectionalizing", "tie"))
        a = t.name(row, rec, "from_node")
        b = t.name(row, rec, "to_node")
        for col, nid in (("from_node", a), ("to_node", b)):
            if nid not in known:
                raise t.err(row, col, f"unknown node {nid} (not a node of the network)")
        if a == b:
            raise t.err(row, "to_node", "a switch must join two different nodes")
        key = _segment_key(a, b)
        if kind == "tie":
            if key in seg_of:
                raise t.err(row, "to_node", f"tie switch on the existing segment {a}-{b}")
            seg_of[key] = len(branches)
            branches.append(segment(t, row, rec, a, b))
        else:
            for col in ("length_ft", "config"):
                if rec[col]:
                    raise t.err(row, col, "a sectionalizing switch sits on an existing segment")
            if key not in seg_of:
                raise t.err(row, "to_node", f"no segment {a}-{b} in lines.csv")
        bi = seg_of[key]
        if bi in switched:
            raise t.err(row, "to_node", f"segment {a}-{b} already carries a switch")
        switched.add(bi)
        normal = t.choice(row, rec, "normal_state", ("open", "closed")) == "closed"
        after = t.choice(row, rec, "state_after_faults", ("open", "closed")) == "closed"
        switches.append(Switch(sname, branches[bi].name, kind, normal, after))

    # faulted segments: out of service
    t = _Table(mg_dir / "faults.csv", ["from_node", "to_node"])
    for row, rec in t.rows:
        a = t.name(row, rec, "from_node")
        b = t.name(row, rec, "to_node")
        key = _segment_key(a, b)
        if key not in seg_of:
            raise t.err(row, "to_node", f"no segment {a}-{b} in the network")
        bi = seg_of[key]
        br = branches[bi]
        branches[bi] = Branch(br.name, br.from_node, br.to_node, br.r, br.x, br.b, False)

    # DGs
    t = _Table(mg_dir / "dgs.csv", ["unit", "type", "node", "s_rated_mva"])
    dgs: list[DG] = []
    for row, rec in t.rows:
        uname = t.name(row, rec, "unit")
        if any(d.name == uname for d in dgs):
            raise t.err(row, "unit", f"unit {uname} is listed twice")
        kind = t.choice(row, rec, "type", ("synchronous", "inverter"))
        nid = t.name(row, rec, "node")
        if nid not in known:
            raise t.err(row, "node", f"unknown node {nid} (not a node of the network)")
        dgs.append(DG(uname, nid, kind, t.number(row, rec, "s_rated_mva", positive=True)))

    # load areas
    t = _Table(mg_dir / "load_areas.csv", ["area", "critical", "nodes"])
    areas: list[LoadArea] = []
    for row, rec in t.rows:
        aname = t.name(row, rec, "area")
        if any(a.name == aname for a in areas):
            raise t.err(row, "area", f"area {aname} is listed twice")
        critical = t.choice(row, rec, "critical", ("yes", "no")) == "yes"
        members = tuple(t.text(row, rec, "nodes").split())
        for nid in members:
            if nid not in known:
                raise t.err(row, "nodes", f"unknown node {nid} (not a node of the network)")
        if len(set(members)) != len(members):
            raise t.err(row, "nodes", "a node is listed twice")
        areas.append(LoadArea(aname, critical, members))

    pv = []
    for k, nid in enumerate(pv_nodes, start=1):
        if nid not in known:
            raise ValueError(f"PV site {k}: unknown node {nid}")
        pv.append(PVSite(f"PV{k}", nid))

    model = NetworkModel(
        name, s_base_mva, v_base_kv, f_hz, nodes, branches, switches, dgs, areas, pv
    )
    # the resource checks (and the FMU's) must accept what the builder makes
    parse_resource(format_resource(model))
    return model


def build_test_microgrid(data_dir: str | Path | None = None) -> NetworkModel:
    """Build the islanded IEEE 37-node test microgrid of ``data/test_mg/README.md``.

    Nodes 799 (the substation, with the regulator and the 799-701 segment) and 775 (behind
    XFM-1, no load) are left out: 35 nodes, 34 feeder segments plus 4 tie segments, 11
    switches, the 2 faulted segments out of service, 8 DGs, 3 load areas and the PV sites of
    :data:`PV_NODES_TEST_MG`.  Loads scaled to 2.5 + j0.8 MVA, ZIP 1.4 / -2.0 / 1.6.

    Parameters
    ----------
    data_dir : path, optional
        Folder holding ``ieee37/`` and ``test_mg/`` (default: the package's own copy).
    """
    root = Path(data_dir) if data_dir is not None else DATA_DIR
    return build_feeder(
        root / "ieee37",
        root / "test_mg",
        name="ieee37-test-microgrid",
        exclude_nodes=("799", "775"),
        load_total_mva=(2.5, 0.8),
        zip_coefficients=ZIP_TEST_MG,
        pv_nodes=PV_NODES_TEST_MG,
    )


# ------------------------------------------------------------ resource file


def _num(x: float) -> str:
    return repr(float(x))


def format_resource(model: NetworkModel) -> str:
    """Render the resource file (format version 1, see the module docstring)."""
    out = [
        f"{RESOURCE_FORMAT} {RESOURCE_VERSION}",
        "# Network FMU resource file, written by orchestrator/microgrid/network.py (do not edit).",
        "# Format: see the docstring of orchestrator/microgrid/network.py and "
        "fmus/Network/README.md.",
        "# All values in system per unit on the base below.",
        f"name {model.name}",
        f"base {_num(model.s_base_mva)} {_num(model.v_base_kv)} {_num(model.f_hz)}",
        f"counts {len(model.nodes)} {len(model.branches)} {len(model.switches)} "
        f"{len(model.dgs)} {len(model.areas)} {len(model.pv)}",
        "# node id p0 q0 zp ip pp zq iq pq",
    ]
    for n in model.nodes:
        out.append(
            f"node {n.id} {_num(n.p0)} {_num(n.q0)} "
            + " ".join(_num(c) for c in (*n.zip_p, *n.zip_q))
        )
    out.append("# branch name from to r x b in_service")
    for b in model.branches:
        out.append(
            f"branch {b.name} {b.from_node} {b.to_node} {_num(b.r)} {_num(b.x)} {_num(b.b)} "
            f"{1 if b.in_service else 0}"
        )
    out.append("# switch name branch kind normal initial")
    for s in model.switches:
        out.append(
            f"switch {s.name} {s.branch} {s.kind} {'closed' if s.normal_closed else 'open'} "
            f"{'closed' if s.initial_closed else 'open'}"
        )
    out.append("# dg name node kind s_rated_mva")
    for d in model.dgs:
        out.append(f"dg {d.name} {d.node} {d.kind} {_num(d.s_rated_mva)}")
    out.append("# area name critical n nodes...")
    for a in model.areas:
        out.append(
            f"area {a.name} {'yes' if a.critical else 'no'} {len(a.nodes)} {' '.join(a.nodes)}"
        )
    out.append("# pv name node")
    for p in model.pv:
        out.append(f"pv {p.name} {p.node}")
    out.append("end")
    return "\n".join(out) + "\n"


def write_resource(model: NetworkModel, path: str | Path) -> Path:
    """Write the Network FMU resource file of ``model`` to ``path`` (folders are created)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(format_resource(model), encoding="ascii", newline="\n")
    return path


_RECORD_FIELDS = {
    "name": ("name",),
    "base": ("s_base_mva", "v_base_kv", "f_hz"),
    "counts": ("nodes", "branches", "switches", "dgs", "areas", "pv"),
    "node": ("id", "p0", "q0", "zp", "ip", "pp", "zq", "iq", "pq"),
    "branch": ("name", "from", "to", "r", "x", "b", "in_service"),
    "switch": ("name", "branch", "kind", "normal", "initial"),
    "dg": ("name", "node", "kind", "s_rated_mva"),
    "pv": ("name", "node"),
    "end": (),
}


def parse_resource(
    text: str | bytes, expect_counts: Mapping[str, int] | None = None
) -> NetworkModel:
    """Parse and validate a resource file (the same rules as the Network FMU's reader).

    Parameters
    ----------
    text : str or bytes
        The file content.
    expect_counts : mapping, optional
        Required values of the ``counts`` record's fields (``nodes``, ``switches``, ``dgs``,
        ``areas``, ``pv``), as the FMU requires its structural sizes.

    Raises
    ------
    ResourceError
        Naming the line (1-based) and the field (``<record>.<name>``) that break the format.
    """
    if isinstance(text, str):
        data = text.encode("utf-8")
    else:
        data = bytes(text)
    lines: list[tuple[int, list[str]]] = []
    for lineno, raw in enumerate(data.split(b"\n"), start=1):
        if len(raw) > 4095:
            raise ResourceError(lineno, "-", "line longer than 4095 bytes")
        body = raw.split(b"#", 1)[0]
        if body.endswith(b"\r"):
            body = body[:-1]
        for ch in body:
            if not (32 <= ch < 127 or ch == 9):
                raise ResourceError(lineno, "-", f"invalid byte 0x{ch:02x}")
        toks = body.decode("ascii").replace("\t", " ").split(" ")
        toks = [x for x in toks if x]
        if toks:
            lines.append((lineno, toks))
    last_line = data.count(b"\n") + 1
    pos = 0

    def nxt(expect: str) -> tuple[int, list[str]]:
        nonlocal pos
        if pos >= len(lines):
            raise ResourceError(
                last_line, f"{expect}", f"file ends before the '{expect}' record (truncated?)"
            )
        item = lines[pos]
        pos += 1
        if item[1][0] != expect:
            raise ResourceError(
                item[0], "record", f"expected a '{expect}' record, got {item[1][0][:40]!r}"
            )
        return item

    def fields(item, rec: str, n: int | None = None) -> list[str]:
        lineno, toks = item
        names = _RECORD_FIELDS.get(rec, ())
        want = len(names) if n is None else n
        if len(toks) - 1 < want:
            fname = names[len(toks) - 1] if len(toks) - 1 < len(names) else str(len(toks))
            raise ResourceError(lineno, f"{rec}.{fname}", f"missing: '{rec}' needs {want} fields")
        if len(toks) - 1 > want:
            raise ResourceError(
                lineno, f"{rec}.{len(toks) - 1}", f"too many fields: '{rec}' takes {want}"
            )
        return toks[1:]

    def name(lineno: int, fld: str, s: str) -> str:
        if not _NAME_RE.fullmatch(s):
            raise ResourceError(lineno, fld, f"{s[:40]!r} is not a valid name")
        return s

    def num(
        lineno: int, fld: str, s: str, minimum: float | None = None, positive: bool = False
    ) -> float:
        if not _NUM_RE.fullmatch(s):
            raise ResourceError(lineno, fld, f"{s[:40]!r} is not a number")
        x = float(s)
        if not math.isfinite(x):
            raise ResourceError(lineno, fld, f"{s[:40]!r} is not a finite number")
        if positive and not x > 0:
            raise ResourceError(lineno, fld, f"{s} must be > 0")
        if minimum is not None and x < minimum:
            raise ResourceError(lineno, fld, f"{s} must be >= {minimum:g}")
        return x

    def integer(lineno: int, fld: str, s: str, lo: int, hi: int) -> int:
        if not _INT_RE.fullmatch(s):
            raise ResourceError(lineno, fld, f"{s[:40]!r} is not a non-negative integer")
        v = int(s)
        if not lo <= v <= hi:
            raise ResourceError(lineno, fld, f"{v} is outside [{lo}, {hi}]")
        return v

    def choice(lineno: int, fld: str, s: str, options: Sequence[str]) -> str:
        if s not in options:
            raise ResourceError(lineno, fld, f"{s[:40]!r} is not one of {', '.join(options)}")
        return s

    if not lines or lines[0][1][0] != RESOURCE_FORMAT:
        ln = lines[0][0] if lines else 1
        raise ResourceError(
            ln,
            "format",
            f"not a Network resource file (the first record must "
            f"be '{RESOURCE_FORMAT} {RESOURCE_VERSION}')",
        )
    lineno, toks = lines[0]
    pos = 1
    if len(toks) != 2 or not _INT_RE.fullmatch(toks[1]):
        raise ResourceError(lineno, "version", "expected one integer version")
    if int(toks[1]) != RESOURCE_VERSION:
        raise ResourceError(
            lineno,
            "version",
            f"version {toks[1]} is not supported (this reader knows {RESOURCE_VERSION})",
        )
    item = nxt("name")
    feeder = name(item[0], "name.name", fields(item, "name")[0])
    item = nxt("base")
    f = fields(item, "base")
    s_base, v_base, f_hz = (
        num(item[0], f"base.{n}", s, positive=True)
        for n, s in zip(_RECORD_FIELDS["base"], f, strict=False)
    )
    item = nxt("counts")
    f = fields(item, "counts")
    counts = [
        integer(item[0], f"counts.{n}", s, 1 if n in ("nodes", "branches") else 0, MAX_COUNT)
        for n, s in zip(_RECORD_FIELDS["counts"], f, strict=False)
    ]
    for n, c in zip(_RECORD_FIELDS["counts"], counts, strict=False):
        if expect_counts and n in expect_counts and c != expect_counts[n]:
            raise ResourceError(item[0], f"counts.{n}", f"{c} {n}, expected {expect_counts[n]}")
    n_node, n_branch, n_sw, n_dg, n_area, n_pv = counts

    nodes: list[Node] = []
    ids: set[str] = set()
    for _ in range(n_node):
        item = nxt("node")
        ln = item[0]
        f = fields(item, "node")
        nid = name(ln, "node.id", f[0])
        if nid in ids:
            raise ResourceError(ln, "node.id", f"node {nid} is defined twice")
        ids.add(nid)
        vals = [
            num(ln, f"node.{n}", s) for n, s in zip(_RECORD_FIELDS["node"][1:], f[1:], strict=False)
        ]
        for fld, trio in (("pp", vals[2:5]), ("pq", vals[5:8])):
            if abs(sum(trio) - 1.0) > 1e-9:
                raise ResourceError(ln, f"node.{fld}", "the ZIP coefficients must sum to 1")
        nodes.append(Node(nid, vals[0], vals[1], tuple(vals[2:5]), tuple(vals[5:8])))

    branches: list[Branch] = []
    bnames: set[str] = set()
    for _ in range(n_branch):
        item = nxt("branch")
        ln = item[0]
        f = fields(item, "branch")
        bname = name(ln, "branch.name", f[0])
        if bname in bnames:
            raise ResourceError(ln, "branch.name", f"branch {bname} is defined twice")
        bnames.add(bname)
        a = name(ln, "branch.from", f[1])
        b = name(ln, "branch.to", f[2])
        for fld, nid in (("branch.from", a), ("branch.to", b)):
            if nid not in ids:
                raise ResourceError(ln, fld, f"unknown node id {nid}")
        if a == b:
            raise ResourceError(ln, "branch.to", "a branch must join two different nodes")
        r = num(ln, "branch.r", f[3], minimum=0.0)
        x = num(ln, "branch.x", f[4], minimum=0.0)
        if r == 0.0 and x == 0.0:
            raise ResourceError(ln, "branch.x", "r and x are both zero")
        bsh = num(ln, "branch.b", f[5], minimum=0.0)
        ins = integer(ln, "branch.in_service", f[6], 0, 1)
        branches.append(Branch(bname, a, b, r, x, bsh, bool(ins)))

    switches: list[Switch] = []
    used: set[str] = set()
    for _ in range(n_sw):
        item = nxt("switch")
        ln = item[0]
        f = fields(item, "switch")
        sname = name(ln, "switch.name", f[0])
        if any(s.name == sname for s in switches):
            raise ResourceError(ln, "switch.name", f"switch {sname} is defined twice")
        br = name(ln, "switch.branch", f[1])
        if br not in bnames:
            raise ResourceError(ln, "switch.branch", f"unknown branch {br}")
        if br in used:
            raise ResourceError(ln, "switch.branch", f"branch {br} already carries a switch")
        used.add(br)
        kind = choice(ln, "switch.kind", f[2], ("sectionalizing", "tie"))
        normal = choice(ln, "switch.normal", f[3], ("open", "closed")) == "closed"
        init = choice(ln, "switch.initial", f[4], ("open", "closed")) == "closed"
        switches.append(Switch(sname, br, kind, normal, init))

    dgs: list[DG] = []
    for _ in range(n_dg):
        item = nxt("dg")
        ln = item[0]
        f = fields(item, "dg")
        dname = name(ln, "dg.name", f[0])
        if any(d.name == dname for d in dgs):
            raise ResourceError(ln, "dg.name", f"DG {dname} is defined twice")
        nid = name(ln, "dg.node", f[1])
        if nid not in ids:
            raise ResourceError(ln, "dg.node", f"unknown node id {nid}")
        kind = choice(ln, "dg.kind", f[2], ("synchronous", "inverter"))
        dgs.append(DG(dname, nid, kind, num(ln, "dg.s_rated_mva", f[3], positive=True)))

    areas: list[LoadArea] = []
    for _ in range(n_area):
        item = nxt("area")
        ln, toks = item
        if len(toks) < 4:
            fname = ("name", "critical", "n")[len(toks) - 1]
            raise ResourceError(
                ln, f"area.{fname}", "missing: 'area' needs name, critical, n and n node ids"
            )
        aname = name(ln, "area.name", toks[1])
        if any(a.name == aname for a in areas):
            raise ResourceError(ln, "area.name", f"area {aname} is defined twice")
        crit = choice(ln, "area.critical", toks[2], ("yes", "no")) == "yes"
        n = integer(ln, "area.n", toks[3], 1, MAX_COUNT)
        members = toks[4:]
        if len(members) != n:
            raise ResourceError(ln, "area.nodes", f"{len(members)} node ids, n says {n}")
        seen: set[str] = set()
        for k, nid in enumerate(members, start=1):
            name(ln, f"area.node{k}", nid)
            if nid not in ids:
                raise ResourceError(ln, f"area.node{k}", f"unknown node id {nid}")
            if nid in seen:
                raise ResourceError(ln, f"area.node{k}", f"node {nid} is listed twice")
            seen.add(nid)
        areas.append(LoadArea(aname, crit, tuple(members)))

    pv: list[PVSite] = []
    for _ in range(n_pv):
        item = nxt("pv")
        ln = item[0]
        f = fields(item, "pv")
        pname = name(ln, "pv.name", f[0])
        if any(p.name == pname for p in pv):
            raise ResourceError(ln, "pv.name", f"PV site {pname} is defined twice")
        nid = name(ln, "pv.node", f[1])
        if nid not in ids:
            raise ResourceError(ln, "pv.node", f"unknown node id {nid}")
        pv.append(PVSite(pname, nid))

    item = nxt("end")
    fields(item, "end")
    if pos < len(lines):
        raise ResourceError(lines[pos][0], "record", "records after 'end'")
    return NetworkModel(feeder, s_base, v_base, f_hz, nodes, branches, switches, dgs, areas, pv)


def read_resource(path: str | Path) -> NetworkModel:
    """Read and validate a resource file (see :func:`parse_resource`)."""
    return parse_resource(Path(path).read_bytes())


# ---------------------------------------------------------------- topology


@dataclass(frozen=True)
class Topology:
    """One switch configuration of the restoration scenario."""

    label: str
    time_s: float
    closed: tuple[bool, ...]


def topologies(
    model: NetworkModel | None = None, scenario: str | Path | None = None
) -> list[Topology]:
    """The 11 switch states of the restoration scenario (``test_mg/scenario.csv``).

    The first is the state after the faults (``state_after_faults``, t < 10 s); each further
    one is the state after one switch operation.  The state vectors follow the order of
    ``model.switches`` (True = closed).

    Raises
    ------
    DataError
        If a row names an unknown switch, an unknown action, or opens an open switch (closes
        a closed one).
    """
    model = model or build_test_microgrid()
    path = Path(scenario) if scenario is not None else DATA_DIR / "test_mg" / "scenario.csv"
    t = _Table(path, ["step", "time_s", "switch", "action"])
    names = [s.name for s in model.switches]
    state = list(model.initial_switch_states())
    out = [Topology("S0 (after the faults)", 0.0, tuple(state))]
    for row, rec in t.rows:
        sw = t.text(row, rec, "switch")
        if sw not in names:
            raise t.err(row, "switch", f"unknown switch {sw!r}")
        action = t.choice(row, rec, "action", ("open", "close"))
        k = names.index(sw)
        if state[k] == (action == "close"):
            raise t.err(row, "action", f"{sw} is already {'closed' if state[k] else 'open'}")
        state[k] = action == "close"
        time_s = t.number(row, rec, "time_s", minimum=0.0)
        out.append(Topology(f"{rec['step']} t={time_s:g} s: {action} {sw}", time_s, tuple(state)))
    return out


def _closed_branches(model: NetworkModel, closed: Sequence[bool]) -> list[bool]:
    if len(closed) != len(model.switches):
        raise ValueError(f"{len(closed)} switch states for {len(model.switches)} switches")
    sw_of = {s.branch: k for k, s in enumerate(model.switches)}
    return [
        b.in_service and (b.name not in sw_of or bool(closed[sw_of[b.name]]))
        for b in model.branches
    ]


def energized_nodes(model: NetworkModel, closed: Sequence[bool]) -> np.ndarray:
    """Boolean mask of the nodes linked to a DG node by closed, in-service branches."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    idx = model.node_index()
    conducting = _closed_branches(model, closed)
    rows = [idx[b.from_node] for b, c in zip(model.branches, conducting, strict=False) if c]
    cols = [idx[b.to_node] for b, c in zip(model.branches, conducting, strict=False) if c]
    n = len(model.nodes)
    graph = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    live = {labels[idx[d.node]] for d in model.dgs}
    return np.array([labels[i] in live for i in range(n)])


# ---------------------------------------------------------------- pandapower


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


def to_pandapower(
    model: NetworkModel,
    switch_states: Sequence[bool] | None = None,
    dg_setpoints: Mapping[str, tuple[float, float]] | None = None,
    *,
    v_set: float = 1.0,
    load_scale: float = 1.0,
    p_pv: Sequence[float] | None = None,
    slack_dg: str | None = None,
):
    """Build the pandapower model of the network in one switch state.

    Parameters
    ----------
    model : NetworkModel
    switch_states : sequence of bool, optional
        True = closed, in ``model.switches`` order (default: the initial states).
    dg_setpoints : mapping, optional
        DG name -> (P in system pu, |V| in pu).  Without it, every DG is a slack generator
        at ``|V| = v_set`` with ``slack_weight`` = its rating and ``p_mw = 0``, so that
        ``runpp(..., distributed_slack=True)`` shares all generation in proportion to rating.
        With it, the DGs hold their P and |V| and ``slack_dg`` (default: the first DG) takes
        the mismatch.
    v_set : float
        Voltage set point of every DG in the slack-sharing mode.
    load_scale : float
        Multiplies every load (pandapower ``scaling``), as the FMU's ``load_scale``.
    p_pv : sequence of float, optional
        PV injections (system pu, unity power factor) per PV site (static generators).

    Returns
    -------
    pandapowerNet
        Buses in ``model.nodes`` order, lines in ``model.branches`` order, loads in node
        order, generators in ``model.dgs`` order, static generators in ``model.pv`` order;
        two line switches per model switch (one at each end of its branch).  Each PV site's
        static generator sits on an extra bus (after the nodes) joined to its node by an extra
        1 micro-ohm line (after the branches): pandapower applies a bus's ZIP shares to its net
        load (loads minus static generators), which would make the PV voltage dependent.
    """
    import pandapower as pp

    closed = model.initial_switch_states() if switch_states is None else tuple(switch_states)
    if len(closed) != len(model.switches):
        raise ValueError(f"{len(closed)} switch states for {len(model.switches)} switches")
    net = pp.create_empty_network(name=model.name, f_hz=model.f_hz, sn_mva=model.s_base_mva)
    bus = {
        n.id: pp.create_bus(net, vn_kv=model.v_base_kv, name=n.id, index=i)
        for i, n in enumerate(model.nodes)
    }
    zb = model.z_base
    line = {}
    for i, b in enumerate(model.branches):
        line[b.name] = pp.create_line_from_parameters(
            net,
            bus[b.from_node],
            bus[b.to_node],
            length_km=1.0,
            r_ohm_per_km=b.r * zb,
            x_ohm_per_km=b.x * zb,
            c_nf_per_km=b.b / zb / (2.0 * math.pi * model.f_hz) * 1e9,
            max_i_ka=1.0,
            name=b.name,
            in_service=b.in_service,
            index=i,
        )
    # a switch disconnects its whole branch (as in the FMU): one line switch at each end, so
    # that an open tie cable is not left charging from its other end
    by_name = {b.name: b for b in model.branches}
    for s, c in zip(model.switches, closed, strict=False):
        br = by_name[s.branch]
        for end in (br.from_node, br.to_node):
            pp.create_switch(net, bus[end], line[s.branch], et="l", closed=bool(c), name=s.name)
    for n in model.nodes:
        pp.create_load(
            net,
            bus[n.id],
            p_mw=n.p0 * model.s_base_mva,
            q_mvar=n.q0 * model.s_base_mva,
            const_z_p_percent=100.0 * n.zip_p[0],
            const_i_p_percent=100.0 * n.zip_p[1],
            const_z_q_percent=100.0 * n.zip_q[0],
            const_i_q_percent=100.0 * n.zip_q[1],
            scaling=load_scale,
            name=n.id,
        )
    if dg_setpoints is None:
        for d in model.dgs:
            pp.create_gen(
                net,
                bus[d.node],
                p_mw=0.0,
                vm_pu=v_set,
                slack=True,
                slack_weight=d.s_rated_mva,
                name=d.name,
            )
    else:
        ref = slack_dg or model.dgs[0].name
        for d in model.dgs:
            p, v = dg_setpoints[d.name]
            pp.create_gen(
                net,
                bus[d.node],
                p_mw=p * model.s_base_mva,
                vm_pu=v,
                slack=d.name == ref,
                slack_weight=1.0 if d.name == ref else 0.0,
                name=d.name,
            )
    p_pv = np.zeros(len(model.pv)) if p_pv is None else np.asarray(p_pv, dtype=float)
    # pandapower applies a bus's ZIP shares to its net load (loads minus static generators),
    # so each PV site gets its own bus, joined to its node by a 1 micro-ohm link
    for k, (site, p) in enumerate(zip(model.pv, p_pv, strict=True)):
        aux = pp.create_bus(
            net, vn_kv=model.v_base_kv, name=f"{site.name}@{site.node}", index=len(model.nodes) + k
        )
        pp.create_line_from_parameters(
            net,
            bus[site.node],
            aux,
            length_km=1.0,
            r_ohm_per_km=1e-6,
            x_ohm_per_km=1e-6,
            c_nf_per_km=0.0,
            max_i_ka=1.0,
            name=f"{site.name}-link",
            index=len(model.branches) + k,
        )
        pp.create_sgen(net, aux, p_mw=p * model.s_base_mva, q_mvar=0.0, name=site.name)
    return net


@dataclass
class PowerFlowResult:
    """A power-flow solution in system per unit (0 at de-energized nodes)."""

    v: np.ndarray  # complex node voltages, model.nodes order
    energized: np.ndarray  # bool per node
    p_dg: np.ndarray  # DG terminal output, model.dgs order
    q_dg: np.ndarray
    p_load: float
    q_load: float
    p_loss: float
    p_pv: float
    net: object = None

    @property
    def p_dg_total(self) -> float:
        """Total DG active output (pu on S_base)."""
        return float(self.p_dg.sum())


def run_power_flow(
    model: NetworkModel,
    switch_states: Sequence[bool] | None = None,
    dg_setpoints: Mapping[str, tuple[float, float]] | None = None,
    *,
    v_set: float = 1.0,
    load_scale: float = 1.0,
    p_pv: Sequence[float] | None = None,
    tolerance_mva: float = 1e-9,
) -> PowerFlowResult:
    """Run the islanded power flow with pandapower (generation shared by rating by default).

    Parameters are those of :func:`to_pandapower`.  The power flow uses
    ``distributed_slack=True`` and ``numba=False``.

    Raises
    ------
    RuntimeError
        If pandapower does not converge.
    """
    net = to_pandapower(
        model, switch_states, dg_setpoints, v_set=v_set, load_scale=load_scale, p_pv=p_pv
    )
    return solve_pandapower(
        model, net, distributed_slack=dg_setpoints is None, tolerance_mva=tolerance_mva
    )


def solve_pandapower(
    model: NetworkModel, net, distributed_slack: bool, tolerance_mva: float = 1e-9
) -> PowerFlowResult:
    """Run pandapower on a net built by :func:`to_pandapower` (possibly with changed set
    points: building the net costs far more than solving it) and read the result.

    Raises
    ------
    RuntimeError
        If pandapower does not converge.
    """
    import pandapower as pp

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            pp.runpp(
                net,
                distributed_slack=distributed_slack,
                numba=False,
                tolerance_mva=tolerance_mva,
                max_iteration=50,
                init="flat",
            )
        except pp.LoadflowNotConverged as exc:
            raise RuntimeError(f"pandapower did not converge: {exc}") from exc
    sb = model.s_base_mva
    n = len(model.nodes)
    vm = net.res_bus.vm_pu.to_numpy(dtype=float)[:n]
    va = np.deg2rad(net.res_bus.va_degree.to_numpy(dtype=float))[:n]
    energized = np.isfinite(vm)
    v = np.where(energized, np.nan_to_num(vm) * np.exp(1j * np.nan_to_num(va)), 0j)
    return PowerFlowResult(
        v=v,
        energized=energized,
        p_dg=np.nan_to_num(net.res_gen.p_mw.to_numpy(dtype=float)) / sb,
        q_dg=np.nan_to_num(net.res_gen.q_mvar.to_numpy(dtype=float)) / sb,
        p_load=float(np.nansum(net.res_load.p_mw.to_numpy(dtype=float))) / sb,
        q_load=float(np.nansum(net.res_load.q_mvar.to_numpy(dtype=float))) / sb,
        p_loss=float(np.nansum(net.res_line.pl_mw.to_numpy(dtype=float)[: len(model.branches)]))
        / sb,
        p_pv=float(np.nansum(net.res_sgen.p_mw.to_numpy(dtype=float))) / sb
        if len(model.pv)
        else 0.0,
        net=net,
    )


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
    for b, c in zip(model.branches, _closed_branches(model, closed), strict=True):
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


def _island_labels(model: NetworkModel, closed: Sequence[bool]) -> np.ndarray:
    """Connected-component label of every node over the conducting branches."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    idx = model.node_index()
    conducting = _closed_branches(model, closed)
    rows = [idx[b.from_node] for b, c in zip(model.branches, conducting, strict=True) if c]
    cols = [idx[b.to_node] for b, c in zip(model.branches, conducting, strict=True) if c]
    n = len(model.nodes)
    graph = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    return connected_components(graph, directed=False)[1]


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
    makes its Q its share, which is the operating point the DGs' AVRs then hold.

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
    labels = _island_labels(model, closed)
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
    for b, c in zip(model.branches, _closed_branches(model, closed), strict=True):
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
