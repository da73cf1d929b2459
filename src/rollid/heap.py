"""Keep freed memory from lingering in the C heap (glibc), for long records.

glibc's malloc raises its mmap threshold each time a block that came from ``mmap`` is
freed (up to 32 MB): after the first few 0.5 MB chunk temporaries are freed, later ones
come from the heap, which fragments and is not given back.  Measured on ``rollid
identify`` of a 1 h record at 1 kHz: 80–120 MB of resident memory more at every stage
(docs/benchmarks-memory.md).  Fixing the thresholds turns that adjustment off, so that
large temporaries are mapped and unmapped, as the first ones are.

Process-wide: called once by the command line (``rollid.cli.run``), not by the library.
"""

from __future__ import annotations

import ctypes
import os

__all__ = ["MMAP_THRESHOLD", "fix_malloc_thresholds"]

#: glibc's default mmap threshold (128 KiB), kept fixed.
MMAP_THRESHOLD = 128 * 1024
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3


def fix_malloc_thresholds() -> bool:
    """Fix glibc's mmap and trim thresholds at 128 KiB; True if done (False elsewhere:
    another C library, or no ``mallopt``)."""
    try:    # (platform.libc_ver() reads the whole interpreter binary: 1 s)
        if not os.confstr("CS_GNU_LIBC_VERSION").startswith("glibc"):
            return False
    except (AttributeError, ValueError, OSError):
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    ok = mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD) == 1
    return bool(mallopt(_M_TRIM_THRESHOLD, MMAP_THRESHOLD) == 1 and ok)
