"""Roll to the horizontal, road bank, and a gravity-compensated a_y from speed and yaw rate.

The paper's roll model assumes a flat road: the chassis-fixed accelerometer then reads

    a_y,m = a_y + g·sin φ                          (φ: body roll relative to the road)

On a real road with bank (and crown) β it reads

    a_y,m = v̇_y + v·r + g·sin(φ + β)              (1)

so the roll angle to the horizontal, φ_h = φ + β (what an INS reports), is seen by two
sensors with complementary errors:

* the roll rate p: φ̇_h ≈ p + r·tan θ  (Euler kinematics; θ the pitch, taken from the
  longitudinal accelerometer when one is given, θ ≈ asin((v̇ − a_x,m)/g)); integrating it
  is exact at high frequency but drifts with the gyro bias and integration error;
* the kinematic accelerometer roll  φ_kin = asin((a_y,m − v·r)/g)  from (1), exact at low
  frequency but disturbed by v̇_y (side-slip rate) and vibration.

:class:`HorizonFilter` fuses them with the Kalman filter of the state x = [φ_h, b]
(b the roll-rate bias)::

    x_{i+1} = [[1, −dt], [0, 1]]·x_i + [dt·(p_i + p_{i+1})/2, 0]ᵀ + w,
    z_i = φ_kin,i = [1, 0]·x_i + v,      w ~ N(0, diag(q·dt, q_b·dt)),  v ~ N(0, r)

causally (:meth:`HorizonFilter.process`, streaming like ``scipy.signal.lfilter`` with
``zi``), and offline with the Rauch–Tung–Striebel smoother (:meth:`HorizonFilter.smooth`;
Rauch, Tung & Striebel, AIAA J. 3(8), 1965), which uses the whole record and halves the
error on the KITTI drives (``docs/real-roads.md``).

With φ_h known, the gravity-compensated (road-frame) lateral acceleration
a_y = a_y,m − g·sin φ_h drives the roll model whatever the bank; the body roll φ the
model predicts from it then gives the bank, β = φ_h − φ, smoothed because a road's
bank changes over tens of metres, not within a roll period.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
import scipy.linalg
import scipy.signal

from .model import G, RollModel
from .record import InputError

# Defaults chosen on the calibration half of the KITTI drives (odd positions in name order,
# `benchmarks/real_roads.py --tune`) and reported on both halves in docs/real-roads.md.
RATE_NOISE = 1e-6        # q: variance growth of the integrated roll rate [rad²/s]
KIN_NOISE = 1e-4         # r: variance of the kinematic roll φ_kin [rad²] (0.57°)²
BIAS_WALK = 1e-10        # q_b: random walk of the roll-rate bias [rad²/s³]
BANK_CUTOFF_HZ = 0.1     # a road's bank changes slowly: the live bank's low-pass [Hz]


def kinematic_roll(ay: np.ndarray, speed: np.ndarray, yaw_rate: np.ndarray) -> np.ndarray:
    """φ_kin = asin((a_y,m − v·r)/g) [rad]: the accelerometer's roll to the horizontal."""
    # in place on one temporary (the same operations as the one-line formula)
    s = np.asarray(speed, float) * np.asarray(yaw_rate, float)
    np.subtract(np.asarray(ay, float), s, out=s)
    s /= G
    np.clip(s, -1.0, 1.0, out=s)
    return np.arcsin(s, out=s)


def pitch_from_ax(ax: np.ndarray, speed: np.ndarray, dt: float) -> np.ndarray:
    """Pitch θ ≈ asin((v̇ − a_x,m)/g) [rad] (ISO 8855: positive nose down), from the
    longitudinal accelerometer and the derivative of the speed."""
    vdot = np.gradient(np.asarray(speed, float), dt)
    return np.arcsin(np.clip((vdot - np.asarray(ax, float)) / G, -1.0, 1.0))


def euler_roll_rate(roll_rate: np.ndarray, yaw_rate: np.ndarray,
                    pitch: np.ndarray | None) -> np.ndarray:
    """φ̇_h = p + r·tan θ (the q·sin φ·tan θ term is second order and left out)."""
    rr = np.asarray(roll_rate, float)
    if pitch is None:
        return rr
    return rr + np.asarray(yaw_rate, float) * np.tan(np.asarray(pitch, float))


