"""The observer (Method 2) with k from Method 1 as it evolves: a causal Method 2.

Method 2 needs k = m_s·h_r/J_xs a priori.  Taking Method 1's *final* k hands the observer
at t = 0 what Method 1 knows only at the record's end, so that run is not causal.  Here
the observer runs in blocks of ``block`` seconds; each block uses the k Method 1 had at
the block's start (its prior's k until it has one), and the observer's state carries
over from block to block, as it would in the car.  Pure: arrays in, arrays out.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .estimators.observer import SlidingModeObserver
from .model import RollModel

__all__ = ["BLOCK_S", "k_schedule", "run_observer_k_online"]

#: How often [s] the observer takes Method 1's latest k.
BLOCK_S = 1.0


def k_schedule(k_rls: np.ndarray, n_block: int, prior_k: float) -> np.ndarray:
    """Per sample, the k in force: Method 1's latest finite, positive k at the start of
    each block of ``n_block`` samples (``prior_k`` before it has one)."""
    k_rls = np.asarray(k_rls, dtype=float)
    out = np.empty(k_rls.size)
    current = float(prior_k)
    for start in range(0, k_rls.size, n_block):
        seen = k_rls[:start + 1]
        good = np.flatnonzero(np.isfinite(seen) & (seen > 0))
        if good.size:
            current = float(seen[good[-1]])
        out[start:start + n_block] = current
    return out


def run_observer_k_online(
    dt: float, ay: np.ndarray, roll_rate: np.ndarray, k_rls: np.ndarray, *,
    config: str = "default", options: dict[str, Any] | None = None,
    prior: RollModel | None = None, block: float = BLOCK_S,
) -> tuple[dict[str, np.ndarray], np.ndarray, SlidingModeObserver]:
    """The observer over a record with k from Method 1's history ``k_rls`` (causal).

    Returns the observer's outputs (as :meth:`SlidingModeObserver.run`), the k used per
    sample, and the last block's observer (for its settings).
    """
    from .estimators.rls import DEFAULT_PRIOR

    prior = prior or DEFAULT_PRIOR
    options = dict(options or {})
    n_block = max(1, int(round(block / dt)))
    ks = k_schedule(k_rls, n_block, prior.k)
    outs: list[dict[str, np.ndarray]] = []
    state = None
    obs = None
    for start in range(0, ay.size, n_block):
        k = ks[start]
        if not (math.isfinite(k) and k > 0):
            k = prior.k
        obs = (SlidingModeObserver.paper(dt, k, **options) if config == "paper"
               else SlidingModeObserver(dt, k, **options))
        if state is None:
            state = obs.initial_state()
        sl = slice(start, start + n_block)
        out, state = obs.process(ay[sl], roll_rate[sl], state)
        outs.append(out)
    merged = {key: np.concatenate([o[key] for o in outs]) for key in outs[0]}
    assert obs is not None
    return merged, ks, obs
