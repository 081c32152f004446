"""orchestrator.microgrid.network: the test microgrid from CSV, CSV errors, the resource format.

References: the numbers of the data READMEs (totals, counts, per-unit bases computed by hand
here) and the format's own rules; no FMU is needed.
"""

from __future__ import annotations

import csv
import math
import shutil
from pathlib import Path

import pytest

from orchestrator.microgrid import network as nw


@pytest.fixture(scope="module")
def mg() -> nw.NetworkModel:
    return nw.build_test_microgrid()


# ------------------------------------------------------------------ the test microgrid


def test_structure(mg):
    ids = [n.id for n in mg.nodes]
    assert len(ids) == 35 and "799" not in ids and "775" not in ids and ids[0] == "701"
    assert len(mg.branches) == 34 + 4
    assert [s.name for s in mg.switches] == [f"SSW{k}" for k in range(1, 8)] + [
        f"TSW{k}" for k in range(1, 5)
    ]
    assert [d.name for d in mg.dgs] == [f"SG{k}" for k in range(1, 5)] + [
        f"IG{k}" for k in range(1, 5)
    ]
    assert sum(d.s_rated_mva for d in mg.dgs) == pytest.approx(2.92)
    assert [a.name for a in mg.areas] == ["LA1", "LA2", "LA3"]
    assert [p.node for p in mg.pv] == list(nw.PV_NODES_TEST_MG)
    out = {b.name for b in mg.branches if not b.in_service}
    assert out == {"L720-707", "L738-711"}  # the two faulted segments
    sw = {s.name: s.branch for s in mg.switches}
    assert sw["SSW5"] == "L720-707" and sw["SSW7"] == "L738-711" and sw["TSW4"] == "L701-724"


def test_loads_scaled_to_the_paper_total(mg):
    p = sum(n.p0 for n in mg.nodes) * nw.S_BASE_MVA
    q = sum(n.q0 for n in mg.nodes) * nw.S_BASE_MVA
    assert p == pytest.approx(2.5, abs=1e-12) and q == pytest.approx(0.8, abs=1e-12)
    n701 = next(n for n in mg.nodes if n.id == "701")
    # 140 + 140 + 350 kW and 70 + 70 + 175 kVAr, scaled by 2500/2457 and 800/1201
    assert n701.p0 == pytest.approx(630 * 2500 / 2457 / 1000 / 2.92, rel=1e-12)
    assert n701.q0 == pytest.approx(315 * 800 / 1201 / 1000 / 2.92, rel=1e-12)
    assert all(n.zip_p == nw.ZIP_TEST_MG and n.zip_q == nw.ZIP_TEST_MG for n in mg.nodes)
    assert sum(1 for n in mg.nodes if n.p0 > 0) == 25


def test_line_per_unit_values(mg):
    zb = 4.8**2 / 2.92
    b = next(b for b in mg.branches if b.name == "L701-702")  # 960 ft of config 722
    miles = 960 / 5280
    assert b.r == pytest.approx(0.316600 * miles / zb, rel=1e-12)
    assert b.x == pytest.approx(0.329433 * miles / zb, rel=1e-12)
    assert b.b == pytest.approx(127.8306e-6 * miles * zb, rel=1e-12)
    t = next(b for b in mg.branches if b.name == "L742-736")  # TSW1: 1720 ft of config 723
    assert t.r == pytest.approx(0.818900 * 1720 / 5280 / zb, rel=1e-12)


def test_topologies_of_the_scenario(mg):
    tops = nw.topologies(mg)
    assert len(tops) == 11
    names = [s.name for s in mg.switches]
    s0 = dict(zip(names, tops[0].closed, strict=True))
    assert not any(s0[k] for k in ("SSW2", "SSW5", "SSW6", "SSW7", "TSW1", "TSW2", "TSW3"))
    assert all(s0[k] for k in ("SSW1", "SSW3", "SSW4"))
    last = dict(zip(names, tops[-1].closed, strict=True))
    assert all(last[k] for k in ("TSW1", "TSW2", "TSW3", "TSW4", "SSW1", "SSW2", "SSW6"))
    assert not last["SSW3"] and not last["SSW4"]
    for a, b in zip(tops, tops[1:], strict=False):
        assert sum(x != y for x, y in zip(a.closed, b.closed, strict=True)) == 1
    live = [nw.energized_nodes(mg, t.closed).sum() for t in tops]
    assert live[0] == 24 and live[-1] == 35


def test_pv_sites_stay_energized_through_the_scenario(mg):
    idx = mg.node_index()
    for t in nw.topologies(mg):
        live = nw.energized_nodes(mg, t.closed)
        assert all(live[idx[p.node]] for p in mg.pv), t.label


