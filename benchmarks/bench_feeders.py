"""The standard feeders as microgrids: a run of cases 1 and 2 of each, and its df_pk.

Usage::

    python benchmarks/bench_feeders.py [--stop 20] [--only case33bw cigre_lv ...]

Feeders: every microgrid file of ``scenarios/feeders/`` (one per distribution network of
``pandapower.networks``, docs/feeders.md).  Each run: ``--stop`` seconds of simulated time at
the default step h = 0.5 ms, the compiled engine, recording the COI frequency; the restoring
operation is the file's first ``[[switch]]`` that is open at t = 0 (the tie that restores
the faulted area), closed at 5 s; case 1 (FFCs on that operation) and case 2 (no FFC).

Printed per feeder: buses (nodes of the island), DGs, the load the tie restores (the change
of the total DG output between the two topologies' shared power flows, in % of the DG
ratings), df_pk (peak-to-peak of the COI frequency over the whole run, in mHz) of case 1
and of case 2, the FFC's cut of df_pk, and
the wall time of both runs together (set-up included: the power flow, the FFC design and,
for a feeder's first run, compiling its Network and Supervisor FMUs, cached afterwards).
A run that fails prints its error in place of the figures; the script's exit code is then 1.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FEEDERS = ROOT / "scenarios" / "feeders"
warnings.filterwarnings("ignore")

from orchestrator.analysis import ffc  # noqa: E402
from orchestrator.microgrid import builder, feeder, metrics, scenario  # noqa: E402

T_OP = 5.0


def microgrid_files() -> list[Path]:
    """The microgrid files of scenarios/feeders/ (the scenarios beside them have none)."""
    return sorted(p for p in FEEDERS.glob("*.toml") if "[network]" in p.read_text())


def restoring_tie(mg: feeder.Microgrid) -> str:
    """The file's first [[switch]] open at t = 0."""
    names = [s.name for s in mg.model.switches]
    start = dict(zip(names, mg.model.initial_switch_states(), strict=True))
    for sid in mg.switch_ids:
        if not start[sid]:
            return sid
    raise ValueError(f"{mg.model.name}: no [[switch]] is open at t = 0")


def run_cases(path: Path, stop: float) -> dict:
    """Cases 1 and 2 of one feeder: df_pk of each (Hz) and the wall time of both."""
    t0 = time.perf_counter()
    mg = feeder.load(path)
    tie = restoring_tie(mg)
    model = mg.model
    before = model.initial_switch_states()
    k = [s.name for s in model.switches].index(tie)
    after = tuple(c or j == k for j, c in enumerate(before))
    p = [float(sum(builder.operating_point(model, st).p_dg)) for st in (before, after)]
    s_dg = sum(d.s_rated_mva for d in model.dgs) / model.s_base_mva  # (pu)
    out = {"buses": len(model.nodes), "dgs": len(model.dgs), "tie": tie}
    out["dp"] = (p[1] - p[0]) / s_dg
    for case in (1, 2):
        scn = scenario.Scenario.from_dict(
            {
                "name": f"{path.stem}_case{case}",
                "case": case,
                "stop_time": stop,
                "microgrid": str(path),
                "record": ["sup.df"],
                "operation": [{"time": T_OP, "switch": tie, "action": "close"}],
            }
        )
        r = ffc.run_with_ffcs(scn)
        if not r.ok:
            raise RuntimeError(f"case {case}: {r.error}")
        out[case] = metrics.compute(r.data, f0=mg.model.f_hz, operations=[T_OP])["df_pk"]
    out["wall_s"] = time.perf_counter() - t0
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--stop", type=float, default=20.0, help="simulated time per run [s]")
    ap.add_argument("--only", nargs="*", help="feeder file stems (default: all)")
    args = ap.parse_args(argv)
    files = microgrid_files()
    if args.only:
        unknown = sorted(set(args.only) - {p.stem for p in files})
        if unknown:
            ap.error(f"no microgrid file {', '.join(unknown)} in {FEEDERS}")
        files = [p for p in files if p.stem in args.only]
    print(f"{len(files)} feeders, {args.stop:g} s each, tie closing at {T_OP:g} s")
    head = (
        f"{'feeder':<38} {'buses':>5} {'DGs':>3} {'dP %S':>6} {'df_pk c1 mHz':>12} "
        f"{'df_pk c2 mHz':>12} "
        f"{'cut':>6} {'wall s':>7}"
    )
    print(head)
    print("-" * len(head))
    failed = 0
    t_all = time.perf_counter()
    for path in files:
        try:
            r = run_cases(path, args.stop)
        except Exception as exc:  # a failed feeder is a row of the table, not the end of it
            failed += 1
            print(f"{path.stem:<38} FAILED: {type(exc).__name__}: {exc}", flush=True)
            continue
        cut = 1 - r[1] / r[2]
        print(
            f"{path.stem:<38} {r['buses']:>5} {r['dgs']:>3} {r['dp']:>6.1%} {r[1] * 1e3:>12.2f} "
            f"{r[2] * 1e3:>12.2f} {cut:>6.1%} {r['wall_s']:>7.1f}",
            flush=True,
        )
    print(f"total wall time {time.perf_counter() - t_all:.0f} s; {failed} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
