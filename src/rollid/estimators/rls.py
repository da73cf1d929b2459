"""Method 1: recursive least squares on the discrete roll model (Tafner et al. 2012, §3).

Model (eq. 11) from v = d a_y,m/dt to the roll rate y = φ̇::

    G(s) = k / (s² + k2·s + k1)

discretised at the regression interval T (eqs. 13–14)::

    y_k = b1·v_{k−1} + b0·v_{k−2} − a1·y_{k−1} − a0·y_{k−2}
    θ = [a1 a0 b1 b0]ᵀ,   ψ_k = [−y_{k−1} −y_{k−2} v_{k−1} v_{k−2}]ᵀ

RLS with forgetting factor λ (eq. 18, Ljung 1999)::

    γ_k = P_{k−1}ψ_k / (λ + ψ_kᵀP_{k−1}ψ_k)
    θ_k = θ_{k−1} + γ_k·(y_k − ψ_kᵀθ_{k−1})
    P_k = (I − γ_kψ_kᵀ)·P_{k−1} / λ

z → s (eqs. 19–22): the poles of z² + a1·z + a0 map exactly by s = ln(z)/T;
k1 = s1·s2, k2 = −(s1 + s2) for a complex or a real pair, and k = K0·k1 with
the DC gain K0 = (b1 + b0)/(1 + a1 + a0).  No continuous equivalent exists
for a0 ≤ 0, a negative real pole or an unstable pair: such an estimate is
reported invalid with its reason, never converted into numbers.

What the default adds to the paper (measured in ``docs/method.md``):

* **Where v enters.**  The ZOH-consistent v_{k−1} is the slope of a_y,m over
  [t_{k−1}, t_k], i.e. the forward difference (u_k − u_{k−1})/T available at
  t_k; a differentiator's (delayed) output costs several percent on k.
* **Same filter on both sides.**  a_y,m and φ̇ pass through one identical
  low-pass (2nd-order Butterworth): LTI filters commute with the model, so the
  regression stays exact while the noise that biases equation-error RLS is cut.
* **Decimation.**  At 1 kHz the discrete poles crowd z = 1 (1 + a1 + a0 ≈
  2·10⁻⁴); the regression runs at ``identify_fs`` (100 Hz) after the low-pass.
* **Forgetting that cannot blow up.**  Bounded-gain forgetting in a discrete
  form μ = 1 − (1 − λ0)(1 − tr P/k0), clipped to [λ0, 1] (after Slotine & Li
  1991), or Fortescue's clamped variable forgetting; plus an excitation gate
  that freezes θ and P while the roll rate or d a_y/dt carry nothing but noise.
"""

from __future__ import annotations

import copy
import math
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.signal

from ..lti import zoh_transfer
from ..model import G, RollModel
from ..record import InputError, check_signal
from ..signals import butter
from ..uncertainty import SMOOTH_HZ, spectral_meat
from ._kernels import rls as K
from ._settings import FrozenSettings, checked_state

__all__ = [
    "DEFAULT_PRIOR",
    "RLSOutput",
    "RecursiveLeastSquares",
    "discretize",
    "to_continuous",
]

#: A typical passenger car (f_n 1.5 Hz, ζ 0.3, 4.5 deg/g), used as the initial θ and for
#: the online roll angle until the first valid estimate.
DEFAULT_PRIOR = RollModel(
    k1=(2 * math.pi * 1.5) ** 2,
    k2=2 * 0.3 * 2 * math.pi * 1.5,
    k=math.radians(4.5) / G * (2 * math.pi * 1.5) ** 2,
)

FORGETTING = {"constant": 0, "bounded-gain": 1, "variable": 2}

STATUS_REASON = {
    K.ST_OK: "ok",
    K.ST_NODATA: "no update yet (not enough excitation)",
    K.ST_A0: "a0 <= 0: the discrete poles have no continuous equivalent",
    K.ST_NEGREAL: "a discrete pole on the negative real axis has no continuous equivalent",
    K.ST_UNSTABLE: "unstable estimate (a discrete pole on or outside the unit circle)",
}