# state layout of the streaming filter
S_PHI, S_B, S_P00, S_P01, S_P11, S_PREV, S_STARTED = range(7)
STATE_SIZE = 7


@numba.njit(cache=True, inline="always")
def _predict(phi, b, p00, p01, p11, prev, rate, dt, q, qb):  # pragma: no cover - compiled
    """The filter's prediction over one step: φ += dt·((p_prev + p)/2 − b), P = F P Fᵀ + Q
    (F = [[1, −dt], [0, 1]]); the forward pass and the smoother's recomputation share it."""
    return (phi + dt * (0.5 * (prev + rate) - b), b,
            p00 - 2.0 * dt * p01 + dt * dt * p11 + q * dt, p01 - dt * p11, p11 + qb * dt)


@numba.njit(cache=True)
def _forward(kin, rate, state, dt, q, r, qb, xf, pf):  # pragma: no cover - compiled
    """Kalman filter over the samples; stores the filtered moments per sample (the
    smoother recomputes the predicted ones: :func:`_smooth`)."""
    phi, b = state[S_PHI], state[S_B]
    p00, p01, p11 = state[S_P00], state[S_P01], state[S_P11]
    prev, started = state[S_PREV], state[S_STARTED]
    for i in range(kin.size):
        if started == 0.0:
            phi, b, started = kin[i], 0.0, 1.0
        else:
            phi, b, p00, p01, p11 = _predict(phi, b, p00, p01, p11, prev, rate[i], dt, q, qb)
        # update with z = φ_kin
        s = p00 + r
        k0, k1 = p00 / s, p01 / s
        e = kin[i] - phi
        phi, b = phi + k0 * e, b + k1 * e
        n00 = p00 - k0 * p00
        n01 = p01 - k0 * p01
        n11 = p11 - k1 * p01
        p00, p01, p11 = n00, n01, n11
        xf[i, 0], xf[i, 1] = phi, b
        pf[i, 0], pf[i, 1], pf[i, 2] = p00, p01, p11
        prev = rate[i]
    state[S_PHI], state[S_B] = phi, b
    state[S_P00], state[S_P01], state[S_P11] = p00, p01, p11
    state[S_PREV], state[S_STARTED] = prev, started


@numba.njit(cache=True)
def _smooth(xf, pf, rate, dt, q, qb):  # pragma: no cover - compiled
    """Rauch–Tung–Striebel pass, backwards from the last filtered sample, in place: the
    filtered moments ``xf``, ``pf`` become the smoothed ones.  The predicted moments of
    sample i + 1 are recomputed from the filtered ones of sample i (the forward pass's
    own arithmetic, :func:`_predict`), not stored: 5 numbers a sample fewer."""
    n = xf.shape[0]
    for i in range(n - 2, -1, -1):
        p0, p1, q00, q01, q11 = _predict(xf[i, 0], xf[i, 1], pf[i, 0], pf[i, 1], pf[i, 2],
                                         rate[i], rate[i + 1], dt, q, qb)
        # C = Pf_i Fᵀ Pp_{i+1}⁻¹ with F = [[1, −dt], [0, 1]]
        a00 = pf[i, 0] - dt * pf[i, 1]
        a01 = pf[i, 1]
        a10 = pf[i, 1] - dt * pf[i, 2]
        a11 = pf[i, 2]
        det = q00 * q11 - q01 * q01
        i00, i01, i11 = q11 / det, -q01 / det, q00 / det
        c00 = a00 * i00 + a01 * i01
        c01 = a00 * i01 + a01 * i11
        c10 = a10 * i00 + a11 * i01
        c11 = a10 * i01 + a11 * i11
        d0 = xf[i + 1, 0] - p0     # xf[i + 1] holds the smoothed state already
        d1 = xf[i + 1, 1] - p1
        xf[i, 0] = xf[i, 0] + c00 * d0 + c01 * d1
        xf[i, 1] = xf[i, 1] + c10 * d0 + c11 * d1
        e00 = pf[i + 1, 0] - q00
        e01 = pf[i + 1, 1] - q01
        e11 = pf[i + 1, 2] - q11
        # P_s = Pf + C E Cᵀ
        t00 = c00 * e00 + c01 * e01
        t01 = c00 * e01 + c01 * e11
        t10 = c10 * e00 + c11 * e01
        t11 = c10 * e01 + c11 * e11
        f0, f1, f2 = pf[i, 0], pf[i, 1], pf[i, 2]
        pf[i, 0] = f0 + t00 * c00 + t01 * c01
        pf[i, 1] = f1 + t00 * c10 + t01 * c11
        pf[i, 2] = f2 + t10 * c10 + t11 * c11


