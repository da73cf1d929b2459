"""What a record can identify: the full roll dynamics, only the roll gradient, or nothing.

The roll model G_φ(s) = k/(s² + k2·s + k1) from a_y,m to φ has, for ω ≪ ω_n = √k1,

    G_φ(jω) ≈ K0·(1 + (ω/ω_n)² − j·ω·k2/k1 + …),     K0 = k/k1

so a drive whose lateral acceleration stays well below the roll eigenfrequency
(a double lane change at 0.5 Hz, a ramp steer, a steady circle) shows the gain
K0 and at most one combination of the small lag k2/k1 and any channel skew —
never k1 and k2 separately.  An estimator run on such data returns numbers
(often unstable, negative damping); this module decides, from the data alone,
whether those numbers mean anything.  The decision rests on independent
evidence, never on an estimator's own covariance alone:

1. excitation: RMS of the band-passed a_y, and the share of a_y power that is
   *coherent* with the roll rate above half the roll eigenfrequency (coherence
   γ²(f) = |S_uy|²/(S_uu·S_yy), Welch; a_y sensor noise is incoherent and does
   not count);
2. the roll gradient's own fit: R², agreement between interleaved data folds;
3. an output-error fit of (f_n, ζ, K0) to the band-passed roll rate: it must be
   interior (not at a bound), stable, physically plausible, agree between
   interleaved folds, and — the decisive test — predict the roll rate on the
   fold it was *not* fitted on better than the static gradient model does.

References: Tafner, Reichhartinger, Horn (2012), §2 and §6; Ljung, *System
Identification* (2nd ed., 1999), ch. 13 (informative experiments, persistence of
excitation) and ch. 16 (cross-validation); Bendat & Piersol, *Random Data*
(4th ed., 2010), ch. 9 (coherence).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.optimize
import scipy.signal

from .model import G, RollModel
from .preprocess import bandpass, gradient_road_to_body, model_road_to_body, shift
from .record import check_signal

__all__ = [
    "GradientFit",
    "Identifiability",
    "OutputErrorFit",
    "WindowVerdict",
    "assess",
    "assess_windows",
    "cross_validate",
    "fit_output_error",
    "gradient_fit",
    "interleaved_folds",
    "plausible",
]

# -- thresholds (documented in docs/real-data.md) ------------------------------
#: Band-passed a_y RMS [m/s²] below which nothing is identified (0.03 g: the roll
#: it causes, ~0.1°, is the size of an INS roll error or a gyro-bias drift).
MIN_AY_RMS = 0.3
#: Mean coherence of roll rate with a_y where a_y has its power (gradient band).
MIN_COHERENCE = 0.6
#: The static gradient model must explain this share of the roll angle variance.
MIN_GRADIENT_R2 = 0.7
#: Interleaved folds must agree on the gradient within this relative spread.
MAX_GRADIENT_SPREAD = 0.15
#: Highest power-weighted frequency [Hz] of a_y in the gradient band at which the roll may
#: be read as static: the static model's gain error is about (f/f_n)², 36 % at 0.6 Hz for
#: the softest car (f_n = 1 Hz), 9-16 % for usual ones (1.5-2 Hz).
MAX_STATIC_FREQUENCY = 0.6
#: Coherent a_y power share above 0.5·f_n needed to see k1 and k2 separately.
MIN_DYNAMIC_SHARE = 0.05
#: Fold agreement for f_n and ζ, and the output-error CRB limits (relative).
MAX_FN_SPREAD, MAX_ZETA_SPREAD = 0.10, 0.25
MAX_FN_SD, MAX_ZETA_SD = 0.10, 0.25
#: Out-of-sample roll-rate error of the dynamic model / that of the static model.
MAX_CV_RATIO = 0.8
#: Physically plausible ranges for a road vehicle's roll (passenger cars: f_n
#: 1–3 Hz, ζ 0.2–0.8, gradient 2–8 deg/g; generous margins around those).
PLAUSIBLE_FN_HZ = (0.3, 6.0)
PLAUSIBLE_ZETA = (0.05, 2.0)
PLAUSIBLE_GRADIENT_DEG_PER_G = (0.3, 15.0)
#: Default roll eigenfrequency [Hz] when nothing better is known.
F_N_DEFAULT = 1.5
#: Length [s] of the interleaved blocks the folds are made of.
BLOCK_S = 5.0
#: Band [Hz] for the gradient (well below f_n: |G/K0 − 1| ≈ (f/f_n)² stays small)
#: and for the dynamic fit (must reach above f_n).
GRADIENT_BAND = (0.05, 1.0)
DYNAMIC_BAND = (0.1, 5.0)


def _fs(t: np.ndarray) -> float:
    return 1.0 / float((t[-1] - t[0]) / (t.size - 1))


def interleaved_folds(n: int, fs: float, block: float = BLOCK_S) -> np.ndarray:
    """Fold index 0/1 per sample, alternating in blocks of ``block`` seconds.

    Interleaving (rather than halves) gives both folds the same mix of the
    manoeuvre: the first half of a frequency sweep alone is quasi-static.
    """
    nb = max(1, int(round(block * fs)))
    return (np.arange(n) // nb) % 2


def plausible(model: RollModel) -> tuple[bool, tuple[str, ...]]:
    """Whether a body-frame model is stable and within the plausible ranges."""
    why = []
    if not model.is_stable:
        why.append(f"unstable (k1 = {model.k1:.4g}, k2 = {model.k2:.4g})")
        return False, tuple(why)
    fn, z, k0 = model.natural_frequency_hz, model.damping_ratio, model.roll_gradient_deg_per_g
    if not PLAUSIBLE_FN_HZ[0] <= fn <= PLAUSIBLE_FN_HZ[1]:
        why.append(f"f_n {fn:.2f} Hz outside {PLAUSIBLE_FN_HZ} Hz")
    if not PLAUSIBLE_ZETA[0] <= z <= PLAUSIBLE_ZETA[1]:
        why.append(f"damping ratio {z:.3f} outside {PLAUSIBLE_ZETA}")
    if not PLAUSIBLE_GRADIENT_DEG_PER_G[0] <= k0 <= PLAUSIBLE_GRADIENT_DEG_PER_G[1]:
        why.append(f"roll gradient {k0:.2f} deg/g outside {PLAUSIBLE_GRADIENT_DEG_PER_G}")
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
    folds : the value on each interleaved fold; spread : |K_a − K_b|/|K|.
    rate_bias : the roll-rate bias [rad/s] fitted alongside (the ramp it makes in ∫φ̇).
    f_eff : power-weighted frequency [Hz] of a_y between the band's lower edge and 5 Hz:
        the static reading holds only well below f_n.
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

    @property
    def deg_per_g(self) -> float:
        """Body-frame roll gradient [deg/g]."""
        return math.degrees(self.value) * G


def _integrate(rate: np.ndarray, dt: float) -> np.ndarray:
    """Trapezoidal running integral (the band-pass removes its constant and drift)."""
    return np.r_[0.0, np.cumsum(0.5 * (rate[1:] + rate[:-1]) * dt)]


def _mean_frequency(x: np.ndarray, fs: float) -> float:
    """Power-weighted mean frequency [Hz] of x."""
    X = np.abs(np.fft.rfft(x)) ** 2
    f = np.fft.rfftfreq(x.size, 1.0 / fs)
    tot = float(X.sum())
    return float((f * X).sum() / tot) if tot > 0 else math.nan


def _lstsq2(X: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, float, float]:
    """(coefficients, gradient, bias) of y = K·x + b·r; nan where x carries no power."""
    if not float(X[:, 0] @ X[:, 0]) > 0:
        return np.full(2, np.nan), math.nan, math.nan
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    return coef, float(coef[0]), float(coef[1])


def gradient_fit(
    t: np.ndarray, ay: np.ndarray, roll_rate: np.ndarray, *, ay_frame: str = "body",
    band: tuple[float, float] = GRADIENT_BAND, block: float = BLOCK_S,
) -> GradientFit:
    """Least-squares roll gradient from the integrated roll rate and a_y.

    With θ = ∫φ̇ dt and B a zero-phase band-pass on ``band``, regress
    B·θ = K·B·a_y (no intercept: B removes offsets, a roll-rate bias — a ramp in
    θ — and the unknown initial angle).  In a band well below f_n the roll is
    static, φ ≈ K·a_y, so K is the gradient against the a_y given; for road-frame
    a_y it is converted to the body frame, K0 = K'/(1 + g·K').
    """
    t = check_signal(t, "t")
    ay = check_signal(ay, "ay", n=t.size)
    rr = check_signal(roll_rate, "roll_rate", n=t.size)
    fs = _fs(t)
    # Order 4 (8 after filtfilt): a steep upper edge keeps the resonance out.
    x = bandpass(ay, fs, *band, order=4)
    y = bandpass(_integrate(rr, 1.0 / fs), fs, *band, order=4)
    # A roll-rate bias b is a ramp b·t in θ. The band-pass removes most of it, but not on a
    # record of a few periods of the lower edge, so b is fitted as a second regressor
    # (SPEC §7: "a bias on the roll rate can be removed by a constant regressor").
    r = bandpass(t - t[0], fs, *band, order=4)
    X = np.column_stack([x, r])
    sxx = float(x @ x)
    coef, k, b = _lstsq2(X, y)
    e = y - X @ coef if np.all(np.isfinite(coef)) else y
    r2 = 1.0 - float(e @ e) / float(y @ y) if float(y @ y) > 0 else math.nan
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
    if ay_frame not in ("body", "road"):
        raise ValueError(f"ay_frame must be 'body' or 'road', not {ay_frame!r}")
    return GradientFit(
        value=conv(k), value_in_frame=k, ay_frame=ay_frame,
        ci95=(conv(k - half), conv(k + half)), r2=r2,
        folds=(conv(ks[0]), conv(ks[1])), spread=spread,
        ay_rms=float(np.std(x)), band=tuple(band), rate_bias=b,
        # where the lateral excitation lies overall, not only inside the gradient band,
        # whose upper edge would hide a sine just above it
        f_eff=_mean_frequency(bandpass(ay, fs, band[0], min(5.0, 0.4 * fs), order=4), fs))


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


def _static_rate(bu: np.ndarray, fs: float) -> np.ndarray:
    return np.gradient(bu, 1.0 / fs)


def fit_output_error(
    t: np.ndarray, ay: np.ndarray, roll_rate: np.ndarray, *, ay_frame: str = "body",
    band: tuple[float, float] = DYNAMIC_BAND, mask: np.ndarray | None = None,
    f_n_hint: float | None = None, skew: bool = False, max_skew: float = 0.1,
    model: RollModel | None = None, edge: float = 1.0, start: RollModel | None = None,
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
    only the skew is fitted; ``start`` (in the frame of ``ay``) adds a start point.
    """
    t = check_signal(t, "t")
    ay = check_signal(ay, "ay", n=t.size)
    rr = check_signal(roll_rate, "roll_rate", n=t.size)
    fs = _fs(t)
    dt = 1.0 / fs
    bu = bandpass(ay, fs, *band)
    by = bandpass(rr, fs, *band)
    w = np.ones(t.size, bool)
    ne = int(edge * fs)
    w[:ne] = False
    w[t.size - ne:] = False
    if mask is not None:
        w &= np.asarray(mask, bool)
    du = _static_rate(bu, fs)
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

    def unpack(p: np.ndarray) -> tuple[RollModel, float]:
        if fixed:
            m = model
            tau = p[0] if skew else 0.0
        else:
            wn, z = math.exp(p[0]), math.exp(p[1])
            m = RollModel(wn * wn, 2 * z * wn, p[2] * wn * wn)
            tau = p[3] if skew else 0.0
        return m, tau

    def predict(p: np.ndarray) -> np.ndarray:
        m, tau = unpack(p)
        u = shift(bu, dt, -tau) if tau else bu
        x0 = (m.roll_gradient * u[0], 0.0) if m.k1 else (0.0, 0.0)
        return m.simulate(u, dt, x0=x0)[1]

    def resid(p: np.ndarray) -> np.ndarray:
        return (predict(p) - by)[w]

    fn0 = f_n_hint or F_N_DEFAULT
    starts = []
    for f0 in ((fn0,) if fixed else (fn0, 2.5 * fn0)):
        p0 = [] if fixed else [math.log(2 * math.pi * min(f0, 0.9 * fn_hi)), math.log(0.4),
                               ks if ks else 1e-3]
        for tau0 in ((0.0,) if not skew else (0.0,)):
            starts.append(np.array(p0 + ([tau0] if skew else []), float))
    if start is not None and not fixed and start.is_stable:
        fz = min(max(start.natural_frequency, math.exp(lo[0]) * 1.01), math.exp(hi[0]) * 0.99)
        zz = min(max(start.damping_ratio, 0.021), 4.9)
        starts.insert(0, np.array([math.log(fz), math.log(zz), start.roll_gradient]
                                  + ([0.0] if skew else []), float))
    best = None
    scale = ([] if fixed else [0.3, 0.3, abs(ks) or 1e-3]) + ([0.01] if skew else [])
    for p0 in starts:
        try:
            r = scipy.optimize.least_squares(resid, p0, bounds=(lo, hi), x_scale=scale,
                                             diff_step=1e-4 if skew else None)
        except (ValueError, np.linalg.LinAlgError):
            continue
        if best is None or r.cost < best.cost:
            best = r
    if best is None:
        return OutputErrorFit(None, None, 0.0, ("failed",), {}, math.inf, math.nan,
                              rss_static, ks)
    p = best.x
    # Within 0.01 (log units) or 0.1 ms of a bound counts as "on the bound".
    tol = {"f_n": 1e-2, "zeta": 1e-2, "K0": 0.0, "skew_s": 1e-4}
    at = tuple(nm for nm, v, a, b in zip(names, p, lo, hi, strict=True)
               if v - a <= tol[nm] or b - v <= tol[nm])
    m_frame, tau = unpack(p)
    jac = np.asarray(best.jac, float)
    n_fit = int(w.sum())
    n_eff = max(len(p) + 2.0, 2.0 * (band[1] - band[0]) * n_fit / fs)
    sigma2 = 2.0 * best.cost / max(n_eff - len(p), 1.0) * (n_eff / n_fit)
    try:
        cov = np.linalg.inv(jac.T @ jac) * sigma2 * (n_fit / n_eff)
        sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
        norms = np.linalg.norm(jac, axis=0)
        sv = np.linalg.svd(jac / np.where(norms > 0, norms, 1.0), compute_uv=False)
        cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf
    except np.linalg.LinAlgError:
        sd = np.full(len(p), math.inf)
        cond = math.inf
    rel = {}
    for i, nm in enumerate(names):
        # d(ln f_n) and d(ln ζ) are relative errors already; K0 is made relative.
        rel[nm] = float(sd[i] / abs(p[i])) if nm == "K0" and p[i] else float(sd[i])
    body = model_road_to_body(m_frame) if (ay_frame == "road" and not fixed) else m_frame
    return OutputErrorFit(model=body, model_in_frame=m_frame, skew=float(tau), at_bound=at,
                          rel_sd=rel, cond=cond, rss=2.0 * float(best.cost),
                          rss_static=rss_static, static_gradient_in_frame=ks)


