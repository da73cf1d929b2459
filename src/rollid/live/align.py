"""Frames at their own rates and with jitter, onto the estimators' uniform time base.

The rule (the readers' rule, made causal; ``docs/live.md``):

* The grid is t_k = t_0 + k·dt, dt = 1/fs, t_0 the first instant at which both fast
  signals (a_y and roll rate) have a sample.
* A grid sample t_k is produced as soon as *both* fast signals have a sample at or after
  t_k; each is then **linearly interpolated** between its two samples around t_k — what
  the readers do offline (``np.interp``), at the cost of at most one frame interval of
  latency.  With a_y and roll rate in one message at the grid rate the grid falls on the
  frames and the samples pass through unchanged.
* The slow signals (speed, yaw rate, reference roll angle) are interpolated the same
  way when a sample after t_k has already arrived, else **held** at their last value;
  their age is reported, never hidden.
* A fast signal whose consecutive samples are more than ``max_gap`` apart (lost frames,
  a silent ECU) is not bridged: the grid restarts at the first sample after the gap
  (the estimators keep their state) and the gap is counted.  Shorter gaps are
  interpolated over, as the readers do (default 0.1 s, the readers' default).
* Samples that go back in time by up to ``max_gap`` (a second source, reordering) are
  dropped and counted; further back is a new time base (another log, a restarted
  logger, a resumed checkpoint on a new clock): the grid starts afresh on it.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np

from ..record import InputError

__all__ = ["FAST", "OnlineAligner"]

FAST = ("ay", "roll_rate")
#: Samples kept per fast signal; more than enough for any rate ratio seen on a bus.
_KEEP = 32


class OnlineAligner:
    """Causal resampler of the fast signals onto the uniform grid.

    ``for t, ay, rr in aligner.push(role, t, x): ...`` yields the grid samples that
    became complete with this sample (often one, sometimes none or several).
    """

    def __init__(self, dt: float, max_gap: float = 0.1) -> None:
        if not (dt > 0 and math.isfinite(dt)):
            raise InputError(f"OnlineAligner: dt must be positive, got {dt!r}")
        if not (max_gap >= dt):
            raise InputError(f"OnlineAligner: max_gap must be at least dt, got {max_gap!r}")
        self.dt = float(dt)
        self.max_gap = float(max_gap)
        # time stamps are rounded in logs (10 µs in BLF, µs in ASC) and epoch times carry
        # ~0.2 µs of float resolution: a frame this close to a grid point is on it
        self._eps = 1e-3 * self.dt
        self.t0 = math.nan                   # anchor of the current grid
        self.k = 0                           # next grid index
        self.bt: dict[str, list[float]] = {r: [] for r in FAST}
        self.bx: dict[str, list[float]] = {r: [] for r in FAST}
        self.gaps = 0
        self.dropped = 0
        self._restarted = False

    @property
    def t_next(self) -> float:
        return self.t0 + self.k * self.dt

    def push(self, role: str, t: float, x: float) -> Iterator[tuple[float, float, float]]:
        bt, bx = self.bt[role], self.bx[role]
        if bt and t <= bt[-1]:
            if t >= bt[-1] - self.max_gap:
                self.dropped += 1
                return
            # far back in time: a new time base (another log, a restarted logger, a
            # resumed state): start the grid afresh on it
            self.gaps += 1
            self.t0, self.k = math.nan, 0
            for r in FAST:
                self.bt[r].clear()
                self.bx[r].clear()
        if bt and t - bt[-1] > self.max_gap and not math.isnan(self.t0):
            # not bridged: restart the grid at this sample (estimator states are kept);
            # the other signal's gap (if it had one) is the same restart
            if self._restarted:
                self.t0 = max(self.t0, t)
            else:
                self.gaps += 1
                self.t0, self.k = t, 0
                self._restarted = True
            for r in FAST:
                if r != role:
                    # keep only what can still bracket the new grid's first samples
                    while len(self.bt[r]) > 1 and self.bt[r][1] <= t:
                        del self.bt[r][0], self.bx[r][0]
            bt.clear()
            bx.clear()
        bt.append(t)
        bx.append(x)
        if len(bt) > _KEEP:
            del bt[0], bx[0]
        ta, tr = self.bt["ay"], self.bt["roll_rate"]
        if not ta or not tr:
            return
        if math.isnan(self.t0):
            self.t0, self.k = max(ta[0], tr[0]), 0
        t_ready = min(ta[-1], tr[-1]) + self._eps
        while self.t_next <= t_ready:
            tk = self.t_next
            yield tk, self._at("ay", tk), self._at("roll_rate", tk)
            self.k += 1
            self._restarted = False
        # drop samples no later grid point can need (keep one at or before t_next)
        tn = self.t_next
        for r in FAST:
            b, v = self.bt[r], self.bx[r]
            while len(b) > 2 and b[1] <= tn:
                del b[0], v[0]

    def push_pair(self, t: float, ay: float, rr: float) -> list[tuple[float, float, float]]:
        """Both fast signals sampled at the same instant (one message carries both, the
        usual ESC/IMU case): the same result as ``push("ay", …)`` then
        ``push("roll_rate", …)``, without the general bookkeeping (tested equal)."""
        ta, tr = self.bt["ay"], self.bt["roll_rate"]
        if not (ta and tr and ta[-1] == tr[-1] and len(ta) == len(tr) and t > ta[-1]
                and t - ta[-1] <= self.max_gap and self.t0 == self.t0):
            return [*self.push("ay", t, ay), *self.push("roll_rate", t, rr)]
        xa, xr = self.bx["ay"], self.bx["roll_rate"]
        t1, a1, r1 = ta[-1], xa[-1], xr[-1]
        ta.append(t)
        xa.append(ay)
        tr.append(t)
        xr.append(rr)
        out = []
        eps = self._eps
        dt, t0 = self.dt, self.t0
        tk = t0 + self.k * dt
        while tk <= t + eps:
            if tk >= t - eps:
                out.append((tk, ay, rr))
            elif tk <= t1 + eps:
                out.append((tk, a1, r1))
            else:
                w = (tk - t1) / (t - t1)
                out.append((tk, a1 + w * (ay - a1), r1 + w * (rr - r1)))
            self.k += 1
            tk = t0 + self.k * dt
        if out:
            self._restarted = False
        while len(ta) > 2 and ta[1] <= tk:
            del ta[0], xa[0], tr[0], xr[0]
        return out

    def _at(self, role: str, tk: float) -> float:
        b, v = self.bt[role], self.bx[role]
        eps = self._eps
        if tk <= b[0] + eps:
            return v[0]          # only right after a restart: held at its first sample
        j = len(b) - 1
        while b[j] > tk + eps:
            j -= 1
        if b[j] >= tk - eps or j == len(b) - 1:
            return v[j]
        # linear between the last sample at or before tk and the next one
        w = (tk - b[j]) / (b[j + 1] - b[j])
        return v[j] + w * (v[j + 1] - v[j])

    # -- checkpoint ------------------------------------------------------------
    def get_state(self) -> dict[str, np.ndarray]:
        return {"align_t0_k": np.array([self.t0, float(self.k), float(self.gaps),
                                        float(self.dropped)]),
                **{f"align_t_{r}": np.array(self.bt[r]) for r in FAST},
                **{f"align_x_{r}": np.array(self.bx[r]) for r in FAST}}

    def set_state(self, st: dict[str, np.ndarray]) -> None:
        t0, k, gaps, dropped = (float(x) for x in st["align_t0_k"])
        self.t0, self.k, self.gaps, self.dropped = t0, int(k), int(gaps), int(dropped)
        for r in FAST:
            self.bt[r] = [float(x) for x in st[f"align_t_{r}"]]
            self.bx[r] = [float(x) for x in st[f"align_x_{r}"]]


class Held:
    """A slow signal: interpolated when a later sample is already there, else held."""

    __slots__ = ("t1", "x1", "t2", "x2")

    def __init__(self) -> None:
        self.t1 = self.x1 = self.t2 = self.x2 = math.nan

    def push(self, t: float, x: float) -> bool:
        if t <= self.t2:
            return False
        self.t1, self.x1, self.t2, self.x2 = self.t2, self.x2, t, x
        return True

    def at(self, tk: float) -> float:
        if math.isnan(self.t2):
            return math.nan
        if tk >= self.t2 or math.isnan(self.t1) or tk <= self.t1:
            # held (after the newest sample) or before the older one (held at it)
            return self.x2 if tk >= self.t2 or math.isnan(self.t1) else self.x1
        w = (tk - self.t1) / (self.t2 - self.t1)
        return self.x1 + w * (self.x2 - self.x1)