def discretize(model: RollModel, T: float) -> np.ndarray:
    """θ = [a1, a0, b1, b0] of the exact ZOH discretisation of k/(s² + k2·s + k1) at T [s]."""
    return zoh_transfer(model.k1, model.k2, model.k, T)


def to_continuous(theta: np.ndarray, T: float) -> tuple[RollModel | None, str]:
    """Continuous model of θ = [a1, a0, b1, b0] at interval T [s], or (None, reason)."""
    a1, a0, b1, b0 = (float(x) for x in theta)
    k1, k2, k, status = K.theta_to_continuous(a1, a0, b1, b0, float(T))
    if status != K.ST_OK:
        return None, STATUS_REASON[int(status)]
    return RollModel(k1, k2, k), "ok"


@dataclass(frozen=True, eq=False)
class RLSOutput:
    """Per-input-sample outputs of :meth:`RecursiveLeastSquares.process`.

    k1, k2, k : current estimate converted to continuous time (nan when invalid)
    status : conversion status code (0 ok; see ``STATUS_REASON``)
    updated : True where the regression was updated (gate open)
    roll_angle, roll_rate : online φ̂ [rad], φ̂̇ [rad/s] from the last valid model
    forgetting : forgetting factor of the last update
    """

    k1: np.ndarray
    k2: np.ndarray
    k: np.ndarray
    status: np.ndarray
    updated: np.ndarray
    roll_angle: np.ndarray
    roll_rate: np.ndarray
    forgetting: np.ndarray


