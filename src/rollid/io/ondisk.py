"""Channels too big for memory: float64 columns in unlinked temporary files, mapped.

A record whose channels would exceed a memory budget (:data:`DEFAULT_BUDGET`, the
``memory_budget`` option of :func:`rollid.io.read_records`) is read chunk by chunk into
temporary files instead of arrays, and the :class:`~rollid.record.Record` gets read-only
memory maps of them.  The numbers are the same bytes, so every stage of an identification
gives the same results as from memory; the difference is where the samples live.  Pages of
a file mapping count in a process's resident set only while they are mapped in: a
background thread (:func:`_release_loop`) gives them back every :data:`RELEASE_S` seconds
(``madvise(MADV_DONTNEED)``: the data stay in the file, i.e. the kernel's page cache, and
the next access maps them in again), so what a stage streams block by block costs its
blocks, not the record.  A whole-array operation on a mapped channel still has that
channel resident while it runs.

The files have no name (``tempfile.TemporaryFile``: ``O_TMPFILE`` where the system has
it, else created and unlinked at once): nothing is left behind, whatever ends the
process.  Outer layer (file system); the core only accepts the read-only maps as
arrays nobody can change (``record._frozen``).
"""

from __future__ import annotations

import mmap
import tempfile
import threading
import time
import weakref
from collections.abc import Iterable

import numpy as np

__all__ = ["DEFAULT_BUDGET", "ColumnSink", "is_mapped", "release", "scratch"]

#: Bytes of float64 channels above which a record is read out of core (64 MiB: 28 min of
#: five channels at 1 kHz).  Below it the record is held in memory.  Measured at 1 h,
#: 1 kHz Parquet (``rollid identify``, in-process): in memory 639 MB peak RSS, 13.2 s CPU;
#: out of core 501 MB, 15.5 s CPU, the same results.
DEFAULT_BUDGET = 64 * 2**20
#: Seconds between two releases of the mapped pages.  A stage that reads a mapped channel
#: faults in up to a whole channel's pages between two releases, so the interval sets how
#: many stay resident at a time: `rollid identify` on 1 h at 1 kHz MF4, three runs each
#: (load ~1): 0.1 s peaked at 551-575 MB, 0.02 s at 536-539 MB, the same CPU (7.1-7.7 s
#: user).  A release of pages that are not resident costs the kernel next to nothing.
RELEASE_S = 0.02
#: Samples per block where the readers work through a mapped channel.
BLOCK = 1 << 20

_MAPS: weakref.WeakSet[mmap.mmap] = weakref.WeakSet()
_LOCK = threading.Lock()
_THREAD: list[threading.Thread] = []


def _release_loop() -> None:
    while True:
        time.sleep(RELEASE_S)
        release()


def release_map(mm: mmap.mmap) -> None:
    """Drop the resident pages of ``mm`` (its data stay in the file)."""
    try:
        mm.madvise(mmap.MADV_DONTNEED)
    except (ValueError, OSError):   # closed meanwhile
        pass


def _register(mm: mmap.mmap) -> None:
    with _LOCK:
        _MAPS.add(mm)
        if not _THREAD:
            th = threading.Thread(target=_release_loop, name="rollid-release", daemon=True)
            th.start()
            _THREAD.append(th)


def release() -> None:
    """Give back the resident pages of every mapped channel now."""
    with _LOCK:
        maps = list(_MAPS)
    for mm in maps:
        release_map(mm)


def is_mapped(a: np.ndarray) -> bool:
    """True for an array (or a view of one) of a mapped temporary file."""
    while isinstance(a, np.ndarray):
        a = a.base
    return isinstance(a, memoryview) and isinstance(a.obj, mmap.mmap)


def _map(fh, nbytes: int, write: bool) -> np.ndarray:
    if nbytes == 0:
        out = np.empty(0)
        out.setflags(write=write)
        return out
    mm = mmap.mmap(fh.fileno(), nbytes, access=mmap.ACCESS_WRITE if write else mmap.ACCESS_READ)
    fh.close()   # the mapping keeps the (nameless) file alive until it is unmapped
    _register(mm)
    return np.frombuffer(memoryview(mm), dtype=np.float64)


#: Samples up to which :func:`scratch` gives an array in memory (the budget's worth).  A
#: mapped temporary costs ~4x the CPU of an in-memory one to fill (its pages are allocated
#: to a file: np.diff of 1 h at 1 kHz 17 ms against 3-4 ms); the reader's temporaries live
#: only during the read, whose peak RSS stays far below the identification's (1 h at
#: 1 kHz: 274 MB against 444 MB, docs/benchmarks-memory.md), so only records beyond the
#: budget per temporary (~2.3 h at 1 kHz) get mapped ones.
SCRATCH_IN_MEMORY = DEFAULT_BUDGET // 8


def scratch(n: int) -> np.ndarray:
    """A writable float64 temporary of ``n`` samples: in memory up to
    :data:`SCRATCH_IN_MEMORY` samples, else a mapped nameless temporary file (its pages
    released like a channel's)."""
    if n <= SCRATCH_IN_MEMORY:
        return np.empty(n)
    fh = tempfile.TemporaryFile(prefix="rollid-")
    fh.truncate(8 * n)
    return _map(fh, 8 * n, write=True)


class ColumnSink:
    """One float64 channel assembled from chunks: in memory (preallocated when its
    ``size`` is known), or appended to a nameless temporary file and mapped read-only by
    :meth:`finish` — from the start (``disk=True``) or once it holds more than ``spill``
    bytes (for files whose length is not known before reading them, like CSV)."""

    def __init__(self, disk: bool, size: int | None = None, spill: int | None = None) -> None:
        self.n = 0
        self._spill = spill
        self._fh = tempfile.TemporaryFile(prefix="rollid-") if disk else None
        self._out = np.empty(size) if (size is not None and not disk) else None
        self._parts: list[np.ndarray] = []

    @property
    def disk(self) -> bool:
        return self._fh is not None

    def append(self, chunk: np.ndarray) -> None:
        chunk = np.ascontiguousarray(chunk, dtype=np.float64)
        if self._fh is None and self._spill is not None and 8 * (self.n + chunk.size) > \
                self._spill:
            self._fh = tempfile.TemporaryFile(prefix="rollid-")
            for part in self._parts if self._out is None else [self._out[:self.n]]:
                self._fh.write(memoryview(part).cast("B"))
            self._parts, self._out = [], None
        if self._fh is not None:
            self._fh.write(memoryview(chunk).cast("B"))
        elif self._out is not None:
            self._out[self.n:self.n + chunk.size] = chunk
        else:
            self._parts.append(chunk.copy() if chunk.base is not None else chunk)
        self.n += chunk.size

    def finish(self) -> np.ndarray:
        """The channel: a read-only map (disk) or an array owning its data."""
        if self._fh is not None:
            self._fh.flush()
            out = _map(self._fh, 8 * self.n, write=False)
            self._fh = None
            return out
        if self._out is not None:
            out = self._out if self.n == self._out.size else self._out[:self.n].copy()
        elif len(self._parts) == 1:
            out = self._parts[0]
        else:
            out = np.concatenate(self._parts) if self._parts else np.empty(0)
        self._parts, self._out = [], None
        return out


def blocks(n: int, block: int | None = None) -> Iterable[tuple[int, int]]:
    """``(start, stop)`` of consecutive blocks (default :data:`BLOCK` samples) covering
    ``range(n)``."""
    block = block or BLOCK
    for i in range(0, n, block):
        yield i, min(i + block, n)
