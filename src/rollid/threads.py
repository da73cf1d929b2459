"""Thread counts of the numeric libraries in a rollid process.

rollid's linear algebra is a few columns wide (p ≤ 8 parameters: normal equations,
covariances, small least-squares steps) and its compiled loops are sequential, so a
threaded BLAS or OpenMP only spins on them: on `identify` with oe, 100 s at 1 kHz, the
threads that OpenBLAS starts by default took the CPU from 0.19 s to 0.42 s (measured on a
loaded 2-core machine).  Parallel work is done by processes instead (``rollid batch``,
one single-threaded worker per core).  The libraries read these variables when they are
first imported, so they must be set before numpy is.
"""

from __future__ import annotations

import os
from collections.abc import MutableMapping

__all__ = ["SINGLE_THREADED", "single_threaded_defaults"]

#: One thread each for OpenMP, OpenBLAS, MKL and numba.
SINGLE_THREADED = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
                   "MKL_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1"}


def single_threaded_defaults(environ: MutableMapping[str, str] = os.environ) -> dict[str, str]:
    """Set :data:`SINGLE_THREADED` in ``environ`` where it sets nothing itself (the user's
    own thread counts win); returns what was set."""
    done = {}
    for key, value in SINGLE_THREADED.items():
        if key not in environ:
            environ[key] = value
            done[key] = value
    return done
