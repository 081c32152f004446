"""The input extrapolation's formulas (orchestrator/cosim/extrapolation.py) on sampled
signals whose values and derivatives are known in closed form.

References: the formulas of the module docstring written out here by hand, and the exact
derivative of the sampled signal (to show which method is exact for which signal)."""

from __future__ import annotations

import numpy as np
import pytest

from orchestrator.cosim.extrapolation import METHODS, Extrapolation

OMEGA_B = 2 * np.pi * 60
R = 0.004  # pu: the rate the phasor turns with (omega_b R = 1.5 rad/s)


def phasor(t, magnitude=lambda t: 1.0 - 0.3 * t**2):
    """A phasor turning at omega_b R with a changing magnitude, and its exact derivative."""
    w = OMEGA_B * R
    a = magnitude(t)
    da = (magnitude(t + 1e-7) - magnitude(t - 1e-7)) / 2e-7
    v = a * np.exp(1j * (w * t + 0.2))
    return v, (da + 1j * w * a) * np.exp(1j * (w * t + 0.2))


def sample(t, s=0.0, **kw):
    """The sample vector [re, im, rate, scalar]."""
    v, _ = phasor(t, **kw)
    return np.array([v.real, v.imag, R, s])


def extrapolation(method, scalars=((3, None),)):
    return Extrapolation(method, [(0, 1, 2, OMEGA_B)], list(scalars), start_time=0.0)


def test_the_rotation_term_is_j_omega_b_r_u():
    line = extrapolation("rotation", scalars=()).step(0.3, sample(0.3), epoch=0)
    v, _ = phasor(0.3)
    w = OMEGA_B * R
    assert line.du.tolist() == [-(w * v.imag), w * v.real]
    assert line.u.tolist() == [v.real, v.imag]


@pytest.mark.parametrize("method", ["difference", "derotated"])
def test_the_differences_of_the_last_two_points(method):
    ex = extrapolation(method)
    h, t = 2e-3, 0.5
    ex.step(t - h, sample(t - h, s=0.25), epoch=3)
    line = ex.step(t, sample(t, s=0.75), epoch=3)
    v, v_prev = phasor(t)[0], phasor(t - h)[0]
    w = OMEGA_B * R
    if method == "difference":
        dv = (v - v_prev) / h
    else:
        dv = 1j * w * v + (v - v_prev * np.exp(1j * w * h)) / h
    np.testing.assert_allclose(line.du, [dv.real, dv.imag, (0.75 - 0.25) / h], rtol=1e-12)


def test_derotated_is_exact_for_a_pure_rotation_and_both_are_first_order_otherwise():
    """A phasor of constant magnitude: the de-rotated difference is zero, so "derotated"
    gives its exact derivative, where "difference" is off by O(h).  With a changing
    magnitude both estimate the derivative to first order in h."""
    for magnitude, exact_derotated in ((lambda t: 1.05, True), (lambda t: 1.0 - 0.3 * t**2, False)):
        errs = {m: [] for m in ("difference", "derotated")}
        for h in (4e-3, 2e-3, 1e-3):
            for m in errs:
                ex = extrapolation(m, scalars=())
                ex.step(1.0 - h, sample(1.0 - h, magnitude=magnitude)[:3], epoch=0)
                du = ex.step(1.0, sample(1.0, magnitude=magnitude)[:3], epoch=0).du
                errs[m].append(abs(complex(*du) - phasor(1.0, magnitude)[1]))
        ratios = np.array(errs["difference"][:-1]) / np.array(errs["difference"][1:])
        np.testing.assert_allclose(ratios, 2.0, rtol=0.02)  # first order
        if exact_derotated:
            assert max(errs["derotated"]) < 1e-9 < min(errs["difference"])
        else:
            ratios = np.array(errs["derotated"][:-1]) / np.array(errs["derotated"][1:])
            np.testing.assert_allclose(ratios, 2.0, rtol=0.02)


