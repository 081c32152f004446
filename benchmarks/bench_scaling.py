"""How the cost of a run grows with the feeder: Network solve and whole co-simulation per step.

Usage::

    PYTHONPATH=. python benchmarks/bench_scaling.py [--stop 1.0] [--sizes 1000 5000]

Feeders (one run each, in this order): the IEEE 37-node test microgrid (35 nodes), the
shipped mv_oberrhein microgrid (177 nodes) and synthetic radial feeders built here
(``synthetic_feeder.py``: 20 kV, a DG every 50 buses, one tie per 100 buses) of the sizes
given.  Each run: case 2, the default step h = 0.5 ms, ``--stop`` seconds of simulated time,
one tie closing at half the time (the Network refactors its admittance matrix), recording
the COI frequency only; the compiled engine.

Printed per feeder: buses, DGs, the Network's time per communication step (its doStep and
output reads, from the core's FMU-call profile, less the clock's own cost), the whole
co-simulation's wall time per step (the stepping loop of the fastest of three profiled runs,
less the profile's clock reads; instantiation is set-up) and its real-time factor, and the
time inside each kind of FMU and in the core; then the
exponent b of cost ~ buses^b fitted (least squares in log-log) over the feeders, for the
Network and for the whole step.  Targets: b <= 1.2, the 1000-bus feeder >= 10x
faster than real time.  Set-up (building the system, compiling FMUs for a new size: cached
after the first time) is printed apart and not part of the per-step figures.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from orchestrator.cosim.files import loads_toml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).parent))
warnings.filterwarnings("ignore")

from synthetic_feeder import synthetic_feeder  # noqa: E402

from orchestrator.cosim import core  # noqa: E402
from orchestrator.microgrid import builder, scenario  # noqa: E402


def _write_feeder(n: int, folder: Path) -> Path:
    """A synthetic feeder as a pandapower JSON file and its microgrid file."""
    import pandapower as pp

    net, doc = synthetic_feeder(n)
    pp.to_json(net, str(folder / f"syn{n}.json"))
    lines = [
        f'name = "{doc["name"]}"',
        "[network]",
        f'file = "syn{n}.json"',
        "zip = [1.4, -2.0, 1.6]",
    ]
    for d in doc["dg"]:
        lines += ["[[dg]]"] + [f"{k} = {v!r}".replace("'", '"') for k, v in d.items()]
        if d["kind"] == "IG":  # Table II's filter in pu on the rating (as the examples)
            zb = 20.0**2 / d["s_rated_mva"]
            lines.append(f"parameters = {{ L_f = {0.2536182 * zb / (2 * math.pi * 50)}, "
                         f"R_f = {0.0164149 * zb} }}")  # fmt: skip
    for s in doc["switch"]:
        lines += ["[[switch]]", f'name = "{s["name"]}"', f'kind = "{s["kind"]}"']
    for a in doc["area"]:
        lines += ["[[area]]", f'name = "{a["name"]}"', f"buses = {a['buses']!r}".replace("'", '"')]
    path = folder / f"syn{n}.toml"
    path.write_text("\n".join(lines) + "\n")
    loads_toml(path.read_text())  # it parses
    return path


def _scenario(microgrid: str, tie: str, stop: float) -> scenario.Scenario:
    t = round(stop / 2 / scenario.DEFAULT_STEP) * scenario.DEFAULT_STEP
    return scenario.Scenario.from_dict(
        {
            "name": "scaling",
            "case": 2,
            "stop_time": stop,
            "microgrid": microgrid,
            "decimation": 20,
            "record": ["sup.f_coi"],
            "operation": [{"time": t, "switch": tie, "action": "close", "ffc": False}],
        }
    )


def measure(label: str, scn: scenario.Scenario) -> dict:
    t0 = time.perf_counter()
    system = builder.build(scn, None)
    setup = time.perf_counter() - t0
    model = system.model
    master = builder.make_master(system, scn)
    master.profile = True
    loops = []
    for _ in range(3):  # the fastest of three runs (a noisy machine only slows runs down)
        res = master.run(scn.stop_time, system.events)
        if not res.ok:
            raise RuntimeError(f"{label}: {res.error}")
        prof = res.profile
        # the stepping loop's wall time less the clock reads of the profile itself
        loops.append(prof["loop_wall_s"] - prof["calls"] * prof["timer_s"])
        if loops[-1] == min(loops):
            best = prof
    prof = best
    timer = prof["timer_s"]
    steps = res.steps
    # time inside the FMU calls by unit kind (the clock's own cost taken off)
    by_kind: dict[str, float] = {}
    for unit, kinds in prof["units"].items():
        kind = {"net": "network", "sup": "supervisor"}.get(unit, unit.rstrip("0123456789"))
        by_kind[kind] = by_kind.get(kind, 0.0) + sum(
            sec - calls * timer for sec, calls in kinds.values()
        )
    net_s = by_kind["network"]
    loop = min(loops)
    return {
        "label": label,
        "buses": len(model.nodes),
        "dgs": len(model.dgs),
        "net_us": net_s / steps * 1e6,
        "step_us": loop / steps * 1e6,
        "rt": scn.stop_time / loop,
        "setup_s": setup,
        "steps": steps,
        "by_kind_us": {k: v / steps * 1e6 for k, v in by_kind.items()},
        "loop_us": loop / steps * 1e6,
    }


def fit(x, y) -> float:
    b, _ = np.polyfit(np.log(x), np.log(y), 1)
    return float(b)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--stop", type=float, default=1.0, help="simulated seconds per run")
    ap.add_argument("--sizes", type=int, nargs="*", default=[1000, 5000])
    args = ap.parse_args(argv)
    if not core.library_path().is_file():
        print(f"the compiled core is not built ({core.library_path()})", file=sys.stderr)
        return 2
    h_ms = scenario.DEFAULT_STEP * 1e3
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; h = {h_ms:g} ms, "
          f"{args.stop:g} s per run, compiled engine")  # fmt: skip
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        runs = [
            ("IEEE 37 test microgrid", _scenario("", "TSW4", args.stop)),
            ("mv_oberrhein", _scenario(str(ROOT / "scenarios/feeders/mv_oberrhein.toml"),
                                       "Switch_14", args.stop)),
        ]  # fmt: skip
        for n in args.sizes:
            runs.append(
                (f"synthetic {n}", _scenario(str(_write_feeder(n, Path(tmp))), "TIE0", args.stop))
            )
        for label, scn in runs:
            r = measure(label, scn)
            rows.append(r)
            print(
                f"{r['label']:24s} {r['buses']:6d} buses {r['dgs']:4d} DGs   network "
                f"{r['net_us']:8.2f} us/step   whole step {r['step_us']:8.2f} us   "
                f"{r['rt']:7.1f} x real time   (set-up {r['setup_s']:.2f} s)",
                flush=True,
            )
            kinds = ", ".join(f"{k} {v:.2f}" for k, v in sorted(r["by_kind_us"].items()))
            core_us = r["loop_us"] - sum(r["by_kind_us"].values())
            # the clock's cost per call is an estimate: a small negative rest means ~0
            own = f"{core_us:.2f}" if core_us > 0 else f"~0 ({core_us:.2f}, clock estimate)"
            print(f"{'':24s} inside the FMUs (us/step): {kinds}; the core's own: {own}")
    buses = [r["buses"] for r in rows]
    b_net = fit(buses, [r["net_us"] for r in rows])
    b_all = fit(buses, [r["step_us"] for r in rows])
    print(f"cost ~ buses^b: network b = {b_net:.3f}, whole step b = {b_all:.3f} (target <= 1.2)")
    k1000 = [r for r in rows if r["buses"] == 1000]
    if k1000:
        print(f"1000-bus feeder: {k1000[0]['rt']:.1f} x faster than real time (target >= 10)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
