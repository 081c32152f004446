"""The small-signal model against the co-simulation (Fig. 8 analog), case 2.

Reference: the co-simulation of the same operation from the same power-flow equilibrium.
The linear model is independent of it: DG models from the FMUs' ME linearization, the
network from the data (Y_A, D_L), the SFC from the Supervisor's ME linearization, sampled.
"""

from __future__ import annotations

from functools import cache

import pytest

from orchestrator.analysis import smallsignal


@cache
def comparison(name: str) -> dict:
    sw, action, start = smallsignal.FIG8_OPERATIONS[name]
    # 10 s after the operation: the paper's switching interval, the window of its Fig. 8
    _, _, figures = smallsignal.compare_operation(sw, action, start, length=10.0)
    for sig, f in figures.items():
        print(
            f"{name} {sig}: NRMSE {f['nrmse']:.2%}, extreme co-sim {f['extreme_cosim']:.5f}, "
            f"linear {f['extreme_linear']:.5f} ({f['extreme_rel_diff']:.2%})"
        )
    return figures


@pytest.mark.parametrize("name", list(smallsignal.FIG8_OPERATIONS))
@pytest.mark.parametrize("signal", ["df", "P_M", "P_IG", "P_L"])
def test_linear_model_follows_the_co_simulation(name, signal):
    # RMS error relative to the peak below 5 %
    assert comparison(name)[signal]["nrmse"] < 0.05


@pytest.mark.parametrize("name", list(smallsignal.FIG8_OPERATIONS))
def test_load_demand_step_and_final_value(name):
    f = comparison(name)["P_L"]
    # the load-demand step and its recovery: the extreme (the final value) within 5 %
    assert f["extreme_rel_diff"] < 0.05


@pytest.mark.parametrize("name", list(smallsignal.FIG8_OPERATIONS))
def test_frequency_nadir_within_5_percent(name):
    assert comparison(name)["df"]["extreme_rel_diff"] < 0.05