def cross_validate(
    t: np.ndarray, ay: np.ndarray, roll_rate: np.ndarray, *, ay_frame: str = "body",
    band: tuple[float, float] = DYNAMIC_BAND, block: float = BLOCK_S,
    f_n_hint: float | None = None, fit_dynamic: Any = None,
    candidate: RollModel | None = None, start: RollModel | None = None,
) -> dict[str, Any]:
    """Two-fold cross-validation of the dynamic model against the static gradient model.

    The record is cut into interleaved blocks; each model is fitted on one fold
    and predicts the band-passed roll rate on the other.  Returns the pooled
    held-out error ratio ``cv_ratio`` = SSE_dynamic / SSE_static (< 1: the
    dynamic model generalises better), the static model's held-out R², and the
    per-fold models.  ``fit_dynamic(t, ay, roll_rate, train_mask) -> RollModel |
    None`` (against the a_y as given) replaces the output-error fit, e.g. an RLS
    frozen outside ``train_mask``.  A ``candidate`` model (fitted elsewhere on
    the whole record) is scored on the same held-out samples: ``cv_ratio_candidate``.
    """
    t = check_signal(t, "t")
    fs = _fs(t)
    bu = bandpass(ay, fs, *band)
    by = bandpass(roll_rate, fs, *band)
    du = _static_rate(bu, fs)
    fold = interleaved_folds(t.size, fs, block)
    ne = int(fs)
    inner = np.zeros(t.size, bool)
    inner[ne:t.size - ne] = True
    sse_d = sse_s = sse_c = sst = 0.0
    models: list[RollModel | None] = []
    for f in (0, 1):
        train = (fold != f) & inner
        test = (fold == f) & inner
        ks = float(du[train] @ by[train]) / max(float(du[train] @ du[train]), 1e-300)
        if fit_dynamic is None:
            m = fit_output_error(t, ay, roll_rate, band=band, mask=train,
                                 f_n_hint=f_n_hint, start=start).model_in_frame
        else:
            m = fit_dynamic(t, ay, roll_rate, train)
        models.append(m)
        sse_s += float(np.sum((by - ks * du)[test] ** 2))
        sst += float(np.sum(by[test] ** 2))
        if m is not None and m.is_stable:
            yd = m.simulate(bu, 1.0 / fs, x0=(m.roll_gradient * bu[0], 0.0))[1]
            sse_d += float(np.sum((by - yd)[test] ** 2))
        else:
            sse_d = math.inf
        if candidate is not None and candidate.is_stable:
            yc = candidate.simulate(bu, 1.0 / fs, x0=(candidate.roll_gradient * bu[0], 0.0))[1]
            sse_c += float(np.sum((by - yc)[test] ** 2))
    body = [(model_road_to_body(m) if (m is not None and ay_frame == "road") else m)
            for m in models]
    out: dict[str, Any] = {
        "cv_ratio": sse_d / sse_s if sse_s > 0 else math.inf,
        "cv_r2_static": 1.0 - sse_s / sst if sst > 0 else math.nan,
        "fold_models": tuple(body),
    }
    if candidate is not None:
        out["cv_ratio_candidate"] = (sse_c / sse_s if candidate.is_stable and sse_s > 0
                                     else math.inf)
    return out