def _filtered_at(b: np.ndarray, a: np.ndarray, x: np.ndarray, q: int,
                 chunk: int = 1 << 16) -> np.ndarray:
    """lfilter(b, a, x) started at rest on x[0], at every q-th sample, in chunks."""
    zi = scipy.signal.lfilter_zi(b, a) * x[0]
    out = np.empty((x.size + q - 1) // q)
    chunk = max(q, chunk // q * q)
    for i in range(0, x.size, chunk):
        y, zi = scipy.signal.lfilter(b, a, x[i:i + chunk], zi=zi)
        out[i // q:i // q + (y.size + q - 1) // q] = y[::q]
    return out


class RecursiveLeastSquares(FrozenSettings):
    """Method 1 as a streaming estimator: one sample, a chunk or a whole record.

    Parameters
    ----------
    dt : input sample interval [s].
    forgetting : "bounded-gain" (default), "variable" (Fortescue, clamped) or "constant".
    lam : λ for "constant", the lower clamp λ0 otherwise.
    trace_bound : k0 of bounded-gain forgetting (trace of P in scaled units).
    sigma0 : expected residual power × memory length for "variable" forgetting.
    prefilter_hz : cut-off of the identical low-pass on a_y,m and φ̇ [Hz]; None = off.
    identify_fs : rate the regression runs at [Hz] (input decimated by an integer
        factor); None = the input rate.
    gate : excitation gate on/off; ``gate_roll_rate`` [rad/s] and ``gate_v``
        [m/s³] are the RMS levels (over ``gate_tau`` s) below which nothing is learnt.
    p0 : initial P = p0·I (scaled units).
    prior : initial θ and the online roll-angle model until a valid estimate exists.
    differentiator : None (forward difference, ZOH-consistent) or an object with
        ``initial_state()``/``process(u, state)`` whose output is used as v (the
        paper's recipe).
    input_taps : taps on v, 2 (the paper's model) or 3 (default). The third tap also
        lets the model represent a roll rate up to about one regression sample late
        (10 ms at 100 Hz): such a channel skew then leaves k1, k2, k unchanged instead of
        biasing them (measured, ``tests/estimators/test_mutations.py``); a_y late is not
        absorbed.
    covariance_update : "standard" (eq. 18, computed symmetric; default) or "joseph" (the
        Joseph form, positive definite under round-off, about twice the work per update).

    Settings are fixed at construction (the pre-filter is designed there once): setting
    one afterwards raises AttributeError; build a new estimator instead.
    """

    #: Scaling of the regressors: typical roll rate [rad/s] and d a_y/dt [m/s³], so that
    #: P, p0 and trace_bound are dimensionless and close to one.
    Y_SCALE = 0.05
    V_SCALE = 10.0

    def __init__(
        self,
        dt: float,
        *,
        forgetting: str = "bounded-gain",
        lam: float = 0.995,
        trace_bound: float = 10.0,
        sigma0: float = 1.0,
        prefilter_hz: float | None = 2.0,
        identify_fs: float | None = 100.0,
        gate: bool = True,
        gate_roll_rate: float = math.radians(0.5),
        gate_v: float = 0.5,
        gate_tau: float = 1.0,
        p0: float = 1e6,
        prior: RollModel = DEFAULT_PRIOR,
        differentiator: Any = None,
        input_taps: int = 3,
        covariance_update: str = "standard",
    ) -> None:
        if not (dt > 0 and math.isfinite(dt)):
            raise InputError(f"RecursiveLeastSquares: dt must be a positive time in s, got {dt!r}")
        if forgetting not in FORGETTING:
            raise InputError(f"RecursiveLeastSquares: forgetting must be one of "
                             f"{sorted(FORGETTING)}, got {forgetting!r}")
        if not (0 < lam <= 1):
            raise InputError(f"RecursiveLeastSquares: lam must be in (0, 1], got {lam!r}")
        for name, val in (("trace_bound", trace_bound), ("sigma0", sigma0), ("p0", p0),
                          ("gate_tau", gate_tau)):
            if not (val > 0 and math.isfinite(val)):
                raise InputError(f"RecursiveLeastSquares: {name} must be positive, got {val!r}")
        if prefilter_hz is not None and not (0 < prefilter_hz < 0.5 / dt):
            raise InputError(f"RecursiveLeastSquares: prefilter_hz must be in (0, {0.5 / dt:g}) "
                             f"Hz (below Nyquist), got {prefilter_hz!r}")
        if identify_fs is not None and not (identify_fs > 0):
            raise InputError(f"RecursiveLeastSquares: identify_fs must be positive, "
                             f"got {identify_fs!r}")
        if input_taps not in (2, 3):
            raise InputError(f"RecursiveLeastSquares: input_taps must be 2 (the paper's model) "
                             f"or 3, got {input_taps!r}")
        if not prior.is_stable:
            raise InputError("RecursiveLeastSquares: the prior model must be stable")
        if covariance_update not in ("standard", "joseph"):
            raise InputError(f"RecursiveLeastSquares: covariance_update must be 'standard' "
                             f"or 'joseph', got {covariance_update!r}")
        self.dt = float(dt)
        self.forgetting = forgetting
        self.lam = float(lam)
        self.trace_bound = float(trace_bound)
        self.sigma0 = float(sigma0)
        self.prefilter_hz = prefilter_hz
        self.identify_fs = identify_fs
        self.gate = bool(gate)
        self.gate_roll_rate = float(gate_roll_rate)
        self.gate_v = float(gate_v)
        self.gate_tau = float(gate_tau)
        self.p0 = float(p0)
        self.prior = prior
        self.differentiator = differentiator
        self.input_taps = int(input_taps)
        self.covariance_update = covariance_update
        if prefilter_hz is None and self.decimation > 1:
            # decimating without a low-pass folds everything above identify_fs/2 onto
            # the band the regression fits
            warnings.warn(f"RecursiveLeastSquares: decimating by {self.decimation} "
                          f"(to {identify_fs:g} Hz) with prefilter_hz=None aliases "
                          "content above the regression's Nyquist rate into the fit; set "
                          "prefilter_hz or identify_fs=None", RuntimeWarning, stacklevel=2)
        # designed once, here: process() is called per chunk, down to one sample
        self._cfg_array = self._build_cfg()
        self._frozen = True

    @classmethod
    def paper(cls, dt: float, differentiator: Any = None, lam: float = 0.999,
              **kw: Any) -> RecursiveLeastSquares:
        """The paper's recipe: v from the robust exact differentiator (explicit Euler),
        constant forgetting, no pre-filter, no decimation, no gate."""
        if differentiator is None:
            from .differentiators import make_differentiator

            differentiator = make_differentiator("levant-explicit", dt)
        kw.setdefault("gate", False)
        return cls(dt, forgetting="constant", lam=lam, prefilter_hz=None, identify_fs=None,
                   differentiator=differentiator, input_taps=2, **kw)

    # -- derived settings -------------------------------------------------------
    @property
    def decimation(self) -> int:
        """Input samples per regression sample."""
        if self.identify_fs is None:
            return 1
        return max(1, int(round(1.0 / (self.dt * self.identify_fs))))

    @property
    def regression_dt(self) -> float:
        """Regression sample interval T [s]."""
        return self.decimation * self.dt

    def _build_cfg(self) -> np.ndarray:
        cfg = np.zeros(K.N_CFG)
        if self.prefilter_hz is None:
            cfg[[K.C_FB0, K.C_FB1, K.C_FB2, K.C_FA1, K.C_FA2]] = [1.0, 0.0, 0.0, 0.0, 0.0]
        else:
            b, a = butter(2, self.prefilter_hz, fs=1.0 / self.dt, output="ba")
            cfg[[K.C_FB0, K.C_FB1, K.C_FB2]] = b
            cfg[[K.C_FA1, K.C_FA2]] = a[1:]
        cfg[K.C_DECIM] = self.decimation
        cfg[K.C_T] = self.regression_dt
        cfg[K.C_MODE] = FORGETTING[self.forgetting]
        cfg[K.C_LAM] = self.lam
        cfg[K.C_K0] = self.trace_bound
        cfg[K.C_SIGMA0] = self.sigma0
        cfg[K.C_GATE] = 1.0 if self.gate else 0.0
        cfg[K.C_GATE_Y] = self.gate_roll_rate
        cfg[K.C_GATE_V] = self.gate_v
        cfg[K.C_GATE_A] = min(1.0, self.regression_dt / self.gate_tau)
        cfg[K.C_YS] = self.Y_SCALE
        cfg[K.C_VS] = self.V_SCALE
        cfg[K.C_DT] = self.dt
        cfg[K.C_VEXT] = 0.0 if self.differentiator is None else 1.0
        cfg[K.C_PK1], cfg[K.C_PK2], cfg[K.C_PK] = self.prior.k1, self.prior.k2, self.prior.k
        cfg[K.C_NB] = self.input_taps
        cfg[K.C_JOSEPH] = 1.0 if self.covariance_update == "joseph" else 0.0
        cfg[K.C_NOPHI] = 0.0
        return cfg

    def model_only(self) -> RecursiveLeastSquares:
        """This estimator without the online roll angle: the same θ, P, gate, forgetting
        and (k1, k2, k) outputs bit for bit, ``roll_angle`` and ``roll_rate`` nan (and nan
        in its states, so that a run continued from one has none either).  For runs whose
        final model is all that is read (the held-out folds, the bootstrap's refits, the
        estimate's own pass): ~40 % less CPU at 1 kHz."""
        new = copy.copy(self)
        cfg = self._cfg_array.copy()
        cfg[K.C_NOPHI] = 1.0
        object.__setattr__(new, "_cfg_array", cfg)
        return new

    def final_only(self) -> RecursiveLeastSquares:
        """:meth:`model_only` with outputs of the chunk's last sample only (each output of
        :meth:`process` an array of one sample, none for an empty chunk; the states bit
        for bit the same): for runs that read nothing but the final state
        (``run_chunked(...)`` without ``keep``, or with ``last=True``)."""
        return self.model_only()._final_copy()

    def _cfg(self) -> np.ndarray:
        return self._cfg_array

    # -- the estimator convention ----------------------------------------------
    def initial_state(self) -> np.ndarray:
        """Fresh state: θ from the prior model, P = p0·I, filters empty."""
        st = np.zeros(K.N_STATE)
        th = discretize(self.prior, self.regression_dt)
        th[2:] *= self.V_SCALE / self.Y_SCALE
        st[K.S_TH:K.S_TH + 4] = th
        st[K.S_P:K.S_P + K.NPMAX**2] = (self.p0 * np.eye(K.NPMAX)).ravel()
        st[K.S_LAMBDA] = 1.0
        st[K.S_TAG] = K.STATE_TAG
        if self.differentiator is not None:
            st = np.concatenate([st, np.asarray(self.differentiator.initial_state(), float)])
        return st

    def check_state(self, state: Any, where: str = "RecursiveLeastSquares") -> np.ndarray:
        """``state`` as a float64 copy; :class:`~rollid.record.InputError` unless it comes
        from :meth:`initial_state` of an estimator like this one (its exact shape and the
        layout tag, which changes whenever the layout does)."""
        return checked_state(state, self._state_size(), K.S_TAG, K.STATE_TAG, where,
                             "estimator")

    def process(
        self, ay: np.ndarray, roll_rate: np.ndarray, state: np.ndarray
    ) -> tuple[RLSOutput, np.ndarray]:
        """Feed a chunk of a_y,m [m/s²] and roll rate [rad/s]; return outputs and new state."""
        u = np.ascontiguousarray(check_signal(ay, "ay"))
        y = np.ascontiguousarray(check_signal(roll_rate, "roll_rate", n=u.size))
        st = self.check_state(state, "RecursiveLeastSquares.process")
        if self.differentiator is not None:
            v, dstate = self.differentiator.process(u, st[K.N_STATE:])
            v = np.ascontiguousarray(v, dtype=np.float64)
            st = np.concatenate([st[:K.N_STATE], np.asarray(dstate, float)])
        else:
            v = np.zeros(0)
        # one array per output column (contiguous, handed out as they are; of the chunk's
        # last sample only for final_only())
        out = tuple(np.empty(self._out_len(u.size)) for _ in range(K.N_OUT))
        core = np.ascontiguousarray(st[:K.N_STATE])
        K.rls_identifier(u, y, v, self._cfg(), core, out)
        st[:K.N_STATE] = core
        res = RLSOutput(
            k1=out[K.O_K1], k2=out[K.O_K2], k=out[K.O_K],
            status=out[K.O_STATUS].astype(np.int8), updated=out[K.O_GATE] > 0.5,
            roll_angle=out[K.O_PHI], roll_rate=out[K.O_PHID],
            forgetting=out[K.O_LAMBDA],
        )
        return res, st

    def _state_size(self) -> int:
        extra = 0
        if self.differentiator is not None:
            extra = np.asarray(self.differentiator.initial_state()).size
        return K.N_STATE + extra

    def run(self, ay: np.ndarray, roll_rate: np.ndarray) -> tuple[RLSOutput, np.ndarray]:
        """Whole record from a fresh state."""
        return self.process(ay, roll_rate, self.initial_state())

    # -- reading a state -------------------------------------------------------
    @property
    def n_parameters(self) -> int:
        """Length of θ: two poles plus the taps on v."""
        return 2 + self.input_taps

    def theta(self, state: np.ndarray) -> np.ndarray:
        """θ = [a1, a0, b1, b0(, b−1)] in physical units (b: rad/s per m/s³)."""
        th = np.array(state[K.S_TH:K.S_TH + self.n_parameters], dtype=float)
        th[2:] *= self.Y_SCALE / self.V_SCALE
        return th

    def covariance(self, state: np.ndarray) -> np.ndarray:
        """P (scaled units), n_parameters × n_parameters."""
        n = self.n_parameters
        full = np.array(state[K.S_P:K.S_P + K.NPMAX**2], dtype=float).reshape(K.NPMAX, K.NPMAX)
        return full[:n, :n]

    def n_updates(self, state: np.ndarray) -> int:
        """How many regression samples were learnt from (gate open)."""
        return int(state[K.S_NUPD])

    def regression(self, ay: np.ndarray, roll_rate: np.ndarray,
                   dudt: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(idx, Ψ, y): the regression of a whole record as the kernel forms it from a
        fresh state — input-sample index of every regression sample, regressors
        ψ = [−y_{k−1}, −y_{k−2}, v_{k−1}, v_{k−2}(, v_{k−3})] and targets y_k, in the
        kernel's scaled units (rows of the first few samples, before the regressors
        exist, are nan).  Offline, for :meth:`estimate_covariance`; ``dudt`` is the
        differentiator's output (computed here when None) for the paper's recipe.
        """
        u = check_signal(ay, "ay")
        y = check_signal(roll_rate, "roll_rate", n=u.size)
        cfg = self._cfg()
        b = cfg[[K.C_FB0, K.C_FB1, K.C_FB2]]
        a = np.r_[1.0, cfg[[K.C_FA1, K.C_FA2]]]
        # the kernel starts both filters at rest on the first sample; filtered in pieces
        # and kept only at the regression samples (no full-rate copies of the record)
        idx = np.arange(0, u.size, self.decimation)
        ur = _filtered_at(b, a, u, self.decimation)
        yr = _filtered_at(b, a, y, self.decimation)
        T = self.regression_dt
        if self.differentiator is not None:
            if dudt is None:
                dudt, _ = self.differentiator.process(u, self.differentiator.initial_state())
            vr = np.asarray(dudt, float)[idx]
            # v_{k−j} is the differentiator's output j regression samples back
            v = np.full(idx.size, np.nan)
            v[1:] = vr[:-1]
        else:
            v = np.full(idx.size, np.nan)
            v[1:] = np.diff(ur) / T          # v_{k−1}: the slope over [t_{k−1}, t_k]
        nb_ = self.input_taps
        psi = np.full((idx.size, 2 + nb_), np.nan)
        k0 = nb_
        psi[k0:, 0] = -yr[k0 - 1:-1]
        psi[k0:, 1] = -yr[k0 - 2:-2]
        for j in range(nb_):
            psi[k0:, 2 + j] = v[k0 - j:idx.size - j]
        psi[:, :2] /= self.Y_SCALE
        psi[:, 2:] /= self.V_SCALE
        return idx, psi, yr / self.Y_SCALE

    def estimate_covariance(self, ay: np.ndarray, roll_rate: np.ndarray, out: RLSOutput,
                            state: np.ndarray, *, smooth_hz: float = SMOOTH_HZ,
                            dudt: np.ndarray | None = None, k_influence: bool = False
                            ) -> tuple[np.ndarray, dict]:
        """Covariance of the final (k1, k2, k) of a whole-record run (``out, state`` from
        :meth:`run` on these signals), and diagnostics.  Of ``out`` it reads ``updated``
        and ``forgetting``, per input sample or only at the regression samples (every
        ``decimation``-th from the first: what a chunked run needs to keep).

        The final θ is the weighted least-squares estimate with weights
        w_k = Π_{j>k} λ_j over the updated samples (P_N⁻¹ = Σ w_k·ψ_k·ψ_kᵀ, up to the
        prior); its covariance is P_N·(Σ_f Ψ̂_wᴴ·S_e·Ψ̂_w)·P_N with S_e the smoothed
        spectrum of the equation-error residual e_k = y_k − ψ_kᵀθ_N — "P scaled by the
        residual variance", with the residual's colour (the pre-filter and the
        equation error's own filter A(q) colour it) accounted for
        (:func:`rollid.uncertainty.spectral_meat`).  Then the delta method through the
        pole mapping to (k1, k2, k).  It knows nothing of the equation error's bias when
        the roll rate in ψ is noisy (errors in variables): that shows in the coverage
        benchmark, not here.

        ``k_influence``: also return, as ``diag["k_influence"]``, k's first-order
        influence (record sample indices i, y_i, e_i with k − k₀ ≈ Σ y_i·e_i,
        y = Ψ_w·P_N·∇k) over the updated samples: what a second estimate that takes this
        k as given needs for its covariance with it
        (:meth:`rollid.estimators.observer.SlidingModeObserver.estimate_covariance`).
        """
        idx, psi, yk = self.regression(ay, roll_rate, dudt)
        npar = self.n_parameters
        n = int(np.asarray(ay).size)

        def at_regression(x: Any, dtype: type) -> np.ndarray:
            # per input sample, or (bounded memory) only at the regression samples
            x = np.asarray(x, dtype)
            return x if x.size == idx.size and x.size != n else x[idx]

        upd = at_regression(out.updated, bool) & np.all(np.isfinite(psi), axis=1)
        lam = np.where(upd, at_regression(out.forgetting, float), 1.0)
        # w_k = product of the forgetting factors of the updates after k
        logl = np.log(np.clip(lam, 1e-300, 1.0))
        del lam
        after = np.concatenate([np.cumsum(logl[::-1])[::-1][1:], [0.0]])
        del logl
        w = np.where(upd, np.exp(after), 0.0)
        del after
        th = np.array(state[K.S_TH:K.S_TH + npar], float)
        # the rows left out zeroed in place (Ψ is this call's own): no second Ψ
        ps = psi
        ps[~upd] = 0.0
        e = np.where(upd, yk - ps @ th, 0.0)
        del yk
        xw = ps * w[:, None]
        h = xw.T @ ps
        del ps, psi
        nan3 = np.full((3, 3), np.nan)
        diag: dict[str, Any] = {"n_updates": int(upd.sum()),
                                "effective_samples": float(w.sum() ** 2 / max((w * w).sum(),
                                                                              1e-300)),
                                "residual_rms": float(np.sqrt(np.mean(e[upd] ** 2)))
                                if upd.any() else math.nan}
        if upd.sum() < npar + 2:
            return nan3, diag
        try:
            hinv = np.linalg.inv(h)
        except np.linalg.LinAlgError:
            return nan3, diag
        cov_th = hinv @ spectral_meat(xw, e, self.regression_dt, weights=upd.astype(float),
                                      smooth_hz=smooth_hz) @ hinv
        white = diag["residual_rms"] ** 2 * hinv @ (xw.T @ xw) @ hinv
        T = self.regression_dt
        sc = self.Y_SCALE / self.V_SCALE

        def cont(t: np.ndarray) -> np.ndarray:
            k1, k2, kk, st = K.theta_to_continuous(float(t[0]), float(t[1]),
                                                   float(t[2:].sum() * sc), 0.0, T)
            return np.array([k1, k2, kk]) if st == K.ST_OK else np.full(3, np.nan)

        grad = np.empty((3, npar))
        sd = np.sqrt(np.maximum(np.diag(cov_th), 0.0))
        for j in range(npar):
            step = 1e-3 * sd[j] if sd[j] > 0 else 1e-9 * max(abs(th[j]), 1.0)
            tp, tm = th.copy(), th.copy()
            tp[j] += step
            tm[j] -= step
            grad[:, j] = (cont(tp) - cont(tm)) / (2 * step)
        if k_influence:
            y = xw[upd] @ (hinv @ grad[2])
            diag["k_influence"] = (idx[upd], y, e[upd])
        diag["sd_white"] = dict(zip(("k1", "k2", "k"),
                                    np.sqrt(np.maximum(np.diag(grad @ white @ grad.T), 0))
                                    .tolist(), strict=True))
        return grad @ cov_th @ grad.T, diag

    def model(self, state: np.ndarray) -> tuple[RollModel | None, str]:
        """The current estimate as a continuous model, or (None, reason)."""
        if self.n_updates(state) == 0:
            return None, STATUS_REASON[K.ST_NODATA]
        th = self.theta(state)
        # the b-taps only enter the continuous model through their sum (the DC gain)
        return to_continuous(np.array([th[0], th[1], th[2:].sum(), 0.0]), self.regression_dt)
