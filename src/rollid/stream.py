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


def iter_chunks(est: Any, ay: np.ndarray, roll_rate: np.ndarray, *, chunk: int = CHUNK,
                state: np.ndarray | None = None) -> Iterator[tuple[int, Any, np.ndarray]]:
    """``(start, outputs, state)`` of ``est.process`` chunk by chunk from ``state``
    (default ``est.initial_state()``): at least one call, so that even an empty input
    gives a state back."""
    if chunk < 1:
        raise ValueError(f"chunk must be at least 1 sample, got {chunk}")
    st = est.initial_state() if state is None else state
    for i in range(0, max(int(np.asarray(ay).size), 1), chunk):
        out, st = est.process(ay[i:i + chunk], roll_rate[i:i + chunk], st)
        yield i, out, st


def run_chunked(est: Any, ay: np.ndarray, roll_rate: np.ndarray, keep: Sequence[str] = (),
                *, last: bool = False, chunk: int = CHUNK, state: np.ndarray | None = None,
                visit: Callable[[int, Any], None] | None = None
                ) -> tuple[dict[str, Any], np.ndarray]:
    """``est.process`` over ``ay``, ``roll_rate`` chunk by chunk from ``state`` (default
    ``est.initial_state()``); returns the outputs named in ``keep`` (each a contiguous
    float64 array over the whole input, or with ``last=True`` its final value as a float)
    and the final state.  The arrays are the rows of one C-contiguous 2-D array
    (``kept[keep[0]].base``), in the order of ``keep``.  ``visit(start, outputs)``, if
    given, sees every chunk's outputs as they come (what else a caller gathers from the
    same run, e.g. a covariance's sums), before they are dropped."""
    n = int(np.asarray(ay).size)
    # the kept outputs are the rows of one 2-D array (``kept[name].base``)
    rows = None if last else np.empty((len(keep), n))
    kept: dict[str, Any] = {name: (np.nan if rows is None else rows[j])
                            for j, name in enumerate(keep)}
    st = state
    for i, out, after in iter_chunks(est, ay, roll_rate, chunk=chunk, state=state):
        st = after
        if visit is not None:
            visit(i, out)
        for name in keep:
            vals = output(out, name)
            if last:
                if vals.size:
                    kept[name] = float(vals[-1])
            else:
                kept[name][i:i + vals.size] = vals
    return kept, st