def test_norton_admittance_defaults(mg):
    g, b = nw.default_norton_admittances(mg)
    y = (0.42 / 2.92) / complex(0.04, 0.12)
    assert g[0] == pytest.approx(y.real) and b[0] == pytest.approx(y.imag)
    assert all(g[4:] == 0) and all(b[4:] == 0)


def test_power_flow_shares_generation_by_rating(mg):
    pf = nw.run_power_flow(mg)
    share = pf.p_dg / [d.s_rated_mva for d in mg.dgs]
    assert max(share) - min(share) < 1e-9
    assert pf.p_dg_total == pytest.approx(pf.p_load + pf.p_loss, abs=1e-8)
    assert abs(pf.v[pf.energized]).min() > 0.99


# ------------------------------------------------------------------ CSV errors


@pytest.fixture()
def data(tmp_path) -> Path:
    shutil.copytree(nw.DATA_DIR / "ieee37", tmp_path / "ieee37")
    shutil.copytree(nw.DATA_DIR / "test_mg", tmp_path / "test_mg")
    return tmp_path


def _set_cell(path: Path, row: int, column: str, value: str) -> None:
    """Set one cell (row counts the header as row 1, as in the error messages)."""
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    rows[row - 1][rows[0].index(column)] = value
    with path.open("w", newline="") as fh:
        csv.writer(fh, lineterminator="\n").writerows(rows)


CSV_CASES = [
    ("ieee37/lines.csv", 3, "length_ft", "abc", "is not a number"),
    ("ieee37/lines.csv", 4, "length_ft", "-10", "must be > 0"),
    ("ieee37/lines.csv", 5, "config", "799", "unknown line configuration"),
    ("ieee37/lines.csv", 6, "to_node", "7777", "unknown node 7777"),
    ("ieee37/lines.csv", 4, "to_node", "702", "connects a node to itself"),
    ("ieee37/line_configs.csv", 3, "r1", "-0.3", "must be >= 0"),
    ("ieee37/line_configs.csv", 4, "x1", "nan", "not a finite number"),
    ("ieee37/line_configs.csv", 2, "b1", "", "empty value"),
    ("ieee37/loads.csv", 5, "P_b", "1O0", "is not a number"),
    ("ieee37/loads.csv", 6, "node", "799", "excluded from the network"),
    ("ieee37/loads.csv", 7, "node", "701", "second load row"),
    ("ieee37/nodes.csv", 20, "kv_ll_base", "0", "must be > 0"),
    ("ieee37/nodes.csv", 4, "node", "701", "node 701 is listed twice"),
    ("test_mg/switches.csv", 3, "state_after_faults", "ajar", "is not one of open, closed"),
    ("test_mg/switches.csv", 4, "to_node", "799", "unknown node 799"),
    ("test_mg/switches.csv", 9, "length_ft", "", "empty value"),
    ("test_mg/switches.csv", 2, "to_node", "744", "no segment 703-744"),
    ("test_mg/switches.csv", 10, "to_node", "709", "tie switch on the existing segment"),
    ("test_mg/dgs.csv", 4, "s_rated_mva", "0", "must be > 0"),
    ("test_mg/dgs.csv", 5, "type", "wind", "is not one of synchronous, inverter"),
    ("test_mg/dgs.csv", 6, "node", "1000", "unknown node 1000"),
    ("test_mg/load_areas.csv", 3, "nodes", "727 744 728 7290", "unknown node 7290"),
    ("test_mg/load_areas.csv", 2, "critical", "maybe", "is not one of yes, no"),
]


@pytest.mark.parametrize("case", CSV_CASES, ids=[f"{c[0]}:{c[1]}:{c[2]}" for c in CSV_CASES])
def test_bad_csv_names_file_row_and_column(data, case):
    rel, row, column, value, reason = case
    _set_cell(data / rel, row, column, value)
    with pytest.raises(nw.DataError) as exc:
        nw.build_test_microgrid(data)
    e = exc.value
    assert (e.file, e.row, e.column) == (Path(rel).name, row, column), str(e)
    msg = str(e)
    assert msg.startswith(f"{Path(rel).name}, row {row}, column {column!r}:")
    assert reason in msg, msg


def test_missing_column_and_file(data):
    path = data / "test_mg" / "dgs.csv"
    text = path.read_text().replace("s_rated_mva", "rating", 1)
    path.write_text(text)
    with pytest.raises(nw.DataError, match=r"dgs.csv, row 1, column 's_rated_mva': required"):
        nw.build_test_microgrid(data)
    path.unlink()
    with pytest.raises(nw.DataError, match=r"dgs.csv.*does not exist"):
        nw.build_test_microgrid(data)


def test_ragged_row(data):
    path = data / "ieee37" / "loads.csv"
    lines = path.read_text().split("\n")
    lines[3] += ",5"
    path.write_text("\n".join(lines))
    with pytest.raises(nw.DataError, match=r"loads.csv, row 4, .*10 fields, the header has 9"):
        nw.build_test_microgrid(data)