@dataclass(frozen=True)
class HorizonOutput:
    """Roll to the horizontal φ_h [rad], its 1-σ [rad] and the roll-rate bias [rad/s]."""

    roll_angle: np.ndarray
    sigma: np.ndarray
    bias: np.ndarray


@dataclass(frozen=True)
class HorizonFilter:
    """Kalman filter (online) and RTS smoother (offline) of the roll to the horizontal.

    Settings are fixed at construction; ``process`` streams (state in, state out: one
    sample, a chunk or the record give the same numbers); ``smooth`` is the offline pass.

    dt : sample interval [s].
    rate_noise : q, variance growth of the integrated roll rate [rad²/s].
    kin_noise : r, variance of the kinematic accelerometer roll [rad²].
    bias_walk : q_b, random walk of the roll-rate bias [rad²/s³].
    """

    dt: float
    rate_noise: float = RATE_NOISE
    kin_noise: float = KIN_NOISE
    bias_walk: float = BIAS_WALK

    def __post_init__(self) -> None:
        for name in ("dt", "rate_noise", "kin_noise"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"HorizonFilter: {name} must be positive and finite, got {v!r}")
        if not (math.isfinite(self.bias_walk) and self.bias_walk >= 0):
            raise InputError(f"HorizonFilter: bias_walk must be ≥ 0, got {self.bias_walk!r}")

    def initial_state(self, bias_sigma: float = 1e-3) -> np.ndarray:
        """The state before the first sample: φ_h taken from the first φ_kin, bias 0 ± σ."""
        s = np.zeros(STATE_SIZE)
        s[S_P00], s[S_P11] = self.kin_noise, bias_sigma ** 2
        return s

    def _run(self, kin: np.ndarray, rate: np.ndarray, state: np.ndarray):
        kin = np.ascontiguousarray(kin, dtype=float)
        rate = np.ascontiguousarray(rate, dtype=float)
        if kin.shape != rate.shape or kin.ndim != 1:
            raise InputError("HorizonFilter: φ_kin and the roll rate must be 1-D and as long")
        state = np.array(state, dtype=float, copy=True)
        if state.shape != (STATE_SIZE,):
            raise InputError(f"HorizonFilter: state must have {STATE_SIZE} values")
        n = kin.size
        xf, pf = np.empty((n, 2)), np.empty((n, 3))
        _forward(kin, rate, state, self.dt, self.rate_noise, self.kin_noise, self.bias_walk,
                 xf, pf)
        return xf, pf, state, rate

    def process(self, kin: np.ndarray, rate: np.ndarray, state: np.ndarray
                ) -> tuple[HorizonOutput, np.ndarray]:
        """Causal estimate for a chunk; returns the output and the new state."""
        xf, pf, state, _ = self._run(kin, rate, state)
        return HorizonOutput(xf[:, 0], np.sqrt(pf[:, 0]), xf[:, 1]), state

    def smooth(self, kin: np.ndarray, rate: np.ndarray) -> HorizonOutput:
        """Offline estimate from the whole record (forward filter + RTS smoother)."""
        return self.filter_and_smooth(kin, rate)[1]

    def filter_and_smooth(self, kin: np.ndarray, rate: np.ndarray
                          ) -> tuple[HorizonOutput, HorizonOutput]:
        """The causal estimate (as :meth:`process` from the initial state) and the
        smoothed one, from one forward pass."""
        roll, sigma, bias, smooth = self._filter_and_smooth(kin, rate, True)
        return HorizonOutput(roll, sigma, bias), smooth

    def _filter_and_smooth(self, kin: np.ndarray, rate: np.ndarray, online_moments: bool
                           ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None,
                                      HorizonOutput]:
        """:meth:`filter_and_smooth` as (online roll, its sigma, its bias, smoothed); the
        online sigma and bias only with ``online_moments`` (two full-length arrays fewer
        for a caller that reads the online roll alone)."""
        xf, pf, _, rate = self._run(kin, rate, self.initial_state())
        roll = xf[:, 0].copy()
        sigma = np.sqrt(pf[:, 0]) if online_moments else None
        bias = xf[:, 1].copy() if online_moments else None
        if xf.shape[0]:
            _smooth(xf, pf, rate, self.dt, self.rate_noise, self.bias_walk)   # in place
        s_sigma = np.maximum(pf[:, 0], 0.0)
        del pf
        return roll, sigma, bias, HorizonOutput(xf[:, 0], np.sqrt(s_sigma, out=s_sigma),
                                                xf[:, 1])


