"""First steps with mgcosim from Python: a run, a changed parameter, a small sweep, a plot.

Run it as ``python examples/first_steps.py --out first-steps`` (about a minute on 2 cores);
the test suite runs it too (``tests/test_examples.py``), so it stays in step with the code.

1. The single-event study shipped with the package (``scenarios/single_event.toml``), cut to
   its first 6.5 s (TSW4 closes at 5 s), run in case 2 (no FFC) and case 1 (FFC).
2. The same case 1 with a communication delay of the FFC coefficients, dT_d = 0.3 s.
3. A sweep of case 1 over dT_d (three runs on a local process pool; resumable: run the
   script again and the sweep skips what is done).
4. One figure: the COI frequency of the three runs, and the peak deviation df_pk of the
   sweep against dT_d beside case 2's.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # no screen needed
import matplotlib.pyplot as plt

from orchestrator.microgrid import metrics, scenario
from orchestrator.studies import overrides, runner, sweep


def main(out: Path) -> None:
    # 1. a shipped scenario, shortened: the operations after 6.5 s are left out
    base, left_out = overrides.shortened(scenario.shipped("single_event"), 6.5)
    print(overrides.left_out_line(base.stop_time, left_out))

    runs = {}
    for folder, label, scn in (
        ("case2", "case 2 (no FFC)", base.with_changes(case=2)),
        ("case1", "case 1 (FFC)", base.with_changes(case=1)),
        # 2. a parameter changed: the FFC coefficients arrive 0.3 s after the operation
        (
            "case1_delay",
            "case 1, dT_d = 0.3 s",
            base.with_changes(case=1, communication__delay=0.3),
        ),
    ):
        folder = out / folder
        result = runner.run_to_folder(scn, folder, progress=False)  # results, run.png, metrics
        m = metrics.of_run(scn, result)
        print(f"{label}: df_pk = {m['df_pk']:.3f} Hz, df_rms = {m['df_rms']:.4f} Hz -> {folder}")
        runs[label] = (result.data, m)

    # 3. a small sweep: case 1 over the FFC delay dT_d
    spec = sweep.SweepSpec(base, fixed={"case": 1}, grid={"dT_d": [0.0, 0.15, 0.3]})
    summary = sweep.run_sweep(spec, out / "sweep", workers=2, progress=False)
    print(sweep.summary_line(summary, out / "sweep"))
    print(summary[["name", "status", "df_pk", "df_rms"]].to_string(index=False))

    # 4. the figure
    fig, (ax_f, ax_s) = plt.subplots(1, 2, figsize=(11, 4))
    for label, (data, _) in runs.items():
        ax_f.plot(data.index, data["sup.f_coi"] * 60.0, label=label)
    ax_f.set_xlabel("time [s]")
    ax_f.set_ylabel("COI frequency f [Hz]")
    ax_f.set_xlim(4.5, base.stop_time)
    ax_f.legend()
    ok = summary[summary["status"] == "ok"]
    ax_s.plot(ok["dT_d"], ok["df_pk"], "o-", label="case 1 (sweep)")
    ax_s.axhline(runs["case 2 (no FFC)"][1]["df_pk"], color="k", ls="--", label="case 2")
    ax_s.set_xlabel("FFC delay dT_d [s]")
    ax_s.set_ylabel("peak deviation df_pk [Hz]")
    ax_s.legend()
    for a in (ax_f, ax_s):
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "sweep.png", dpi=100)
    print(f"figure: {out / 'sweep.png'}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="first-steps", help="output folder")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    main(out)
