"""The Network FMU's resource file (``resources/network.txt``): writer and checking reader.

The reader applies the same rules as the FMU's own.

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
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path

from orchestrator.microgrid.network.model import (
    DG,
    NAME_RE,
    Branch,
    LoadArea,
    NetworkModel,
    Node,
    PVSite,
    Switch,
)

__all__ = [
    "RESOURCE_FORMAT",
    "RESOURCE_VERSION",
    "MAX_COUNT",
    "ResourceError",
    "format_resource",
    "write_resource",
    "parse_resource",
    "read_resource",
]

#: Name and version written in the first line of the resource file.
RESOURCE_FORMAT = "mgcosim-network"
RESOURCE_VERSION = 1
#: Largest count (of any record kind, and of the nodes of one area) in a resource file.
MAX_COUNT = 10000

_NUM_RE = re.compile(r"[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?")
_INT_RE = re.compile(r"\d{1,9}")


class ResourceError(ValueError):
    """A resource file that breaks the format; the message names the line and field."""

    def __init__(self, line: int, field_name: str, message: str):
        self.line, self.field = line, field_name
        super().__init__(f"line {line}, field {field_name}: {message}")


# ------------------------------------------------------------ resource file


def _num(x: float) -> str:
    return repr(float(x))


def format_resource(model: NetworkModel) -> str:
    """Render the resource file (format version 1, see the module docstring)."""
    out = [
        f"{RESOURCE_FORMAT} {RESOURCE_VERSION}",
        "# Network FMU resource file, written by orchestrator/microgrid/network/resource.py "
        "(do not edit).",
        "# Format: see the docstring of orchestrator/microgrid/network/resource.py and "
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
        if not NAME_RE.fullmatch(s):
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

    def records(rec: str, count: int):
        """The ``count`` records of kind ``rec`` that come next: (line, fields)."""
        for _ in range(count):
            item = nxt(rec)
            yield item[0], fields(item, rec)

    def unique(lineno: int, fld: str, s: str, taken: set[str], what: str) -> str:
        """A record's name, not used before by a record of its kind (``taken``)."""
        s = name(lineno, fld, s)
        if s in taken:
            raise ResourceError(lineno, fld, f"{what} {s} is defined twice")
        taken.add(s)
        return s

    def node_ref(lineno: int, fld: str, s: str) -> str:
        """A reference to a node defined above."""
        s = name(lineno, fld, s)
        if s not in ids:
            raise ResourceError(lineno, fld, f"unknown node id {s}")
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
    for ln, f in records("node", n_node):
        nid = unique(ln, "node.id", f[0], ids, "node")
        vals = [
            num(ln, f"node.{n}", s) for n, s in zip(_RECORD_FIELDS["node"][1:], f[1:], strict=False)
        ]
        for fld, trio in (("pp", vals[2:5]), ("pq", vals[5:8])):
            if abs(sum(trio) - 1.0) > 1e-9:
                raise ResourceError(ln, f"node.{fld}", "the ZIP coefficients must sum to 1")
        nodes.append(Node(nid, vals[0], vals[1], tuple(vals[2:5]), tuple(vals[5:8])))

    branches: list[Branch] = []
    bnames: set[str] = set()
    for ln, f in records("branch", n_branch):
        bname = unique(ln, "branch.name", f[0], bnames, "branch")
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
    snames: set[str] = set()
    used: set[str] = set()
    for ln, f in records("switch", n_sw):
        sname = unique(ln, "switch.name", f[0], snames, "switch")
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
    dnames: set[str] = set()
    for ln, f in records("dg", n_dg):
        dname = unique(ln, "dg.name", f[0], dnames, "DG")
        nid = node_ref(ln, "dg.node", f[1])
        kind = choice(ln, "dg.kind", f[2], ("synchronous", "inverter"))
        dgs.append(DG(dname, nid, kind, num(ln, "dg.s_rated_mva", f[3], positive=True)))

    areas: list[LoadArea] = []
    anames: set[str] = set()
    for _ in range(n_area):
        item = nxt("area")
        ln, toks = item
        if len(toks) < 4:
            fname = ("name", "critical", "n")[len(toks) - 1]
            raise ResourceError(
                ln, f"area.{fname}", "missing: 'area' needs name, critical, n and n node ids"
            )
        aname = unique(ln, "area.name", toks[1], anames, "area")
        crit = choice(ln, "area.critical", toks[2], ("yes", "no")) == "yes"
        n = integer(ln, "area.n", toks[3], 1, MAX_COUNT)
        members = toks[4:]
        if len(members) != n:
            raise ResourceError(ln, "area.nodes", f"{len(members)} node ids, n says {n}")
        seen: set[str] = set()
        for k, nid in enumerate(members, start=1):
            node_ref(ln, f"area.node{k}", nid)
            if nid in seen:
                raise ResourceError(ln, f"area.node{k}", f"node {nid} is listed twice")
            seen.add(nid)
        areas.append(LoadArea(aname, crit, tuple(members)))

    pv: list[PVSite] = []
    pnames: set[str] = set()
    for ln, f in records("pv", n_pv):
        pname = unique(ln, "pv.name", f[0], pnames, "PV site")
        nid = node_ref(ln, "pv.node", f[1])
        pv.append(PVSite(pname, nid))

    item = nxt("end")
    fields(item, "end")
    if pos < len(lines):
        raise ResourceError(lines[pos][0], "record", "records after 'end'")
    return NetworkModel(feeder, s_base, v_base, f_hz, nodes, branches, switches, dgs, areas, pv)


def read_resource(path: str | Path) -> NetworkModel:
    """Read and validate a resource file (see :func:`parse_resource`)."""
    return parse_resource(Path(path).read_bytes())
