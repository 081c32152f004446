"""What an importer that holds the inputs over each step gets, at the default step.

FMI 3.0 has no input derivatives: an importer that gives the units no Intermediate Update
callback (fmpy's ``simulate_fmu``, Ecos) steps the DGs with their terminal voltage, their
reference dFR and the Supervisor with the SG speeds held over each step; an FMI 2.0
importer that sends no ``fmi2SetRealInputDerivatives`` gets the same.  This runs the
single-event study (``scenarios/single_event.toml``, cases 2 and 1) at the scenario's default
step with ``extrapolation = "none"`` and with the default coupling, and prints the largest COI
frequency error of each at every communication point against the default coupling at a
fifth of the step (its own error is below 0.01 mHz there, docs/convergence.md).

Run: ``python benchmarks/bench_held_inputs.py``.
"""

from __future__ import annotations

import sys

import numpy as np

from orchestrator.analysis import ffc
from orchestrator.microgrid import builder as microgrid
from orchestrator.microgrid import scenario


def coi_hz(scn):
    """The COI frequency in Hz of a run, indexed by its time in whole nanoseconds."""
    system = microgrid.build(scn, ffc.sets_for(scn))
    r = microgrid.make_master(system, scn).run(scn.stop_time, system.events)
    assert r.ok, r.error
    f = r.data["sup.f_coi"] * 60.0
    f.index = np.round(f.index.to_numpy() * 1e9).astype(np.int64)
    return f


def main() -> int:
    base = scenario.shipped("single_event")
    h = base.step
    for case in (2, 1):
        scn = base.with_changes(case=case, decimation=1, record=("sup.f_coi",))
        ref = coi_hz(scn.with_changes(step=h / 5))
        for method in ("none", scn.extrapolation):
            f = coi_hz(scn.with_changes(extrapolation=method))
            common = f.index.intersection(ref.index)
            err = np.abs(f.loc[common].to_numpy() - ref.loc[common].to_numpy())
            k = int(np.argmax(err))
            print(
                f"single event, case {case}, h = {h * 1e3:g} ms, extrapolation {method!r}: "
                f"max |f - f_ref| = {err[k] * 1e3:.3f} mHz at t = {common[k] * 1e-9:.3f} s "
                f"({len(common)} points)"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
