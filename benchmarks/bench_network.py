"""Cost of the Network FMU's solve at the default communication step (raw fmi2 calls).

Usage::

    MGCOSIM_FMU_DIR=<dir with the FMUs> PYTHONPATH=. python benchmarks/bench_network.py \
        [--n 2000] [--no-replay]

Figures (median of n repetitions of raw ctypes calls with preallocated buffers, so the
Python-side cost is the same in every row):

* "call overhead": set the DG Norton currents to the values they already have and read
  every Real output.  Nothing is solved (the inputs did not change); this is the cost of the
  two fmi2 calls from Python, which a compiled master does not pay.  It is measured right
  after each solve (the same calls again), so both figures see the same machine load;
* "solve": change the Norton currents (by a random 1e-4 of their values: a change as from
  one step to the next, but not a smooth one, so that the solver's extrapolated start does
  not help) and read every output; "solve only" is that minus the call overhead;
* "solve, new topology": toggle a switch (Y rebuilt, Jacobian refactorized) and read;
* "doStep h with changed inputs + read outputs": the full per-step cost for a master;
* "replay": the Network inputs of real runs, case 2 at the default step ``DEFAULT_STEP``,
  recorded by the master first, then fed to a fresh Network instance step by step (set the
  inputs, apply the switch events, read every output, doStep): the single-event scenario's
  first operation (TSW4 closes) moved to 0.5 s, stopped at 1.5 s; and the restoration
  scenario from 9.5 to 12 s (TSW1 closes at 10 s; the RegD load variation and the PV change
  ``load_scale`` and ``P_pv`` at every step).  Median, mean and 90th percentile of the
  per-step cost, minus the call overhead.

* "scaling" (``--scaling``): Network FMUs built for larger feeders (``--dim N_NODE=...``),
  made of copies of the test microgrid joined in a binary tree (each copy's loads divided by
  the number of copies; in the copies the tie segments conduct, so each adds four loops; the
  switches, DGs, areas and PV sites are the first copy's); the DG currents follow a smooth
  trajectory (the start currents turning at 0.3 Hz off f0 with a 1 % ripple) and each step
  sets them and reads every output.  Per size: instantiation (reading the file and planning
  the sparse factorization), the solve per step and per node, a topology change.

Every fmi2 call's status is checked: a status other than fmi2OK stops the benchmark with the
call, the time and the message the FMU logged.
"""

from __future__ import annotations

import argparse
import ctypes
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from fmi_driver import OK, Driver  # noqa: E402
from fmpy import platform as FMI_PLATFORM  # noqa: E402

from orchestrator.cosim import fmus  # noqa: E402
from orchestrator.microgrid import builder, scenario  # noqa: E402
from orchestrator.microgrid import network as nw  # noqa: E402
from orchestrator.microgrid.scenario import DEFAULT_STEP, Operation  # noqa: E402

T_OP, STOP = 0.5, 1.5
RESTORATION_FROM, RESTORATION_STOP = 9.5, 12.0
N_SETS = 64


class FmiError(RuntimeError):
    """An fmi2 call returned a status other than fmi2OK."""


def check(d: Driver, status: int, call: str) -> None:
    """Raise :class:`FmiError` unless ``status`` is fmi2OK.

    Parameters
    ----------
    d : Driver
        The instance (its last logged message goes into the error).
    status : int
        The fmi2Status the call returned.
    call : str
        What was called (for the message).
    """
    if status != OK:
        raise FmiError(f"{call} returned status {status}: {d.last_error()}")


def _median_us(fn, n: int) -> float:
    times = []
    for k in range(n):
        t0 = time.perf_counter_ns()
        fn(k)
        times.append(time.perf_counter_ns() - t0)
    return statistics.median(times) / 1e3


