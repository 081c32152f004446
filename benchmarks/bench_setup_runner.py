"""The sweep runner of ``benchmarks/bench_setup.py``: ``ffc.run_with_ffcs`` with set-up marks.

A sweep's worker imports its runner's module before its first run (start-up, not a run), as
it does the default runner ``orchestrator.analysis.ffc:run_with_ffcs``; this module imports the
same modules at the top, marking when the import starts and ends, so the benchmark can tell
the worker's start-up from each run's set-up.
"""

from __future__ import annotations

from orchestrator.cosim import timeline

timeline.mark("runner import start")

from bench_setup import install_first_step_marks  # noqa: E402

from orchestrator.analysis import ffc  # noqa: E402

install_first_step_marks()  # start-up, not the run

timeline.mark("runner imported")


def timed_simulate(scn, out=None, progress=False):
    """``ffc.run_with_ffcs`` with the first step marked (the Python engine's mark is its
    progress bar, so that engine runs with one)."""
    timeline.mark("run start")
    return ffc.run_with_ffcs(scn, out=out, progress=scn.engine == "python")
