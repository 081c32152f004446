"""Per-run set-up: the operating point's power flow and the content cache of the set-up results.

References: pandapower (an independent power-flow solver and network model) for the
project's own power flow of the operating point, python-control for the FFC designs that
the cache serves back, and the cache's contract: a key covers every input of a result (each
one changed gives another key), a corrupted or foreign file is recomputed, never trusted,
and a second process reads what the first computed without computing or importing the
design tools.
"""

from __future__ import annotations

import doctest
import json
import os
import shutil
import subprocess
import sys
import textwrap
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from orchestrator.analysis import ffc
from orchestrator.cosim import cache, fmus, timeline
from orchestrator.microgrid import builder, scenario
from orchestrator.microgrid import network as nw

ROOT = Path(__file__).resolve().parents[2]
SINGLE_EVENT = ROOT / "scenarios" / "single_event.toml"


@pytest.fixture(scope="module")
def mg() -> nw.NetworkModel:
    return nw.build_test_microgrid()


@pytest.fixture(scope="module")
def tops(mg):
    return nw.topologies(mg)


@pytest.fixture()
def cache_dir(tmp_path, monkeypatch):
    """An empty disk cache of this test's own, and empty memory layers."""
    d = tmp_path / "cache"
    monkeypatch.setenv("MGCOSIM_CACHE_DIR", str(d))
    monkeypatch.delenv("MGCOSIM_CACHE", raising=False)
    for c in (builder._OP_CACHE, builder._NORTON_CACHE, ffc._DESIGN_CACHE):
        c.clear_memory()
        c.stats.update(dict.fromkeys(c.stats, 0))
    yield d
    for c in (builder._OP_CACHE, builder._NORTON_CACHE, ffc._DESIGN_CACHE):
        c.clear_memory()


def _shares(mg) -> np.ndarray:
    w = np.array([d.s_rated_mva for d in mg.dgs])
    return w / w.sum()


# ------------------------------------------------------------------ one power flow per topology


@pytest.mark.parametrize("k", range(11))
def test_shared_power_flow_against_pandapower(mg, tops, k):
    """Every scenario topology: pandapower, given the DGs' P and |V| of our solution (the
    first DG as its slack), finds the same voltages, slack output, load and loss."""
    pf = nw.shared_power_flow(mg, tops[k].closed)
    idx = mg.node_index()
    setpoints = {d.name: (pf.p_dg[j], abs(pf.v[idx[d.node]])) for j, d in enumerate(mg.dgs)}
    ref = nw.run_power_flow(mg, tops[k].closed, setpoints)
    dv = float(np.max(np.abs(pf.v - ref.v)))
    print(f"{tops[k].label}: max |V - V_pandapower| = {dv:.2e} pu")
    assert np.array_equal(pf.energized, ref.energized)
    assert dv < 1e-8
    assert abs(pf.p_dg[0] - ref.p_dg[0]) < 1e-8  # pandapower's slack takes what is left
    assert abs(pf.p_load - ref.p_load) < 1e-8
    assert abs(pf.p_loss - ref.p_loss) < 1e-9
    # the point of the solver: active AND reactive power shared by rating
    w = _shares(mg)
    assert np.max(np.abs(pf.p_dg / pf.p_dg.sum() - w)) < 1e-10
    assert np.max(np.abs(pf.q_dg / pf.q_dg.sum() - w)) < 1e-10
    assert abs(pf.p_dg.sum() - pf.p_load - pf.p_loss) < 1e-10
    assert pf.v[idx[mg.dgs[0].node]] == pytest.approx(1.0, abs=1e-12)


def test_operating_point_is_the_shared_power_flow(mg, tops, cache_dir):
    pf = builder.operating_point(mg, tops[3].closed)
    ref = nw.shared_power_flow(mg, tops[3].closed)
    assert np.array_equal(pf.v, ref.v) and np.array_equal(pf.q_dg, ref.q_dg)