def recorded_inputs(name: str, t_op: float | None, stop: float):
    """The Network's start values, switch events and inputs in a run of a shipped scenario.

    Parameters
    ----------
    name : str
        The scenario file's stem (``scenarios/<name>.toml``), run in case 2 at the default
        step.
    t_op : float or None
        Move the first operation there and leave the others out (None: keep them).
    stop : float
        Stop time in s.

    Returns
    -------
    start : dict
        Start values of the ``net`` component.
    events : list of (float, str, bool)
        Time, switch variable and value of each switch event.
    times : numpy.ndarray
        Communication points.
    inputs : dict of str to numpy.ndarray
        ``I_re[k]``, ``I_im[k]``, ``load_scale``, ``P_pv[k]`` at every communication point.
    """
    base = scenario.load(ROOT / "scenarios" / f"{name}.toml")
    ops = tuple(o for o in base.operations if o.time < stop)
    if t_op is not None:
        first = base.operations[0]
        ops = (Operation(time=t_op, switch=first.switch, action=first.action, ffc=first.ffc),)
    n_dg, n_pv = 8, 4
    names = [f"I_{p}[{k + 1}]" for p in ("re", "im") for k in range(n_dg)]
    names += ["load_scale"] + [f"P_pv[{k + 1}]" for k in range(n_pv)]
    scn = base.with_changes(
        case=2,
        stop_time=stop,
        operations=ops,
        step=DEFAULT_STEP,
        decimation=1,
        record=tuple(f"net.{x}" for x in names),
    )
    system = builder.build(scn)
    start = next(c.start for c in system.components if c.name == "net")
    events = [(e.time, e.variable, e.value) for e in system.events if e.component == "net"]
    res = builder.build_and_run(scn)
    if not res.ok:
        raise RuntimeError(f"the recorded run failed: {res.error}")
    return (
        start,
        events,
        res.data.index.to_numpy(),
        {x: res.data[f"net.{x}"].to_numpy() for x in names},
    )


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print its figures.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        0 on success (an fmi2 error raises :class:`FmiError`).
    """
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=2000, help="repetitions per figure")
    ap.add_argument("--no-replay", dest="replay", action="store_false", help="skip the replay")
    ap.add_argument(
        "--scaling",
        type=int,
        nargs="*",
        default=None,
        help="also time feeders of these many copies of the test microgrid (e.g. 1 10 40 143)",
    )
    args = ap.parse_args(argv)
    h = DEFAULT_STEP

    path = fmus.fmu_path("Network")
    d = Driver(path)
    if not d.ok:
        raise FmiError(f"fmi2Instantiate failed: {d.messages}")
    check(d, d.init({}), "initialization")
    md = d.md
    raw, c = d.raw, d.c
    n_dg = sum(1 for v in md.modelVariables if v.name.startswith("I_re["))
    in_names = [f"I_re[{k + 1}]" for k in range(n_dg)] + [f"I_im[{k + 1}]" for k in range(n_dg)]
    out_names = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    in_vr = (ctypes.c_uint * len(in_names))(*[d.vr[x] for x in in_names])
    out_vr = (ctypes.c_uint * len(out_names))(*[d.vr[x] for x in out_names])
    out = (ctypes.c_double * len(out_names))()
    start = [float(d.var[x].start) for x in in_names]
    # 64 input sets, each current off its start value by a random 1e-4 (relative): from one
    # set to the next the change is not smooth, so neither extrapolated start helps
    rng = np.random.default_rng(1)
    vals = [
        (ctypes.c_double * len(in_names))(
            *[
                s * (1 + 1e-4 * u)
                for s, u in zip(start, rng.uniform(-1, 1, len(start)), strict=True)
            ]
        )
        for k in range(N_SETS)
    ]
    sw_vr = (ctypes.c_uint * 1)(d.vr["sw[8]"])  # TSW1
    sw_val = [(ctypes.c_int * 1)(0), (ctypes.c_int * 1)(1)]
    it_vr = (ctypes.c_uint * 2)(d.vr["n_iter"], d.vr["n_factor"])
    it = (ctypes.c_int * 2)()
    n_in, n_out = len(in_names), len(out_names)
    set_real, get_real, do_step = raw["fmi2SetReal"], raw["fmi2GetReal"], raw["fmi2DoStep"]
    set_bool, get_int = raw["fmi2SetBoolean"], raw["fmi2GetInteger"]
    t = [0.0]

    # the status of every call is checked; the checks cost the same in every row
    def solve(k):
        check(d, set_real(c, in_vr, n_in, vals[k % N_SETS]), "fmi2SetReal")
        check(d, get_real(c, out_vr, n_out, out), "fmi2GetReal")

    def solve_topology(k):
        check(d, set_bool(c, sw_vr, 1, sw_val[k % 2]), "fmi2SetBoolean")
        check(d, get_real(c, out_vr, n_out, out), "fmi2GetReal")

    def step_changed(k):
        check(d, set_real(c, in_vr, n_in, vals[k % N_SETS]), "fmi2SetReal")
        check(d, do_step(c, t[0], h, 1), f"fmi2DoStep at t = {t[0]:.6f}")
        t[0] += h
        check(d, get_real(c, out_vr, n_out, out), "fmi2GetReal")

    def step_only(k):
        check(d, do_step(c, t[0], h, 1), f"fmi2DoStep at t = {t[0]:.6f}")
        t[0] += h

    for k in range(50):  # warm up
        solve(k)
    iters = []
    for k in range(21):
        solve(k)
        check(d, get_int(c, it_vr, 2, it), "fmi2GetInteger")
        iters.append(it[0])
    res = {}
    t_solve, t_same = [], []
    for k in range(args.n):  # alternating: both see the same conditions
        t0 = time.perf_counter_ns()
        solve(k)
        t1 = time.perf_counter_ns()
        check(d, set_real(c, in_vr, n_in, vals[k % N_SETS]), "fmi2SetReal")
        check(d, get_real(c, out_vr, n_out, out), "fmi2GetReal")
        t_solve.append(t1 - t0)
        t_same.append(time.perf_counter_ns() - t1)
    overhead = statistics.median(t_same) / 1e3
    changed = statistics.median(t_solve) / 1e3
    res["call overhead: same inputs set again, outputs read (no solve)"] = overhead
    res["solve: DG currents changed, outputs read"] = changed
    res["  solve only (minus the call overhead)"] = changed - overhead
    res["solve, new topology (a switch toggled)"] = _median_us(solve_topology, args.n // 4)
    check(d, set_bool(c, sw_vr, 1, sw_val[0]), "fmi2SetBoolean")
    res[f"doStep h = {h * 1e3:g} ms with changed inputs + outputs read"] = _median_us(
        step_changed, args.n
    )
    res[f"doStep h = {h * 1e3:g} ms, inputs unchanged"] = _median_us(step_only, args.n)
    print(f"Network FMU {path}")
    print(
        f"{n_out} real outputs, {n_in} real inputs changed per solve; median of {args.n} "
        f"calls (raw ctypes, preallocated buffers, every status checked)"
    )
    for k, v in res.items():
        print(f"  {k:58s} {v:8.2f} us")
    print(f"  linear solves per solve (DG currents changed): median {statistics.median(iters):g}")
    check(d, raw["fmi2Terminate"](c), "fmi2Terminate")
    d.free()

    if args.replay:
        replay(args, path, h, "single_event", T_OP, STOP, 0.0)
        replay(args, path, h, "restoration", None, RESTORATION_STOP, RESTORATION_FROM)
    if args.scaling:
        scaling(args.scaling, min(args.n, 1000))
    return 0


def replay(args, path, h: float, name: str, t_op, stop: float, t_from: float) -> None:
    """Feed a recorded run's Network inputs to a fresh instance and time every step from
    ``t_from`` on (the steps before bring the instance to the recorded state untimed)."""
    t_rec = time.perf_counter()
    start, events, times, cur = recorded_inputs(name, t_op, stop)
    t_rec = time.perf_counter() - t_rec
    d = Driver(path)
    if not d.ok:
        raise FmiError(f"fmi2Instantiate failed: {d.messages}")
    check(d, d.init(start), "initialization")
    raw, c = d.raw, d.c
    names = list(cur)
    in_vr = (ctypes.c_uint * len(names))(*[d.vr[x] for x in names])
    out_names = [
        v.name for v in d.md.modelVariables if v.causality == "output" and v.type == "Real"
    ]
    out_vr = (ctypes.c_uint * len(out_names))(*[d.vr[x] for x in out_names])
    out = (ctypes.c_double * len(out_names))()
    rows = np.column_stack([cur[x] for x in names])
    bufs = [(ctypes.c_double * len(names))(*row) for row in rows]
    it_vr = (ctypes.c_uint * 2)(d.vr["n_iter"], d.vr["n_factor"])
    it = (ctypes.c_int * 2)()
    set_real, get_real, do_step = raw["fmi2SetReal"], raw["fmi2GetReal"], raw["fmi2DoStep"]
    set_bool, get_int = raw["fmi2SetBoolean"], raw["fmi2GetInteger"]
    sw = {}
    for te, var, val in events:
        sw.setdefault(int(round(te / h)), []).append(((ctypes.c_uint * 1)(d.vr[var]), val))
    cost, over, n_iter, n_fac = [], [], [], []
    t = float(times[0])
    for k in range(len(times)):
        t0 = time.perf_counter_ns()
        for vr, val in sw.get(k, ()):
            check(d, set_bool(c, vr, 1, (ctypes.c_int * 1)(int(val))), "fmi2SetBoolean")
        check(d, set_real(c, in_vr, len(names), bufs[k]), f"fmi2SetReal at t = {t:.6f}")
        check(d, get_real(c, out_vr, len(out_names), out), f"fmi2GetReal at t = {t:.6f}")
        t1 = time.perf_counter_ns()
        # the same calls again: nothing changed, nothing is solved (the call overhead, measured
        # step by step under the same conditions)
        check(d, set_real(c, in_vr, len(names), bufs[k]), f"fmi2SetReal at t = {t:.6f}")
        check(d, get_real(c, out_vr, len(out_names), out), f"fmi2GetReal at t = {t:.6f}")
        t2 = time.perf_counter_ns()
        check(d, get_int(c, it_vr, 2, it), "fmi2GetInteger")
        if t >= t_from - 1e-9:
            n_iter.append(it[0])
            n_fac.append(it[1])
            cost.append(t1 - t0)
            over.append(t2 - t1)
        if k + 1 < len(times):
            check(d, do_step(c, t, h, 1), f"fmi2DoStep at t = {t:.6f}")
            t = float(times[k + 1])
    overhead = statistics.median(over) / 1e3
    check(d, raw["fmi2Terminate"](c), "fmi2Terminate")
    d.free()
    cost_us = np.array(cost) / 1e3 - overhead
    n_iter = np.array(n_iter)
    ops = ", ".join(f"{var} -> {int(val)} at {te:g} s" for te, var, val in events) or "none"
    print(
        f"replay {name}: {len(cost)} steps of h = {h * 1e3:g} ms from {t_from:g} to {stop:g} s "
        f"(switch events: {ops}; load_scale {np.min(cur['load_scale']):.4f} to "
        f"{np.max(cur['load_scale']):.4f}), case 2, recorded by the master in {t_rec:.1f} s"
    )
    print(f"  call overhead (same inputs, outputs read)                  {overhead:8.2f} us")
    print(
        f"  solve only per step: median {np.median(cost_us):.2f} us, mean {np.mean(cost_us):.2f} "
        f"us, p90 {np.percentile(cost_us, 90):.2f} us, max {np.max(cost_us):.1f} us"
    )
    print(
        f"  linear solves per step: median {np.median(n_iter):g}, mean {np.mean(n_iter):.2f}, "
        f"max {np.max(n_iter)}; factorizations: {int(np.sum(n_fac))}"
    )


def copies_feeder(k: int) -> nw.NetworkModel:
    """k copies of the test microgrid joined in a binary tree (see the module docstring).

    Parameters
    ----------
    k : int
        Number of copies (k = 1: the test microgrid itself).

    Returns
    -------
    orchestrator.microgrid.network.NetworkModel
    """
    mg = nw.build_test_microgrid()
    if k == 1:
        return mg
    switched = {sw.branch for sw in mg.switches}
    nodes, branches = list(mg.nodes), list(mg.branches)
    root = mg.dgs[0].node  # every copy hangs from the node of its parent copy's first DG
    link = next(b for b in mg.branches if b.in_service and b.name not in switched)
    nodes = [replace(n, p0=n.p0 / k, q0=n.q0 / k) for n in mg.nodes]
    for c in range(1, k):
        nodes += [replace(n, id=f"{n.id}.{c}", p0=n.p0 / k, q0=n.q0 / k) for n in mg.nodes]
        for b in mg.branches:
            branches.append(
                replace(
                    b,
                    name=f"{b.name}.{c}",
                    from_node=f"{b.from_node}.{c}",
                    to_node=f"{b.to_node}.{c}",
                )
            )
        parent = "" if (c - 1) // 2 == 0 else f".{(c - 1) // 2}"
        branches.append(
            nw.Branch(f"J{c}", f"{root}{parent}", f"{root}.{c}", link.r, link.x, link.b)
        )
    return replace(mg, name=f"copies{k}", nodes=nodes, branches=branches)


def build_network_fmu(model: nw.NetworkModel, folder: Path) -> Path:
    """A Network FMU for ``model``'s sizes, built from the source tree with gcc.

    Parameters
    ----------
    model : orchestrator.microgrid.network.NetworkModel
    folder : Path
        Work folder (created).

    Returns
    -------
    Path
        The .fmu file.
    """
    src = ROOT / "fmus"
    gen, stage = folder / "gen", folder / "stage"
    dims = {"N_NODE": len(model.nodes)}
    cmd = [sys.executable, str(src / "codegen.py"), str(src / "Network" / "model.toml"), str(gen)]
    cmd += [a for k, v in dims.items() for a in ("--dim", f"{k}={v}")]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    so = stage / "binaries" / FMI_PLATFORM / "Network.so"
    so.parent.mkdir(parents=True, exist_ok=True)
    common = [src / "common" / f for f in ("runtime.c", "fmi2Functions.c")]
    sources = [*common, *sorted((src / "Network").glob("*.c"))]
    inc = [gen, src / "Network", src / "common", src / "common" / "fmi2"]
    subprocess.run(
        ["gcc", "-shared", "-fPIC", "-O3", "-DNDEBUG", "-fvisibility=hidden"]
        + [a for p in inc for a in ("-I", str(p))]
        + [str(x) for x in sources]
        + ["-o", str(so), "-lm"],
        check=True,
        capture_output=True,
    )
    shutil.copy(gen / "modelDescription.xml", stage / "modelDescription.xml")
    nw.write_resource(model, stage / "resources" / "network.txt")
    fmu = folder / "Network.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as zf:
        for q in sorted(stage.rglob("*")):
            if q.is_file():
                zf.write(q, q.relative_to(stage).as_posix())
    return fmu


def time_feeder(model: nw.NetworkModel, fmu: Path, n: int) -> dict:
    """Instantiate one feeder's Network FMU and time its solve (see the module docstring).

    Parameters
    ----------
    model : orchestrator.microgrid.network.NetworkModel
    fmu : Path
        Its Network FMU (:func:`build_network_fmu`).
    n : int
        Steps of the smooth trajectory.

    Returns
    -------
    dict
        ``instantiate`` (s), ``solve``, ``topology``, ``overhead`` (us), ``iters`` (median
        linear solves per step), ``n_lu`` (blocks of the LU factors).
    """
    t0 = time.perf_counter()
    d = Driver(fmu)
    t_inst = time.perf_counter() - t0
    if not d.ok:
        raise FmiError(f"fmi2Instantiate failed: {d.messages}")
    check(d, d.init({}), "initialization")
    raw, c = d.raw, d.c
    n_dg = len(model.dgs)
    names = [f"I_{p}[{j + 1}]" for p in ("re", "im") for j in range(n_dg)]
    in_vr = (ctypes.c_uint * len(names))(*[d.vr[x] for x in names])
    outs = [v.name for v in d.md.modelVariables if v.causality == "output" and v.type == "Real"]
    out_vr = (ctypes.c_uint * len(outs))(*[d.vr[x] for x in outs])
    out = (ctypes.c_double * len(outs))()
    i0 = np.array([float(d.var[f"I_re[{j + 1}]"].start) for j in range(n_dg)])
    i0 = i0 + 1j * np.array([float(d.var[f"I_im[{j + 1}]"].start) for j in range(n_dg)])
    h = DEFAULT_STEP
    bufs = []
    for j in range(n):
        t = j * h
        i = i0 * np.exp(2j * np.pi * 0.3 * t) * (1 + 0.01 * np.sin(2 * np.pi * 2.0 * t))
        bufs.append((ctypes.c_double * len(names))(*np.concatenate([i.real, i.imag])))
    set_real, get_real, get_int = raw["fmi2SetReal"], raw["fmi2GetReal"], raw["fmi2GetInteger"]
    it_vr = (ctypes.c_uint * 2)(d.vr["n_iter"], d.vr["n_lu"])
    it = (ctypes.c_int * 2)()
    cost, iters = [], []
    for j in range(n):
        t0 = time.perf_counter_ns()
        check(d, set_real(c, in_vr, len(names), bufs[j]), "fmi2SetReal")
        check(d, get_real(c, out_vr, len(outs), out), "fmi2GetReal")
        cost.append(time.perf_counter_ns() - t0)
        check(d, get_int(c, it_vr, 2, it), "fmi2GetInteger")
        iters.append(it[0])
    n_lu = it[1]
    last = bufs[-1]

    def same(_):
        check(d, set_real(c, in_vr, len(names), last), "fmi2SetReal")
        check(d, get_real(c, out_vr, len(outs), out), "fmi2GetReal")

    overhead = _median_us(same, n)
    sw_vr = (ctypes.c_uint * 1)(d.vr["sw[8]"])
    sw_val = [(ctypes.c_int * 1)(0), (ctypes.c_int * 1)(1)]

    def toggle(j):
        check(d, raw["fmi2SetBoolean"](c, sw_vr, 1, sw_val[j % 2]), "fmi2SetBoolean")
        check(d, get_real(c, out_vr, len(outs), out), "fmi2GetReal")

    topo = _median_us(toggle, max(20, n // 10)) - overhead
    check(d, raw["fmi2Terminate"](c), "fmi2Terminate")
    d.free()
    return {
        "instantiate": t_inst,
        "solve": statistics.median(cost) / 1e3 - overhead,
        "topology": topo,
        "overhead": overhead,
        "iters": statistics.median(iters),
        "n_lu": n_lu,
    }


def scaling(copies: list[int], n: int) -> None:
    """Time the solve on feeders of several sizes and print the table."""
    print(f"scaling: feeders of k copies of the test microgrid, {n} steps each")
    print(
        f"  {'k':>4} {'nodes':>6} {'branches':>8} {'LU blocks':>9} {'instantiate':>12} "
        f"{'solve/step':>11} {'per node':>9} {'new topology':>13} {'lin. solves':>11} "
        f"{'overhead':>9}"
    )
    with tempfile.TemporaryDirectory() as tmp:
        for k in copies:
            model = copies_feeder(k)
            r = time_feeder(model, build_network_fmu(model, Path(tmp) / f"k{k}"), n)
            nn, nb = len(model.nodes), len(model.branches)
            print(
                f"  {k:>4} {nn:>6} {nb:>8} {r['n_lu']:>9} {r['instantiate'] * 1e3:9.1f} ms "
                f"{r['solve']:8.2f} us {r['solve'] / nn * 1e3:6.1f} ns {r['topology']:10.1f} us "
                f"{r['iters']:>11g} {r['overhead']:6.2f} us"
            )


if __name__ == "__main__":
    raise SystemExit(main())
