"""Streaming estimators over a record in chunks: bounded memory, the same numbers.

Every estimator streams like ``scipy.signal.lfilter`` with ``zi`` (``out, state =
est.process(chunk, state)``), and one call or many give identical outputs
(property-tested in ``tests/estimators``). Running a whole record in one call makes the
kernel write every output it has for every sample (the RLS 8, the observer 11: 230 MB and
320 MB per hour at 1 kHz) even where only the final state or two outputs are used. Here a
record is fed in chunks of :data:`CHUNK` samples and only the outputs asked for are kept.

Pure: arrays in, arrays out; no I/O.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from typing import Any

import numpy as np

__all__ = ["CHUNK", "iter_chunks", "output", "run_chunked"]

#: Samples per chunk (0.5 MB per output column): the per-call overhead of the estimators
#: (settings packed, state copied) is negligible at this size.
CHUNK = 1 << 16


def output(out: Any, name: str) -> np.ndarray:
    """Output ``name`` of one ``process`` call (a dict or a named tuple of arrays)."""
    return out[name] if isinstance(out, dict) else getattr(out, name)


def _bounds(n: int, chunk: int, cuts: Sequence[int]) -> list[int]:
    """Chunk starts and the end: every ``chunk`` samples, plus the ``cuts`` inside."""
    if chunk < 1:
        raise ValueError(f"chunk must be at least 1 sample, got {chunk}")
    edges = set(range(0, max(n, 1), chunk)) | {c for c in cuts if 0 < c < n}
    return [*sorted(edges), max(n, 1)]


def iter_chunks(est: Any, ay: np.ndarray, roll_rate: np.ndarray, *, chunk: int = CHUNK,
                state: np.ndarray | None = None, cuts: Sequence[int] = ()
                ) -> Iterator[tuple[int, Any, np.ndarray]]:
    """``(start, outputs, state)`` of ``est.process`` chunk by chunk from ``state``
    (default ``est.initial_state()``): at least one call, so that even an empty input
    gives a state back.  ``cuts``: sample counts where a chunk also ends (the state
    after exactly that many samples is one of the states yielded; any chunking gives
    the same numbers)."""
    st = est.initial_state() if state is None else state
    edges = _bounds(int(np.asarray(ay).size), chunk, cuts)
    for i, j in zip(edges[:-1], edges[1:], strict=True):
        out, st = est.process(ay[i:j], roll_rate[i:j], st)
        yield i, out, st


def run_chunked(est: Any, ay: np.ndarray, roll_rate: np.ndarray, keep: Sequence[str] = (),
                *, last: bool = False, chunk: int = CHUNK, state: np.ndarray | None = None,
                visit: Callable[[int, Any], None] | None = None,
                snapshots: dict[int, Any] | None = None
                ) -> tuple[dict[str, Any], np.ndarray]:
    """``est.process`` over ``ay``, ``roll_rate`` chunk by chunk from ``state`` (default
    ``est.initial_state()``); returns the outputs named in ``keep`` (each a contiguous
    float64 array over the whole input, or with ``last=True`` its final value as a float)
    and the final state.  The arrays are the rows of one C-contiguous 2-D array
    (``kept[keep[0]].base``), in the order of ``keep``.  ``visit(start, outputs)``, if
    given, sees every chunk's outputs as they come (what else a caller gathers from the
    same run, e.g. a covariance's sums), before they are dropped.  ``snapshots``: a
    dict whose keys are sample counts 0 < m <= n; each value is set to (a copy of) the
    state after the first m samples — what a run over ``ay[:m]`` ends in, bit for bit
    (a prefix of the record needs no run of its own)."""
    n = int(np.asarray(ay).size)
    cuts = () if snapshots is None else tuple(snapshots)
    edges = _bounds(n, chunk, cuts)
    ends = dict(zip(edges[:-1], edges[1:], strict=True))   # chunk start -> its end
    # the kept outputs are the rows of one 2-D array (``kept[name].base``)
    rows = None if last else np.empty((len(keep), n))
    kept: dict[str, Any] = {name: (np.nan if rows is None else rows[j])
                            for j, name in enumerate(keep)}
    st = state
    for i, out, after in iter_chunks(est, ay, roll_rate, chunk=chunk, state=state,
                                     cuts=cuts):
        st = after
        if visit is not None:
            visit(i, out)
        for name in keep:
            vals = output(out, name)
            if last:
                if vals.size:
                    kept[name] = float(vals[-1])
            elif vals.size != ends[i] - i:
                raise ValueError(f"run_chunked: output {name!r} has {vals.size} samples "
                                 f"for a chunk of {ends[i] - i} (an estimator that gives "
                                 "final values only needs last=True)")
            else:
                kept[name][i:i + vals.size] = vals
        if snapshots is not None and ends[i] in snapshots:
            snapshots[ends[i]] = np.array(after, copy=True)
    return kept, st