def test_fault_on_a_missing_segment(data):
    path = data / "test_mg" / "faults.csv"
    _set_cell(path, 3, "to_node", "740")
    with pytest.raises(nw.DataError, match=r"faults.csv, row 3, column 'to_node': no segment"):
        nw.build_test_microgrid(data)


def test_scenario_errors(mg, tmp_path):
    src = nw.DATA_DIR / "test_mg" / "scenario.csv"
    bad = tmp_path / "scenario.csv"
    shutil.copy(src, bad)
    _set_cell(bad, 3, "switch", "SSW9")
    with pytest.raises(nw.DataError, match=r"scenario.csv, row 3, column 'switch': unknown"):
        nw.topologies(mg, bad)
    shutil.copy(src, bad)
    _set_cell(bad, 2, "action", "open")  # TSW1 is open already
    with pytest.raises(nw.DataError, match=r"row 2, column 'action': TSW1 is already open"):
        nw.topologies(mg, bad)


def test_other_feeder_from_the_same_tables(tmp_path):
    """The same builder makes other networks: here without loads scaling, 775 still out."""
    other = nw.build_feeder(
        nw.DATA_DIR / "ieee37",
        nw.DATA_DIR / "test_mg",
        name="ieee37-unscaled",
        exclude_nodes=("799", "775"),
        s_base_mva=1.0,
        zip_coefficients=(0.0, 0.0, 1.0),
        pv_nodes=("712",),
    )
    assert sum(n.p0 for n in other.nodes) == pytest.approx(2.457)
    path = nw.write_resource(other, tmp_path / "x" / "network.txt")
    back = nw.read_resource(path)
    assert back == other
    with pytest.raises(nw.DataError, match=r"nodes.csv, row 21, column 'kv_ll_base'"):
        nw.build_feeder(nw.DATA_DIR / "ieee37", nw.DATA_DIR / "test_mg", exclude_nodes=("799",))


# ------------------------------------------------------------------ the resource format


def test_resource_round_trip(mg, tmp_path):
    text = nw.format_resource(mg)
    assert text.startswith(f"{nw.RESOURCE_FORMAT} {nw.RESOURCE_VERSION}\n")
    back = nw.parse_resource(text)
    assert back == mg  # every value survives (repr of floats round-trips)
    assert nw.format_resource(back) == text
    path = nw.write_resource(mg, tmp_path / "network.txt")
    assert nw.read_resource(path) == mg
    # CRLF line ends, tabs, comments and blank lines are accepted
    crlf = text.replace("\n", "\t# note\r\n").replace("\r\nname", "\r\n\r\nname")
    assert nw.parse_resource(crlf.encode()) == mg


@pytest.mark.parametrize(
    "line_start, old, new, field",
    [
        ("counts", "counts 35", "counts 35 1", None),
        ("branch L702-705", "L702-705 702 705", "L702-705 702 7055", "branch.to"),
        ("node 703", "node 703 0.0", "node 703 1e400", "node.p0"),
        ("switch SSW2", "L704-720", "L701-702 x", "switch.6"),
        ("area LA1", "yes 6", "yes 7", "area.nodes"),
        ("end", "end", "endx", "record"),
    ],
)
def test_resource_errors_name_line_and_field(mg, line_start, old, new, field):
    lines = nw.format_resource(mg).split("\n")
    ln = next(i for i, s in enumerate(lines, 1) if s.startswith(line_start))
    lines[ln - 1] = lines[ln - 1].replace(old, new, 1)
    with pytest.raises(nw.ResourceError) as exc:
        nw.parse_resource("\n".join(lines))
    if field is None:
        field = "counts.7"
    assert (exc.value.line, exc.value.field) == (ln, field), str(exc.value)


def test_resource_expected_counts(mg):
    text = nw.format_resource(mg)
    nw.parse_resource(text, expect_counts={"nodes": 35, "pv": 4})
    with pytest.raises(nw.ResourceError, match=r"line 7, field counts.pv: 4 pv, expected 3"):
        nw.parse_resource(text, expect_counts={"pv": 3})


def test_truncated_and_trailing(mg):
    text = nw.format_resource(mg)
    with pytest.raises(nw.ResourceError, match="file ends before the 'end' record"):
        nw.parse_resource(text[: text.rindex("end")])
    with pytest.raises(nw.ResourceError, match="records after 'end'"):
        nw.parse_resource(text + "node 1 0 0 0 0 1 0 0 1\n")
    with pytest.raises(nw.ResourceError, match="invalid byte 0x00"):
        nw.parse_resource(text.replace("name ieee37", "name ieee\x0037"))
    assert math.isfinite(nw.parse_resource(text + "# trailing comment \xff\n").s_base_mva)