def complementary_baseline(ay: np.ndarray, roll_rate: np.ndarray, speed: np.ndarray,
                           yaw_rate: np.ndarray, dt: float, tau: float = 2.0) -> np.ndarray:
    """The plain complementary filter of ∫p and φ_kin (τ = 2 s) the issue measured against;
    kept as the benchmark's peer, never used for a result."""
    kin = kinematic_roll(ay, speed, yaw_rate)
    rate = np.asarray(roll_rate, float)
    a = tau / (tau + dt)
    # φ_i = a·(φ_{i−1} + dt·(p_{i−1} + p_i)/2) + (1 − a)·φ_kin,i, started at φ_kin,0
    inc = np.concatenate([[0.0], 0.5 * dt * (rate[1:] + rate[:-1])])
    y, _ = scipy.signal.lfilter([1.0], [1.0, -a], a * inc + (1.0 - a) * kin,
                                zi=np.array([a * kin[0]]))
    return y


# -- bank from the roll rate and the kinematic roll, jointly with the roll model -------------

#: The bank is a cubic B-spline over time with knots this far apart [s] (at 20 m/s: a bank
#: that changes over 60 m and more); the body's roll dynamics (1–3 Hz) cannot hide in it.
BANK_KNOT_SPACING = 3.0
#: Weight of the kinematic roll against the roll rate in the joint fit [1/s²]:
#: (σ_p/σ_kin)², a gyro good to ~0.1°/s against a φ_kin disturbed by side-slip by ~2°.
KIN_WEIGHT = 1e-3
#: The joint fit runs on a view decimated to about this rate [Hz] (the bank and the roll
#: model live below 5 Hz).
BANK_FIT_FS = 50.0


@dataclass(frozen=True)
class BankFit:
    """The road bank fitted jointly with the body roll.

    bank, bank_rate : β [rad] and β̇ [rad/s] on the record's time base.
    gyro_bias : constant roll-rate bias found with it [rad/s].
    model : the roll model refitted with the bank (None for the static fit).
    gradient : for the static fit, φ = gradient·a_y,m [rad per m/s²].
    rms_rate, rms_kin : RMS residuals of the roll rate [rad/s] and φ_kin [rad].
    """

    bank: np.ndarray
    bank_rate: np.ndarray
    gyro_bias: float
    model: RollModel | None
    gradient: float | None
    rms_rate: float
    rms_kin: float
    knot_spacing: float


def _spline_bases(t: np.ndarray, spacing: float):
    """The cubic B-spline basis over ``t`` (knots ``spacing`` apart) and its derivative, as
    sparse (n × nb) design matrices (4 and 3 non-zeros a row: a dense basis is n·nb
    numbers, ~O(T²): 2 GB at 1 h of 50 Hz fit view with 3 s knots), and the knots."""
    import scipy.sparse as sp
    from scipy.interpolate import BSpline

    deg = 3
    span = float(t[-1] - t[0])
    n_int = max(1, int(math.ceil(span / spacing)))
    inner = np.linspace(t[0], t[-1], n_int + 1)
    knots = np.r_[[t[0]] * deg, inner, [t[-1]] * deg]
    nb = knots.size - deg - 1
    basis = BSpline.design_matrix(t, knots, deg)
    # d/dt of basis function j in the degree-2 basis on knots[1:-1]: (nb − 1) × nb, two
    # non-zeros a column (BSpline.derivative of the identity coefficients)
    dspl = BSpline(knots, np.eye(nb), deg).derivative()
    dcoef = sp.csr_array(dspl.c[:dspl.t.size - deg])
    deriv = BSpline.design_matrix(t, dspl.t, deg - 1) @ dcoef
    return sp.csr_array(basis), sp.csr_array(deriv), knots


