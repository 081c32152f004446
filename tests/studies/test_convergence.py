"""Step-size convergence of the master on the microgrid (docs/convergence.md, short window).

The single-event study's first operation (TSW4 closes) is moved to t_op = 0.5 s and the run
stops 1 s later, so a window that includes the operation and the first second of the
frequency transient runs in well under a second per step size.  Both orderings run at the
default step h = ``DEFAULT_STEP``, h / 2 and h / 4; the COI frequency ``sup.f_coi`` (x 60 Hz) is
compared on a common grid.  The checks: the runs stay at 60 Hz (to 1 uHz) before the
operation at every step, the coupling error is first order in h (halving h halves the
difference), the feedthrough ordering is more accurate than Jacobi at every step, and the
default step meets the 1 mHz criterion against a finer step in the feedthrough ordering
(Jacobi, with its one-step lag, does not: an expected failure).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from orchestrator.analysis import ffc
from orchestrator.microgrid import scenario
from orchestrator.microgrid.scenario import DEFAULT_STEP, Operation

ROOT = Path(__file__).resolve().parents[2]
F0 = 60.0
TOL = 1e-3  # Hz: the convergence criterion
H = DEFAULT_STEP
M = max(1, round(0.01 / H))  # decimation at h: a grid of about 10 ms
GRID = M * H
T_OP = GRID * round(0.5 / GRID)  # the operation on every step's grid
STOP = T_OP + GRID * round(1.0 / GRID)
ORDERINGS = ("feedthrough", "jacobi")
DIVISORS = (1, 2, 4)  # steps h, h / 2, h / 4


def _scenario() -> scenario.Scenario:
    base = scenario.load(ROOT / "scenarios" / "single_event.toml")
    first = base.operations[0]
    assert (first.switch, first.action) == ("TSW4", "close")
    op = Operation(time=T_OP, switch=first.switch, action=first.action, ffc=first.ffc)
    return base.with_changes(case=2, stop_time=STOP, operations=(op,))


@pytest.fixture(scope="module")
def freq() -> dict[tuple[str, int], pd.Series]:
    """COI frequency in Hz per (ordering, divisor), indexed by the grid sample number."""
    scn = _scenario()
    out = {}
    for ordering in ORDERINGS:
        for n in DIVISORS:
            s = scn.with_changes(
                step=H / n, ordering=ordering, decimation=M * n, record=("sup.f_coi",)
            )
            r = ffc.simulate(s)
            assert r.ok, r.error
            t = r.data.index.to_numpy()
            k = np.rint(t / GRID).astype(np.int64)
            np.testing.assert_allclose(k * GRID, t, atol=1e-9)
            out[(ordering, n)] = pd.Series(r.data["sup.f_coi"].to_numpy() * F0, index=k)
    ref = out[("feedthrough", 4)]
    for f in out.values():
        assert f.index.equals(ref.index)
        assert np.all(np.isfinite(f.to_numpy()))
    return out


def _max_diff(a: pd.Series, b: pd.Series) -> float:
    return float(np.max(np.abs(a.to_numpy() - b.to_numpy())))


def test_flat_before_the_operation(freq):
    before = freq[("feedthrough", 4)].index < round(T_OP / GRID)
    # flat to the power flow's tolerance (a few nHz), whatever the step and the ordering
    for f in freq.values():
        np.testing.assert_allclose(f.to_numpy()[before], F0, rtol=0, atol=1e-6)
    # the operation moves the frequency (so the comparisons below mean something)
    assert F0 - freq[("feedthrough", 4)].min() > 0.1


@pytest.mark.parametrize("ordering", ORDERINGS)
def test_coupling_error_is_first_order(freq, ordering):
    d1 = _max_diff(freq[(ordering, 1)], freq[(ordering, 2)])  # ~ C h / 2
    d2 = _max_diff(freq[(ordering, 2)], freq[(ordering, 4)])  # ~ C h / 4
    assert d2 > 0
    assert 1.4 < d1 / d2 < 2.6, (d1, d2)  # 2 for first order (1.88 and 1.66 at h = 1 ms)


def test_feedthrough_is_more_accurate_than_jacobi(freq):
    # first-order Richardson extrapolation of the feedthrough runs as the exact solution
    exact = 2.0 * freq[("feedthrough", 4)] - freq[("feedthrough", 2)]
    for n in DIVISORS:
        e_ft = _max_diff(freq[("feedthrough", n)], exact)
        e_ja = _max_diff(freq[("jacobi", n)], exact)
        assert e_ft < e_ja, (n, e_ft, e_ja)


def test_default_step_meets_the_1_mhz_criterion(freq):
    # the default ordering (feedthrough, with the DGs' voltages extrapolated as phasors that
    # turn with the COI frequency) at the default step, against h / 4
    err = _max_diff(freq[("feedthrough", 1)], freq[("feedthrough", 4)])
    print(f"feedthrough, h = {H * 1e3:g} ms: {err * 1e3:.3g} mHz against h / 4")
    assert err < TOL, f"feedthrough, h = {H * 1e3:g} ms: {err * 1e3:.3g} mHz"


@pytest.mark.xfail(
    strict=True,
    reason="Jacobi reads the Network's voltages one step late (its feedthrough lag): at "
    "the default step it does not meet 1 mHz; the default ordering is feedthrough",
)
def test_jacobi_at_the_default_step_meets_the_1_mhz_criterion(freq):
    err = _max_diff(freq[("jacobi", 1)], freq[("feedthrough", 4)])
    assert err < TOL, f"jacobi, h = {H * 1e3:g} ms: {err * 1e3:.3g} mHz"
