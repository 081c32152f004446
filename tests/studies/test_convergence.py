"""Step-size convergence of the master on the microgrid (docs/convergence.md, short window).

The single-event study's first operation (TSW4 closes) is moved to t_op = 0.5 s and the run
stops 1 s later, so a window that includes the operation and the first second of the
frequency transient runs in about a second per step size.  The first-order phasor coupling
(``extrapolation = "phasor"``, the DG voltages turn with the COI frequency; the second-order
default is tested in tests/studies/test_coupling.py), cases 2 (no FFC) and 1 (FFC), both
orderings, at h = 0.5 ms (the step it needs for 1 mHz), h / 2 and h / 4; the COI frequency
``sup.f_coi`` (x 60 Hz) is compared on a common grid.

The references do not come from the ordering under test: each ordering runs at 0.1 and
0.05 ms, and the first-order Richardson extrapolation ``2 f(0.05 ms) - f(0.1 ms)`` of each
estimates the exact (h -> 0) solution.  The two orderings' fine runs differ by much more than
1 mHz (Jacobi's one-step lag), but their extrapolations agree: that agreement is checked, and
every comparison of one ordering is made against the other ordering's reference (and, where
it says so, against both).

The checks: the runs stay at 60 Hz (to 1 uHz) before the operation at every step, the
coupling error is first order in h (halving h halves the difference), the two references
agree to a quarter of the criterion, the feedthrough ordering is more accurate than Jacobi
at every step against either reference, and h = 0.5 ms meets the 1 mHz criterion in
the feedthrough ordering in both cases (Jacobi, with its one-step lag, does not: an expected
failure).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from orchestrator.analysis import ffc
from orchestrator.microgrid import scenario
from orchestrator.microgrid.scenario import Operation

ROOT = Path(__file__).resolve().parents[2]
F0 = 60.0
TOL = 1e-3  # Hz: the convergence criterion
REF_AGREE = 0.25 * TOL  # Hz: the two references agree to a quarter of the criterion
H = 5e-4  # s: the phasor coupling's 1 mHz step (docs/convergence.md)
GRID = 0.01  # s: the common sampling grid (a multiple of every step below)
T_OP = GRID * round(0.5 / GRID)  # the operation on every step's grid
STOP = T_OP + GRID * round(1.0 / GRID)
CASES = (2, 1)
ORDERINGS = ("feedthrough", "jacobi")
DIVISORS = (1, 2, 4)  # steps h, h / 2, h / 4
REF_STEPS = (1e-4, 5e-5)  # each ordering's reference runs: h_ref and h_ref / 2


def _scenario(case: int) -> scenario.Scenario:
    base = scenario.load(ROOT / "scenarios" / "single_event.toml")
    first = base.operations[0]
    assert (first.switch, first.action) == ("TSW4", "close")
    op = Operation(time=T_OP, switch=first.switch, action=first.action, ffc=first.ffc)
    return base.with_changes(case=case, stop_time=STOP, operations=(op,), extrapolation="phasor")


def _steps() -> list[float]:
    return [H / n for n in DIVISORS] + list(REF_STEPS)


@pytest.fixture(scope="module")
def freq() -> dict[tuple[int, str, float], pd.Series]:
    """COI frequency in Hz per (case, ordering, step), indexed by the grid sample number."""
    out = {}
    for case in CASES:
        scn = _scenario(case)
        for ordering in ORDERINGS:
            for step in _steps():
                m = round(GRID / step)
                assert abs(m * step - GRID) < 1e-12
                s = scn.with_changes(
                    step=step, ordering=ordering, decimation=m, record=("sup.f_coi",)
                )
                r = ffc.run_with_ffcs(s)
                assert r.ok, r.error
                t = r.data.index.to_numpy()
                k = np.rint(t / GRID).astype(np.int64)
                np.testing.assert_allclose(k * GRID, t, atol=1e-9)
                out[(case, ordering, step)] = pd.Series(
                    r.data["sup.f_coi"].to_numpy() * F0, index=k
                )
    first = next(iter(out.values()))
    for f in out.values():
        assert f.index.equals(first.index)
        assert np.all(np.isfinite(f.to_numpy()))
    return out


def _ref(freq, case: int, ordering: str) -> pd.Series:
    """The ordering's reference: 2 f(h_ref / 2) - f(h_ref)."""
    return 2.0 * freq[(case, ordering, REF_STEPS[1])] - freq[(case, ordering, REF_STEPS[0])]


