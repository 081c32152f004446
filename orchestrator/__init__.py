"""mgcosim: FMI co-simulation of feedforward frequency control in a self-healing microgrid.

The package bundles four FMI 2.0 FMUs built from C sources at install time
(:mod:`orchestrator.fmus`), the master algorithm, the analytical model of the paper and the
case studies.  The command-line interface is ``mgcosim`` (:mod:`orchestrator.cli`).
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