def fit_bank(t: np.ndarray, ay: np.ndarray, roll_rate: np.ndarray, kin: np.ndarray,
             start: RollModel | None = None, *, knot_spacing: float = BANK_KNOT_SPACING,
             kin_weight: float = KIN_WEIGHT, fs_fit: float = BANK_FIT_FS) -> BankFit:
    """Fit the road bank β(t) (a B-spline) with the body roll model.

    Minimises, over the roll model θ and the spline coefficients c (and a gyro bias b)::

        Σ (p − φ̇_θ(a_y,m) − β̇_c − b)² + w·Σ (φ_kin − φ_θ(a_y,m) − β_c)²

    The roll rate p carries the body's roll rate and the bank's rate β̇; the kinematic
    roll φ_kin carries body roll plus bank (plus side-slip rate, hence the small weight w).
    For a fixed θ the problem is linear in (c, b), solved exactly (variable projection);
    θ is refined by ``scipy.optimize.least_squares`` from ``start`` (a :class:`RollModel`).
    Without a start model, the body roll is taken as static, φ = G·a_y,m, and the whole
    problem is linear in (G, c, b).
    """
    from scipy.optimize import least_squares

    t = np.asarray(t, float)
    dt = float((t[-1] - t[0]) / (t.size - 1))
    step = max(1, int(round(1.0 / (fs_fit * dt))))
    if step > 1:
        # anti-alias the fit's view with one filter on every signal
        sos = scipy.signal.butter(4, 0.4 / (step * dt), fs=1.0 / dt, output="sos")
        # a copy of the decimated samples: a strided view would keep each full-rate
        # filtered signal (29 MB per hour at 1 kHz) alive through the fit
        lp = lambda x: scipy.signal.sosfiltfilt(sos, x)[::step].copy()  # noqa: E731
    else:
        lp = lambda x: np.asarray(x, float)  # noqa: E731
    import scipy.sparse as sp
    from scipy.interpolate import BSpline

    tv, uv, pv, kv = t[::step], lp(ay), lp(roll_rate), lp(kin)
    B, Bd, knots = _spline_bases(tv - tv[0], knot_spacing)
    sw = math.sqrt(kin_weight)
    one = np.ones((tv.size, 1))
    A = sp.vstack([sp.hstack([Bd, one]), sp.hstack([sw * B, np.zeros((tv.size, 1))])],
                  format="csr")
    model = None
    gradient = None
    if start is None:
        # static body roll: unknowns (G, c, b), from their normal equations (a banded
        # matrix of nb + 2 columns)
        col = np.r_[np.gradient(uv, tv), sw * uv][:, None]
        full = sp.hstack([col, A], format="csr")
        y = np.r_[pv, sw * kv]
        sol, *_ = np.linalg.lstsq((full.T @ full).toarray(), full.T @ y, rcond=None)
        gradient = float(sol[0])
        c = sol[1:]
        e = y - full @ sol
    else:
        # normal equations of the linear part, factorised once for every θ
        cho = scipy.linalg.cho_factor((A.T @ A).toarray())
        dtv = float(tv[1] - tv[0])

        def resid(z, out=False):
            m = RollModel(*np.exp(z))          # log-parameters keep k1, k2, k positive
            phi, rate = m.simulate(uv, dtv)
            y = np.r_[pv - rate, sw * (kv - phi)]
            cc = scipy.linalg.cho_solve(cho, A.T @ y)
            e = y - A @ cc
            return (e, cc, m) if out else e

        z0 = np.log(np.maximum([start.k1, start.k2, start.k], 1e-9))
        res = least_squares(resid, z0, method="lm")
        e, c, model = resid(res.x, True)
    coef, bias = c[:-1], float(c[-1])
    # the spline itself at every sample (4 basis functions each), not a dense basis
    spline = BSpline(knots, coef, 3)
    tt = t - tv[0]
    bank = spline(tt)
    bank_rate = spline.derivative()(tt)
    n = tv.size
    return BankFit(bank=bank, bank_rate=bank_rate, gyro_bias=bias, model=model,
                   gradient=gradient, rms_rate=float(np.sqrt(np.mean(e[:n] ** 2))),
                   rms_kin=float(np.sqrt(np.mean(e[n:] ** 2)) / sw),
                   knot_spacing=knot_spacing)


