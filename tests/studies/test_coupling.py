"""The second-order coupling on the microgrid, short window (docs/convergence.md).

Case 1 (FFC) of the single-event study with TSW4's closing moved to t_op = 0.2 s, stopped
0.3 s later: the window holds the operation, its FFC delivery and the fastest part of the
transient (where the full study's largest errors are).  The method under test is
``"derotated"`` (Python engine) with the DG voltages, the SG speeds into the Supervisor and
the Supervisor's references into the DGs extrapolated (``extrapolated_inputs`` of
``benchmarks/bench_convergence.py``, the study's own choice of inputs).  The COI frequency
is compared with the references at every communication point of each run.

References, each independent of the other: ``"derotated"`` at 0.1 and 0.05 ms with the
second-order Richardson extrapolation ``(4 f(h/2) - f(h)) / 3``, and today's ``"rotation"``
at the same steps (compiled engine) with the first-order one ``2 f(h/2) - f(h)``.

Checked: flat before the operation; the two references agree far below the errors under
test; the method's error falls by about 4 when h halves (2 -> 1 ms), the rotation's by
about 2 (1 -> 0.5 ms); at 1 ms the method has less than half the rotation's error at
0.5 ms, and at 2 ms it meets the 1 mHz criterion; at the default step (2.5 ms) the shipped
coupling, with the step after the event in two halves, meets it too, with less than half the
error of the same step taken whole.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from orchestrator.analysis import ffc
from orchestrator.microgrid import builder, scenario
from orchestrator.microgrid.scenario import Operation

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "benchmarks"))
import bench_convergence as bench  # noqa: E402

T_OP, STOP = 0.2, 0.5
REF_STEPS = (1e-4, 5e-5)
UNIT = REF_STEPS[1]  # s: the sample numbers count the finer reference step


@pytest.fixture(scope="module")
def freq() -> dict[tuple[str, float], pd.Series]:
    base = scenario.load(ROOT / "scenarios" / "single_event.toml")
    first = base.operations[0]
    op = Operation(time=T_OP, switch=first.switch, action=first.action, ffc=first.ffc)
    scn = base.with_changes(case=1, stop_time=STOP, operations=(op,))
    sets = ffc.sets_for(scn)
    plan = [("derotated", h) for h in (scenario.DEFAULT_STEP, 2e-3, 1e-3, *REF_STEPS)]
    plan.append(("derotated@1", scenario.DEFAULT_STEP))  # the step after the event whole
    plan += [("rotation", h) for h in (1e-3, 5e-4, *REF_STEPS)]
    out = {}
    for method, h in plan:
        cand = bench.parse_candidate(method)
        # every communication point of each run (grid 0)
        r = bench.run_one(scn, "feedthrough", h, 0.0, cand=cand, ffc_sets=sets, unit=UNIT)
        out[(method, h)] = r.freq
    return out


def _max(a: pd.Series, b: pd.Series) -> float:
    """Largest |a - b| at the samples of a (b has all of them)."""
    return bench.errors(a, b, UNIT)[0]


def _refs(freq) -> tuple[pd.Series, pd.Series]:
    second = bench.extrapolated(freq[("derotated", 5e-5)], freq[("derotated", 1e-4)], order=2)
    first = bench.extrapolated(freq[("rotation", 5e-5)], freq[("rotation", 1e-4)], order=1)
    return second, first


def test_flat_before_the_operation(freq):
    for f in freq.values():
        np.testing.assert_allclose(f[f.index < round(T_OP / UNIT)], 60.0, rtol=0, atol=1e-6)
    assert 60.0 - freq[("derotated", 2e-3)].min() > 0.02  # the operation moves it


def test_second_order_on_the_microgrid(freq):
    second, first = _refs(freq)
    agree = _max(second, first)
    e = {
        (m, h): _max(f, first if m.startswith("derotated") else second)
        for (m, h), f in freq.items()
        if h not in REF_STEPS
    }
    print(
        f"references agree to {agree * 1e3:.3g} mHz; derotated 2, 1 ms: "
        f"{e[('derotated', 2e-3)] * 1e3:.4g}, {e[('derotated', 1e-3)] * 1e3:.4g} mHz; "
        f"rotation 1, 0.5 ms: {e[('rotation', 1e-3)] * 1e3:.4g}, "
        f"{e[('rotation', 5e-4)] * 1e3:.4g} mHz"
    )
    assert agree < 0.02 * e[("derotated", 1e-3)]
    assert e[("derotated", 2e-3)] / e[("derotated", 1e-3)] > 3.4  # 4 for second order
    assert 1.6 < e[("rotation", 1e-3)] / e[("rotation", 5e-4)] < 2.4  # 2 for first order
    assert e[("derotated", 1e-3)] < 0.5 * e[("rotation", 5e-4)]
    assert e[("derotated", 2e-3)] < 1e-3  # the 1 mHz criterion at 2 ms


def test_the_default_step_meets_1_mhz_with_the_step_after_the_event_in_halves(freq):
    """At the default step the shipped coupling (the step after each event point in two
    halves, builder.EVENT_SUBSTEPS) meets the 1 mHz criterion, and is closer to the
    references than the same method with that step whole."""
    second, first = _refs(freq)
    h = scenario.DEFAULT_STEP
    split, whole = _max(freq[("derotated", h)], first), _max(freq[("derotated@1", h)], first)
    print(f"derotated at h = {h * 1e3:g} ms: {split * 1e3:.4g} mHz, whole: {whole * 1e3:.4g} mHz")
    assert builder.EVENT_SUBSTEPS == 2
    assert split < 1e-3
    assert split < 0.5 * whole  # measured: 0.3723 against 1.032 mHz


@pytest.mark.parametrize("fmi_version", [2, 3])
def test_the_engines_agree_on_the_microgrid(fmi_version):
    """The scenario's default coupling (``derotated``, builder.coupling) in both engines:
    the compiled core (fmus/core/mgcore_extrap.c; FMI 3.0 units through Intermediate
    Update) gives the Python engine's run, case 1 around TSW4's closing and its FFC
    delivery, at the default step."""
    base = scenario.load(ROOT / "scenarios" / "single_event.toml")
    first = base.operations[0]
    op = Operation(time=T_OP, switch=first.switch, action=first.action, ffc=first.ffc)
    scn = base.with_changes(case=1, stop_time=STOP, operations=(op,), fmi_version=fmi_version)
    assert scn.extrapolation == "derotated"
    sets = ffc.sets_for(scn)
    system = builder.build(scn, sets)
    runs = {
        e: builder.make_master(system, scn.with_changes(engine=e)).run(STOP, system.events)
        for e in ("python", "compiled")
    }
    assert all(r.ok for r in runs.values()), {e: r.error for e, r in runs.items()}
    a, b = runs["python"].data, runs["compiled"].data
    assert a.index.equals(b.index) and list(a.columns) == list(b.columns)
    diff = np.nanmax(np.abs(a.to_numpy() - b.to_numpy()))
    print(f"FMI {fmi_version}.0 units: max |python - compiled| = {diff:.3g} over {a.shape}")
    assert diff <= 1e-12
    assert 60.0 - 60.0 * a["sup.f_coi"].min() > 0.02  # the operation moves it


def test_the_fmi3_units_give_the_fmi2_run_with_the_default_coupling():
    """The FMI 3.0 builds take every extrapolated input (the DGs' voltages and dFR, the
    Supervisor's speeds) through Intermediate Update and give the FMI 2.0 builds' run
    (fmi2SetRealInputDerivatives): COI frequency within 1e-9 Hz."""
    base = scenario.load(ROOT / "scenarios" / "single_event.toml")
    first = base.operations[0]
    op = Operation(time=T_OP, switch=first.switch, action=first.action, ffc=first.ffc)
    runs = {}
    for v in (2, 3):
        scn = base.with_changes(case=1, stop_time=STOP, operations=(op,), fmi_version=v)
        system = builder.build(scn, ffc.sets_for(scn))
        runs[v] = builder.make_master(system, scn).run(STOP, system.events)
        assert runs[v].ok, runs[v].error
    f2, f3 = (60.0 * runs[v].data["sup.f_coi"].to_numpy() for v in (2, 3))
    err = float(np.max(np.abs(f3 - f2)))
    print(f"FMI 3.0 vs FMI 2.0 units, derotated: max |df_coi| = {err:.3g} Hz")
    assert err <= 1e-9
    counts = runs[3].counts
    assert counts["sg1"]["intermediate_updates"] > 0 and counts["sup"]["intermediate_updates"] > 0
