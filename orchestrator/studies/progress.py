"""What a long job says while it runs: which study step runs, how many remain, the time left.

A job is a list of :class:`Step` (a study and one part of it, with its expected cost); at
the start of each step :class:`StudyProgress` prints one line to stderr::

    reproduce: step 3 of 12: single-event study (...), case 3; 9 after it; about 1 min 5 s left

The estimate is the expected cost of the steps left, scaled by how the measured steps
compared with their expected cost (a loaded or a fast machine).  Only lines are written,
so a log (stderr not a terminal) gets one line per step; the progress bars of the runs and
sweeps inside a step are for a terminal only (:attr:`StudyProgress.bars`).  At the end,
:meth:`StudyProgress.studies` gives each study's wall time.

Examples
--------
>>> import io
>>> log = io.StringIO()
>>> p = StudyProgress([Step("study A", "part 1", 2.0), Step("study B", "part 1", 1.0)], stream=log)
>>> for k in range(2):
...     with p.step():
...         pass
>>> print(log.getvalue().splitlines()[0])
reproduce: step 1 of 2: study A, part 1; 1 after it; about 3 s left
>>> [x["study"] for x in p.studies()], p.bars
(['study A', 'study B'], False)
>>> duration(125.4)
'2 min 5 s'
"""

from __future__ import annotations

import contextlib
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import TextIO

__all__ = ["Step", "StudyProgress", "duration"]


def duration(seconds: float) -> str:
    """A wall time for people: ``"42 s"``, ``"3 min 5 s"``."""
    n = max(0, round(float(seconds)))
    return f"{n // 60} min {n % 60} s" if n >= 60 else f"{n} s"


@dataclass(frozen=True)
class Step:
    """One step of a job: its study, what it does, its expected wall time in seconds."""

    study: str
    label: str
    expected_s: float


class StudyProgress:
    """The lines a job prints while it runs, and each step's wall time.

    Parameters
    ----------
    steps : sequence of Step
        The job's steps, in the order they run.
    stream : file, optional
        Where the lines go (default stderr).
    enabled : bool
        False: print nothing (the wall times are still measured).
    name : str
        The job's name at the start of each line.
    """

    def __init__(
        self,
        steps: Sequence[Step],
        stream: TextIO | None = None,
        enabled: bool = True,
        name: str = "reproduce",
    ):
        self.steps = list(steps)
        self.stream = sys.stderr if stream is None else stream
        self.enabled = enabled
        self.name = name
        self.wall: list[float] = []

    @property
    def bars(self) -> bool:
        """Whether the runs and sweeps inside a step may draw progress bars (a terminal)."""
        isatty = getattr(self.stream, "isatty", None)
        return bool(self.enabled and isatty is not None and isatty())

    def _left_s(self, k: int) -> float:
        """Expected wall seconds of steps k.. at the speed measured on the steps before."""
        done = sum(s.expected_s for s in self.steps[:k])
        speed = sum(self.wall) / done if k and done > 0 else 1.0
        return speed * sum(s.expected_s for s in self.steps[k:])

    @contextlib.contextmanager
    def step(self) -> Iterator[Step]:
        """Run the next step: print its line, measure its wall time."""
        k = len(self.wall)
        if k >= len(self.steps):
            raise RuntimeError(f"{self.name}: step {k + 1} of a job of {len(self.steps)} steps")
        s = self.steps[k]
        if self.enabled:
            n = len(self.steps)
            print(
                f"{self.name}: step {k + 1} of {n}: {s.study}, {s.label}; {n - k - 1} after it; "
                f"about {duration(self._left_s(k))} left",
                file=self.stream,
                flush=True,
            )
        t0 = time.perf_counter()
        try:
            yield s
        finally:
            self.wall.append(time.perf_counter() - t0)

    def studies(self) -> list[dict]:
        """Per study, in order: ``study``, ``steps`` (measured) and ``wall_s`` (their sum)."""
        out: dict[str, dict] = {}
        for s, w in zip(self.steps, self.wall, strict=False):
            row = out.setdefault(s.study, {"study": s.study, "steps": 0, "wall_s": 0.0})
            row["steps"] += 1
            row["wall_s"] += w
        return list(out.values())