# -- the verdict -------------------------------------------------------------------

@dataclass(frozen=True)
class Identifiability:
    """The verdict on one record (or window): "dynamic", "gradient" or "none".

    reasons : why (each failed or decisive test in words, with its figure);
    figures : the numbers behind it (JSON-ready floats and strings);
    gradient : the roll gradient fit; model : the output-error dynamic model
        (body frame) — only meaningful when ``verdict == "dynamic"``.
    """

    verdict: str
    reasons: tuple[str, ...]
    figures: dict[str, Any] = field(default_factory=dict)
    gradient: GradientFit | None = None
    model: RollModel | None = None

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready: ``{"identifiable": ..., "reasons": [...], "figures": {...}}``."""
        return {"identifiable": self.verdict, "reasons": list(self.reasons),
                "figures": dict(self.figures)}


def _coherent_shares(ay: np.ndarray, rr: np.ndarray, fs: float, f_edge: float,
                     band: tuple[float, float]) -> tuple[float, float, float]:
    """(share of coherent a_y power at f ≥ f_edge, mean coherence below, above)."""
    nper = int(min(max(64, ay.size // 4), 4 * fs))
    with np.errstate(invalid="ignore", divide="ignore"):
        f, coh = scipy.signal.coherence(ay, rr, fs, nperseg=nper)
    # a band with no power at all (noise-free straight driving) is not coherent
    coh = np.nan_to_num(coh, nan=0.0)
    _, paa = scipy.signal.welch(ay, fs, nperseg=nper)
    inb = (f >= band[0]) & (f <= band[1])
    pc = paa * coh
    tot = float(pc[inb].sum())
    up = inb & (f >= f_edge)
    low = inb & (f < f_edge)
    share = float(pc[up].sum()) / tot if tot > 0 else 0.0
    c_low = float(pc[low].sum() / paa[low].sum()) if paa[low].sum() > 0 else 0.0
    c_up = float(pc[up].sum() / paa[up].sum()) if paa[up].sum() > 0 else 0.0
    return share, c_low, c_up


def assess(
    t: np.ndarray, ay: np.ndarray, roll_rate: np.ndarray, *, ay_frame: str = "body",
    f_n_hint: float | None = None, fit_dynamic: Any = None, block: float = BLOCK_S,
    gradient_band: tuple[float, float] = GRADIENT_BAND,
    dynamic_band: tuple[float, float] = DYNAMIC_BAND,
) -> Identifiability:
    """Decide what the record identifies.  Offsets and skew should be handled first
    (:mod:`rollid.preprocess`); a skew left in shifts the fitted damping.

    "none" when a_y is too weak, the roll rate is not coherent with it, or the
    gradient is not reproducible (fit R², fold spread, plausibility); "dynamic"
    when, in addition, coherent excitation reaches above 0.5·f_n and the
    output-error model is interior, stable, plausible, agrees between folds,
    has small CRB deviations and predicts held-out roll rate better than the
    static model (:data:`MAX_CV_RATIO`); "gradient" otherwise.
    """
    t = check_signal(t, "t")
    ay = check_signal(ay, "ay", n=t.size)
    rr = check_signal(roll_rate, "roll_rate", n=t.size)
    fs = _fs(t)
    gf = gradient_fit(t, ay, rr, ay_frame=ay_frame, band=gradient_band, block=block)
    figs: dict[str, Any] = {
        "ay_frame": ay_frame, "duration_s": float(t[-1] - t[0]),
        "ay_rms_mps2": gf.ay_rms, "gradient_deg_per_g": gf.deg_per_g,
        "gradient_in_frame_deg_per_g": math.degrees(gf.value_in_frame) * G,
        "gradient_ci95_deg_per_g": [math.degrees(v) * G for v in gf.ci95],
        "gradient_r2": gf.r2, "gradient_fold_spread": gf.spread,
        "gradient_band_frequency_Hz": gf.f_eff,
    }
    none: list[str] = []
    if not gf.ay_rms >= MIN_AY_RMS:
        none.append(f"too little lateral excitation: a_y RMS {gf.ay_rms:.2f} m/s² in "
                    f"{gradient_band[0]}-{gradient_band[1]} Hz < {MIN_AY_RMS}")
    fn_ref = f_n_hint or F_N_DEFAULT
    share, c_low, _ = _coherent_shares(ay, rr, fs, 0.5 * fn_ref, dynamic_band)
    figs["coherence_low"] = c_low
    if not c_low >= MIN_COHERENCE:
        none.append(f"roll rate not coherent with a_y below {0.5 * fn_ref:.2f} Hz "
                    f"(coherence {c_low:.2f} < {MIN_COHERENCE})")
    if none:
        return Identifiability("none", tuple(none), figs, gf, None)

    # Excitation and coherence hold; first the dynamics (when they are
    # identified, the gradient is the model's k/k1), then the gradient alone.
    oe = fit_output_error(t, ay, rr, ay_frame=ay_frame, band=dynamic_band, f_n_hint=f_n_hint)
    dyn: list[str] = []
    m = oe.model
    if m is not None:
        figs.update({"oe_k1": m.k1, "oe_k2": m.k2, "oe_k": m.k,
                     "oe_f_n_Hz": m.natural_frequency_hz, "oe_zeta": m.damping_ratio,
                     "oe_rel_sd_f_n": oe.rel_sd.get("f_n", math.nan),
                     "oe_rel_sd_zeta": oe.rel_sd.get("zeta", math.nan), "oe_cond": oe.cond,
                     "oe_rss_ratio_in_sample": oe.rss / oe.rss_static if oe.rss_static else
                     math.nan})
    if m is None or oe.at_bound:
        what = ", ".join(oe.at_bound) if oe.at_bound else "no fit"
        dyn.append(f"dynamic fit ends on a bound ({what}): the data show no roll lag or "
                   "resonance the static model lacks"
                   + (" (f_n at the upper bound = static limit)" if "f_n" in oe.at_bound else "")
                   + (" (wants negative damping)" if "zeta" in oe.at_bound and m is not None
                      and m.damping_ratio < 0.05 else ""))
    else:
        ok, why = plausible(m)
        if not ok:
            dyn.append("dynamic fit not plausible: " + "; ".join(why))
        fn_ref = m.natural_frequency_hz if ok else fn_ref
        if oe.rel_sd.get("f_n", math.inf) > MAX_FN_SD or \
                oe.rel_sd.get("zeta", math.inf) > MAX_ZETA_SD:
            dyn.append(f"regression ill-conditioned: CRB sd f_n {oe.rel_sd['f_n']:.0%}, "
                       f"zeta {oe.rel_sd['zeta']:.0%} (cond {oe.cond:.0f})")
    share, _, c_up = _coherent_shares(ay, rr, fs, 0.5 * fn_ref, dynamic_band)
    figs.update({"f_n_ref_Hz": fn_ref, "coherent_share_above_half_fn": share,
                 "coherence_above_half_fn": c_up})
    if share < MIN_DYNAMIC_SHARE:
        dyn.append(f"excitation below the roll eigenfrequency only: {share:.1%} of the "
                   f"coherent a_y power above {0.5 * fn_ref:.2f} Hz (< {MIN_DYNAMIC_SHARE:.0%});"
                   " such data carry k/k1 but not k1, k2 separately")
    if m is not None:
        cv = cross_validate(t, ay, rr, ay_frame=ay_frame, band=dynamic_band, block=block,
                            f_n_hint=f_n_hint, fit_dynamic=fit_dynamic,
                            start=oe.model_in_frame)
        figs["cv_ratio"] = cv["cv_ratio"]
        figs["cv_r2_static"] = cv["cv_r2_static"]
        fms = cv["fold_models"]
        if any(fm is None or not fm.is_stable for fm in fms):
            dyn.append("a fold's dynamic fit is unstable")
        else:
            fns = [fm.natural_frequency_hz for fm in fms]
            zs = [fm.damping_ratio for fm in fms]
            sp_fn = abs(fns[0] - fns[1]) / m.natural_frequency_hz
            sp_z = abs(zs[0] - zs[1]) / m.damping_ratio
            figs.update({"fold_f_n_Hz": fns, "fold_zeta": zs, "fold_spread_f_n": sp_fn,
                         "fold_spread_zeta": sp_z})
            if sp_fn > MAX_FN_SPREAD or sp_z > MAX_ZETA_SPREAD:
                dyn.append(f"folds disagree: f_n {fns[0]:.2f}/{fns[1]:.2f} Hz, "
                           f"zeta {zs[0]:.2f}/{zs[1]:.2f}")
        if not cv["cv_ratio"] <= MAX_CV_RATIO:
            dyn.append(f"dynamic model does not predict held-out roll rate better than the "
                       f"static gradient model (error ratio {cv['cv_ratio']:.2f} > "
                       f"{MAX_CV_RATIO})")
    if dyn:
        bad = []
        if not gf.r2 >= MIN_GRADIENT_R2:
            bad.append(f"static gradient model explains only {gf.r2:.0%} of the roll "
                       f"(R² < {MIN_GRADIENT_R2})")
        if not gf.spread <= MAX_GRADIENT_SPREAD:
            bad.append(f"gradient not reproducible: folds give "
                       f"{math.degrees(gf.folds[0]) * G:.2f} and "
                       f"{math.degrees(gf.folds[1]) * G:.2f} deg/g "
                       f"(spread {gf.spread:.0%} > {MAX_GRADIENT_SPREAD:.0%})")
        if not gf.f_eff <= MAX_STATIC_FREQUENCY:
            bad.append(f"the lateral excitation sits near the roll eigenfrequency "
                       f"(power-weighted {gf.f_eff:.2f} Hz > {MAX_STATIC_FREQUENCY} Hz): the "
                       "roll there is not static, so neither k/k1 nor k1, k2 can be read off")
        lo_g, hi_g = PLAUSIBLE_GRADIENT_DEG_PER_G
        if not lo_g <= gf.deg_per_g <= hi_g:
            bad.append(f"gradient {gf.deg_per_g:.2f} deg/g outside the plausible "
                       f"{lo_g}-{hi_g}")
        if bad:
            return Identifiability("none", ("neither the dynamics nor the gradient is "
                                            "identifiable", *bad, *dyn), figs, gf, None)
        return Identifiability("gradient", ("only the roll gradient k/k1 is identifiable",
                                            *dyn), figs, gf, None)
    return Identifiability("dynamic", (
        f"dynamic model identifiable: f_n {m.natural_frequency_hz:.2f} Hz, zeta "
        f"{m.damping_ratio:.2f}; held-out roll-rate error {figs['cv_ratio']:.2g}x the static "
        "model's",), figs, gf, m)


@dataclass(frozen=True)
class WindowVerdict:
    """The verdict on the window [t_start, t_end] (available at t_end: causal)."""

    t_start: float
    t_end: float
    result: Identifiability


def assess_windows(
    t: np.ndarray, ay: np.ndarray, roll_rate: np.ndarray, *, window: float = 20.0,
    step: float = 10.0, **kwargs: Any,
) -> tuple[WindowVerdict, ...]:
    """The online verdict: :func:`assess` on sliding windows of ``window`` s every
    ``step`` s.  Each verdict uses only its window, so it is known at the window's
    end — what an online estimator may rely on at that time."""
    t = check_signal(t, "t")
    fs = _fs(t)
    nw, ns = int(round(window * fs)), max(1, int(round(step * fs)))
    out = []
    for a in range(0, max(1, t.size - nw + 1), ns):
        b = min(t.size, a + nw)
        res = assess(t[a:b], ay[a:b], roll_rate[a:b], **kwargs)
        out.append(WindowVerdict(float(t[a]), float(t[b - 1]), res))
    return tuple(out)
