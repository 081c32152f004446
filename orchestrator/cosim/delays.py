"""Communication-link models: fixed delay, seeded random jitter and packet loss.

A value sent at time t over a link with delay d arrives at t + d (d >= 0).  With jitter, each
packet gets an extra delay drawn from a seeded generator; with loss, each packet is dropped
with probability ``loss``.  The receiver holds the newest value that has arrived (a packet
overtaken by a newer one is ignored), as a sample-and-hold network interface does.

Examples
--------
>>> from orchestrator.cosim.delays import LinkModel
>>> link = LinkModel(delay=0.05)
>>> link.arrival(1.0)
1.05
>>> LinkModel(delay=0.1, loss=1.0, seed=1).arrival(0.0) is None
True
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

__all__ = ["LinkModel", "DelayLine"]


@dataclass
class LinkModel:
    """Delay, jitter and loss of one connection.

    Parameters
    ----------
    delay : float
        Fixed delay d >= 0 in seconds.
    jitter : float
        Mean of the extra random delay in seconds (exponentially distributed, >= 0);
        0 disables it.
    loss : float
        Probability in [0, 1] that a packet is dropped.
    seed : int or None
        Seed of the link's own random generator (runs are reproducible).
    quantum : float or None
        When given, arrival times are rounded up to a multiple of it (the master's step),
        so that a delivery lands on a communication point.
    """

    delay: float = 0.0
    jitter: float = 0.0
    loss: float = 0.0
    seed: int | None = None
    quantum: float | None = None
    _rng: np.random.Generator = field(init=False, repr=False)

    def __post_init__(self):
        for name in ("delay", "jitter"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"link {name} = {value!r} must be finite and >= 0")
        if not (0.0 <= self.loss <= 1.0):
            raise ValueError(f"link loss = {self.loss!r} must be in [0, 1]")
        if self.quantum is not None and not (self.quantum > 0):
            raise ValueError(f"link quantum = {self.quantum!r} must be > 0")
        self._rng = np.random.default_rng(self.seed)

    @property
    def is_ideal(self) -> bool:
        """True when the link neither delays, jitters nor loses."""
        return self.delay == 0 and self.jitter == 0 and self.loss == 0

    def arrival(self, t_send: float) -> float | None:
        """Arrival time of a packet sent at ``t_send``, or None if it is lost.

        Draws from the model's own generator (seeded once, when the model is made); a
        run uses :meth:`sampler` instead, so that every run of a master starts the
        stream afresh."""
        return self._arrive(t_send, *self._draw(self._rng))

    def sampler(self):
        """A fresh ``arrival(t_send)`` function with its own generator seeded by ``seed``.

        Returns
        -------
        callable
            ``arrival(t_send) -> float | None``, the same stream of draws as a new
            :class:`LinkModel` with this seed would give.
        """
        rng = np.random.default_rng(self.seed)
        return lambda t_send: self._arrive(t_send, *self._draw(rng))

    def draw(self, rng: np.random.Generator) -> tuple[bool, float]:
        """One packet's draws: (lost, extra delay), from ``rng``."""
        return self._draw(rng)

    def _draw(self, rng: np.random.Generator) -> tuple[bool, float]:
        # draw both numbers for every packet so that loss and jitter streams stay aligned
        u = rng.random()
        extra = rng.exponential(self.jitter) if self.jitter > 0 else 0.0
        return bool(u < self.loss), float(extra)

    def arrive(self, t_send: float, extra: float) -> float:
        """Arrival time of a packet sent at ``t_send`` with the extra (jitter) delay
        ``extra``: ``t_send + delay + extra``, rounded up to the quantum if there is one."""
        t = t_send + self.delay + extra
        if self.quantum:
            k = math.ceil((t - 1e-9 * self.quantum) / self.quantum)
            t = k * self.quantum
        return t

    def _arrive(self, t_send: float, lost: bool, extra: float) -> float | None:
        return None if lost else self.arrive(t_send, extra)


class DelayLine:
    """The packets in flight on one link and the value the receiver holds.

    The packet sent at t carries the last value sent at t: a second send at the same time
    updates it, wherever it is (in flight, or already delivered and held).
    """

    __slots__ = ("model", "queue", "held", "held_sent", "last_sent", "last_lost", "_arrival")

    def __init__(self, model: LinkModel, initial: float):
        self.model = model
        self._arrival = model.sampler()
        self.reset(initial)

    def reset(self, initial: float) -> None:
        """Hold ``initial``, nothing in flight, nothing sent yet (the start of a run)."""
        self.queue: deque[tuple[float, float, float]] = deque()  # (arrival, sent, value)
        self.held = initial
        self.held_sent = -math.inf
        self.last_sent = -math.inf
        self.last_lost = False

    def send(self, t: float, value: float) -> None:
        """Send ``value`` at time ``t`` (a second send at the same time updates the packet)."""
        if t == self.last_sent:
            if self.last_lost:
                return
            if self.queue and self.queue[-1][1] == t:
                self.queue[-1] = (self.queue[-1][0], t, value)
            elif self.held_sent == t:  # delivered already: the receiver holds the update
                self.held = value
            return
        self.last_sent = t
        arrival = self._arrival(t)
        self.last_lost = arrival is None
        if arrival is not None:
            self.queue.append((arrival, t, value))

    def receive(self, t: float) -> float:
        """Return the value held at time ``t`` (newest arrived by send time)."""
        if self.queue:
            eps = 1e-9 * max(1.0, abs(t))
            keep = deque()
            for arrival, sent, value in self.queue:
                if arrival <= t + eps:
                    if sent > self.held_sent:
                        self.held, self.held_sent = value, sent
                else:
                    keep.append((arrival, sent, value))
            self.queue = keep
        return self.held
