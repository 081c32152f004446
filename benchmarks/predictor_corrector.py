"""A predictor-corrector step with rollback by FMU state: a candidate coupling of
``benchmarks/bench_convergence.py`` (docs/convergence.md), measured and not chosen.

Each communication step from t_k to t_{k+1} (feedthrough ordering, Python engine):

1. predictor: every unit stores its state (``fmi2GetFMUstate``) and steps with the master's
   extrapolation (:mod:`orchestrator.cosim.extrapolation`); the outputs at t_{k+1} are read
   and the Network is evaluated there (no events), which gives the predicted inputs
   u^p_{k+1};
2. corrector: every unit goes back to t_k (``fmi2SetFMUstate``) and steps again with each
   extrapolated input on the chord u_k + (u^p_{k+1} - u_k) (t - t_k) / h
   (:meth:`~orchestrator.cosim.extrapolation.Extrapolation.chord`; a sampled input whose
   sample instant is t_{k+1} is held).

Twice the doSteps and the reads of a step, plus a state copy and restore per unit; no
restart is needed at events (both ends of the chord lie on one side of them).  The class
reuses the Python engine's plan; it refuses delayed links (the predicted reads would send
packets into the delay lines).
"""

from __future__ import annotations

import ctypes
import time
from collections import deque

import numpy as np
import pandas as pd

from orchestrator.cosim import master as _m


class PredictorCorrector(_m.Master):
    """:class:`~orchestrator.cosim.master.Master` with a predictor-corrector step (Python
    engine, feedthrough ordering).  ``calls`` counts the FMI calls of the stepping loop.

    ``at_events_only``: correct only the steps that start at an event point (where the
    extrapolation's history restarts and the first step would hold the change); the other
    steps are the master's own."""

    def __init__(self, *args, at_events_only: bool = False, **kwargs):
        kwargs["engine"] = "python"
        super().__init__(*args, **kwargs)
        self.at_events_only = bool(at_events_only)
        if self.ordering != "feedthrough":
            raise ValueError("the predictor-corrector step is written for the feedthrough ordering")
        self.calls = 0

    def _run_python(
        self, stop_time: float, events: list, start_time: float, out=None, chunk_rows=None
    ) -> _m.Result:
        if out is not None:
            raise ValueError("the predictor-corrector master keeps its rows in memory (out=None)")
        wall = time.perf_counter()
        grid = _m.time_grid(start_time, stop_time, self.step, [e.time for e in events])
        recorded = _m.record_mask(grid, start_time, self.step, self.decimation)
        cols = [f"{c}.{v}" for c, v in self._record_list()]
        rows = np.full((int(recorded.sum()), len(cols)), np.nan)
        times = np.full(len(rows), np.nan)
        error, k_done, rec = None, 0, 0
        try:
            self._instantiate(start_time)
            self._build()
            if self.lines:
                raise ValueError("the predictor-corrector step takes zero-delay links only")
            ev = deque(events)
            self._apply_events(ev, start_time)
            for g in self.read_all:
                g(start_time)
            for _ in range(2):
                self._evaluate(start_time)
            for u in self.units.values():
                u.exit_initialization(start_time)
            units = list(self.units.values())
            saved = [ctypes.c_void_p() for _ in units]
            reads = [a for a in self.plan if isinstance(a, (_m._Get, _m._Set))]
            ders = [a for a in self.plan if isinstance(a, _m._Extrapolate)]
            per_eval = sum(1 for _ in reads) + sum(len(a.calls) for a in ders)
            bus = self.bus_view
            for k in range(len(grid) - 1):
                t, t_next = grid[k], grid[k + 1]
                epoch = self._epoch
                self._evaluate(t, ev)
                if recorded[k]:
                    times[rec], rows[rec] = t, bus[self.record_idx]
                    rec += 1
                h = t_next - t
                if self.at_events_only and self._epoch == epoch:
                    for u in units:
                        u.check(u._do_step(u.c, t, h, 1), "fmi2DoStep", t)
                    self.calls += per_eval + len(units)
                    k_done = k + 1
                    continue
                at_k = bus.copy()
                for u, s in zip(units, saved, strict=True):
                    u.check(u.raw["fmi2GetFMUstate"](u.c, ctypes.byref(s)), "fmi2GetFMUstate", t)
                    u.check(u._do_step(u.c, t, h, 1), "fmi2DoStep", t)
                for a in reads:  # the predicted outputs and Network solution at t_next
                    a(t_next)
                predicted = bus.copy()
                for u, s in zip(units, saved, strict=True):
                    u.check(u.raw["fmi2SetFMUstate"](u.c, s), "fmi2SetFMUstate", t)
                bus[:] = at_k
                for a in ders:
                    a.send(a.ex.chord(t, at_k, t_next, predicted).du, t)
                for u in units:
                    u.check(u._do_step(u.c, t, h, 1), "fmi2DoStep", t)
                # evaluate + get/set state + 2 doSteps + predicted reads + corrector ders
                self.calls += (
                    per_eval + 4 * len(units) + len(reads) + sum(len(a.calls) for a in ders)
                )
                k_done = k + 1
            t = grid[-1]
            self._evaluate(t, ev)
            if recorded[-1]:
                times[rec], rows[rec] = t, bus[self.record_idx]
                rec += 1
            for u, s in zip(units, saved, strict=True):
                u.raw["fmi2FreeFMUstate"](u.c, ctypes.byref(s))
        except _m.SimulationError as exc:
            error = exc
        finally:
            for u in self.units.values():
                u.free()
            self.units.clear()
        data = pd.DataFrame(rows[:rec], index=pd.Index(times[:rec], name="time"), columns=cols)
        return _m.Result(data, error, k_done, time.perf_counter() - wall, dict(self.notes))


