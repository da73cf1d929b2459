"""The online estimator: decoded samples in, both methods' estimates out.

:class:`LiveEstimator` takes (role, time, SI value) samples in bus order, aligns the fast
ones onto the uniform grid (:mod:`.align`), steps Method 1 and Method 2 once per grid
sample, and on request gives a snapshot: per method k1, k2, k, f_n, ζ, roll gradient,
the online and the fused roll angle, validity, and which inputs are stale.  It does no
I/O; :mod:`.session` connects it to a bus or a log.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from .. import identifiability as idf
from ..estimators._kernels import rls as _kr
from ..estimators.observer import SlidingModeObserver
from ..estimators.rls import DEFAULT_PRIOR, RecursiveLeastSquares
from ..model import RollModel
from ..observer_k import BLOCK_S as K_BLOCK_S
from ..record import InputError
from ..roll_angle import TAU_DYNAMIC
from .align import FAST, Held, OnlineAligner
from .streams import FusionStream, HorizonStream, RLSStream, RollAngleStream, SMOStream

__all__ = ["CHECKPOINT_VERSION", "LiveEstimator", "LiveSettings"]

# 2: the observer state gained its layout tag (SlidingModeObserver.check_state)
# 3: the observer state gained v at i − 3 (its default alignment became "smooth")
CHECKPOINT_VERSION = 3
SLOW = ("speed", "yaw_rate", "roll_angle")


@dataclass(frozen=True)
class LiveSettings:
    """Settings of the online estimation (scikit-learn-like: fixed at construction).

    fs : grid rate [Hz] the estimators run at.
    methods : any of "rls", "smo".
    observer_k : Method 2's k [rad/m]; None = Method 1's estimate as it evolves, by the
        rule of :mod:`rollid.observer_k` (every ``BLOCK_S`` s Method 1's latest finite,
        positive k; the prior's before it has one) — ``identify(k="rls-online")``.
    rls, smo : keyword settings of :class:`RecursiveLeastSquares` and
        :class:`SlidingModeObserver` (as ``identify_record(rls=..., smo=...)``).
    timeout : a role is stale when its newest sample is older than
        max(timeout, 3 × its DBC cycle time) [s].
    max_gap : longest gap of a fast signal interpolated over [s] (see :mod:`.align`).
    verdict_window : length [s] of the online identifiability verdict's window (step
        half a window); None = off (it costs about 0.3 s per window, see docs/live.md).
    """

    fs: float = 100.0
    methods: tuple[str, ...] = ("rls", "smo")
    observer_k: float | None = None
    rls: dict[str, Any] = field(default_factory=dict)
    smo: dict[str, Any] = field(default_factory=dict)
    timeout: float = 0.1
    max_gap: float = 0.1
    verdict_window: float | None = None

    def __post_init__(self) -> None:
        if not (self.fs > 0 and math.isfinite(self.fs)):
            raise InputError(f"fs must be a positive rate in Hz, got {self.fs!r}")
        for m in self.methods:
            if m not in ("rls", "smo"):
                raise InputError(f"unknown method {m!r}; choose from rls, smo")
        if self.observer_k is not None and not (self.observer_k > 0
                                                and math.isfinite(self.observer_k)):
            raise InputError(f"observer k must be positive (rad/m), got {self.observer_k!r}")
        for name in ("timeout", "max_gap"):
            v = getattr(self, name)
            if not (v > 0 and math.isfinite(v)):
                raise InputError(f"{name} must be a positive time in s, got {v!r}")
        if self.verdict_window is not None and not (self.verdict_window > 0):
            raise InputError(f"verdict window must be positive (s), got {self.verdict_window!r}")

    @property
    def dt(self) -> float:
        return 1.0 / self.fs

    def fingerprint(self) -> str:
        """What a checkpoint must have been made with to be resumed."""
        d = asdict(self)
        d["methods"] = list(self.methods)
        return json.dumps(d, sort_keys=True, default=str)


def _model_values(m: RollModel | None) -> dict[str, Any]:
    """The characteristic values under the JSON keys of :func:`rollid.io.model_values`
    (the cheap ones: no step response per output line)."""
    if m is None:
        return dict.fromkeys(("k1", "k2", "k", "f_n_Hz", "damping_ratio",
                              "roll_gradient_deg_per_g"))
    return {"k1": m.k1, "k2": m.k2, "k": m.k, "f_n_Hz": m.natural_frequency_hz,
            "damping_ratio": m.damping_ratio,
            "roll_gradient_deg_per_g": m.roll_gradient_deg_per_g}


def _checked(m: RollModel | None, why: str) -> tuple[RollModel | None, list[str]]:
    if m is None:
        return None, [why]
    if not (m.k > 0):
        return None, [f"k = {m.k:.3g} rad/m <= 0: the body would roll into the turn"]
    ok, reasons = idf.plausible(m)
    return (m, []) if ok else (None, list(reasons))


class LiveEstimator:
    """Online estimation from asynchronous SI samples.

    ``feed(role, t, x)`` for every decoded sample in bus order; ``snapshot(now)`` for the
    current estimates; ``get_state()``/``set_state()`` to checkpoint and resume.
    ``cycle`` maps role → DBC cycle time [s] (for the timeouts).
    """

    def __init__(self, settings: LiveSettings, cycle: dict[str, float | None] | None = None
                 ) -> None:
        self.s = settings
        dt = settings.dt
        self.align = OnlineAligner(dt, settings.max_gap)
        self.slow = {r: Held() for r in SLOW}
        self.rls_est = RecursiveLeastSquares(dt, **settings.rls)
        self.rls = RLSStream(self.rls_est)
        self.rls_phi = math.nan
        self.rls_fused = FusionStream(dt, TAU_DYNAMIC)
        self.rls_fused_phi = math.nan
        self.smo_obs: SlidingModeObserver | None = None
        self.smo: SMOStream | None = None
        self.smo_k1 = self.smo_k2 = math.nan
        self.smo_phi_stream = RollAngleStream(dt, DEFAULT_PRIOR)
        self.smo_phi = math.nan
        self.smo_fused = FusionStream(dt, TAU_DYNAMIC)
        self.smo_fused_phi = math.nan
        self.smo_start = math.nan
        self.k_latest = math.nan
        self.n_block = max(1, int(round(K_BLOCK_S / dt)))
        if "smo" in settings.methods and settings.observer_k is not None:
            self._start_smo(settings.observer_k)
        cycle = cycle or {}
        # roll to the horizontal and bank when speed and yaw rate are on the bus
        self.horizon = (HorizonStream(dt) if "speed" in cycle and "yaw_rate" in cycle
                        else None)
        self.timeout = {r: max(settings.timeout, 3.0 * (cycle.get(r) or 0.0))
                        for r in (*FAST, *SLOW)}
        self.mapped = set(cycle) if cycle else set(FAST)
        self.last_seen = {r: math.nan for r in (*FAST, *SLOW)}
        self.t_first = math.nan
        self.t_grid = math.nan
        self.n_grid = 0
        self.n_samples = 0
        self.stale_events = dict.fromkeys((*FAST, *SLOW), 0)
        self._stale_now: set[str] = set()
        # online verdict
        self.verdict: str | None = None
        self.verdict_reasons: list[str] = []
        self.verdict_t: float = math.nan
        self._vbuf: np.ndarray | None = None
        if settings.verdict_window is not None:
            nw = int(round(settings.verdict_window * settings.fs))
            self._vbuf = np.zeros((3, nw))
            self._vstep = max(1, nw // 2)
        self._rls_valid = False

    # -- construction helpers ----------------------------------------------------
    def _start_smo(self, k: float) -> None:
        self.smo_obs = SlidingModeObserver(self.s.dt, k, **self.s.smo)
        self.smo = SMOStream(self.smo_obs)

    # -- input ---------------------------------------------------------------------
    def feed(self, role: str, t: float, x: float) -> int:
        """One decoded sample [SI]; returns how many grid samples it completed."""
        self.n_samples += 1
        if math.isnan(self.t_first):
            self.t_first = t
        ls = self.last_seen[role]
        if not (ls >= t) or t < ls - self.s.max_gap:
            self.last_seen[role] = t       # (the second: a new time base, see .align)
        if role in self.slow:
            h = self.slow[role]
            if t < h.t2 - self.s.max_gap:
                h.t1 = h.x1 = h.t2 = h.x2 = math.nan
            h.push(t, x)
            return 0
        n = 0
        for tk, ay, rr in self.align.push(role, t, x):
            self._tick(tk, ay, rr)
            n += 1
        return n

    def feed_pair(self, t: float, ay: float, rr: float) -> int:
        """a_y and roll rate of one frame (same instant): as two :meth:`feed` calls."""
        self.n_samples += 2
        if self.t_first != self.t_first:
            self.t_first = t
        ls = self.last_seen
        for r in FAST:
            v = ls[r]
            if not (v >= t) or t < v - self.s.max_gap:
                ls[r] = t
        n = 0
        for tk, a, p in self.align.push_pair(t, ay, rr):
            self._tick(tk, a, p)
            n += 1
        return n

    def _tick(self, tk: float, ay: float, rr: float) -> None:
        self.t_grid = tk
        self.n_grid += 1
        o = self.rls.step(ay, rr)
        self.rls_phi = o[_kr.O_PHI]
        self.rls_fused_phi = self.rls_fused.step(self.rls_phi, rr)
        if self.horizon is not None:
            sl = self.slow
            self.horizon.step(ay, rr, sl["speed"].at(tk), sl["yaw_rate"].at(tk),
                              self.rls_fused_phi)
        if "smo" in self.s.methods:
            k_rls = o[_kr.O_K]
            if k_rls > 0 and math.isfinite(k_rls):
                self.k_latest = float(k_rls)
            if self.s.observer_k is None and (self.n_grid - 1) % self.n_block == 0:
                # observer_k's rule: at each block start, Method 1's latest k (the prior's
                # before it has one) — what `identify --observer-k rls-online` does
                k = self.k_latest if math.isfinite(self.k_latest) else DEFAULT_PRIOR.k
                if self.smo is None:
                    self._start_smo(k)
                    self.smo_start = tk
                else:
                    self.smo.set_k(k)
            if self.smo is not None:
                self.smo_k1, self.smo_k2 = self.smo.step(ay, rr)
                self.smo_phi = self.smo_phi_stream.step(ay, self.smo_k1, self.smo_k2,
                                                        self.smo.k)
                self.smo_fused_phi = self.smo_fused.step(self.smo_phi, rr)
        if self._vbuf is not None:
            self._verdict_push(tk, ay, rr)

    def _verdict_push(self, tk: float, ay: float, rr: float) -> None:
        buf = self._vbuf
        assert buf is not None
        nw = buf.shape[1]
        i = (self.n_grid - 1) % nw
        buf[0, i], buf[1, i], buf[2, i] = tk, ay, rr
        if self.n_grid >= nw and (self.n_grid - nw) % self._vstep == 0:
            order = np.roll(np.arange(nw), -(i + 1))
            t, a, r = buf[0, order], buf[1, order], buf[2, order]
            try:
                res = idf.assess(t - t[0], a, r)
                self.verdict, self.verdict_reasons = res.verdict, list(res.reasons)
            except ValueError as exc:
                self.verdict, self.verdict_reasons = None, [str(exc)]
            self.verdict_t = tk

    # -- output --------------------------------------------------------------------
    def stale(self, now: float) -> list[str]:
        """Mapped roles whose newest sample is older than their timeout at ``now``."""
        out = []
        for r in self.mapped:
            ls = self.last_seen[r]
            ref = ls if not math.isnan(ls) else self.t_first
            if not math.isnan(ref) and now - ref > self.timeout[r]:
                out.append(r)
        new = set(out) - self._stale_now
        for r in new:
            self.stale_events[r] += 1
        self._stale_now = set(out)
        return sorted(out)

    def methods_snapshot(self) -> dict[str, dict[str, Any]]:
        res: dict[str, dict[str, Any]] = {}
        if "rls" in self.s.methods:
            m, why = self.rls.model()
            model, reasons = _checked(m, why)
            cand = m
            res["rls"] = {**_model_values(model), "valid": model is not None,
                          "reasons": reasons, "updates": self.rls_est.n_updates(self.rls.state),
                          "candidate": None if cand is None or model is not None else
                          {"k1": cand.k1, "k2": cand.k2, "k": cand.k},
                          "roll_angle_rad": _f(self.rls_phi),
                          "roll_angle_fused_rad": _f(self.rls_fused_phi)}
        if "smo" in self.s.methods:
            if self.smo is None:
                model, reasons = None, ["the observer has not started"]
                k_used = None
            else:
                k_used = self.smo.k
                m = (RollModel(self.smo_k1, self.smo_k2, k_used)
                     if math.isfinite(self.smo_k1) and math.isfinite(self.smo_k2) else None)
                model, reasons = _checked(m, "the observer has no estimate yet")
            res["smo"] = {**_model_values(model), "valid": model is not None,
                          "reasons": reasons, "k_source": "user" if self.s.observer_k
                          is not None else "rls-online", "k_used": k_used,
                          "roll_angle_rad": _f(self.smo_phi),
                          "roll_angle_fused_rad": _f(self.smo_fused_phi)}
        return res

    def snapshot(self, now: float) -> dict[str, Any]:
        """The estimates at bus time ``now`` [s] (JSON-ready, SI units)."""
        stale = self.stale(now)
        held = any(r in stale for r in FAST) or self.n_grid == 0
        ref = self.slow["roll_angle"].at(self.t_grid) if self.n_grid else math.nan
        return {
            "t": now, "t_grid": _f(self.t_grid), "grid_samples": self.n_grid,
            "held": held, "stale": stale,
            "verdict": self.verdict, "verdict_t": _f(self.verdict_t),
            **{m: v for m, v in self.methods_snapshot().items()},
            "reference_roll_angle_rad": _f(ref),
            "roll_horizontal_rad": _f(self.horizon.roll_h) if self.horizon else None,
            "bank_rad": _f(self.horizon.bank) if self.horizon else None,
            "speed_mps": _f(self.slow["speed"].at(self.t_grid) if self.n_grid else math.nan),
            "yaw_rate_rad_s": _f(self.slow["yaw_rate"].at(self.t_grid)
                                 if self.n_grid else math.nan),
        }

    # -- checkpoint ----------------------------------------------------------------
    def get_state(self) -> dict[str, np.ndarray]:
        st: dict[str, np.ndarray] = {
            "version": np.array([CHECKPOINT_VERSION]),
            "fingerprint": np.array(self.s.fingerprint()),
            "rls_state": self.rls.state.copy(),
            "rls_out": np.array([self.rls_phi, self.rls_fused_phi]),
            "rls_fused": self.rls_fused.state.copy(),
            "smo_out": np.array([self.smo_k1, self.smo_k2, self.smo_phi, self.smo_fused_phi,
                                 self.smo_start, math.nan if self.smo is None else self.smo.k,
                                 self.k_latest]),
            "smo_phi": self.smo_phi_stream.get_state(),
            "smo_fused": self.smo_fused.state.copy(),
            "counters": np.array([self.t_first, self.t_grid, float(self.n_grid),
                                  float(self.n_samples)]),
            "last_seen": np.array([self.last_seen[r] for r in (*FAST, *SLOW)]),
            "slow": np.array([[h.t1, h.x1, h.t2, h.x2] for h in self.slow.values()]),
            **self.align.get_state(),
        }
        if self.smo is not None:
            st["smo_state"] = self.smo.state.copy()
        if self.horizon is not None:
            st["horizon"] = self.horizon.get_state()
        return st

    def set_state(self, st: dict[str, np.ndarray]) -> None:
        if int(st["version"][0]) != CHECKPOINT_VERSION:
            raise InputError(f"checkpoint version {int(st['version'][0])} is not "
                             f"{CHECKPOINT_VERSION}")
        if str(st["fingerprint"]) != self.s.fingerprint():
            raise InputError("checkpoint was written with other settings (rate, methods or "
                             "estimator options); resume with the same options")
        self.rls = RLSStream(self.rls_est, st["rls_state"])
        self.rls_phi, self.rls_fused_phi = (float(x) for x in st["rls_out"])
        self.rls_fused.state = np.array(st["rls_fused"], dtype=float)
        k1, k2, phi, fphi, start, k, self.k_latest = (float(x) for x in st["smo_out"])
        self.smo_k1, self.smo_k2, self.smo_phi, self.smo_fused_phi, self.smo_start = (
            k1, k2, phi, fphi, start)
        if "smo_state" in st:
            self._start_smo(k)
            assert self.smo_obs is not None
            self.smo = SMOStream(self.smo_obs, st["smo_state"])
        self.smo_phi_stream.set_state(st["smo_phi"])
        self.smo_fused.state = np.array(st["smo_fused"], dtype=float)
        t_first, t_grid, n_grid, n_samples = (float(x) for x in st["counters"])
        self.t_first, self.t_grid, self.n_grid, self.n_samples = (
            t_first, t_grid, int(n_grid), int(n_samples))
        for r, v in zip((*FAST, *SLOW), st["last_seen"], strict=True):
            self.last_seen[r] = float(v)
        for h, row in zip(self.slow.values(), st["slow"], strict=True):
            h.t1, h.x1, h.t2, h.x2 = (float(x) for x in row)
        self.align.set_state(st)
        if self.horizon is not None and "horizon" in st:
            self.horizon.set_state(st["horizon"])


def _f(x: float) -> float | None:
    """A float for JSON: None for nan."""
    x = float(x)
    return x if math.isfinite(x) else None