# -- the road step of an identification -------------------------------------------------

#: A bank whose rate stays below this RMS [rad/s] (0.05 deg/s) is indistinguishable from
#: a flat road: the roll rate is then left as measured.
BANK_RATE_MIN = math.radians(0.05)
#: The roll to the horizontal is taken from the roll model plus bank only where the joint
#: fit explains this share of the roll rate's variance.
MODEL_R2_MIN = 0.9


@dataclass(frozen=True)
class RoadEstimate:
    """Roll to the horizontal and road bank of one record (ISO 8855 signs, rad).

    roll_horizontal : φ_h offline: the fitted roll model's body roll plus the bank where
        the joint fit explains the roll rate (R² ≥ :data:`MODEL_R2_MIN`), else the RTS
        smoother of roll rate and kinematic roll; ``roll_horizontal_source`` says which;
    roll_horizontal_sigma : the smoother's own 1-σ (white-noise model: it understates a
        coloured side-slip disturbance; docs/real-roads.md gives the measured errors);
    roll_horizontal_online : φ_h from the causal filter alone (what a car would have);
    bank, bank_rate : β and β̇ from :func:`fit_bank`;
    body_model : "dynamic" (fitted with a roll model) or "static" (φ = G·a_y,m);
    applied : the roll rate handed to the methods had β̇ removed.
    """

    roll_horizontal: np.ndarray
    roll_horizontal_sigma: np.ndarray
    roll_horizontal_online: np.ndarray
    bank: np.ndarray
    bank_rate: np.ndarray
    body_model: str
    applied: bool
    pitch_from_ax: bool
    fit: BankFit
    body_roll_rate: np.ndarray
    roll_horizontal_source: str = "smoother"
    #: what the record's reference roll angle is: "road" (body roll) or "horizontal"
    reference_frame: str = "road"

    def as_dict(self) -> dict[str, object]:
        b = np.degrees(self.bank)
        return {
            "roll_horizontal_source": self.roll_horizontal_source,
            "reference_frame": self.reference_frame,
            "roll_horizontal_method": "Kalman filter of the roll rate (Euler kinematics"
                                      + (", pitch from a_x" if self.pitch_from_ax else "")
                                      + ") and asin((a_y,m − v·r)/g), RTS-smoothed",
            "roll_horizontal_sigma_deg_median": float(np.degrees(
                np.median(self.roll_horizontal_sigma))),
            "bank_deg_mean": float(np.mean(b)), "bank_deg_min": float(np.min(b)),
            "bank_deg_max": float(np.max(b)),
            "bank_rate_deg_s_rms": float(np.degrees(np.sqrt(np.mean(self.bank_rate ** 2)))),
            "bank_body_model": self.body_model,
            "bank_knot_spacing_s": self.fit.knot_spacing,
            "roll_rate_corrected_for_bank": bool(self.applied),
            "gyro_bias_deg_s": float(np.degrees(self.fit.gyro_bias)),
            # the static joint fit also gives the roll gradient with the bank separated
            "static_roll_gradient_deg_per_g": (None if self.fit.gradient is None else
                                               float(np.degrees(self.fit.gradient) * G)),
        }


