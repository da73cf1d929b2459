"""One-sample steps of the core estimators, cheap enough to run on every CAN frame.

The estimators' ``process(chunk, state)`` validates its input and rebuilds its settings
(e.g. the pre-filter's Butterworth design) on every call: right for chunks, about
0.4 ms for a single sample.  These adapters build the settings once and call the same
compiled kernels with the same state arrays, so the numbers and the states are those
of ``process`` (tested sample by sample in ``tests/live/test_streams.py``) and a state
checkpointed here resumes in the estimator and the other way round.
"""

from __future__ import annotations

import math

import numpy as np

from ..estimators._kernels import observer as _ko
from ..estimators._kernels import rls as _kr
from ..estimators.observer import _OUT_NAMES, SlidingModeObserver
from ..estimators.rls import RecursiveLeastSquares
from ..lti import REBUILD_REL, foh_coefficients
from ..model import RollModel
from ..record import InputError

__all__ = ["FusionStream", "HorizonStream", "RLSStream", "RollAngleStream", "SMOStream"]


class RLSStream:
    """Method 1, one sample per :meth:`step`; ``state`` is the estimator's own state."""

    def __init__(self, est: RecursiveLeastSquares, state: np.ndarray | None = None) -> None:
        if est.differentiator is not None:
            raise InputError("RLSStream: an external differentiator is not supported live "
                             "(use the default forward difference)")
        self.est = est
        self._cfg = est._cfg()
        self.state = np.ascontiguousarray(
            est.initial_state() if state is None else est.check_state(state, "RLSStream"))
        self._u = np.zeros(1)
        self._y = np.zeros(1)
        self._v = np.zeros(0)
        self.out = np.zeros((_kr.N_OUT, 1))
        self._cols = tuple(self.out)       # the kernel's one array per output column

    def step(self, ay: float, roll_rate: float) -> np.ndarray:
        """Feed one sample; returns the output row (index with ``_kernels.rls.O_*``)."""
        self._u[0] = ay
        self._y[0] = roll_rate
        _kr.rls_identifier(self._u, self._y, self._v, self._cfg, self.state, self._cols)
        return self.out[:, 0]

    def model(self) -> tuple[RollModel | None, str]:
        return self.est.model(self.state)


class SMOStream:
    """Method 2, one sample per :meth:`step`, with k that may change between samples.

    k enters the observer only as a parameter (Ψ, the filters and the state do not
    depend on it), so :meth:`set_k` changes it for the following samples exactly as an
    observer built with the new k and continued from this state would.
    """

    def __init__(self, obs: SlidingModeObserver, state: np.ndarray | None = None) -> None:
        self.obs = obs
        self._par = obs._par.copy()
        self._sos = obs._sos
        self.state = np.ascontiguousarray(
            obs.initial_state() if state is None else obs.check_state(state, "SMOStream"))
        self._u = np.zeros(1)
        self._z = np.zeros(1)
        self.outs = tuple(np.zeros(1) for _ in _OUT_NAMES)
        self._i1 = _OUT_NAMES.index("k1")
        self._i2 = _OUT_NAMES.index("k2")

    @property
    def k(self) -> float:
        return float(self._par[_ko.P_K])

    def set_k(self, k: float) -> None:
        if not (k > 0 and math.isfinite(k)):
            raise InputError(f"SMOStream: k must be positive, got {k!r}")
        self._par[_ko.P_K] = k

    def step(self, ay: float, roll_rate: float) -> tuple[float, float]:
        """Feed one sample; returns (k1, k2), nan until the observer has an estimate."""
        self._u[0] = ay
        self._z[0] = roll_rate
        _ko.observer_process(self._u, self._z, self._u, self._par, self._sos, self.state,
                             self.outs)
        return float(self.outs[self._i1][0]), float(self.outs[self._i2][0])


class RollAngleStream:
    """The online roll angle of a method whose parameters evolve (as
    :func:`rollid.identify.roll_angle_online`): sample i → i+1 uses the last finite,
    stable (k1, k2, k) seen up to sample i, before any the prior.

    The step is the first-order-hold update of the core (``foh_coefficients``), rebuilt
    by the same rule as ``varying_simulate``; the few multiply-adds of a step run here
    in Python (cheaper than a compiled call per sample).
    ``state`` = [φ̂, φ̂̇, u_prev, k1_used, k2_used, k_used, started, k1, k2, k pending].
    """

    def __init__(self, dt: float, prior: RollModel, state: np.ndarray | None = None) -> None:
        self.dt = float(dt)
        self.prior = prior
        self._buf = np.zeros(8)
        if state is None:
            state = np.array([0.0, 0.0, 0.0, prior.k1, prior.k2, prior.k, 0.0,
                              math.nan, math.nan, math.nan])
        self.set_state(state)

    def _rebuild(self) -> None:
        foh_coefficients(self.c1, self.c2, self.ck, self.dt, self._buf)
        self._co = self._buf.tolist()

    def step(self, ay: float, k1: float, k2: float, k: float) -> float:
        """φ̂ [rad] at this sample; (k1, k2, k) are the estimate known at this sample."""
        if not self.started:
            self.a = self.prior.roll_gradient * ay
            self.b = 0.0
            self.started = True
        else:
            p1, p2, pk = self.pending
            if p1 > 0.0 and p2 > 0.0 and math.isfinite(pk) and (
                    abs(p1 - self.c1) > REBUILD_REL * self.c1
                    or abs(p2 - self.c2) > REBUILD_REL * self.c2
                    or abs(pk - self.ck) > REBUILD_REL * abs(self.ck)):
                self.c1, self.c2, self.ck = p1, p2, pk
                self._rebuild()
            c = self._co
            u = self.u_prev
            du = ay - u
            a, b = self.a, self.b
            self.a = c[0] * a + c[1] * b + c[4] * u + c[6] * du
            self.b = c[2] * a + c[3] * b + c[5] * u + c[7] * du
        self.u_prev = ay
        self.pending = (k1, k2, k)
        return self.a

    def get_state(self) -> np.ndarray:
        return np.array([self.a, self.b, self.u_prev, self.c1, self.c2, self.ck,
                         float(self.started), *self.pending])

    def set_state(self, st: np.ndarray) -> None:
        v = [float(x) for x in st]
        self.a, self.b, self.u_prev, self.c1, self.c2, self.ck = v[:6]
        self.started = v[6] != 0.0
        self.pending = (v[7], v[8], v[9])
        self._rebuild()