def test_no_operating_point_beyond_the_ratings(mg, tops, cache_dir):
    """Every load x 100: the Newton solve finds voltages, but the DGs would supply 100 times
    their ratings; the operating point says so (and caches nothing)."""
    heavy = replace(mg, nodes=[replace(n, p0=100 * n.p0, q0=100 * n.q0) for n in mg.nodes])
    misses = builder._OP_CACHE.stats["misses"]
    with pytest.raises(RuntimeError, match="rating"):
        builder.operating_point(heavy, tops[3].closed)
    assert builder._OP_CACHE.stats["misses"] == misses + 1
    assert not list(cache_dir.rglob("*.json"))


def test_power_flow_that_does_not_converge(mg):
    heavy = replace(mg, nodes=[replace(n, p0=1e4 * n.p0, q0=1e4 * n.q0) for n in mg.nodes])
    with pytest.raises(RuntimeError, match="did not converge"):
        nw.shared_power_flow(heavy)


# ------------------------------------------------------------------ keys


def _distinct(keys: dict[str, str]) -> None:
    seen: dict[str, str] = {}
    for name, key in keys.items():
        assert key not in seen, f"{name} gives the same key as {seen.get(key)}"
        seen[key] = name


def test_operating_point_key_covers_every_input(mg, tops, monkeypatch):
    states = tops[3].closed
    node = next(n for n in mg.nodes if n.p0 > 0)
    branch = mg.branches[7]
    flipped = list(states)
    flipped[0] = not flipped[0]

    def key(model=mg, st=states, v_ref=1.0, tol=1e-10):
        return builder._OP_CACHE.key(builder.operating_point_key(model, st, v_ref, tol))

    keys = {
        "base": key(),
        "a load 1e-12 larger": key(
            replace(
                mg,
                nodes=[
                    replace(node, p0=node.p0 * (1 + 1e-12)) if n is node else n for n in mg.nodes
                ],
            )
        ),
        "a ZIP coefficient": key(
            replace(
                mg,
                nodes=[replace(node, zip_q=(1.5, -2.1, 1.6)) if n is node else n for n in mg.nodes],
            )
        ),
        "a line reactance": key(
            replace(
                mg,
                branches=[
                    replace(branch, x=branch.x * 1.001) if b is branch else b for b in mg.branches
                ],
            )
        ),
        "a DG rating": key(
            replace(
                mg,
                dgs=[replace(mg.dgs[2], s_rated_mva=0.5) if d is mg.dgs[2] else d for d in mg.dgs],
            )
        ),
        "a switch state": key(st=tuple(flipped)),
        "v_ref": key(v_ref=1.01),
        "tol": key(tol=1e-9),
    }
    monkeypatch.setattr(builder, "_code_version", lambda: {"source": "edited", "versions": {}})
    keys["the code"] = key()
    _distinct(keys)
    # the same inputs give the same key (a list of states is the tuple of them)
    monkeypatch.undo()
    assert key(st=list(states)) == keys["base"]
    assert key(nw.build_test_microgrid()) == keys["base"]


@pytest.fixture()
def fmu_copy(tmp_path, monkeypatch):
    """The built FMUs copied to a folder of this test (MGCOSIM_FMU_DIR points there)."""
    d = tmp_path / "fmus"
    d.mkdir()
    for kind in fmus.KINDS:
        shutil.copyfile(fmus.fmu_path(kind), d / f"{kind}.fmu")
    monkeypatch.setenv("MGCOSIM_FMU_DIR", str(d))
    return d