def estimate_road(t: np.ndarray, ay: np.ndarray, roll_rate: np.ndarray, speed: np.ndarray,
                  yaw_rate: np.ndarray, ax: np.ndarray | None = None,
                  start: RollModel | None = None, *, filt: HorizonFilter | None = None,
                  bank_rate_min: float = BANK_RATE_MIN) -> RoadEstimate:
    """Roll to the horizontal and bank from a body-frame a_y,m, roll rate, speed and yaw
    rate (and, if given, a_x,m for the pitch).  ``start`` is a roll model to fit the bank
    with (else the body roll is taken as static, and the roll rate is not corrected)."""
    t = np.asarray(t, float)
    dt = float((t[-1] - t[0]) / (t.size - 1))
    pitch = None if ax is None else pitch_from_ax(ax, speed, dt)
    rate = euler_roll_rate(roll_rate, yaw_rate, pitch)
    kin = kinematic_roll(ay, speed, yaw_rate)
    # the bank first: its full-rate filter temporaries are gone before the smoother's
    # moments are made (peak memory; the two are independent)
    fit = fit_bank(t, ay, rate, kin, start)
    hf = filt or HorizonFilter(dt)
    online_roll, _, _, smooth = hf._filter_and_smooth(kin, rate, False)
    rms_rate = float(np.sqrt(np.mean(fit.bank_rate ** 2)))
    applied = fit.model is not None and rms_rate > bank_rate_min
    roll_h, source = smooth.roll_angle, "smoother"
    if fit.model is not None:
        r2 = 1.0 - fit.rms_rate ** 2 / max(float(np.var(rate)), 1e-30)
        if r2 >= MODEL_R2_MIN:
            # the kinematic roll is disturbed by side-slip in every manoeuvre; a roll model
            # that explains the roll rate plus the slow bank is far closer (docs/real-roads.md)
            body, _ = fit.model.simulate(np.asarray(ay, float), dt)
            roll_h, source = body + fit.bank, "roll model + bank"
    return RoadEstimate(roll_horizontal=roll_h, roll_horizontal_source=source,
                        roll_horizontal_sigma=smooth.sigma,
                        roll_horizontal_online=online_roll,
                        bank=fit.bank, bank_rate=fit.bank_rate,
                        body_model="dynamic" if fit.model is not None else "static",
                        applied=applied, pitch_from_ax=pitch is not None, fit=fit,
                        body_roll_rate=rate - fit.bank_rate)


# -- sensor lever arm and sign conventions ---------------------------------------------------

#: |h| [m] above which a sensor "above the roll axis" is not on a road vehicle's body.
MAX_IMU_HEIGHT = 3.0


def check_imu_height(height: float | None, source: str | None = None) -> float | None:
    """``--imu-height`` checked once for ``identify`` and ``batch`` (InputError when absurd)."""
    if height is not None and not (math.isfinite(height) and abs(height) < MAX_IMU_HEIGHT):
        raise InputError(f"--imu-height must be a height in m within ±{MAX_IMU_HEIGHT:g}, "
                         f"got {height!r}", source=source)
    return height


def lever_arm_correction(ay: np.ndarray, roll_rate: np.ndarray, dt: float,
                         height: float) -> np.ndarray:
    """a_y at the roll axis from a sensor ``height`` [m] above it: a_y,m + h·φ̈.

    A chassis-fixed accelerometer above the roll axis reads a_y,m = a_y,axis − h·φ̈ (it is
    swung sideways by the roll acceleration).  φ̈ is the Savitzky–Golay derivative of the
    roll rate over about 50 ms (non-causal: an offline correction).  Without it the roll
    model is the sensor's apparent one, J_xs' = J_xs − m_s·h_r·h: it predicts the roll
    angle from a_y,m as well, but its k1, k2, k are not the roll axis's.  h is not
    separable from (k1, k2, k) in a_y,m and the roll rate alone: the apparent model has
    the same structure, ``(1 − k·h)·φ̈ + k2·φ̇ + k1·φ = k·a_y,m``.
    """
    rr = np.asarray(roll_rate, float)
    win = max(5, int(round(0.05 / dt)) | 1)
    if rr.size < win:
        return np.asarray(ay, float)
    phidd = scipy.signal.savgol_filter(rr, win, 2, deriv=1, delta=dt)
    return np.asarray(ay, float) + height * phidd


def sign_conflict(ay: np.ndarray, speed: np.ndarray, yaw_rate: np.ndarray,
                  min_std: float = 0.3) -> float | None:
    """The correlation of a_y,m with v·r when it is negative and v·r varies by at least
    ``min_std`` [m/s²] RMS (their signs disagree: a convention problem), else None."""
    vr = np.asarray(speed, float) * np.asarray(yaw_rate, float)
    if float(np.std(vr)) < min_std:
        return None
    c = float(np.corrcoef(np.asarray(ay, float), vr)[0, 1])
    return c if c < -0.5 else None
