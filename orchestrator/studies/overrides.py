"""A scenario with changes from the command line: checked like a scenario file, cut short.

``mgcosim run --stop T`` before some of a scenario's operations runs the part asked for:
the operations after ``T`` are left out (and named), the others kept.  Every changed value
is checked by :meth:`Scenario.from_dict`, as the same value in a scenario file would be.

Examples
--------
>>> from orchestrator.microgrid.scenario import Scenario, Operation
>>> scn = Scenario(stop_time=25.0, operations=(Operation(5.0, "TSW4", "close"),
...                                            Operation(15.0, "SSW1", "open")))
>>> short, left_out = with_changes(scn, {"stop_time": 6.0})
>>> short.stop_time, [o.switch for o in short.operations], [o.switch for o in left_out]
(6.0, ['TSW4'], ['SSW1'])
>>> print(left_out_line(6.0, left_out))
the run stops at 6 s: 1 operation after it is left out: open SSW1 at 15 s
>>> with_changes(scn, {"communication__delay": -1.0})  # doctest: +IGNORE_EXCEPTION_DETAIL
Traceback (most recent call last):
...
ScenarioError: communication.delay = -1.0 must be >= 0.0
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from orchestrator.microgrid.scenario import Operation, Scenario

__all__ = ["with_changes", "shortened", "left_out_line"]


def shortened(scn: Scenario, stop_time: float) -> tuple[Scenario, tuple[Operation, ...]]:
    """The scenario run to ``stop_time``: the operations after it left out.

    Returns
    -------
    (Scenario, tuple of Operation)
        The scenario (checked) and the operations left out, in time order.
    """
    return with_changes(scn, {"stop_time": stop_time})


def with_changes(
    scn: Scenario, changes: Mapping[str, Any]
) -> tuple[Scenario, tuple[Operation, ...]]:
    """``scn`` with ``changes`` (Scenario fields; ``communication__delay`` reaches inside),
    checked as a scenario file's values; a ``stop_time`` change leaves out the operations
    after it.

    Parameters
    ----------
    scn : Scenario
    changes : mapping
        Field name -> value.

    Returns
    -------
    (Scenario, tuple of Operation)
        The changed scenario and the operations left out (empty unless the stop time is
        before some operations).

    Raises
    ------
    ScenarioError
        A value the scenario refuses (the message names the field).
    """
    data = dataclasses.asdict(scn)
    for key, value in changes.items():
        outer, _, inner = key.partition("__")
        if inner:
            data[outer][inner] = value
        else:
            data[key] = value
    left_out: tuple[Operation, ...] = ()
    stop = data["stop_time"]
    if "stop_time" in changes and isinstance(stop, int | float) and not isinstance(stop, bool):
        left_out = tuple(o for o in scn.operations if o.time > stop)
        data["operations"] = [dataclasses.asdict(o) for o in scn.operations if o.time <= stop]
        if left_out:  # the description says what the run no longer does
            data["description"] = f"{scn.description} ({left_out_line(stop, left_out)})".strip()
    return Scenario.from_dict(data), left_out


def left_out_line(stop_time: float, left_out: tuple[Operation, ...]) -> str:
    """One line: where the run stops and which operations fall after it."""
    ops = ", ".join(f"{o.action} {o.switch} at {o.time:g} s" for o in left_out)
    n = len(left_out)
    return (
        f"the run stops at {stop_time:g} s: {n} operation{'s' if n != 1 else ''} after it "
        f"{'are' if n != 1 else 'is'} left out: {ops}"
    )
