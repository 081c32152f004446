"""The sweep runner of ``benchmarks/bench_setup.py``: ``ffc.simulate`` with set-up marks.

A sweep's worker imports its runner's module before its first run (start-up, not a run), as
it does the default runner ``orchestrator.analysis.ffc:simulate``; this module imports the
same modules at the top, marking when the import starts and ends, so the benchmark can tell
the worker's start-up from each run's set-up.
"""

from __future__ import annotations

from orchestrator.cosim import timeline

timeline.mark("runner import start")

import tqdm  # noqa: E402  (the bar that marks the first step: start-up, not the run)

from orchestrator.analysis import ffc  # noqa: E402

timeline.mark("runner imported")


def _hook_first_step() -> None:
    """Mark "first step" when the master creates its progress bar (just before stepping)."""
    if getattr(tqdm.tqdm, "_mgcosim_marks", False):
        return

    class _Marked(tqdm.tqdm):
        _mgcosim_marks = True

        def __init__(self, *args, **kwargs):
            timeline.mark("first step")
            super().__init__(*args, **kwargs)

    tqdm.tqdm = _Marked


def timed_simulate(scn, out=None, progress=False):
    """``ffc.simulate`` with a progress bar (whose creation marks the first step)."""
    timeline.mark("run start")
    _hook_first_step()
    return ffc.simulate(scn, out=out, progress=True)
