"""The ``mgcosim`` command line: one subcommand per job.

Run ``mgcosim --help`` for the list and ``mgcosim SUBCOMMAND --help`` for each.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path

__all__ = ["main", "build_parser"]


class CliError(Exception):
    """A user error: printed as one line, exit status 2."""


def _fmus_list(args: argparse.Namespace) -> int:
    from orchestrator.cosim import fmus

    built = {v: fmus.available(v) for v in fmus.FMI_VERSIONS}
    if not any(built.values()):
        raise CliError(f"no FMUs are built in {fmus.fmu_dir()} (install with 'pip install .')")
    print(f"{'kind':<22} {'FMI':<4} {'interfaces':<10} {'vars':>5} {'states':>6}  GUID / token")
    for version, kinds in built.items():
        for kind in kinds:
            i = fmus.info(kind, version)
            print(
                f"{i.kind:<22} {i.fmi_version:<4} {'+'.join(i.interfaces):<10} "
                f"{i.n_variables:>5} {i.n_states:>6}  {i.guid}"
            )
        missing = [k for k in fmus.KINDS if k not in kinds]
        if missing:
            print(f"not built yet (FMI {version}.0): {', '.join(missing)}")
    return 0


def _fmus_export(args: argparse.Namespace) -> int:
    from orchestrator.cosim import fmus

    if args.microgrid:  # the FMUs sized for a feeder (built from the sources, cached)
        import shutil

        if args.fmi != 2:
            raise CliError("--microgrid builds FMI 2.0 FMUs only (use --fmi 2)")

        from orchestrator.microgrid import builder, scenario

        model = builder.microgrid_of(scenario.Scenario(microgrid=str(Path(args.microgrid))))
        dest = Path(args.dir)
        dest.mkdir(parents=True, exist_ok=True)
        for kind in args.kind or fmus.KINDS:
            target = dest / f"{kind}.fmu"
            shutil.copyfile(builder.unit_fmu(model, kind), target)
            print(target)
        return 0
    for path in fmus.export(args.dir, args.kind or None, fmi_version=args.fmi):
        print(path)
    return 0


def _fmus_system(args: argparse.Namespace) -> int:
    from orchestrator.studies import system_fmu

    print(
        system_fmu.system_fmu_command(
            args.scenario, args.out, case=args.case, fmi_version=args.fmi,
            unit_fmi_version=args.unit_fmi,
        )
    )  # fmt: skip
    return 0


def _fmus_check(args: argparse.Namespace) -> int:
    from orchestrator.microgrid import checks

    return 0 if checks.run_all(verbose=True) else 1


#: ``mgcosim run``'s flags and the scenario fields they change
RUN_FLAGS = {
    "case": "case",
    "delay": "communication__delay",
    "step": "step",
    "stop": "stop_time",
    "engine": "engine",
}


def _run(args: argparse.Namespace) -> int:
    from orchestrator.microgrid import scenario
    from orchestrator.studies import overrides, runner

    scn = scenario.load(args.scenario)
    changes = {
        field: getattr(args, flag)
        for flag, field in RUN_FLAGS.items()
        if getattr(args, flag) is not None
    }
    try:
        scn, left_out = overrides.with_changes(scn, changes) if changes else (scn, ())
    except scenario.ScenarioError as exc:  # name the flags the user typed
        given = " ".join(
            f"--{f} {getattr(args, f)}" for f in RUN_FLAGS if getattr(args, f) is not None
        )
        raise CliError(f"{given}: {exc}") from None
    if left_out:
        print(f"mgcosim: {overrides.left_out_line(scn.stop_time, left_out)}", file=sys.stderr)
    result = runner.run_to_folder(
        scn, args.out, progress=not args.no_progress, csv=args.csv or None
    )
    print((Path(args.out) / "metrics.md").read_text())
    if result.error:
        print(f"mgcosim: run failed: {result.error}", file=sys.stderr)
        print(
            f"mgcosim: results up to t = {result.error.time:.6f} s are in {args.out}",
            file=sys.stderr,
        )
        return 1
    return 0


def _ssp_export(args: argparse.Namespace) -> int:
    from orchestrator.studies import export

    print(
        export.export_command(
            args.out, args.scenario, pack=args.pack, step=args.step, connectors=args.connectors
        )
    )
    return 0


def _ssp_run(args: argparse.Namespace) -> int:
    from orchestrator.cosim import ssp_run

    result, _ = ssp_run.run_ssp(
        args.system,
        args.out,
        stop=args.stop,
        step=args.step,
        engine=args.engine,
        ordering=args.ordering,
        progress=not args.no_progress,
        record_point=args.record_point,
        csv=args.csv,
    )
    print((Path(args.out) / "metrics.md").read_text())
    if result.error:
        print(f"mgcosim: run failed: {result.error}", file=sys.stderr)
        return 1
    return 0


def _analyze(args: argparse.Namespace) -> int:
    from orchestrator.analysis import analyze

    analyze.analyze(Path(args.out), quick=args.quick, progress=not args.no_progress)
    print(f"analysis written to {args.out}")
    return 0


def _reproduce(args: argparse.Namespace) -> int:
    from orchestrator.studies import reproduce

    s = reproduce.reproduce(
        args.out,
        quick=args.quick,
        workers=args.workers,
        scheduler=args.scheduler,
        progress=not args.no_progress,
    )
    out = Path(args.out)
    print((out / "report.md").read_text())
    print("wall time per study:")
    for line in reproduce.study_lines(s):
        print(f"  {line}")
    print(
        f"report written to {out / 'report.md'} and {out / 'report.html'} "
        f"({s['wall_time_s']:.0f} s)"
    )
    return 0


def _positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text} must be 1 or more")
    return value


class _Version(argparse.Action):
    """``--version``: computed when asked for (it reads the built FMUs and the core)."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, **kwargs):
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None):
        from orchestrator.studies import provenance

        print(provenance.version_text())
        parser.exit(0)


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser with every subcommand."""
    p = argparse.ArgumentParser(
        prog="mgcosim",
        description="FMI co-simulation of feedforward frequency control in a self-healing "
        "microgrid (IEEE 37-node feeder; Kim, 'Feedforward Control of DGs for a Self-healing "
        "Microgrid').",
    )
    p.add_argument(
        "--version",
        action=_Version,
        help="the package version, the FMI version of each built FMU and the core's build",
    )
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    f = sub.add_parser("fmus", help="list, export and check the bundled FMUs")
    fsub = f.add_subparsers(dest="fmus_command", metavar="ACTION")
    fl = fsub.add_parser(
        "list", help="name each built FMU (FMI 2.0 and 3.0) with its GUID / instantiation token"
    )
    fl.set_defaults(func=_fmus_list)
    fe = fsub.add_parser("export", help="write the built .fmu files to DIR")
    fe.add_argument("dir", metavar="DIR", help="destination folder (created if missing)")
    fe.add_argument("--kind", action="append", help="only this kind (repeatable)")
    fe.add_argument(
        "--fmi", type=int, choices=[2, 3], default=2, help="FMI version of the FMUs (default 2)"
    )
    fe.add_argument(
        "--microgrid",
        metavar="FILE",
        help="a microgrid file (scenarios/feeders/*.toml): the Network and Supervisor FMUs "
        "sized for that feeder, with its network in the Network's resources",
    )
    fe.set_defaults(func=_fmus_export)
    fc = fsub.add_parser(
        "check",
        help="validate every FMU (FMI 2.0 and 3.0) and run its flat (undisturbed) test in CS "
        "and ME",
    )
    fc.set_defaults(func=_fmus_check)
    fs = fsub.add_parser(
        "system",
        help="write the whole microgrid of a scenario as one FMI 2.0 or 3.0 Co-Simulation FMU",
        description="Write the test microgrid of a scenario as one system FMU: the unit FMUs "
        "and the system description in its resources, the compiled core as its binary and "
        "sources. Stepped by any importer at a step H that is a multiple of the scenario's "
        "step h, it reproduces 'mgcosim run' (switch operations and FFC deliveries apply "
        "inside at their exact times unless its parameter 'schedule' is false).",
    )
    fs.add_argument("scenario", metavar="SCENARIO.toml")
    fs.add_argument("out", metavar="OUT.fmu")
    fs.add_argument("--case", type=int, choices=[1, 2, 3, 4], help="override the case")
    fs.add_argument(
        "--fmi", type=int, choices=[2, 3], default=2, help="the system FMU's FMI version"
    )
    fs.add_argument(
        "--unit-fmi",
        type=int,
        choices=[2, 3],
        help="the FMI version of the unit FMUs inside (default: the system FMU's)",
    )
    fs.set_defaults(func=_fmus_system)
    f.set_defaults(func=lambda a: (f.print_help(), 0)[1])

    r = sub.add_parser(
        "run",
        help="run one scenario (TOML) and write results, a plot and metrics",
        description="Run one co-simulation scenario (see scenarios/README.md) and write "
        "results.parquet (as the run goes; docs/results.md), run.png and metrics.json/.md "
        "into --out (results.csv too with --csv).",
    )
    r.add_argument("scenario", metavar="SCENARIO.toml")
    r.add_argument("--out", required=True, metavar="DIR", help="output folder")
    r.add_argument("--case", type=int, choices=[1, 2, 3, 4], help="override the case")
    r.add_argument("--delay", type=float, help="override the FFC delay dT_d [s]")
    r.add_argument("--step", type=float, help="override the communication step h [s]")
    r.add_argument("--stop", type=float, help="override the stop time [s]")
    r.add_argument(
        "--engine",
        choices=["compiled", "python"],
        help="the loop that steps the FMUs: the compiled core (the default) or the Python "
        "reference loop (same results)",
    )
    r.add_argument(
        "--csv", action="store_true", help="also write results.csv (or csv = true in the scenario)"
    )
    r.add_argument("--no-progress", action="store_true", help="no progress bar")
    r.set_defaults(func=_run)

    from orchestrator.studies import sweep

    sw = sub.add_parser(
        "sweep",
        help="run many scenarios (a grid or a list of runs) on a process pool or Dask",
        description=sweep.DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sweep.add_arguments(sw)

    sp = sub.add_parser("ssp", help="SSP 1.0: export the microgrid, run any system of FMUs")
    ssub = sp.add_subparsers(dest="ssp_command", metavar="ACTION")
    from orchestrator.studies import jacobi  # light: the help text only

    se = ssub.add_parser(
        "export",
        help="write SystemStructure.ssd, the FMUs under resources/ and events.json to OUT",
        description="Write the microgrid of a scenario as SSP 1.0: OUT/SystemStructure.ssd,\n"
        "the FMUs under OUT/resources/ and the switch operations in OUT/events.json.",
        epilog=jacobi.help_epilog(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    se.add_argument("out", metavar="OUT")
    se.add_argument("--scenario", metavar="FILE", help="scenario TOML (default: post-fault)")
    se.add_argument(
        "--step",
        type=float,
        metavar="H",
        help="communication step written into the SSD [s] (default: the scenario's)",
    )
    se.add_argument(
        "--connectors",
        choices=("all", "connected-inputs"),
        default="all",
        help="list every FMU input and output, or leave unconnected inputs out (fmpy.ssp)",
    )
    se.add_argument("--pack", action="store_true", help="also write OUT.ssp")
    se.set_defaults(func=_ssp_export)
    sr = ssub.add_parser(
        "run",
        help="run any SSP 1.0 system of FMI 2.0 / 3.0 Co-Simulation FMUs (docs/ssp-run.md)",
        description="Run an SSP 1.0 system (.ssp, .ssd, or a folder with SystemStructure.ssd) "
        "of FMI 2.0 and 3.0 Co-Simulation FMUs and write results.parquet (as the run goes; "
        "docs/results.md), run.png and metrics.json/.md into --out (results.csv too with "
        "--csv). A bad system is one error line (exit 2).",
    )
    sr.add_argument("system", metavar="SYSTEM")
    sr.add_argument("--out", required=True, metavar="DIR", help="output folder")
    sr.add_argument("--stop", type=float, metavar="T", help="stop time [s] (default: the SSD's)")
    sr.add_argument(
        "--step", type=float, metavar="H", help="communication step [s] (default: the SSD's)"
    )
    sr.add_argument(
        "--engine",
        choices=["compiled", "python"],
        help="default: the compiled core (the Python engine is the reference loop)",
    )
    sr.add_argument("--ordering", choices=["feedthrough", "jacobi"], default="feedthrough")
    sr.add_argument(
        "--record-point",
        choices=["mixed", "before-inputs", "after-inputs"],
        default="mixed",
        help="Jacobi only: record each value before the inputs at t are set (as libcosim "
        "samples), after them (as Ecos does), or link sources before and the rest after "
        "(default); the Python engine runs the other two",
    )
    sr.add_argument("--csv", action="store_true", help="also write results.csv")
    sr.add_argument("--no-progress", action="store_true", help="no progress bar")
    sr.set_defaults(func=_ssp_run)
    sp.set_defaults(func=lambda a: (sp.print_help(), 0)[1])

    an = sub.add_parser(
        "analyze",
        help="analytical model and small-signal analysis: Table I, Figs. 3-5, dP_L table",
    )
    an.add_argument("--out", required=True, metavar="DIR")
    an.add_argument("--quick", action="store_true", help="shorter co-simulations")
    an.add_argument("--no-progress", action="store_true")
    an.set_defaults(func=_analyze)

    rp = sub.add_parser(
        "reproduce",
        help="every study of the paper and a report beside the paper's values",
        description="Runs the single-event study (Table V, Fig. 9), the restoration "
        "scenario (Table VI, Fig. 11), Fig. 8, the robustness sweep (Fig. 12) and the "
        "analysis (Table I, Figs. 3-5), and writes OUT/report.md with the data behind it.",
    )
    rp.add_argument(
        "--out",
        default="mgcosim-report",
        metavar="DIR",
        help="output folder (default: mgcosim-report)",
    )
    rp.add_argument(
        "--quick", action="store_true", help="reduced studies that finish in minutes on 2 cores"
    )
    rp.add_argument("--workers", type=_positive_int, metavar="N", help="local worker processes")
    rp.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler for the sweep")
    rp.add_argument("--no-progress", action="store_true")
    rp.set_defaults(func=_reproduce)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``mgcosim``; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    func: Callable[[argparse.Namespace], int] | None = getattr(args, "func", None)
    if func is None:
        parser.print_help()
        return 0
    try:
        return func(args)
    except CliError as exc:
        print(f"mgcosim: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # "No such file or directory: PATH", not "[Errno 2] ..."
        where = f": {exc.filename}" if exc.filename else ""
        print(f"mgcosim: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return 2
    except (ValueError, RuntimeError) as exc:
        print(f"mgcosim: error: {exc}", file=sys.stderr)
        return 2