def _other(ordering: str) -> str:
    return ORDERINGS[1 - ORDERINGS.index(ordering)]


def _max_diff(a: pd.Series, b: pd.Series) -> float:
    return float(np.max(np.abs(a.to_numpy() - b.to_numpy())))


@pytest.mark.parametrize("case", CASES)
def test_flat_before_the_operation(freq, case):
    before = freq[(case, "feedthrough", H)].index < round(T_OP / GRID)
    # flat to the power flow's tolerance (a few nHz), whatever the step and the ordering
    for (c, _, _), f in freq.items():
        if c == case:
            np.testing.assert_allclose(f.to_numpy()[before], F0, rtol=0, atol=1e-6)
    # the operation moves the frequency (so the comparisons below mean something)
    assert F0 - freq[(case, "feedthrough", H)].min() > 0.05


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("ordering", ORDERINGS)
def test_coupling_error_is_first_order(freq, case, ordering):
    d1 = _max_diff(freq[(case, ordering, H)], freq[(case, ordering, H / 2)])  # ~ C h / 2
    d2 = _max_diff(freq[(case, ordering, H / 2)], freq[(case, ordering, H / 4)])  # ~ C h / 4
    assert d2 > 0
    assert 1.4 < d1 / d2 < 2.6, (d1, d2)  # 2 for first order


@pytest.mark.parametrize("case", CASES)
def test_the_two_references_agree(freq, case):
    # the fine runs of the two orderings differ (Jacobi's lag) ...
    raw = _max_diff(freq[(case, "feedthrough", REF_STEPS[1])], freq[(case, "jacobi", REF_STEPS[1])])
    # ... but their extrapolations, two independent estimates of the h -> 0 solution, agree
    agree = _max_diff(_ref(freq, case, "feedthrough"), _ref(freq, case, "jacobi"))
    print(
        f"case {case}: references differ by {agree * 1e3:.3g} mHz; the raw "
        f"{REF_STEPS[1] * 1e3:g} ms runs by {raw * 1e3:.3g} mHz"
    )
    assert agree < REF_AGREE, f"{agree * 1e3:.3g} mHz"
    assert raw > 5 * agree  # the agreement is the extrapolations', not the runs'


@pytest.mark.parametrize("case", CASES)
def test_feedthrough_is_more_accurate_than_jacobi(freq, case):
    # against either ordering's reference: the claim does not depend on the reference
    for ref_ordering in ORDERINGS:
        ref = _ref(freq, case, ref_ordering)
        for n in DIVISORS:
            e_ft = _max_diff(freq[(case, "feedthrough", H / n)], ref)
            e_ja = _max_diff(freq[(case, "jacobi", H / n)], ref)
            assert e_ft < e_ja, (ref_ordering, n, e_ft, e_ja)


@pytest.mark.parametrize("case", CASES)
def test_default_step_meets_the_1_mhz_criterion(freq, case):
    # the default ordering (feedthrough, with the DGs' voltages extrapolated as phasors that
    # turn with the COI frequency) at h = 0.5 ms, against the Jacobi runs' reference
    # (independent of the ordering under test) and against its own
    f = freq[(case, "feedthrough", H)]
    err = _max_diff(f, _ref(freq, case, "jacobi"))
    own = _max_diff(f, _ref(freq, case, "feedthrough"))
    print(
        f"case {case}, feedthrough, h = {H * 1e3:g} ms: {err * 1e3:.3g} mHz against the "
        f"jacobi reference, {own * 1e3:.3g} mHz against the feedthrough reference"
    )
    assert err < TOL, f"{err * 1e3:.3g} mHz"
    assert own < TOL, f"{own * 1e3:.3g} mHz"


@pytest.mark.xfail(
    strict=True,
    reason="Jacobi reads the Network's voltages one step late (its feedthrough lag): at "
    "0.5 ms it does not meet 1 mHz; the default ordering is feedthrough",
)
@pytest.mark.parametrize("case", CASES)
def test_jacobi_at_the_default_step_meets_the_1_mhz_criterion(freq, case):
    err = _max_diff(freq[(case, "jacobi", H)], _ref(freq, case, _other("jacobi")))
    assert err < TOL, f"jacobi, h = {H * 1e3:g} ms: {err * 1e3:.3g} mHz"