def test_ffc_design_key_covers_every_input(mg, tops, fmu_copy, monkeypatch):
    before, after = tops[3].closed, tops[4].closed

    def key(model=mg, b=before, a=after, case=1, load_model="network", order=4, e=0.0):
        return ffc._DESIGN_CACHE.key(ffc.design_key(model, b, a, case, load_model, order, e))

    node = next(n for n in mg.nodes if n.q0 > 0)
    keys = {
        "base": key(),
        "the network data": key(
            replace(
                mg, nodes=[replace(node, q0=node.q0 * 1.01) if n is node else n for n in mg.nodes]
            )
        ),
        "the state before": key(b=tops[2].closed),
        "the state after": key(a=tops[5].closed),
        "case 3 (Supervisor P_f, I_f only)": key(case=3),
        "case 4 (droops, IRE gain)": key(case=4),
        "load model static": key(load_model="static"),
        "load model nominal": key(load_model="nominal"),
        "order": key(order=3),
        "model error e": key(e=0.1),
        "model error e + 1e-15": key(e=1e-15),
    }
    # the FMUs the design reads: each changed file (binary, GUID) gives another key
    for kind in ("SynchronousGenerator", "InverterGenerator", "Supervisor"):
        path = fmu_copy / f"{kind}.fmu"
        original = path.read_bytes()
        path.write_bytes(original + b"\0")  # any other content: another build
        keys[f"the {kind} FMU"] = key()
        path.write_bytes(original)
    assert key() == keys["base"]
    monkeypatch.setitem(cache._VERSIONS, "control", "0.0.test")
    keys["the python-control version"] = key()
    monkeypatch.undo()
    monkeypatch.setenv("MGCOSIM_FMU_DIR", str(fmu_copy))
    monkeypatch.setattr(ffc, "_code_version", lambda: {"source": "edited", "versions": {}})
    keys["the code"] = key()
    _distinct(keys)
    monkeypatch.undo()
    monkeypatch.setenv("MGCOSIM_FMU_DIR", str(fmu_copy))
    # cases 1 and 2 have the same DG parameters (Table IV): one design serves both;
    # the Network FMU is no input of the design (the network data is)
    assert key(case=2) == keys["base"]
    net = fmu_copy / "Network.fmu"
    net.write_bytes(net.read_bytes() + b"\0")
    assert key() == keys["base"]


def test_norton_key_covers_the_fmu_and_the_rating(fmu_copy):
    def key(**params):
        return builder._norton_key(
            "SynchronousGenerator", {"S_rated": 0.8, "S_base": 2.92, **params}
        )

    base = key()
    assert key(S_rated=0.9) != base
    assert key(S_base=56.0) != base  # the base of G_N, B_N
    assert key(Xppd=0.2) != base  # a unit's parameter override
    path = fmu_copy / "SynchronousGenerator.fmu"
    path.write_bytes(path.read_bytes() + b"\0")
    assert key() != base


def test_norton_admittance_is_on_the_system_base():
    """G_N, B_N read from the SG FMU: (S_rated / S_base) / (R_s + j X''_d) with the network's
    S_base (a feeder's, not the FMU's default 2.92 MVA)."""

    dg = nw.DG("SG1", "b1", "synchronous", 25.0)
    for s_base in (2.92, 56.0):
        g, b = builder._norton("SynchronousGenerator", dg, s_base)
        y = (25.0 / s_base) / complex(0.04, 0.12)  # Table II R_s, X''_d
        assert complex(g, b) == pytest.approx(y, rel=1e-12)


def test_source_digest_and_versions(tmp_path):
    import types

    paths = []
    for k, text in enumerate(("x = 1\n", "x = 2\n")):
        p = tmp_path / f"m{k}.py"
        p.write_text(text)
        paths.append(p)
    mods = [types.ModuleType(f"mgcosim_test_mod_{k}") for k in range(2)]
    for m, p in zip(mods, paths, strict=True):
        m.__file__ = str(p)
        sys.modules[m.__name__] = m
    try:
        d0, d1 = (cache.source_digest(m) for m in mods)
        assert d0 != d1 and cache.file_digest(paths[0]) != cache.file_digest(paths[1])
    finally:
        for m in mods:
            del sys.modules[m.__name__]
    # no readable source: a digest of this process alone, not an error
    frozen = types.ModuleType("mgcosim_test_mod_frozen")
    assert len(cache.source_digest(frozen)) == 64
    import numpy

    assert cache.versions("numpy", "no-such-distribution-x") == {
        "numpy": numpy.__version__,
        "no-such-distribution-x": None,
    }