class OutputDerivatives(_m.Master):
    """:class:`~orchestrator.cosim.master.Master` (Python engine) whose extrapolated inputs
    fed by the outputs ``sources`` of one unit take their derivative from that unit instead
    of the history: what ``fmi2GetRealOutputDerivatives`` (``maxOutputDerivativeOrder = 1``)
    would give, emulated by a probe step of ``eps`` seconds from the communication point
    with rollback by FMU state.  A measurement of what output derivatives would bring, not
    a method (the probe costs a state copy, a step and a restore per point)."""

    def __init__(self, *args, source_unit: str, sources: dict, eps: float = 1e-6, **kwargs):
        # sources: {(component, input): output of source_unit}
        kwargs["engine"] = "python"
        super().__init__(*args, **kwargs)
        self.source_unit, self.sources, self.eps = source_unit, dict(sources), float(eps)

    def _build(self) -> None:
        super()._build()
        k = next(i for i, a in enumerate(self.plan) if isinstance(a, _m._Extrapolate))
        ext = self.plan[k]
        n_pair = 2 * len(self.rotating_inputs)
        pos, names = [], []
        for m, x in enumerate(self.extrapolated_inputs):
            if (x.component, x.variable) in self.sources:
                pos.append(n_pair + m)
                names.append(self.sources[(x.component, x.variable)])
        unit = self.units[self.source_unit]
        n = len(names)
        refs = (ctypes.c_uint * n)(*[unit.element(v).vr for v in names])
        y0, y1 = (ctypes.c_double * n)(), (ctypes.c_double * n)()
        state = ctypes.c_void_p()
        pos = np.array(pos, dtype=np.intp)
        eps = self.eps

        def probe(t: float) -> None:
            du = ext.ex.step(t, ext.values, ext.epoch()).du.copy()
            if t == self._start_time:  # initialization mode (no steps); at rest anyway
                ext.send(du, t)
                return
            get = unit._get_real
            unit.check(get(unit.c, refs, n, y0), "fmi2GetReal", t)
            unit.check(unit.raw["fmi2GetFMUstate"](unit.c, ctypes.byref(state)), "get", t)
            unit.check(unit._do_step(unit.c, t, eps, 1), "fmi2DoStep (probe)", t)
            unit.check(get(unit.c, refs, n, y1), "fmi2GetReal", t)
            unit.check(unit.raw["fmi2SetFMUstate"](unit.c, state), "set", t)
            du[pos] = (np.frombuffer(y1) - np.frombuffer(y0)) / eps
            ext.send(du, t)

        self.plan[k] = probe
        # FMI calls per step: the plan's, the probe's five and one doStep per unit
        reads = sum(1 for a in self.plan if isinstance(a, (_m._Get, _m._Set)))
        self.calls_per_step = reads + len(ext.calls) + 5 + len(self.units)
