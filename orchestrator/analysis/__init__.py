"""The analytical microgrid model, FFC design and small-signal analysis (paper Secs. II-III)."""