class FusionStream:
    """:func:`rollid.roll_angle.fuse_reference` one sample at a time: the complementary
    filter of a roll-angle reference r (a method's online φ̂) with the measured roll rate,
    the core kernel's recurrence (static mode, K0 = 1) in Python.
    ``state`` as :class:`~rollid.roll_angle.RollAngleFusion`'s."""

    def __init__(self, dt: float, tau: float, state: np.ndarray | None = None) -> None:
        from ..roll_angle import RollAngleFusion

        f = RollAngleFusion(dt, gradient=1.0, tau=tau)   # validates dt, tau
        self.dt = float(dt)
        self.c = math.exp(-self.dt / float(tau))
        self.state = f.initial_state() if state is None else np.array(state, dtype=np.float64)

    @property
    def state(self) -> np.ndarray:
        return np.array([self.p, self.p, 0.0, self.up, self.rp, float(self.started)])

    @state.setter
    def state(self, st: np.ndarray) -> None:
        self.p, self.up, self.rp = float(st[0]), float(st[3]), float(st[4])
        self.started = float(st[5]) != 0.0

    def step(self, reference: float, roll_rate: float) -> float:
        if not self.started:
            self.p = reference
            self.started = True
        else:
            c = self.c
            self.p = c * (self.p + 0.5 * self.dt * (roll_rate + self.rp)) + (1.0 - c) * reference
        self.up = reference
        self.rp = roll_rate
        return self.p


class HorizonStream:
    """Roll to the horizontal and road bank online, when speed and yaw rate are on the bus.

    φ_h: :class:`rollid.road.HorizonFilter`'s causal Kalman filter of the roll rate and the
    kinematic roll asin((a_y,m − v·r)/g) (its kernel, one sample per call; the same as
    ``HorizonFilter.process`` — tested).  Bank: φ_h minus the body roll (Method 1's fused
    roll angle), through a causal 2nd-order Butterworth low-pass at
    ``rollid.road.BANK_CUTOFF_HZ`` (a road's bank changes slowly).  Offline,
    ``rollid.road.estimate_road`` fits the bank jointly with the roll model over the whole
    record; this is the causal counterpart, not the same number.
    """

    def __init__(self, dt: float) -> None:
        import scipy.signal

        from .. import road

        self._road = road
        self.filt = road.HorizonFilter(dt)
        self.state = self.filt.initial_state()
        self._kin = np.zeros(1)
        self._rate = np.zeros(1)
        self._xf = np.zeros((1, 2))
        self._pf = np.zeros((1, 3))
        b, a = scipy.signal.butter(2, road.BANK_CUTOFF_HZ, fs=1.0 / dt)
        self._b = [float(x) for x in b]
        self._a = [float(x) for x in a]
        self.z = [0.0, 0.0]        # DF-II-T state of the bank low-pass
        self.started = False
        self.roll_h = math.nan
        self.bank = math.nan

    def step(self, ay: float, roll_rate: float, speed: float, yaw_rate: float,
             body_roll: float) -> tuple[float, float]:
        """(φ_h, bank) [rad]; nan while speed or yaw rate has not been seen."""
        if not (math.isfinite(speed) and math.isfinite(yaw_rate)):
            return math.nan, math.nan
        s = (ay - speed * yaw_rate) / self._road.G
        self._kin[0] = math.asin(min(1.0, max(-1.0, s)))
        self._rate[0] = roll_rate
        f = self.filt
        self._road._forward(self._kin, self._rate, self.state, f.dt, f.rate_noise,
                            f.kin_noise, f.bias_walk, self._xf, self._pf)
        self.roll_h = float(self._xf[0, 0])
        d = self.roll_h - body_roll
        if not math.isfinite(d):
            return self.roll_h, self.bank
        b, a, z = self._b, self._a, self.z
        if not self.started:
            # start in steady state at the first difference (no 0 → d transient)
            z[0] = d - b[0] * d
            z[1] = d * (b[2] - a[2])
            self.started = True
        y = b[0] * d + z[0]
        z[0] = b[1] * d - a[1] * y + z[1]
        z[1] = b[2] * d - a[2] * y
        self.bank = y
        return self.roll_h, self.bank

    def get_state(self) -> np.ndarray:
        return np.concatenate([self.state, [self.z[0], self.z[1], float(self.started),
                                            self.roll_h, self.bank]])

    def set_state(self, st: np.ndarray) -> None:
        n = self.state.size
        self.state = np.array(st[:n], dtype=np.float64)
        self.z = [float(st[n]), float(st[n + 1])]
        self.started = float(st[n + 2]) != 0.0
        self.roll_h, self.bank = float(st[n + 3]), float(st[n + 4])