@pytest.mark.parametrize("method", ["difference", "derotated"])
def test_an_event_point_restarts_the_history(method):
    """Samples of two epochs are not differenced: the rotation term alone, scalars held."""
    ex = extrapolation(method)
    ex.step(0.1, sample(0.1, s=1.0), epoch=0)
    line = ex.step(0.101, sample(0.101, s=5.0), epoch=1)
    v = phasor(0.101)[0]
    w = OMEGA_B * R
    assert line.du.tolist() == [-(w * v.imag), w * v.real, 0.0]
    # the next point differences again, from the restart point
    line = ex.step(0.102, sample(0.102, s=6.0), epoch=1)
    assert line.du[2] == pytest.approx(1000.0, rel=1e-9)


def test_a_sampled_scalar_restarts_at_its_sample_instants():
    """A source sampled and held every T from t0 jumps at t0 + j T: the difference that
    spans such an instant is replaced by a hold; a continuous scalar is differenced."""
    t0, period, h = 0.05, 0.02, 0.005
    ex = Extrapolation("difference", [], [(0, period), (1, None)], start_time=t0)
    times = t0 + h * np.arange(13)
    held = np.floor((times - t0) / period + 1e-9)  # the staircase: one step per instant
    ramp = 3.0 * times
    du = np.array(
        [ex.step(t, np.array([held[k], ramp[k]]), epoch=0).du for k, t in enumerate(times)]
    )
    jumps = np.flatnonzero(np.diff(held)) + 1
    assert jumps.tolist() == [4, 8, 12]  # the instants t0 + j T lie on the points
    assert np.all(du[:, 0] == 0.0)  # held across each jump, and zero between them
    np.testing.assert_allclose(du[1:, 1], 3.0, rtol=1e-9)
    assert du[0, 1] == 0.0  # no history at the first point


def test_a_second_call_at_one_point_replaces_its_sample():
    ex = extrapolation("difference")
    ex.step(0.0, sample(0.0, s=1.0), epoch=0)
    ex.step(0.01, sample(0.01, s=99.0), epoch=0)
    line = ex.step(0.01, sample(0.01, s=2.0), epoch=0)  # again at 0.01: differences from 0.0
    assert line.du[2] == pytest.approx(100.0, rel=1e-12)


def test_the_line_at_an_intermediate_point_and_the_chord():
    """``Line.at`` is what an FMI 3.0 unit gets at an intermediate-update point;
    ``chord`` is the corrector's line to a predicted point (a sampled scalar held)."""
    ex = Extrapolation("difference", [(0, 1, 2, OMEGA_B)], [(3, 0.01)], start_time=0.0)
    ex.step(0.0, np.array([1.0, 0.0, R, 4.0]), epoch=0)
    line = ex.step(0.002, np.array([1.0, 0.02, R, 5.0]), epoch=0)
    np.testing.assert_allclose(line.at(0.003), [1.0, 0.03, 5.5], rtol=1e-12)
    chord = ex.chord(0.002, np.array([1.0, 0.02, R, 5.0]), 0.004, np.array([2.0, 0.0, R, 9.0]))
    np.testing.assert_allclose(chord.du, [500.0, -10.0, 2000.0], rtol=1e-12)
    across = ex.chord(0.008, np.array([1.0, 0.0, R, 5.0]), 0.01, np.array([1.0, 0.0, R, 9.0]))
    assert across.du[2] == 0.0  # the sample instant 0.01 lies in (0.008, 0.01]


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="extrapolation = 'cubic' must be one of"):
        Extrapolation("cubic", [], [], 0.0)
    with pytest.raises(ValueError, match="'rotation' extrapolates rotating inputs only"):
        Extrapolation("rotation", [], [(0, None)], 0.0)
    with pytest.raises(ValueError, match=r"sample_period = -1\.0 must be finite and > 0"):
        Extrapolation("difference", [], [(0, -1.0)], 0.0)
    assert METHODS[0] == "rotation"  # the master's default comes first
