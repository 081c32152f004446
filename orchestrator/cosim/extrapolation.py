"""Input extrapolation: what a unit's inputs do between two communication points.

A Co-Simulation unit holds an input at the value it was given at the communication point
t_k unless the importer tells it how the input moves.  The master tells it with one straight
line per input and step,

    u(t) = u_k + du_k (t - t_k),        t_k <= t <= t_{k+1},

sent to an FMI 2.0 unit as the value u_k (``fmi2SetReal``) and its derivative du_k
(``fmi2SetRealInputDerivatives``, order 1; the unit declares ``canInterpolateInputs``); an
FMI 3.0 unit is given u_k + du_k (t_s - t_k) at each intermediate-update point t_s of the
step (:meth:`Line.at`).  :class:`Extrapolation` computes (u_k, du_k) for every extrapolated
input of a system once per communication point, by one of :data:`METHODS`.  Rotating inputs
(:class:`~orchestrator.cosim.system.RotatingInput`) are phasor pairs u = re + j im with a
rate r (an output: the frequency deviation, in pu, of the frame the phasor turns in);
extrapolated inputs (:class:`~orchestrator.cosim.system.ExtrapolatedInput`) are scalars.

``"rotation"``
    du_k = j omega_b r_k u_k for a pair: the phasor turns at omega_b r_k and keeps its
    magnitude and its angle in the turning frame; scalars are not extrapolated.  The
    change of the magnitude and angle is held over the step: first order in h.
``"difference"``
    The backward difference of the last two communication points,
    du_k = (u_k - u_{k-1}) / (t_k - t_{k-1}), for pairs (complex) and scalars: first order
    in the derivative, so the held part of the input is second order in h.
``"derotated"``
    For a pair, the difference of the de-rotated phasor plus the exact rotation,

        du_k = j omega_b r_k u_k + (u_k - u_{k-1} exp(j dphi_k)) / (t_k - t_{k-1}),
        dphi_k = omega_b (r_k + r_{k-1}) (t_k - t_{k-1}) / 2,

    (the phasor u_{k-1} turned to t_k at the trapezoidal mean of the rate, so the
    difference holds only the change of magnitude and angle in the turning frame); scalars
    as ``"difference"``.

Restart: a difference never spans a discontinuity.  Every communication point where events
were applied (switchings, deliveries, any :class:`~orchestrator.cosim.system.Event`) starts
a new history for every input: the engine passes ``epoch``, the number of event points
whose values its outputs already show when it reads them, and two samples of different
epochs are not differenced.  A scalar input whose source is sampled and held every T
(``ExtrapolatedInput.sample_period``: the source jumps at t_0 + j T) also starts a new
history when j changes between two samples.  On the first step of a history a pair gets
the rotation term alone and a scalar is held (du_k = 0).

Examples
--------
A phasor turning at 2 rad/s with a magnitude falling by 0.1 per second, sampled at 0 and
0.01 s: ``"derotated"`` gives the rotation of the last sample plus the change of magnitude.

>>> import numpy as np
>>> ex = Extrapolation("derotated", pairs=[(0, 1, 2, 1.0)], scalars=[], start_time=0.0)
>>> def sample(t):
...     v = (1.0 - 0.1 * t) * np.exp(2j * t)
...     return np.array([v.real, v.imag, 2.0])
>>> first = ex.step(0.0, sample(0.0), epoch=0)  # no history: rotation alone
>>> first.du.round(6).tolist()
[-0.0, 2.0]
>>> line = ex.step(0.01, sample(0.01), epoch=0)
>>> exact = -0.1 * np.exp(0.02j) + 2j * (1.0 - 0.001) * np.exp(0.02j)
>>> bool(abs(complex(*line.du) - exact) < 1e-12)
True
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["METHODS", "Line", "Extrapolation"]

#: The extrapolation methods (module docstring); ``"rotation"`` is the master's default.
METHODS = ("rotation", "difference", "derotated")


def _turn(x: float) -> tuple[float, float]:
    """(cos x, sin x) in the operations of ``turn`` in fmus/core/mgcore_extrap.c (the core
    uses no libm): x halved to |y| <= 1/32, Taylor polynomials to y^8 and y^9, doubled back
    by squaring e^{jy}."""
    y, m = x, 0
    while (y > 0.03125 or y < -0.03125) and m < 64:
        y = y * 0.5
        m += 1
    y2 = y * y
    c = 1.0 + y2 * (-1.0 / 2.0 + y2 * (1.0 / 24.0 + y2 * (-1.0 / 720.0 + y2 * (1.0 / 40320.0))))
    s = y * (
        1.0 + y2 * (-1.0 / 6.0 + y2 * (1.0 / 120.0 + y2 * (-1.0 / 5040.0 + y2 * (1.0 / 362880.0))))
    )
    for _ in range(m):
        c, s = c * c - s * s, 2.0 * c * s
    return c, s


@dataclass(frozen=True)
class Line:
    """The inputs over one step: u(t) = u + du (t - t) for t from ``t`` to the next point.

    ``u`` and ``du`` list the pairs first (re, im of each, in the order given to
    :class:`Extrapolation`), then the scalars.
    """

    t: float
    u: np.ndarray
    du: np.ndarray

    def at(self, t: float) -> np.ndarray:
        """The extrapolated inputs at time ``t`` of the step (FMI 3.0 intermediate update).

        Parameters
        ----------
        t : float

        Returns
        -------
        numpy.ndarray
        """
        return self.u + self.du * (t - self.t)


class Extrapolation:
    """(u_k, du_k) of every extrapolated input at each communication point.

    Parameters
    ----------
    method : {"rotation", "difference", "derotated"}
    pairs : sequence of (int, int, int, float)
        Per phasor pair: the indices of its real part, imaginary part and rate in the
        sample vector given to :meth:`step`, and omega_b (rad/s per unit of rate).
    scalars : sequence of (int, float or None)
        Per scalar input: its index in the sample vector and its source's sampling period
        T in seconds (None: continuous between events).
    start_time : float
        t_0, the start of the run (the phase of the sampling periods).

    Raises
    ------
    ValueError
        For an unknown method, scalars with ``"rotation"``, or a period that is not finite
        and > 0.
    """

    def __init__(
        self,
        method: str,
        pairs: Sequence[tuple[int, int, int, float]],
        scalars: Sequence[tuple[int, float | None]],
        start_time: float,
    ):
        if method not in METHODS:
            raise ValueError(f"extrapolation = {method!r} must be one of {METHODS}")
        if method == "rotation" and len(scalars):
            raise ValueError(
                "extrapolation = 'rotation' extrapolates rotating inputs only; extrapolated "
                "(scalar) inputs need 'difference' or 'derotated'"
            )
        for _, period in scalars:
            if period is not None and not (math.isfinite(period) and period > 0):
                raise ValueError(f"sample_period = {period!r} must be finite and > 0")
        self.method = method
        self.t0 = float(start_time)
        # the sample vector's entries in the line's order: re, im of each pair, then scalars
        self._gather = np.array(
            [i for p in pairs for i in (p[0], p[1])] + [sc[0] for sc in scalars], dtype=np.intp
        )
        self._rate = np.array([p[2] for p in pairs], dtype=np.intp)
        self._omega_b = np.array([p[3] for p in pairs], dtype=np.float64)
        self._n_pair = 2 * len(pairs)
        self._sampled = np.array([sc[1] is not None for sc in scalars], dtype=bool)
        self._period = np.array([sc[1] or 1.0 for sc in scalars], dtype=np.float64)
        self._any_sampled = bool(self._sampled.any())
        self.n = len(self._gather)
        #: the sample vector's index of each entry of a line (pairs' re, im, then scalars)
        self.sources = self._gather
        # (t, u, rate, epoch, sample index of each scalar) at the latest point and the one
        # before it
        self._last: tuple | None = None
        self._prev: tuple | None = None

    def _index(self, t: float) -> np.ndarray | None:
        """j of the sample instant t_0 + j T at or before t, per sampled scalar."""
        if not self._any_sampled:
            return None
        return np.floor((t - self.t0) / self._period + 1e-9)

    def step(self, t: float, values: np.ndarray, epoch: int) -> Line:
        """The line of every input from communication point ``t`` to the next.

        Parameters
        ----------
        t : float
            The communication point t_k.  A second call at the same point (the master
            propagates initial values more than once) replaces that point's sample.
        values : numpy.ndarray
            The sample vector: the inputs' values (and the pairs' rates) at ``t``.
        epoch : int
            The number of event points before these values (module docstring, Restart).

        Returns
        -------
        Line
        """
        u = values[self._gather]
        rate = values[self._rate]
        j = self._index(t)
        if self._last is None:
            self._prev = None
        elif t != self._last[0]:
            self._prev = self._last
        prev = self._prev
        self._last = (t, u, rate, epoch, j)

        npair = self._n_pair
        du = np.zeros(self.n)
        # the rotation term, in real arithmetic (as fmus/core does)
        w = self._omega_b * rate
        du[0:npair:2] = -(w * u[1:npair:2])
        du[1:npair:2] = w * u[0:npair:2]
        if prev is None or prev[3] != epoch or self.method == "rotation":
            return Line(t, u, du)  # no history: the rotation term alone, scalars held
        dt = t - prev[0]
        # real arithmetic in the operations of fmus/core/mgcore_extrap.c (the same bits)
        re, im = u[0:npair:2], u[1:npair:2]
        p_re, p_im = prev[1][0:npair:2], prev[1][1:npair:2]
        if self.method == "difference":
            du[0:npair:2] = (re - p_re) / dt
            du[1:npair:2] = (im - p_im) / dt
        else:
            dphi = self._omega_b * (0.5 * dt) * (rate + prev[2])
            c, sn = np.array([_turn(x) for x in dphi.tolist()]).reshape(-1, 2).T
            du[0:npair:2] += (re - (p_re * c - p_im * sn)) / dt
            du[1:npair:2] += (im - (p_re * sn + p_im * c)) / dt
        du[npair:] = (u[npair:] - prev[1][npair:]) / dt
        if j is not None:
            du[npair:][self._sampled & (j != prev[4])] = 0.0
        return Line(t, u, du)

    def chord(self, t: float, values: np.ndarray, t_next: float, predicted: np.ndarray) -> Line:
        """The straight line from the values at ``t`` to predicted values at ``t_next``
        (the corrector of a predictor-corrector step); a sampled scalar whose sample
        instant falls in (t, t_next] is held.  Keeps no history.

        Parameters
        ----------
        t, t_next : float
            The communication point and the next one.
        values, predicted : numpy.ndarray
            Sample vectors (as for :meth:`step`) at ``t`` and, predicted, at ``t_next``.

        Returns
        -------
        Line
        """
        u, u_next = values[self._gather], predicted[self._gather]
        du = (u_next - u) / (t_next - t)
        j0, j1 = self._index(t), self._index(t_next)
        if j0 is not None:
            du[self._n_pair :][self._sampled & (j0 != j1)] = 0.0
        return Line(t, u, du)