def test_digest_rules():
    assert cache.digest([1.0, (True, None)]) == cache.digest((1.0, [True, None]))
    assert cache.digest({"a": 1, "b": 2}) == cache.digest({"b": 2, "a": 1})
    assert cache.digest(0.0) != cache.digest(-0.0)
    assert cache.digest(1) != cache.digest(1.0) != cache.digest(True)
    assert cache.digest("ab") != cache.digest(["a", "b"])
    assert cache.digest(np.arange(3.0)) != cache.digest(np.arange(3))
    with pytest.raises(TypeError, match="file_digest"):
        cache.digest(Path("x"))
    with pytest.raises(TypeError, match="object"):
        cache.digest(object())


def test_plain_round_trip_is_exact():
    value = {
        "v": np.array([1 + 2j, np.nextafter(1.0, 2.0) - 1e-300j]),
        "mask": np.array([True, False]),
        "n": np.arange(4, dtype=np.int64).reshape(2, 2),
        "x": 0.1 + 0.2,
        "z": 3 - 4j,
        "s": "text",
        "none": None,
        "nested": [np.array([np.pi]), (1, 2)],
    }
    back = cache.from_plain(json.loads(json.dumps(cache.to_plain(value))))
    for k in ("v", "mask", "n"):
        assert back[k].dtype == value[k].dtype and np.array_equal(back[k], value[k])
    assert back["x"] == value["x"] and back["z"] == value["z"] and back["none"] is None
    assert back["nested"][0][0] == np.pi and back["nested"][1] == [1, 2]
    with pytest.raises(TypeError):
        cache.to_plain({1: 2})
    with pytest.raises(TypeError):
        cache.to_plain(np.array(["a"]))


# ------------------------------------------------------------------ files not to be trusted


