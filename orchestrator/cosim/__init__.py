"""FMI 2.0 co-simulation of any FMUs: FMU paths, the master and its engines, delay and link
models, SSP read/write, libcosim interop, linearization of FMUs through their ME interface.

Layer rule: this package knows nothing of microgrids. It imports nothing from the other
subpackages of :mod:`orchestrator` (only the standard library, numpy, pandas, fmpy).
"""
