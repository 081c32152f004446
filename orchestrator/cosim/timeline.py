"""Set-up timestamps for benchmarks: a cheap hook that costs nothing unless it is switched on.

With the environment variable ``MGCOSIM_TIMELINE`` set to a file path, every :func:`mark`
appends one line ``<unix time> <pid> <process CPU time> <event>`` to that file (worker
processes inherit the variable, so a sweep's workers write to the same file; each line is
one ``write`` of an ``O_APPEND`` file, so lines of concurrent processes do not mix).
Without it, :func:`mark` is one dictionary lookup.  ``benchmarks/bench_setup.py`` reads the
file to split a run's set-up (from the command to the first co-simulation step) into its
parts.

Examples
--------
>>> import os, tempfile
>>> from orchestrator.cosim import timeline
>>> path = os.path.join(tempfile.mkdtemp(), "t.log")
>>> os.environ["MGCOSIM_TIMELINE"] = path
>>> timeline.mark("built")
>>> del os.environ["MGCOSIM_TIMELINE"]
>>> [(pid == os.getpid(), event) for _, pid, _, event in timeline.read(path)]
[(True, 'built')]
"""

from __future__ import annotations

import os
import time
from pathlib import Path

__all__ = ["ENV", "mark", "read"]

#: The environment variable that switches the marks on (a file path).
ENV = "MGCOSIM_TIMELINE"


def mark(event: str) -> None:
    """Append ``<unix time> <pid> <CPU time> <event>`` to the file ``$MGCOSIM_TIMELINE``
    (if set); the CPU time is the process's (``time.process_time``), which a loaded machine
    does not stretch.

    Parameters
    ----------
    event : str
        A short name without line breaks (``"first step"``, ``"system built"``).
    """
    path = os.environ.get(ENV)
    if not path:
        return
    line = f"{time.time():.6f} {os.getpid()} {time.process_time():.6f} {event}\n".encode()
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(fd, line)
    finally:
        os.close(fd)


def read(path: str | Path) -> list[tuple[float, int, float, str]]:
    """The marks of a timeline file as ``(unix time, pid, CPU time, event)``, in file order."""
    out = []
    for line in Path(path).read_text().splitlines():
        t, pid, cpu, event = line.split(" ", 3)
        out.append((float(t), int(pid), float(cpu), event))
    return out
