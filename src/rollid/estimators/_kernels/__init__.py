"""Compiled per-sample loops (numba, ``cache=True``).

Nothing here validates or allocates Python objects: inputs are finite float64
arrays checked by :mod:`rollid.record` and the friendly estimator classes.
One module per algorithm so that each can be read against its equations.
"""
