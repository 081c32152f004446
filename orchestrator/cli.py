"""The ``mgcosim`` command line: one subcommand per job.

Run ``mgcosim --help`` for the list and ``mgcosim SUBCOMMAND --help`` for each.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable

__all__ = ["main", "build_parser"]


class CliError(Exception):
    """A user error: printed as one line, exit status 2."""


def _fmus_list(args: argparse.Namespace) -> int:
    from orchestrator import fmus

    kinds = fmus.available()
    if not kinds:
        raise CliError(f"no FMUs are built in {fmus.fmu_dir()} (install with 'pip install .')")
    print(f"{'kind':<22} {'FMI':<4} {'interfaces':<10} {'vars':>5} {'states':>6}  GUID")
    for kind in kinds:
        i = fmus.info(kind)
        print(
            f"{i.kind:<22} {i.fmi_version:<4} {'+'.join(i.interfaces):<10} "
            f"{i.n_variables:>5} {i.n_states:>6}  {i.guid}"
        )
    missing = [k for k in fmus.KINDS if k not in kinds]
    if missing:
        print(f"not built yet: {', '.join(missing)}")
    return 0


def _fmus_export(args: argparse.Namespace) -> int:
    from orchestrator import fmus

    for path in fmus.export(args.dir, args.kind or None):
        print(path)
    return 0


def _fmus_check(args: argparse.Namespace) -> int:
    from orchestrator import checks

    return 0 if checks.run_all(verbose=True) else 1


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser with every subcommand."""
    p = argparse.ArgumentParser(
        prog="mgcosim",
        description="FMI co-simulation of feedforward frequency control in a self-healing "
        "microgrid (IEEE 37-node feeder; Kim, 'Feedforward Control of DGs for a Self-healing "
        "Microgrid').",
    )
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    f = sub.add_parser("fmus", help="list, export and check the bundled FMUs")
    fsub = f.add_subparsers(dest="fmus_command", metavar="ACTION")
    fl = fsub.add_parser("list", help="name each built FMU with its FMI version and GUID")
    fl.set_defaults(func=_fmus_list)
    fe = fsub.add_parser("export", help="write the built .fmu files to DIR")
    fe.add_argument("dir", metavar="DIR", help="destination folder (created if missing)")
    fe.add_argument("--kind", action="append", help="only this kind (repeatable)")
    fe.set_defaults(func=_fmus_export)
    fc = fsub.add_parser(
        "check", help="validate every FMU and run its flat (undisturbed) test in CS and ME"
    )
    fc.set_defaults(func=_fmus_check)
    f.set_defaults(func=lambda a: (f.print_help(), 0)[1])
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
    except (ValueError, FileNotFoundError) as exc:
        print(f"mgcosim: error: {exc}", file=sys.stderr)
        return 2
