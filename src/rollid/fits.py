"""The fits, one floor above the signals: the static roll gradient and the output-error
dynamic model.

Both take a :class:`~rollid.record.Record` (or arrays they turn into one: the single
gate) and a :class:`~rollid.policy.Policy` for their bands.  Above them,
:mod:`rollid.preprocess` (the skew estimate) and :mod:`rollid.identifiability` (the
verdict) use them and never each other.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import weakref
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
import scipy.optimize

from .estimators._kernels.oe import foh_derivatives as _foh_derivatives
from .frames import gradient_road_to_body, model_road_to_body
from .lti import compress_normal_equations as _compress
from .lti import foh_moments as _foh_moments
from .lti import foh_prefilter as _correct
from .model import G, RollModel
from .policy import DEFAULT_POLICY, Policy
from .record import InputError, Record, _frozen
from .signals import (
    bandpass,
    integrate,
    interleaved_folds,
    mean_frequency,
    pair_mean_frequencies,
    transforms,
)

__all__ = ["GradientFit", "OutputErrorFit", "as_record", "fit_output_error", "gradient_fit",
           "gradient_fits", "gradient_regression", "plausible", "static_gradient_fit",
           "static_rate"]


def as_record(record: Record | None = None, t: np.ndarray | None = None,
              ay: np.ndarray | None = None, roll_rate: np.ndarray | None = None, *,
              ay_frame: str = "body", source: str = "arrays") -> Record:
    """The single gate for the analysis functions: a Record, or one built from arrays
    (uniform, strictly increasing time, finite signals of equal length; else InputError)."""
    if isinstance(record, Record):
        return record
    if record is not None:
        raise InputError("expected a Record or arrays t, ay, roll_rate, got "
                         f"{type(record).__name__}")
    if t is None or ay is None or roll_rate is None:
        raise InputError("give a Record or all of t, ay and roll_rate")
    return Record(t=t, ay=ay, roll_rate=roll_rate, ay_frame=ay_frame, source=source)


#: Band-passes of read-only signals kept by :func:`banded` (their number: a 1 h view's
#: dynamic-band a_y and roll rate are 2.9 MB each; the check, the model choice and the
#: held-out scores of every method band-pass those two a dozen times per record).
BANDED_KEEP = 4
_BANDED: OrderedDict[tuple, tuple[weakref.ref, np.ndarray]] = OrderedDict()
_BANDED_LOCK = threading.Lock()


def banded(x: np.ndarray, fs: float, lo: float | None, hi: float | None,
           order: int = 2) -> np.ndarray:
    """:func:`rollid.signals.bandpass` of ``x``, computed once for a signal nobody can
    change (a :class:`Record`'s read-only channel, by identity while it lives; the last
    :data:`BANDED_KEEP` are kept).  The same array as one call; callers must not change
    it (any other ``x`` gets a fresh band-pass)."""
    if not _frozen(x):
        return bandpass(x, fs, lo, hi, order)
    key = (id(x), float(fs), lo, hi, int(order))
    with _BANDED_LOCK:
        got = _BANDED.get(key)
        if got is not None and got[0]() is x:
            _BANDED.move_to_end(key)
            return got[1]
    y = bandpass(x, fs, lo, hi, order)
    with _BANDED_LOCK:
        _BANDED[key] = (weakref.ref(x), y)
        while len(_BANDED) > BANDED_KEEP:
            _BANDED.popitem(last=False)
    return y


def plausible(model: RollModel, policy: Policy = DEFAULT_POLICY) -> tuple[bool, tuple[str, ...]]:
    """Whether a body-frame model is stable and within the plausible ranges."""
    why = []
    if not model.is_stable:
        why.append(f"unstable (k1 = {model.k1:.4g}, k2 = {model.k2:.4g})")
        return False, tuple(why)
    fn, z, k0 = model.natural_frequency_hz, model.damping_ratio, model.roll_gradient_deg_per_g
    if not policy.plausible_fn_hz[0] <= fn <= policy.plausible_fn_hz[1]:
        why.append(f"f_n {fn:.2f} Hz outside {policy.plausible_fn_hz} Hz")
    if not policy.plausible_zeta[0] <= z <= policy.plausible_zeta[1]:
        why.append(f"damping ratio {z:.3f} outside {policy.plausible_zeta}")
    if not policy.plausible_gradient_deg_per_g[0] <= k0 <= policy.plausible_gradient_deg_per_g[1]:
        why.append(f"roll gradient {k0:.2f} deg/g outside {policy.plausible_gradient_deg_per_g}")
    return not why, tuple(why)


# -- the roll gradient -----------------------------------------------------------

@dataclass(frozen=True)
class GradientFit:
    """Roll gradient from roll rate and a_y alone (the INS roll is not used).

    value : K0 = k/k1 against body-frame a_y,m [rad per m/s²] (the model's).
    value_in_frame : the gradient against the a_y as given (= value for body;
        K0' = k/(k1 − g·k) for road), i.e. what to multiply *that* a_y with.
    ci95 : 95 % interval of ``value`` (regression error with the effective number
        of independent samples, widened to the fold disagreement).
    r2 : share of the band-passed roll-angle variance explained.
    folds : the value on each interleaved fold; spread : |K_a − K_b|/|K| (nan where the
        record's one transition cannot be split into two folds: not testable).
    rate_bias : the roll-rate bias [rad/s] fitted alongside (the ramp it makes in ∫φ̇).
    f_eff : power-weighted frequency [Hz] of a_y between the band's lower edge and 5 Hz:
        the static reading holds only well below f_n.
    source : what the roll angle regressed on a_y was: the band-passed integrated roll
        rate (:func:`gradient_fit`), or, for quasi-static records
        (:func:`static_gradient_fit`), the reference roll angle or the integrated roll
        rate with its bias fitted where a_y is constant (straight, standstill).
    """

    value: float
    value_in_frame: float
    ay_frame: str
    ci95: tuple[float, float]
    r2: float
    folds: tuple[float, float]
    spread: float
    ay_rms: float
    band: tuple[float, float]
    rate_bias: float = 0.0
    f_eff: float = 0.0
    source: str = "band-passed integrated roll rate"

    @property
    def deg_per_g(self) -> float:
        """Body-frame roll gradient [deg/g]."""
        return math.degrees(self.value) * G


def _gate(record: Record | np.ndarray, ay: np.ndarray | None,
          roll_rate: np.ndarray | None, ay_frame: str) -> Record:
    if isinstance(record, Record):
        return record
    return as_record(None, record, ay, roll_rate, ay_frame=ay_frame)


def _lstsq2(X: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, float, float]:
    """(coefficients, gradient, bias) of y = K·x + b·r; nan where x carries no power."""
    if not float(X[:, 0] @ X[:, 0]) > 0:
        return np.full(2, np.nan), math.nan, math.nan
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    return coef, float(coef[0]), float(coef[1])


def gradient_regression(x: np.ndarray, y: np.ndarray, r: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray, float, float, np.ndarray, float]:
    """The regression of :func:`gradient_fit`, y = K·x + b·r on band-passed a_y ``x``,
    integrated roll rate ``y`` and time ramp ``r``: (X, coefficients, K, b, residual,
    R²); K nan where x carries no power."""
    X = np.column_stack([x, r])
    coef, k, b = _lstsq2(X, y)
    e = y - X @ coef if np.all(np.isfinite(coef)) else y
    r2 = 1.0 - float(e @ e) / float(y @ y) if float(y @ y) > 0 else math.nan
    return X, coef, k, b, e, r2


def gradient_fit(
    record: Record | np.ndarray, ay: np.ndarray | None = None,
    roll_rate: np.ndarray | None = None, *, ay_frame: str = "body",
    band: tuple[float, float] | None = None, block: float | None = None,
    policy: Policy = DEFAULT_POLICY,
) -> GradientFit:
    """Least-squares roll gradient from the integrated roll rate and a_y.

    With θ = ∫φ̇ dt and B a zero-phase band-pass on ``band``, regress
    B·θ = K·B·a_y (no intercept: B removes offsets, a roll-rate bias — a ramp in
    θ — and the unknown initial angle).  In a band well below f_n the roll is
    static, φ ≈ K·a_y, so K is the gradient against the a_y given; for road-frame
    a_y it is converted to the body frame, K0 = K'/(1 + g·K').
    """
    rec = _gate(record, ay, roll_rate, ay_frame)
    gf, xf = _gradient_fit(rec, band, block, policy)
    return dataclasses.replace(gf, f_eff=mean_frequency(xf, rec.fs))


def gradient_fits(record: Record, policy: Policy = DEFAULT_POLICY,
                  extra: np.ndarray | None = None
                  ) -> tuple[GradientFit, GradientFit, np.ndarray | None]:
    """(:func:`gradient_fit`, :func:`static_gradient_fit`) of a record with the policy's
    bands — the same fits, their two f_eff from one complex transform
    (:func:`rollid.signals.pair_mean_frequencies`; equal to rounding) — and the
    transform of ``extra`` (a complex signal of the record's length, or None), made in
    the same call (:func:`rollid.signals.transforms`: one plan for both)."""
    band, xb = _gradient_fit(record, None, None, policy)
    qs, xq = _static_gradient_fit(record, policy)
    rows = [xb + 1j * (np.zeros_like(xb) if xq is None else xq)]
    if extra is not None:
        rows.append(np.asarray(extra, complex))
    z = transforms(rows)
    fb, fq = pair_mean_frequencies(z[0], record.fs)
    band = dataclasses.replace(band, f_eff=fb)
    qs = qs if xq is None else dataclasses.replace(qs, f_eff=fq)
    return band, qs, None if extra is None else z[1]


def _gradient_fit(rec: Record, band: tuple[float, float] | None, block: float | None,
                  policy: Policy) -> tuple[GradientFit, np.ndarray]:
    """:func:`gradient_fit` without its f_eff, and the signal f_eff is the mean
    frequency of."""
    t, ay, rr, ay_frame, fs = rec.t, rec.ay, rec.roll_rate, rec.ay_frame, rec.fs
    band = policy.gradient_band if band is None else band
    block = policy.block_s if block is None else block
    # Order 4 (8 after filtfilt): a steep upper edge keeps the resonance out.
    x = bandpass(ay, fs, *band, order=4)
    y = bandpass(integrate(rr, 1.0 / fs), fs, *band, order=4)
    # A roll-rate bias b is a ramp b·t in θ. The band-pass removes most of it, but not on a
    # record of a few periods of the lower edge, so b is fitted as a second regressor
    # (SPEC §7: "a bias on the roll rate can be removed by a constant regressor").
    r = bandpass(t - t[0], fs, *band, order=4)
    X, coef, k, b, e, r2 = gradient_regression(x, y, r)
    sxx = float(x @ x)
    fold = interleaved_folds(t.size, fs, block)
    ks = []
    for f in (0, 1):
        s = fold == f
        ks.append(_lstsq2(X[s], y[s])[1])
    spread = abs(ks[0] - ks[1]) / abs(k) if k else math.inf
    # Band-limited residuals are correlated: ~2·(hi − lo)·T independent samples.
    n_eff = max(2.0, 2.0 * (band[1] - band[0]) * float(t[-1] - t[0]))
    if sxx > 0:
        # the gradient's share of (XᵀX)⁻¹: the bias regressor widens it where it competes
        xtx = X.T @ X
        det = float(xtx[0, 0] * xtx[1, 1] - xtx[0, 1] ** 2)
        inv00 = float(xtx[1, 1]) / det if det > 0 else 1.0 / sxx
        se = math.sqrt(float(e @ e) / max(n_eff - 2, 1.0) * inv00)
    else:
        se = math.inf
    half = max(1.96 * se, 0.5 * abs(ks[0] - ks[1]))
    conv = gradient_road_to_body if ay_frame == "road" else (lambda v: v)
    return GradientFit(
        value=conv(k), value_in_frame=k, ay_frame=ay_frame,
        ci95=(conv(k - half), conv(k + half)), r2=r2,
        folds=(conv(ks[0]), conv(ks[1])), spread=spread,
        ay_rms=float(np.std(x)), band=tuple(band), rate_bias=b), \
        bandpass(ay, fs, band[0], min(5.0, 0.4 * fs), order=4)
    # f_eff: where the lateral excitation lies overall, not only inside the gradient
    # band, whose upper edge would hide a sine just above it


def static_gradient_fit(record: Record, *, policy: Policy = DEFAULT_POLICY) -> GradientFit:
    """The roll gradient of a quasi-static record (ISO 4138 circle, ramp steer).

    A steady circle or a slow ramp has almost all of its a_y below any band-pass's lower
    edge, so :func:`gradient_fit` sees little of it.  Here the signals are only low-passed
    (at the gradient band's upper edge, to keep the resonance out) and regressed without
    a high-pass:

    - with a reference roll angle φ_ref:  φ_ref = K·a_y + c;
    - else with θ = ∫φ̇ dt:  θ = K·a_y + c + b·(t − t0): the roll-rate bias b is told apart
      from the gradient by the stretches where a_y stays constant (the straight lead-in,
      standstill, the steady part of a circle); without such stretches K and b are
      collinear and the interval below widens accordingly.

    Only samples where a_y changes slowly enough for the roll to be static enter
    (``policy.static_lag_s``, ``policy.static_error``).

    ``ci95`` from the regression covariance with ~2·f_hi·T independent samples, widened to
    the disagreement of the two contiguous halves (``folds``).
    """
    gf, xf = _static_gradient_fit(record, policy)
    return gf if xf is None else dataclasses.replace(gf, f_eff=mean_frequency(xf, record.fs))


def _static_gradient_fit(record: Record, policy: Policy
                         ) -> tuple[GradientFit, np.ndarray | None]:
    """:func:`static_gradient_fit` without its f_eff, and the signal f_eff is the mean
    frequency of (None: no fit, f_eff 0)."""
    t, ay, fs, frame = record.t, record.ay, record.fs, record.ay_frame
    hi = policy.gradient_band[1]
    x = bandpass(ay, fs, None, hi, order=4)
    tt = t - t[0]
    if record.roll_angle is not None:
        y = bandpass(record.roll_angle, fs, None, hi, order=4)
        X = np.column_stack([x, np.ones_like(x)])
        source = "reference roll angle"
        bias_sd = 0.0
    else:
        # The roll-rate bias from the straight parts (a_y near zero and steady, the roll
        # then static at zero: the roll rate there is the bias), else fitted jointly.
        span0 = float(np.ptp(x))
        low = float(np.median(x[np.abs(x) <= np.percentile(np.abs(x), 5)]))
        # strictly straight: a bias error δb tilts ∫φ̇ by δb·t, which a ramp steer turns
        # into a gradient error δb·cov(t, a_y)/var(a_y); a_y within 0.1 % of the span
        still = np.abs(x - low) <= 0.1 * policy.static_error * span0
        still &= np.abs(np.gradient(x, 1.0 / fs)) * policy.static_lag_s \
            <= 0.1 * policy.static_error * span0
        if still.sum() >= policy.min_straight_s * fs and span0 > 0:
            bias = float(np.mean(record.roll_rate[still]))
            bias_sd = float(np.std(record.roll_rate[still])) / math.sqrt(still.sum())
            y = bandpass(integrate(record.roll_rate - bias, 1.0 / fs), fs, None, hi, order=4)
            X = np.column_stack([x, np.ones_like(x)])
            source = (f"integrated roll rate, bias {math.degrees(bias):+.3f} deg/s from "
                      f"{still.sum() / fs:.1f} s where a_y is constant")
        else:
            bias, bias_sd = math.nan, 0.0
            y = bandpass(integrate(record.roll_rate, 1.0 / fs), fs, None, hi, order=4)
            X = np.column_stack([x, np.ones_like(x), tt])
            source = "integrated roll rate, bias fitted jointly (no straight part)"
    nan = math.nan

    def solve(sel: np.ndarray) -> tuple[np.ndarray, float]:
        Xs, ys = X[sel], y[sel]
        if not float(np.ptp(Xs[:, 0])) > 0:
            return np.full(X.shape[1], nan), nan
        coef, *_ = np.linalg.lstsq(Xs, ys, rcond=None)
        return coef, float(coef[0])

    # Only samples where the roll is static: a lag of up to ``static_lag_s`` (k2/k1 of a
    # car is 0.03-0.1 s) moves the roll by K·ȧ_y·lag, kept below ``static_error`` of the
    # a_y span (a circle's turn-in is left out, its steady part and a slow ramp stay in).
    # The static model's error on a slow input is K·(−(k2/k1)·ȧ + ((k2/k1)² − 1/k1)·ä …):
    # both the slope and the curvature of a_y must be small (a sine's peaks are flat, but
    # the roll there is not static).
    span = float(np.ptp(x))
    slope = np.gradient(x, 1.0 / fs)
    curv = np.gradient(slope, 1.0 / fs)
    allm = (np.abs(slope) * policy.static_lag_s <= policy.static_error * span) & \
        (np.abs(curv) * policy.static_inertia_s2 <= policy.static_error * span)
    enough = allm.sum() >= max(10, int(fs)) and span > 0 and \
        float(np.ptp(x[allm])) >= 0.5 * span
    coef, k = solve(allm) if enough else (np.full(X.shape[1], nan), nan)
    if not math.isfinite(k):
        return GradientFit(nan, nan, frame, (nan, nan), nan, (nan, nan), math.inf,
                           float(np.std(x)), (0.0, hi), source=source), None
    e = (y - X @ coef)[allm]
    yc = y[allm] - y[allm].mean()
    r2 = 1.0 - float(e @ e) / float(yc @ yc) if float(yc @ yc) > 0 else nan
    idx = np.flatnonzero(allm)
    first = np.zeros(t.size, bool)
    first[idx[: idx.size // 2]] = True
    second = allm & ~first
    ks = (solve(first)[1], solve(second)[1])
    if min(float(np.ptp(x[first])), float(np.ptp(x[second]))) < 0.2 * span:
        # one transition (a steady circle: straight, then the corner held): the halves
        # cannot both show it, so reproducibility is not testable; the interval decides
        spread = math.nan
        ks = (math.nan, math.nan)
    else:
        spread = abs(ks[0] - ks[1]) / abs(k) if k and all(map(math.isfinite, ks)) else math.inf
    # low-passed residuals are correlated: ~2·f_hi independent samples per second
    n_eff = max(X.shape[1] + 1.0, 2.0 * hi * allm.sum() / fs)
    try:
        Xm = X[allm]
        cov = np.linalg.inv(Xm.T @ Xm) * float(e @ e) / max(n_eff - X.shape[1], 1.0)
        se = math.sqrt(max(float(cov[0, 0]), 0.0))
    except np.linalg.LinAlgError:
        se = math.inf
    fold_half = 0.5 * abs(ks[0] - ks[1]) if math.isfinite(spread) else 0.0
    if bias_sd > 0:
        # the bias taken from the straight part is uncertain: propagate it (see above)
        xm, tm = x[allm] - x[allm].mean(), tt[allm] - tt[allm].mean()
        se = math.hypot(se, bias_sd * abs(float(xm @ tm) / float(xm @ xm)))
    half = max(1.96 * se, fold_half)
    conv = gradient_road_to_body if frame == "road" else (lambda v: v)
    return GradientFit(
        value=conv(k), value_in_frame=k, ay_frame=frame, ci95=(conv(k - half), conv(k + half)),
        r2=r2, folds=(conv(ks[0]), conv(ks[1])), spread=spread, ay_rms=float(np.std(x)),
        band=(0.0, hi), rate_bias=float(coef[2]) if X.shape[1] == 3 else (
            0.0 if record.roll_angle is not None else bias),
        source=source), x - x.mean()


# -- the dynamic model by output error ----------------------------------------------

@dataclass(frozen=True)
class OutputErrorFit:
    """Roll model fitted to the band-passed roll rate by output error.

    model : body-frame :class:`RollModel` (converted when a_y was road frame);
    model_in_frame : the model against the a_y as given.
    skew : fitted delay of a_y behind the roll rate [s] (0 unless fitted).
    at_bound : names of the parameters that ended on a bound.
    rel_sd : Cramér–Rao standard deviations (relative for f_n, ζ, K0; in s for
        the skew), from the Jacobian with the effective sample count.
    cond : condition number of the column-normalised Jacobian.
    rss, rss_static : residual sum of squares of this and of the static model
        (φ̇ = K·d a_y/dt) on the fitted samples.
    """

    model: RollModel | None
    model_in_frame: RollModel | None
    skew: float
    at_bound: tuple[str, ...]
    rel_sd: dict[str, float]
    cond: float
    rss: float
    rss_static: float
    static_gradient_in_frame: float


def _column_cond(jac: np.ndarray) -> float:
    """Condition number of the column-normalised Jacobian, from its p × p Gram matrix
    (the singular values are the square roots of its eigenvalues; no SVD of n rows)."""
    gram = jac.T @ jac
    d = np.sqrt(np.diag(gram))
    d = np.where(d > 0, d, 1.0)
    ev = np.linalg.eigvalsh(gram / np.outer(d, d))
    lo, hi = float(ev[0]), float(ev[-1])
    return math.sqrt(hi / lo) if lo > 0 else math.inf


class _Shifter:
    """u(i + s) and du/di for a constant sub-sample shift s, from one natural cubic spline
    through the samples (as :func:`rollid.signals.shift`); beyond the ends the end values
    are held (derivative 0 there).  The shift is the same for every sample, so each
    evaluation is the spline's local cubic at one fraction: four vector operations, no
    interval search."""

    def __init__(self, u: np.ndarray) -> None:
        import scipy.interpolate

        self.n = u.size
        self.u = u
        # PPoly coefficients of piece j: u(j + f) = c0·f³ + c1·f² + c2·f + c3, 0 ≤ f ≤ 1
        self.c = scipy.interpolate.CubicSpline(np.arange(self.n), u, bc_type="natural").c

    def __call__(self, s: float) -> tuple[np.ndarray, np.ndarray]:
        n = self.n
        i0 = math.floor(s)
        f = s - i0
        # piece j = i + i0 (the last piece also serves the last sample, with f = 1)
        lo, hi = max(0, -i0), min(n, n - 1 - i0)     # samples i with 0 <= i + i0 <= n - 2
        u = np.empty(n)
        du = np.zeros(n)
        if hi > lo:
            c0, c1, c2, c3 = (self.c[k, lo + i0:hi + i0] for k in range(4))
            u[lo:hi] = ((c0 * f + c1) * f + c2) * f + c3
            du[lo:hi] = (3.0 * c0 * f + 2.0 * c1) * f + c2
        # i + s beyond the first or last sample: the end value held
        u[:lo] = self.u[0]
        u[hi:] = self.u[-1]
        if i0 + hi == n - 1 and f == 0.0 and hi < n:
            # exactly on the last sample: the spline's value there, its slope from the left
            c0, c1, c2, _ = self.c[:, -1]
            du[hi] = 3.0 * c0 + 2.0 * c1 + c2
        return u, du


def static_rate(bu: np.ndarray, fs: float) -> np.ndarray:
    """The static model's roll-rate regressor d(B·a_y)/dt."""
    return np.gradient(bu, 1.0 / fs)


def fit_output_error(
    record: Record | np.ndarray, ay: np.ndarray | None = None,
    roll_rate: np.ndarray | None = None, *, ay_frame: str = "body",
    band: tuple[float, float] | None = None, mask: np.ndarray | None = None,
    f_n_hint: float | None = None, skew: bool = False, max_skew: float = 0.1,
    model: RollModel | None = None, edge: float = 1.0, start: RollModel | None = None,
    search: bool = True, policy: Policy = DEFAULT_POLICY,
) -> OutputErrorFit:
    """Fit (f_n, ζ, K0) [and a skew τ] so that G(s)·s·e^(−sτ) driven by B·a_y
    reproduces B·φ̇ (B the zero-phase band-pass on ``band``).

    Output error is used because it needs no derivative of the noisy roll rate
    and is not biased by roll-rate noise (equation-error regressions are: SPEC
    §7).  The parametrisation ln ω_n, ln ζ keeps the model stable; a fit that
    wants instability (negative damping) ends on the ζ bound and is reported
    as ``at_bound``.  Only samples in ``mask`` (and not within ``edge`` s of the
    ends) enter the cost; the model is simulated over the whole record, so the
    input before a masked stretch sets its initial state.  With ``model`` given
    only the skew is fitted; ``start`` (in the frame of ``ay``) adds a start point, and
    with ``search=False`` it is the only one (a refit on part of the record from the
    whole record's fit, which lies in the refit's basin: the interleaved folds of
    :func:`rollid.identifiability.cross_validate`); without a stable ``start`` the cold
    starts are used all the same.
    """
    rec = _gate(record, ay, roll_rate, ay_frame)
    t, ay, rr, ay_frame, fs = rec.t, rec.ay, rec.roll_rate, rec.ay_frame, rec.fs
    band = policy.dynamic_band if band is None else band
    dt = 1.0 / fs
    bu = banded(ay, fs, *band)
    by = banded(rr, fs, *band)
    w = np.ones(t.size, bool)
    ne = int(edge * fs)
    w[:ne] = False
    w[t.size - ne:] = False
    if mask is not None:
        w &= np.asarray(mask, bool)
    du = static_rate(bu, fs)
    den = float(du[w] @ du[w])
    ks = float(du[w] @ by[w]) / den if den > 0 else 0.0
    rss_static = float(np.sum((by - ks * du)[w] ** 2))
    fn_hi = min(10.0, 0.2 * fs)
    lo = [math.log(2 * math.pi * 0.2), math.log(0.02), -np.inf]
    hi = [math.log(2 * math.pi * fn_hi), math.log(5.0), np.inf]
    names = ["f_n", "zeta", "K0"]
    fixed = model is not None
    if fixed:
        lo, hi, names = [], [], []
    if skew:
        lo.append(-max_skew)
        hi.append(max_skew)
        names.append("skew_s")
    prob = _BandedOE(bu, by, w, dt, model, skew)
    starts = _band_starts(prob, f_n_hint or policy.f_n_default, fn_hi, ks, lo, hi, start,
                          search)
    best = None
    scale = ([] if fixed else [0.3, 0.3, abs(ks) or 1e-3]) + ([0.01] if skew else [])
    for p0 in starts:
        try:
            r = scipy.optimize.least_squares(prob.resid, p0, jac=prob.jacobian,
                                             bounds=(lo, hi), x_scale=scale, tr_solver="exact")
        except (ValueError, np.linalg.LinAlgError):
            continue
        if best is None or r.cost < best.cost:
            best = r
    if best is None:
        return OutputErrorFit(None, None, 0.0, ("failed",), {}, math.inf, math.nan,
                              rss_static, ks)
    return _band_fit(prob, best, names, lo, hi, band, int(np.count_nonzero(w)), fs,
                     ay_frame, rss_static, ks)


class _BandedOE:
    """The least-squares problem of :func:`fit_output_error`: the band-passed input ``bu``
    (pre-filtered, and shifted when the skew is fitted) through the model against the
    band-passed roll rate ``by`` on the samples ``w``, in θ = (ln ω_n, ln ζ, K0[, τ]) (or
    τ alone with ``model`` fixed)."""

    def __init__(self, bu: np.ndarray, by: np.ndarray, w: np.ndarray, dt: float,
                 model: RollModel | None, skew: bool) -> None:
        self.dt, self.model, self.skew = dt, model, skew
        self.fixed = model is not None
        # The (−1, 14, −1)/12 pre-filter undoes the first-order hold's sinc² to O(h⁴), as
        # in the oe fit (at 100 Hz the plain hold would bias k by ~0.1 % at 1.5 Hz); it is
        # linear and time-invariant like the shift, so it is applied once, before the
        # spline.
        self.bu_c = _correct(bu)
        # The skew moves the input by a sub-sample τ: one cubic spline through it, built
        # once per fit (its coefficients do not depend on τ), evaluated with its derivative.
        self.shifter = _Shifter(self.bu_c) if skew else None
        self.cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
        self.want = ([0, 1, 2] if not self.fixed else []) + ([3] if skew else [])
        self.w_c = np.ascontiguousarray(w)
        self.by_c = np.ascontiguousarray(by, dtype=np.float64)
        self.yy = float(by[w] @ by[w])
        self.no_s0 = np.zeros((3, 2))

    def unpack(self, p: np.ndarray) -> tuple[RollModel, float]:
        if self.fixed:
            m = self.model
            tau = p[0] if self.skew else 0.0
        else:
            wn, z = math.exp(p[0]), math.exp(p[1])
            m = RollModel(wn * wn, 2 * z * wn, p[2] * wn * wn)
            tau = p[3] if self.skew else 0.0
        return m, tau

    def moments(self, p: np.ndarray, sens: bool
                ) -> tuple[np.ndarray, np.ndarray, float, float]:
        """Gram matrix and gradient of the residuals on the fitted samples by θ (exact:
        the discrete model's sensitivities, :func:`rollid.lti.foh_moments`), Σr², Σr·y."""
        m, tau = self.unpack(p)
        dt, fixed, skew = self.dt, self.fixed, self.skew
        if self.shifter is not None:
            u, du = self.shifter(tau / dt)
            du /= dt
        else:
            u, du = self.bu_c, self.bu_c
        k1, k2, k = m.k1, m.k2, m.k
        c, dc = _foh_derivatives(k1, k2, k, dt)
        u0 = float(u[0])
        # steady state at the first sample, x0 = (k/k1·u0, 0): a function of θ too
        x0 = np.array([k / k1 * u0, 0.0]) if k1 else np.zeros(2)
        s0 = self.no_s0
        if k1 and sens and not fixed:
            s0 = np.zeros((3, 2))
            s0[0, 0] = -k * u0 / (k1 * k1)
            s0[2, 0] = u0 / k1
        use_skew = sens and skew
        xs0 = np.array([m.roll_gradient * float(du[0]), 0.0]) if (use_skew and k1) \
            else np.zeros(2)
        g4, h4, rr, ry = _foh_moments(c, dc, u, x0, s0, du, xs0, self.by_c, self.w_c,
                                      sens and not fixed, use_skew)
        if not sens:
            return g4[:0, :0], h4[:0], rr, ry
        # θ = (ln ω_n, ln ζ, K0): k1 = ω_n², k2 = 2ζω_n, k = K0·ω_n²; J_θ = J_k·T
        want = self.want
        tr = np.eye(4)
        if not fixed:
            tr[:3, :3] = [[2.0 * k1, 0.0, 0.0], [k2, k2, 0.0], [2.0 * k, 0.0, k1]]
        tr = tr[np.ix_(want, want)]
        gram = tr.T @ g4[np.ix_(want, want)] @ tr
        return gram, tr.T @ h4[want], rr, ry

    def evaluate(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The fit's least-squares problem compressed to p + 1 rows
        (:func:`rollid.lti.compress_normal_equations`): the solver sees the same cost,
        gradient and Gauss-Newton model as with the n residual rows, and its steps cost
        nothing next to the simulation."""
        key = np.asarray(p, float).tobytes()
        if key in self.cache:
            return self.cache[key]
        gram, grad, rr, _ = self.moments(p, True)
        out = _compress(gram, grad, rr)
        self.cache.clear()
        self.cache[key] = out
        return out

    def resid(self, p: np.ndarray) -> np.ndarray:
        return self.evaluate(p)[0]

    def jacobian(self, p: np.ndarray) -> np.ndarray:
        return self.evaluate(p)[1]

    def best_gain(self, p0: np.ndarray) -> np.ndarray:
        """p0 with K0 at its least-squares value for p0's ω_n, ζ (and τ): the output is
        linear in K0 (input and initial state both scale with k), so this is one
        simulation; a cold start's trust region then no longer crawls from a gain that
        is orders of magnitude off (measured: ~30 evaluations per start down to ~8)."""
        q = p0.copy()
        q[2] = 1.0
        _, _, rr, ry = self.moments(q, False)
        yy = self.yy
        gy, gg = ry + yy, rr + 2.0 * ry + yy      # the unit-gain output g: g·y, g·g
        if gg > 0 and math.isfinite(gg) and math.isfinite(gy):
            q[2] = gy / gg
            return q
        return p0


def _band_starts(prob: _BandedOE, fn0: float, fn_hi: float, ks: float, lo: list[float],
                 hi: list[float], start: RollModel | None, search: bool) -> list[np.ndarray]:
    """The start points of :func:`fit_output_error`: the cold starts at ``fn0`` and
    2.5·``fn0`` (each with its best gain) unless a stable ``start`` alone is asked for
    (``search=False``), and that ``start`` first."""
    fixed, skew = prob.fixed, prob.skew
    starts = []
    warm = start is not None and not fixed and start.is_stable
    for f0 in ((fn0,) if fixed else () if warm and not search else (fn0, 2.5 * fn0)):
        p0 = [] if fixed else [math.log(2 * math.pi * min(f0, 0.9 * fn_hi)), math.log(0.4),
                               ks if ks else 1e-3]
        for tau0 in ((0.0,) if not skew else (0.0,)):
            starts.append(np.array(p0 + ([tau0] if skew else []), float))
    if not fixed:
        starts = [prob.best_gain(p0) for p0 in starts]
    if warm:
        fz = min(max(start.natural_frequency, math.exp(lo[0]) * 1.01), math.exp(hi[0]) * 0.99)
        zz = min(max(start.damping_ratio, 0.021), 4.9)
        starts.insert(0, np.array([math.log(fz), math.log(zz), start.roll_gradient]
                                  + ([0.0] if skew else []), float))
    return starts


def _band_fit(prob: _BandedOE, best: scipy.optimize.OptimizeResult, names: list[str],
              lo: list[float], hi: list[float], band: tuple[float, float], n_fit: int,
              fs: float, ay_frame: str, rss_static: float, ks: float) -> OutputErrorFit:
    """:func:`fit_output_error`'s answer from the best solver result: the model, the
    parameters on a bound, the Cramér–Rao deviations with the effective sample count."""
    p = best.x
    # Within 0.01 (log units) or 0.1 ms of a bound counts as "on the bound".
    tol = {"f_n": 1e-2, "zeta": 1e-2, "K0": 0.0, "skew_s": 1e-4}
    at = tuple(nm for nm, v, a, b in zip(names, p, lo, hi, strict=True)
               if v - a <= tol[nm] or b - v <= tol[nm])
    m_frame, tau = prob.unpack(p)
    jac = np.asarray(best.jac, float)
    n_eff = max(len(p) + 2.0, 2.0 * (band[1] - band[0]) * n_fit / fs)
    sigma2 = 2.0 * best.cost / max(n_eff - len(p), 1.0) * (n_eff / n_fit)
    try:
        cov = np.linalg.inv(jac.T @ jac) * sigma2 * (n_fit / n_eff)
        sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
        cond = _column_cond(jac)
    except np.linalg.LinAlgError:
        sd = np.full(len(p), math.inf)
        cond = math.inf
    rel = {}
    for i, nm in enumerate(names):
        # d(ln f_n) and d(ln ζ) are relative errors already; K0 is made relative.
        rel[nm] = float(sd[i] / abs(p[i])) if nm == "K0" and p[i] else float(sd[i])
    body = model_road_to_body(m_frame) if (ay_frame == "road" and not prob.fixed) else m_frame
    return OutputErrorFit(model=body, model_in_frame=m_frame, skew=float(tau), at_bound=at,
                          rel_sd=rel, cond=cond, rss=2.0 * float(best.cost),
                          rss_static=rss_static, static_gradient_in_frame=ks)