def _corrupt(path: Path, how: str) -> None:
    raw = path.read_bytes()
    head, _, payload = raw.partition(b"\n")
    header = json.loads(head)
    if how == "truncated":
        path.write_bytes(raw[: len(raw) // 2])
    elif how == "empty":
        path.write_bytes(b"")
    elif how == "a payload digit changed":
        i = payload.index(b"3")
        path.write_bytes(head + b"\n" + payload[:i] + b"4" + payload[i + 1 :])
    elif how == "not JSON":
        path.write_bytes(b"\x00\xff garbage\n{{{")
    elif how == "another key in the header":
        header["key"] = "0" * 64
        path.write_bytes(json.dumps(header).encode() + b"\n" + payload)
    elif how == "another format":
        header["format"] = "mgcosim-cache 0"
        path.write_bytes(json.dumps(header).encode() + b"\n" + payload)
    elif how == "a well-formed file the decoder rejects":
        bad = json.dumps({"value": "not a number"}).encode()
        import hashlib

        header["sha256"] = hashlib.sha256(bad).hexdigest()
        path.write_bytes(json.dumps(header).encode() + b"\n" + bad)
    else:
        raise AssertionError(how)


CORRUPTIONS = [
    "truncated",
    "empty",
    "a payload digit changed",
    "not JSON",
    "another key in the header",
    "another format",
    "a well-formed file the decoder rejects",
]


@pytest.mark.parametrize("how", CORRUPTIONS)
def test_a_corrupted_file_is_recomputed(cache_dir, how):
    def decode(d):
        if not isinstance(d["value"], float):
            raise ValueError("value must be a float")
        return d

    c = cache.ContentCache("test-corruption", decode=decode)
    calls = []

    def compute():
        calls.append(1)
        return {"value": 1 / 3}

    assert c.get_or_compute(("x", 1), compute) == {"value": 1 / 3}
    (path,) = list((cache_dir / "test-corruption").rglob("*.json"))
    _corrupt(path, how)
    c.clear_memory()
    assert c.get_or_compute(("x", 1), compute) == {"value": 1 / 3}
    assert len(calls) == 2 and c.stats["rejected"] == 1
    # the file was replaced by a good one: a new process reads it
    fresh = cache.ContentCache("test-corruption", decode=decode)
    assert fresh.get_or_compute(("x", 1), lambda: 1 / 0) == {"value": 1 / 3}
    assert fresh.stats["disk_hits"] == 1


def test_a_corrupted_operating_point_is_recomputed(mg, tops, cache_dir):
    first = builder.operating_point(mg, tops[4].closed)
    (path,) = list((cache_dir / "operating-point").rglob("*.json"))
    good = path.read_bytes()
    _corrupt(path, "a payload digit changed")
    builder._OP_CACHE.clear_memory()
    again = builder.operating_point(mg, tops[4].closed)
    assert builder._OP_CACHE.stats["rejected"] == 1
    assert np.array_equal(again.v, first.v) and np.array_equal(again.q_dg, first.q_dg)
    assert path.read_bytes() == good
    # a file with the right checksum but complex voltages stored as reals: rejected too
    head, _, payload = good.partition(b"\n")
    data = json.loads(payload)
    data["v"] = {"__array__": "<f8", "shape": [len(first.v)], "data": [1.0] * len(first.v)}
    import hashlib

    bad = json.dumps(data).encode()
    header = json.loads(head)
    header["sha256"] = hashlib.sha256(bad).hexdigest()
    path.write_bytes(json.dumps(header).encode() + b"\n" + bad)
    builder._OP_CACHE.clear_memory()
    assert np.array_equal(builder.operating_point(mg, tops[4].closed).v, first.v)
    assert builder._OP_CACHE.stats["rejected"] == 2


def test_disk_layer_off_and_unwritable(tmp_path, monkeypatch):
    monkeypatch.setenv("MGCOSIM_CACHE", "off")
    c = cache.ContentCache("test-off")
    assert cache.cache_dir() is None and c.path(c.key(1)) is None
    assert c.get_or_compute(1, lambda: [1.0]) == [1.0]
    monkeypatch.delenv("MGCOSIM_CACHE")
    blocked = tmp_path / "file"
    blocked.write_text("a file where the cache folder should be")
    monkeypatch.setenv("MGCOSIM_CACHE_DIR", str(blocked))
    c2 = cache.ContentCache("test-blocked")
    assert c2.get_or_compute(1, lambda: [2.0]) == [2.0]  # the run goes on, unsaved
    with pytest.raises(ValueError, match="cache name"):
        cache.ContentCache("Bad Name")


# ------------------------------------------------------------------ the FFC designs


def test_cached_design_is_the_python_control_design(mg, tops, cache_dir):
    """The coefficients the cache serves (from memory and from disk) are those of the
    python-control design of (28)-(29), bit for bit."""
    import control

    from orchestrator.analysis import mgmodel

    before, after = tops[3].closed, tops[4].closed
    got = ffc.design_coefficients(mg, before, after, 1, "network", 4, 0.2)
    with ffc._one_blas_thread():
        om = mgmodel.operation_model(mg, before, after, case=1)
        p, err = ffc.reduced_p(om, 4)
        ref = ffc.design(p, 0.2, "", "network", err)
    ffc._DESIGN_CACHE.clear_memory()
    from_disk = ffc.design_coefficients(mg, before, after, 1, "network", 4, 0.2)
    assert ffc._DESIGN_CACHE.stats["disk_hits"] == 1
    for c in (got, from_disk):
        assert c.p_reduction_error == err and c.dpl_inf == ref.dpl_inf
        for pairs, systems in ((c.S, ref.S), (c.H, ref.H)):
            assert len(pairs) == len(systems)
            for (num, den), tf in zip(pairs, systems, strict=True):
                assert isinstance(tf, control.TransferFunction)
                assert np.array_equal(num, tf.num[0][0]) and np.array_equal(den, tf.den[0][0])


_CHILD = textwrap.dedent(
    """
    import hashlib, json, sys
    from orchestrator.analysis import ffc
    from orchestrator.microgrid import builder, scenario
    scn = scenario.load(sys.argv[1]).with_changes(case=1)
    system = builder.build(scn, ffc.sets_for(scn))
    h = hashlib.sha256()
    for ev in system.events:
        h.update(repr((ev.time, ev.component, ev.variable, ev.value)).encode())
    print(json.dumps({
        "design": ffc._DESIGN_CACHE.stats,
        "operating_point": builder._OP_CACHE.stats,
        "norton": builder._NORTON_CACHE.stats,
        "events": h.hexdigest(),
        "start": repr([c.start for c in system.components]),
        "imported": sorted(m for m in ("control", "slycot", "pandapower", "scipy.signal")
                           if m in sys.modules),
    }))
    """
)


def test_a_second_process_reads_the_set_up_from_disk(tmp_path):
    """Two processes build the single-event system of case 1: the first computes the
    operating point, the Norton admittances and both FFC designs; the second computes
    nothing, imports neither python-control nor pandapower, and builds the same system."""
    env = dict(os.environ, MGCOSIM_CACHE_DIR=str(tmp_path / "cache"))
    env.pop("MGCOSIM_CACHE", None)

    def child():
        out = subprocess.run(
            [sys.executable, "-c", _CHILD, str(SINGLE_EVENT)],
            env=env,
            cwd=tmp_path,  # the installed package (python -c puts the cwd on sys.path)
            capture_output=True,
            text=True,
            timeout=600,
            check=True,
        )
        return json.loads(out.stdout.strip().splitlines()[-1])

    first, second = child(), child()
    print(json.dumps({"first": first["design"], "second": second["design"]}))
    assert first["design"]["misses"] == 2 and first["operating_point"]["misses"] >= 1
    assert "control" in first["imported"]
    for name in ("design", "operating_point", "norton"):
        assert second[name]["misses"] == 0 and second[name]["rejected"] == 0, name
        assert second[name]["disk_hits"] >= 1, name
    assert second["imported"] == []
    assert second["events"] == first["events"] and second["start"] == first["start"]
    assert "pandapower" not in first["imported"]  # the set-up needs no pandapower at all


_EDIT_CHILD = textwrap.dedent(
    """
    import json, sys
    import orchestrator
    from orchestrator.analysis import ffc
    from orchestrator.microgrid import builder, network
    assert orchestrator.__file__.startswith(sys.argv[1]), orchestrator.__file__
    mg = network.build_test_microgrid()
    tops = network.topologies(mg)
    builder.operating_point(mg, tops[3].closed)
    ffc.design_coefficients(mg, tops[3].closed, tops[4].closed, 1, "static")
    print(json.dumps({"operating_point": builder._OP_CACHE.stats,
                      "design": ffc._DESIGN_CACHE.stats}))
    """
)


def test_an_edit_of_a_module_of_the_network_package_recomputes_the_set_up(tmp_path):
    """The code digests cover the modules split off into packages: in a copy of the installed
    package whose orchestrator/microgrid/network/powerflow.py has one comment more, the
    operating point and the FFC design are computed again, where a process on an unedited
    copy reads both from the disk cache the first process wrote."""
    import orchestrator

    installed = Path(orchestrator.__file__).parent
    trees = {}
    for name in ("pristine", "edited"):
        trees[name] = tmp_path / name
        shutil.copytree(
            installed, trees[name] / "orchestrator", ignore=shutil.ignore_patterns("__pycache__")
        )
    module = trees["edited"] / "orchestrator" / "microgrid" / "network" / "powerflow.py"
    module.write_text(module.read_text() + "\n# an edit that changes no behaviour\n")

    def child(tree: Path) -> dict:
        env = dict(os.environ, MGCOSIM_CACHE_DIR=str(tmp_path / "cache"), PYTHONPATH=str(tree))
        for var in ("MGCOSIM_CACHE", "MGCOSIM_FMU_DIR"):
            env.pop(var, None)
        out = subprocess.run(
            [sys.executable, "-c", _EDIT_CHILD, str(tree)],
            env=env,
            cwd=tree,
            capture_output=True,
            text=True,
            timeout=600,
        )
        assert out.returncode == 0, out.stderr
        return json.loads(out.stdout.strip().splitlines()[-1])

    first, again, edited = (
        child(trees["pristine"]),
        child(trees["pristine"]),
        child(trees["edited"]),
    )
    print(json.dumps({"first": first, "again": again, "edited": edited}))
    for name in ("operating_point", "design"):
        assert first[name]["misses"] >= 1, name
        assert again[name]["misses"] == 0 and again[name]["disk_hits"] >= 1, name
        assert edited[name]["misses"] >= 1 and edited[name]["disk_hits"] == 0, name


def test_runs_in_one_process_share_the_set_up(cache_dir):
    scn = scenario.load(SINGLE_EVENT).with_changes(case=1)
    a = builder.build(scn, ffc.sets_for(scn))
    misses = (builder._OP_CACHE.stats["misses"], ffc._DESIGN_CACHE.stats["misses"])
    b = builder.build(scn.with_changes(communication__delay=0.1), ffc.sets_for(scn))
    assert (builder._OP_CACHE.stats["misses"], ffc._DESIGN_CACHE.stats["misses"]) == misses
    assert [c.start for c in a.components] == [c.start for c in b.components]


# ------------------------------------------------------------------ the modules' examples


@pytest.mark.parametrize("module", [cache, timeline])
def test_examples(module, monkeypatch):
    monkeypatch.delenv("MGCOSIM_TIMELINE", raising=False)
    res = doctest.testmod(module, optionflags=doctest.ELLIPSIS, verbose=False)
    assert res.attempted > 0 and res.failed == 0


def test_prepare_computes_each_design_once(cache_dir):
    """A sweep's parent prepares its runs: two model errors give two designs per operation;
    the repeated run and the other delay reuse them; a refused scenario is skipped."""
    base = scenario.load(SINGLE_EVENT).with_changes(case=1)
    runs = [
        base,
        base.with_changes(communication__delay=0.2),
        base.with_changes(ffc__error=0.4),
        base,
        base.with_changes(start_topology=("TSW4",), operations=base.operations[:1]),
    ]
    assert ffc.prepare(runs) == {"scenarios": 5, "refused": 1}
    assert ffc._DESIGN_CACHE.stats["misses"] == 2 * 2
    assert len(list((cache_dir / "ffc-design").rglob("*.json"))) == 4


def test_prepare_shares_the_designs_out_between_processes(cache_dir):
    """workers = 2: the first slice of the runs is prepared here, the rest in a spawned
    process; the designs of both reach the disk cache, each computed once, and the refused
    scenarios are counted where they are.  With fewer than two scenarios per process that
    differ in more than their link, one process does it all."""
    base = scenario.load(SINGLE_EVENT).with_changes(case=1)
    refused = {"start_topology": ("TSW4",), "operations": base.operations[:1]}
    runs = [
        base,
        base.with_changes(communication__delay=0.2),
        base.with_changes(**refused),
        base.with_changes(ffc__error=0.4),
        base.with_changes(ffc__error=0.4, communication__delay=0.1),
        base.with_changes(ffc__error=0.4, **refused),
    ]
    assert ffc.prepare(runs, workers=2) == {"scenarios": 6, "refused": 2}
    # here: e = 0 (two operations); the other process: e = 0.4
    assert ffc._DESIGN_CACHE.stats["misses"] == 2
    assert len(list((cache_dir / "ffc-design").rglob("*.json"))) == 4
    builder.build(runs[3], ffc.sets_for(runs[3]))  # found on disk, not designed again
    assert ffc._DESIGN_CACHE.stats["misses"] == 2
    # three that differ in more than their link: one process
    more = [base.with_changes(ffc__error=0.2), base.with_changes(ffc__error=0.2, **refused)]
    assert ffc.prepare(runs[:2] + more, workers=2) == {"scenarios": 4, "refused": 1}
    assert ffc._DESIGN_CACHE.stats["misses"] == 2 + 2  # e = 0.2 designed here
    for bad in (0, 1.5, True):
        with pytest.raises(ValueError, match=f"workers = {bad!r} must be a positive integer"):
            ffc.prepare(runs, workers=bad)
