"""The test microgrid as FMUs: network data and the Network FMU's resource file, the
pandapower twin, the operating point, the system builder, the Supervisor's slot protocol,
disturbance signals, scenario files, the paper's metrics of a run, and ``data/``.

Layer rule: imports :mod:`orchestrator.cosim` only (never ``analysis`` or ``studies``). The FFC
coefficient sets of case 1 are designed above it and handed to the builder as data.
"""
