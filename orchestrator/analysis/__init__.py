"""The analytical microgrid model, FFC design, small-signal analysis and Table I (paper
Secs. II-III).

Layer rule: imports :mod:`orchestrator.cosim` and :mod:`orchestrator.microgrid` (never
``studies``).
"""
