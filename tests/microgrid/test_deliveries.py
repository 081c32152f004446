"""FFC deliveries over the scenario's communication link.

Reference: the link model's arithmetic (a delivery sent at the operation time t arrives at
t + dT_d); a delivery that would arrive after the run's end is not part of the run.
"""

from __future__ import annotations

import json

from orchestrator.analysis import ffc
from orchestrator.microgrid import builder as microgrid
from orchestrator.microgrid import scenario


def zero_filters(system, k, op):
    """FFC sets without the FFC design: the zero filter for every DG."""
    return [None] * len(system.sg), [None] * len(system.ig)


def test_a_delivery_after_the_end_is_dropped_and_counted():
    base = scenario.shipped("single_event")
    # TSW4 closes at 5 s (arrives at 5.3 s), SSW1 opens at 15 s (would arrive at 15.3 s)
    scn = base.with_changes(case=1, stop_time=15.2, communication__delay=0.3)
    system = microgrid.build(scn, zero_filters)
    sup = [e for e in system.events if e.component == "sup"]
    assert sup and all(abs(e.time - 5.3) < 1e-9 for e in sup), [e.time for e in sup]
    assert all(e.time <= scn.stop_time for e in system.events)
    assert system.dropped_deliveries == 1


def test_the_run_summary_counts_the_dropped_delivery(tmp_path, monkeypatch):
    from orchestrator.studies import runner

    first = scenario.shipped("single_event").operations[:1]
    scn = scenario.shipped("single_event").with_changes(
        case=1,
        stop_time=5.2,
        communication__delay=0.3,
        operations=first,
        record=("sup.df", "sup.nr[1]"),
    )
    monkeypatch.setattr(ffc, "sets_for", lambda s: zero_filters)
    r = runner.run_to_folder(scn, tmp_path, progress=False)
    assert r.ok, r.error
    summary = json.loads((tmp_path / "metrics.json").read_text())
    assert summary["dropped_deliveries"] == 1
    # the last row is the state at the stop time: the NR-initiating signal never arrived
    assert r.data.index[-1] == 5.2
    assert r.data["sup.nr[1]"].iloc[-1] == r.data["sup.nr[1]"].iloc[0] == 0.0
