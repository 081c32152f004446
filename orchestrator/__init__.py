"""mgcosim: FMI co-simulation of feedforward frequency control in a self-healing microgrid.

The package bundles four FMI 2.0 FMUs built from C sources at install time, in layers that
import only downwards:

* :mod:`orchestrator.cosim`: FMI 2.0 co-simulation of any FMUs (FMU paths, master, delays,
  SSP, libcosim, linearization);
* :mod:`orchestrator.microgrid`: the test microgrid as FMUs (network, builder, Supervisor
  protocol, scenarios, metrics);
* :mod:`orchestrator.analysis`: the analytical model, FFC design, small-signal analysis;
* :mod:`orchestrator.studies`: runs, sweeps, reproduce, plots;
* :mod:`orchestrator.cli`: the command-line interface ``mgcosim`` on top.
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
