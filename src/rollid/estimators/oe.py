r"""Method 3: output-error (prediction-error) maximum-likelihood fit of the roll model.

The roll rate is *simulated* from the measured a_y,m and compared with the measured
one; the parameters that minimise the squared difference over the whole record are
the maximum-likelihood estimate for white Gaussian roll-rate noise (Ljung, *System
Identification*, 2nd ed. 1999, §7.3 output-error models, §9.3 asymptotic covariance;
Söderström & Stoica, *System Identification* 1989, ch. 7)::

    ẋ = A(θ)·x + B(θ)·u,  x = [φ, φ̇],  A = [[0, 1], [−k1, −k2]],  B = [0, k],  u = a_y,m(t + τ)
    ŷ_i(p) = φ̇(t_i) + b                                       (b: roll-rate bias)
    p̂ = argmin Σ_i w_i·(y_i − ŷ_i(p))²,   p = [ln k1, ln k2, k, b, φ0, φ̇0 (, τ)]

Unlike equation error (Method 1) it needs no derivative of the noisy roll rate and is
not biased by roll-rate noise; unlike the observer (Method 2) it needs no a-priori k.
It is offline: the whole record is needed.

Discretisation.  The exact first-order-hold step (:mod:`rollid.lti`):
x[i+1] = Φ·x[i] + Γ0·u[i] + Γ1·(u[i+1] − u[i]).  The linear
interpolation behind it low-passes a band-limited input by sinc²(f·h) ≈ 1 − (ω·h)²/12;
``input_correction`` pre-filters u by (−1, 14, −1)/12 (gain 1 + (ω·h)²/12 + O(h⁴)),
which leaves an O((ω·h)⁴) error (measured in ``docs/oe.md``).

Jacobian.  Exact, by the sensitivity equations of the discrete recursion (simulated
in the same pass, :func:`._kernels.oe.oe_simulate`)::

    s_j[i+1] = Φ·s_j[i] + ∂Φ/∂θ_j·x[i] + ∂Γ0/∂θ_j·u[i] + ∂Γ1/∂θ_j·(u[i+1] − u[i])

with (Φ, Γ0, Γ1) and their derivatives from the augmented matrix exponential
e^M, M = [[A·h, B·h, 0], [0, 0, 1], [0, 0, 0]] and its Fréchet derivative (Van
Loan 1978); ∂ŷ/∂(φ0, φ̇0) are the free responses, ∂ŷ/∂τ the response to du/dt.

Nuisance parameters per record: roll-rate bias b, initial state (φ0, φ̇0), and
optionally the channel skew τ (a_y late by τ).  An a_y offset is *not* a parameter:
a constant input changes φ̇ only through the initial transient, exactly as the free
response to x0 = A⁻¹B does, so the roll rate cannot tell it (remove it at standstill).

Decimated view.  The roll dynamics lie below ~5 Hz; the fit runs on both signals
passed through one identical zero-phase FIR anti-alias filter and decimated to at most
``fit_fs`` (200 Hz by default: the residual FOH error there is < 10⁻⁵ at 2 Hz).
Identical LTI filters on input and output leave the input-output relation intact.

Normal equations.  The fit never forms the n × p Jacobian: one compiled pass per
segment (:func:`._kernels.oe.oe_moments`) runs the recursion with its sensitivities and
sums JᵀJ, Jᵀr and |r|² (:meth:`OEProblem.normal_equations`), and the solver works on
the equivalent (p + 1)-row problem (:meth:`OEProblem.compressed`,
:func:`rollid.lti.compress_normal_equations`): the same cost, gradient and
Gauss–Newton model, so the same steps to rounding, in memory of a few signal copies
instead of the Jacobian and the solver's copies of it.  The covariance takes the
projected rows J·(JᵀJ)⁻¹ from another such pass (:meth:`OEProblem.rows`).
:meth:`OEProblem.residuals` and :meth:`OEProblem.jacobian` give the n-row form (checks).

Start.  Given (k1, k2), the model is linear in k, b and x0 (variable projection): a
grid over f_n and ζ with those solved by linear least squares (normal equations summed
in one pass for all grid points, :func:`._kernels.oe.ff_moments`) picks the start, which
``scipy.optimize.least_squares`` (Levenberg–Marquardt, ``jac=`` the sensitivities)
refines; a start model (e.g. Method 1's) joins the grid.

Uncertainty.  With J the residual Jacobian at p̂ (weighted), the covariance of the
least-squares estimate with a coloured residual of covariance matrix Σ is::

    cov(p̂) = (JᵀJ)⁻¹ · Jᵀ·Σ·J · (JᵀJ)⁻¹,   Jᵀ·Σ·J = Σ_f Ĵ(f)ᴴ·S_r(f)·Ĵ(f)

(Ljung 1999, §9.3: the output-error covariance when the noise is not white), with S_r
the residual's periodogram smoothed over ±``smooth_hz``
(:func:`rollid.uncertainty.spectral_meat`), which stays right when the residual is
coloured (the 5 Hz low-pass, sensor filters, a_y noise through the roll resonance).
``cov_white`` is the classical Cramér–Rao form σ²·(JᵀJ)⁻¹, valid for white residuals
only.  :func:`hac_covariance` (Newey–West on the scores) is kept for comparison; it was
measured 15–25 % too narrow here (``docs/oe.md``).

Several records (:meth:`OutputError.fit_segments`) share (k1, k2, k); each keeps its
own bias, initial state (and skew), and is weighted by its own residual level.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.fft
import scipy.interpolate
import scipy.optimize
import scipy.signal

from ..lti import compress_normal_equations, foh_coefficients, foh_prefilter, foh_simulate
from ..model import RollModel
from ..record import check_signal
from ..signals import butter, decimate
from ..uncertainty import SMOOTH_HZ, spectral_meat
from ._kernels.oe import ff_moments, free_forced, oe_moments, oe_simulate
from ._kernels.oe import foh_derivatives as _foh_derivatives

__all__ = [
    "OEFit",
    "OEProblem",
    "OutputError",
    "SegmentFit",
    "decimated_view",
    "foh_derivatives",
    "hac_covariance",
]

#: Highest rate [Hz] the fit runs at (roll dynamics < 5 Hz; FOH error < 1e-5 at 2 Hz).
FIT_FS = 200.0
#: Grid the start is chosen from: eigenfrequencies [Hz] and damping ratios.
START_FN_HZ = tuple(np.geomspace(0.4, 5.0, 12))
START_ZETA = (0.1, 0.25, 0.45, 0.7, 1.1)
#: Rate [Hz] of the view the start grid is searched on.
START_FS = 40.0
#: Lowest low-pass [Hz] applied alike to a_y and roll rate before the fit (zero phase).
#: Above a_y's band it carries sensor noise only, which — fed through the model —
#: correlates with the sensitivities and biases the fit (errors in variables: about
#: −0.4 % without a low-pass, −0.1 % with 5 Hz, on three slow noisy sines; see
#: docs/benchmarks-oe-calibration.md).
LOWPASS_HZ = 5.0
#: ``lowpass_hz="auto"``: the cut-off is BAND_FACTOR × the frequency below which
#: BAND_POWER of a_y's power lies, never below LOWPASS_HZ.  On a nonlinear car a cut-off
#: inside the band changes how the criterion weights frequencies and so which linear
#: model fits best (a few hundredths of a percent at 5 Hz on broadband drives).  Chosen on
#: benchmarks/oe_calibration.py's drives (60 km/h, seeds 2–3; slow sines from seed 101),
#: not the reported ones.
BAND_FACTOR = 4.0
#: Fraction of a_y's power (mean removed) that defines its band for ``"auto"``.
BAND_POWER = 0.999
#: Multiple of the white-noise floor taken off the periodogram before the band is found.
NOISE_FLOOR_FACTOR = 3.0


def band_edge_hz(u: np.ndarray, dt: float, power: float | None = None
                 ) -> tuple[float, float]:
    """(edge, noise): the frequency [Hz] below which ``power`` (default
    :data:`BAND_POWER`) of the signal's power (mean removed) lies once its white-noise
    floor is taken off, and the fraction of the power that floor holds.

    The floor is the mean periodogram level of the upper half of the band (its median
    / ln 2: a periodogram bin of white noise is exponentially distributed), which a
    roll manoeuvre does not reach; three times it is taken off each bin before the edge
    is found.
    """
    power = BAND_POWER if power is None else power
    x = np.asarray(u, float) - float(np.mean(u))
    p = np.abs(scipy.fft.rfft(x)) ** 2
    total = float(np.sum(p[1:]))
    if p.size < 8 or not total > 0:
        return 0.0, 0.0
    floor = float(np.median(p[p.size // 2:])) / math.log(2.0)
    c = np.cumsum(np.maximum(p[1:] - NOISE_FLOOR_FACTOR * floor, 0.0))
    if not c[-1] > 0:
        return 0.0, 1.0
    i = int(np.searchsorted(c, power * c[-1]))
    return float((i + 1) / (x.size * dt)), min(1.0, floor * (p.size - 1) / total)


def lowpass_cutoff(u: np.ndarray, dt: float, lowpass_hz: float | str | None) -> float | None:
    """The low-pass [Hz] :class:`OutputError` applies to a record (None: none).

    ``"auto"``: :data:`BAND_FACTOR` × the band edge, at least :data:`LOWPASS_HZ`; and
    :data:`LOWPASS_HZ` itself when a_y's white noise holds more than 1 − BAND_POWER of
    its power: then the tail that defines the edge is noise (a weakly excited record,
    e.g. 0.5 m/s² against 0.02 m/s² noise), and the errors-in-variables bias it brings
    is what the low-pass is for.
    """
    if lowpass_hz is None:
        return None
    if lowpass_hz == "auto":
        edge, noise = band_edge_hz(u, dt)
        if noise > 1.0 - BAND_POWER:
            return LOWPASS_HZ
        return max(LOWPASS_HZ, BAND_FACTOR * edge)
    return float(lowpass_hz)


def decimated_view(
    ay: np.ndarray, roll_rate: np.ndarray, dt: float, fit_fs: float = FIT_FS,
) -> tuple[np.ndarray, np.ndarray, float, int]:
    """Both signals through one zero-phase FIR anti-alias filter, decimated to ≤ fit_fs.

    Returns (u, y, dt_view, q) with q the decimation factor (1: unchanged).
    """
    q = max(1, int(math.floor((1.0 / dt) / fit_fs + 1e-9)))
    if q == 1:
        return np.ascontiguousarray(ay, float), np.ascontiguousarray(roll_rate, float), dt, 1
    # the one decimation of the analysis (rollid.signals.decimate), on both signals alike
    u = decimate(np.asarray(ay, float), q)[0]
    y = decimate(np.asarray(roll_rate, float), q)[0]
    return u, y, dt * q, q


def foh_derivatives(k1: float, k2: float, k: float, h: float) -> tuple[np.ndarray, np.ndarray]:
    """(c, dc): the FOH step c = [Φ (row-major), Γ0, Γ1] (8,) and ∂c/∂(k1, k2, k) (3, 8),
    from the block-triangular exponential of the augmented matrix (exact to rounding)."""
    return _foh_derivatives(float(k1), float(k2), float(k), float(h))


#: Range [ln(1/s²), ln(1/s)] the model's ln k1, ln k2 are held in (f_n 0.016-50 Hz, k2
#: 10⁻³-10⁴ 1/s): far outside any vehicle, it only keeps a fit on data without roll
#: dynamics from overflowing; a fit that ends there is reported as on a bound.
LN_K1 = (math.log(0.01), math.log(1e5))
LN_K2 = (math.log(1e-3), math.log(1e4))


def _k12(p: np.ndarray) -> tuple[float, float]:
    return (math.exp(min(max(p[0], LN_K1[0]), LN_K1[1])),
            math.exp(min(max(p[1], LN_K2[0]), LN_K2[1])))


def _dot(a: np.ndarray, b: np.ndarray) -> float:
    """a·b of two vectors without BLAS: multi-threaded OpenBLAS ddot costs milliseconds
    (thread wake-up) where the sum itself takes microseconds, on a busy machine more."""
    return float(np.einsum("i,i", a, b))


def _correct(u: np.ndarray) -> np.ndarray:
    """(−1, 14, −1)/12 pre-filter: undoes the linear interpolation's sinc² to O(h⁴)."""
    return foh_prefilter(u)


def hac_covariance(g: np.ndarray, lag: int) -> np.ndarray:
    """Σ_{|l|≤lag} (1 − |l|/(lag+1))·Σ_i g_i·g_{i−l}ᵀ for scores g (n, p), by FFT.

    Zero-padded to n + lag so that the circular correlation equals the linear one for
    every lag used.
    """
    n, p = g.shape
    if lag <= 0:
        return g.T @ g
    nfft = scipy.fft.next_fast_len(n + lag + 1, real=True)
    f = scipy.fft.rfft(g, nfft, axis=0)
    w = 1.0 - np.arange(1, lag + 1) / (lag + 1.0)
    pairs = [(a, b) for a in range(p) for b in range(a, p)]
    # c[l] = Σ_i g_a[i]·g_b[i−l] (l ≥ 0) and c[nfft − l] the negative lags
    c = scipy.fft.irfft(np.stack([f[:, a] * np.conj(f[:, b]) for a, b in pairs], axis=1),
                        nfft, axis=0)
    out = np.empty((p, p))
    for q, (a, b) in enumerate(pairs):
        col = c[:, q]
        val = col[0] + _dot(w, col[1:lag + 1] + col[nfft - lag:][::-1])
        out[a, b] = out[b, a] = val
    return out


@dataclass(frozen=True, eq=False)
class _Seg:
    """One record as the fit sees it (the decimated view)."""

    u: np.ndarray
    y: np.ndarray
    w: np.ndarray       # residual weights (0 outside the mask)
    dt: float
    spline: object | None = None   # for the skew
    lowpass_hz: float | None = None     # the low-pass applied to both signals (None: none)
    q: int = 1                          # the view's decimation of the record given


class OEProblem:
    """The output-error least-squares problem on one or several segments.

    Parameter vector p = [ln k1, ln k2, k] + per segment [b (, φ0, φ̇0) (, τ)].
    :meth:`compressed` is what ``least_squares`` runs on (from :meth:`normal_equations`);
    :meth:`residuals` and :meth:`jacobian` are the n-row form of the same problem, public
    so that the fit can be checked or reused (e.g. by another optimiser).
    """

    def __init__(self, segments: Sequence[_Seg], *, rate_bias: bool = True,
                 initial_state: bool = True, skew: bool = False,
                 input_correction: bool = True) -> None:
        self.segments = list(segments)
        self.rate_bias, self.initial_state, self.skew = rate_bias, initial_state, skew
        self.input_correction = input_correction
        self.n_seg_params = int(rate_bias) + 2 * int(initial_state) + int(skew)
        self.n_params = 3 + self.n_seg_params * len(self.segments)
        self._cache: tuple[bytes, np.ndarray, np.ndarray] | None = None
        self._ne: tuple[bytes, tuple] | None = None
        self._fj: tuple[bytes, tuple[np.ndarray, np.ndarray]] | None = None
        self._u_corr: dict[int, np.ndarray] = {}
        self.scale = np.ones(len(self.segments))    # 1/σ per segment (set by the fit)

    # -- parameter layout -------------------------------------------------------------
    def names(self) -> list[str]:
        out = ["ln_k1", "ln_k2", "k"]
        for s in range(len(self.segments)):
            if self.rate_bias:
                out.append(f"rate_bias[{s}]")
            if self.initial_state:
                out += [f"phi0[{s}]", f"phidot0[{s}]"]
            if self.skew:
                out.append(f"skew[{s}]")
        return out

    def seg_slice(self, s: int) -> slice:
        a = 3 + s * self.n_seg_params
        return slice(a, a + self.n_seg_params)

    def unpack(self, p: np.ndarray, s: int) -> tuple[float, np.ndarray | None, float]:
        """(rate bias, initial state or None, skew) of segment s."""
        q = p[self.seg_slice(s)]
        i = 0
        b = 0.0
        if self.rate_bias:
            b = float(q[0])
            i = 1
        x0 = None
        if self.initial_state:
            x0 = np.array(q[i:i + 2], float)
            i += 2
        tau = float(q[i]) if self.skew else 0.0
        return b, x0, tau

    def model(self, p: np.ndarray) -> RollModel:
        k1, k2 = _k12(p)
        return RollModel(k1, k2, float(p[2]))

    # -- simulation -----------------------------------------------------------------
    def _input(self, seg: _Seg, tau: float) -> tuple[np.ndarray, np.ndarray | None]:
        """The input the model sees (advanced by τ) and, with the skew, its derivative."""
        if not self.skew or seg.spline is None:
            if self.input_correction:
                key = id(seg)
                if key not in self._u_corr:
                    self._u_corr[key] = np.ascontiguousarray(_correct(seg.u))
                return self._u_corr[key], None
            return np.ascontiguousarray(seg.u), None
        else:
            n = seg.u.size
            tq = np.arange(n) + tau / seg.dt
            inside = (tq >= 0) & (tq <= n - 1)
            tq = np.clip(tq, 0, n - 1)
            u = np.asarray(seg.spline(tq), float)
            # beyond the record the end value is held: there it does not move with τ
            du = np.where(inside, np.asarray(seg.spline(tq, 1), float) / seg.dt, 0.0)
        if self.input_correction:
            u = _correct(u)
            du = None if du is None else _correct(du)
        return np.ascontiguousarray(u), du

    def _evaluate(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = np.asarray(p, float).tobytes()
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1], self._cache[2]
        k1, k2 = _k12(p)
        res, jac = [], []
        coef: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        for s, seg in enumerate(self.segments):
            c, dc, b, x0, s0, u, du = self._start(p, s, coef)
            x, dy, fr = oe_simulate(c, dc, u, x0, s0, True)
            sc = self.scale[s]
            wr = seg.w * sc
            res.append(wr * (x[:, 1] + b - seg.y))
            jj = np.zeros((u.size, self.n_params))
            # beyond a clamp the model no longer moves with that parameter
            jj[:, 0] = dy[:, 0] * k1 if LN_K1[0] < p[0] < LN_K1[1] else 0.0
            jj[:, 1] = dy[:, 1] * k2 if LN_K2[0] < p[1] < LN_K2[1] else 0.0
            jj[:, 2] = dy[:, 2]
            sl = self.seg_slice(s)
            col = sl.start
            if self.rate_bias:
                jj[:, col] = 1.0
                col += 1
            if self.initial_state:
                jj[:, col:col + 2] = fr
                col += 2
            if self.skew and du is not None:
                jj[:, col] = foh_simulate(c, np.ascontiguousarray(du), np.zeros(2))[:, 1]
            jac.append(jj * wr[:, None])
        r = np.concatenate(res)
        j = np.vstack(jac)
        self._cache = (key, r, j)
        return r, j

    def residuals(self, p: np.ndarray) -> np.ndarray:
        """Weighted residuals ŷ − y of all segments, concatenated."""
        return self._evaluate(p)[0]

    def jacobian(self, p: np.ndarray) -> np.ndarray:
        """∂residuals/∂p (exact sensitivities), n × n_params."""
        return self._evaluate(p)[1]

    def _start(self, p: np.ndarray, s: int, coef: dict
               ) -> tuple[np.ndarray, np.ndarray, float, np.ndarray, np.ndarray, np.ndarray,
                          np.ndarray | None]:
        """What a pass over segment s starts from: the FOH step and its derivatives
        (``coef``, one per sample time), the roll-rate bias, the initial state and its
        sensitivities, the (shifted) input and its skew response's input."""
        k1, k2 = _k12(p)
        k = float(p[2])
        seg = self.segments[s]
        if seg.dt not in coef:
            coef[seg.dt] = foh_derivatives(k1, k2, k, seg.dt)
        c, dc = coef[seg.dt]
        b, x0, tau = self.unpack(p, s)
        u, du = self._input(seg, tau)
        s0 = np.zeros((3, 2))
        if x0 is None:
            # steady state at the first sample: φ0 = (k/k1)·u0, a function of θ
            x0 = np.array([k / k1 * u[0], 0.0])
            s0[0, 0] = -k * u[0] / (k1 * k1)
            s0[2, 0] = u[0] / k1
        return c, dc, b, x0, s0, u, du

    # -- the normal-equation form the fit runs on ------------------------------------------
    def _pass(self, p: np.ndarray, s: int, coef: dict, proj: np.ndarray | None = None
              ) -> tuple[np.ndarray, np.ndarray, float, np.ndarray, np.ndarray, np.ndarray]:
        """One compiled pass over segment s (:func:`._kernels.oe.oe_moments`): its
        normal equations in the columns v = (∂φ̇/∂k1, ∂φ̇/∂k2, ∂φ̇/∂k, 1, free responses,
        skew response) — G (7, 7), h (7,), Σw²e² — the map M (7, n_params) from those
        columns to ∂residual/∂p, and with ``proj`` (n_params, m) the unweighted residual
        e (n,) and v·M·proj (n, m) of every sample."""
        k1, k2 = _k12(p)
        seg = self.segments[s]
        c, dc, b, x0, s0, u, du = self._start(p, s, coef)
        use_skew = self.skew and du is not None
        act = np.array([True, True, True, self.rate_bias, self.initial_state,
                        self.initial_state, use_skew])
        m = np.zeros((7, self.n_params))
        # beyond a clamp the model no longer moves with that parameter
        m[0, 0] = k1 if LN_K1[0] < p[0] < LN_K1[1] else 0.0
        m[1, 1] = k2 if LN_K2[0] < p[1] < LN_K2[1] else 0.0
        m[2, 2] = 1.0
        col = self.seg_slice(s).start
        if self.rate_bias:
            m[3, col] = 1.0
            col += 1
        if self.initial_state:
            m[4, col] = m[5, col + 1] = 1.0
            col += 2
        if use_skew:
            m[6, col] = 1.0
        if proj is None:
            pm, e, xs = np.zeros((7, 0)), np.empty(0), np.empty((0, 0))
        else:
            pm = np.ascontiguousarray(m @ proj)
            e, xs = np.empty(u.size), np.empty((u.size, pm.shape[1]))
        g, h, rr = oe_moments(c, dc, u, np.asarray(x0, float), s0,
                              du if use_skew else u, seg.w, seg.y, b, act, pm, e, xs)
        return g, h, rr, m, e, xs

    def normal_equations(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, float,
                                                       np.ndarray]:
        """(JᵀJ, Jᵀr, |r|², per-segment Σw²·e²) of :meth:`residuals` and :meth:`jacobian`
        at p, summed in one compiled pass per segment: no n-row array is formed."""
        key = np.asarray(p, float).tobytes()
        if self._ne is not None and self._ne[0] == key:
            return self._ne[1]
        gram = np.zeros((self.n_params, self.n_params))
        grad = np.zeros(self.n_params)
        rr = 0.0
        per = np.empty(len(self.segments))
        coef: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        for s in range(len(self.segments)):
            g, h, r2, m, _, _ = self._pass(p, s, coef)
            sc2 = float(self.scale[s]) ** 2
            gram += sc2 * (m.T @ g @ m)
            grad += sc2 * (m.T @ h)
            rr += sc2 * r2
            per[s] = r2
        out = (gram, grad, rr, per)
        self._ne = (key, out)
        return out

    def compressed(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The least-squares problem at p compressed to n_params + 1 rows (f, J)
        (:func:`rollid.lti.compress_normal_equations`): the same cost, gradient and
        Gauss–Newton model as (:meth:`residuals`, :meth:`jacobian`), so a trust-region or
        Levenberg–Marquardt solver takes the same steps on it, to rounding."""
        key = np.asarray(p, float).tobytes()
        if self._fj is None or self._fj[0] != key:
            gram, grad, rr, _ = self.normal_equations(p)
            self._fj = (key, compress_normal_equations(gram, grad, rr))
        return self._fj[1]

    def compressed_residuals(self, p: np.ndarray) -> np.ndarray:
        """f of :meth:`compressed` (``least_squares``' ``fun``)."""
        return self.compressed(p)[0]

    def compressed_jacobian(self, p: np.ndarray) -> np.ndarray:
        """J of :meth:`compressed` (``least_squares``' ``jac``)."""
        return self.compressed(p)[1]

    def rows(self, p: np.ndarray, s: int, proj: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(r, J·proj) of segment s at p, weighted as :meth:`residuals` and
        :meth:`jacobian` (n,), (n, m): the residual and the Jacobian's projection on
        ``proj`` (n_params, m) sample by sample, without the n × n_params Jacobian."""
        _, _, _, _, e, xs = self._pass(p, s, {}, np.asarray(proj, float))
        wr = self.segments[s].w * float(self.scale[s])
        e *= wr
        xs *= wr[:, None]
        return e, xs

    def residual(self, p: np.ndarray, s: int) -> np.ndarray:
        """The weighted residual of segment s at p, as :meth:`rows` gives it (the same
        recursion, to the bit), from one simulation without the sensitivities."""
        c, _, b, x0, _, u, _ = self._start(p, s, {})
        seg = self.segments[s]
        e = foh_simulate(c, u, np.asarray(x0, float))[:, 1] + b
        e -= seg.y
        e *= seg.w
        e *= float(self.scale[s])
        return e

    def reset(self) -> None:
        """Forget the cached evaluations (after a change of :attr:`scale`)."""
        self._cache = self._ne = self._fj = None

    def with_masks(self, masks: Sequence[np.ndarray | None]) -> OEProblem:
        """The same problem (the same views: no filtering or decimation again) with only
        the samples of each segment's mask in the cost (a mask of the record as given to
        :meth:`OutputError.problem`, as its own ``mask`` would be; None: unchanged)."""
        segs = [seg if mk is None else dataclasses.replace(
                    seg, w=seg.w * np.asarray(mk, bool)[::seg.q][:seg.w.size])
                for seg, mk in zip(self.segments, masks, strict=True)]
        out = OEProblem(segs, rate_bias=self.rate_bias, initial_state=self.initial_state,
                        skew=self.skew, input_correction=self.input_correction)
        out.scale = self.scale.copy()
        return out

    def simulate(self, p: np.ndarray, s: int) -> tuple[np.ndarray, np.ndarray]:
        """φ̂ and ŷ (= φ̂̇ + b) of segment s on its view."""
        k1, k2 = _k12(p)
        k = float(p[2])
        seg = self.segments[s]
        c = np.empty(8)
        foh_coefficients(k1, k2, k, seg.dt, c)
        b, x0, tau = self.unpack(p, s)
        u, _ = self._input(seg, tau)
        if x0 is None:
            x0 = np.array([k / k1 * u[0], 0.0])
        x = foh_simulate(c, u, np.asarray(x0, float))
        return x[:, 0], x[:, 1] + b

    # -- the start: variable projection on a grid -----------------------------------------
    def profile(self, k1: float, k2: float) -> tuple[float, np.ndarray]:
        """(cost, p) with k, biases and initial states solved by linear least squares
        for fixed k1, k2 (skew 0): the model is linear in them (variable projection)."""
        return self.profiles([(k1, k2)])[0]

    def profiles(self, pairs: Sequence[tuple[float, float]]
                 ) -> list[tuple[float, np.ndarray]]:
        """:meth:`profile` of every (k1, k2) in ``pairs``, their normal equations summed
        in one compiled pass per segment for all of them (:func:`._kernels.oe.ff_moments`;
        each pair's numbers are those of its own pass)."""
        n_lin = 1 + self.n_seg_params * len(self.segments)
        n_p = len(pairs)
        ata = np.zeros((n_p, n_lin, n_lin))
        aty = np.zeros((n_p, n_lin))
        yty = np.zeros(n_p)
        for s, seg in enumerate(self.segments):
            cs = np.empty((n_p, 8))
            for j, (k1, k2) in enumerate(pairs):
                foh_coefficients(k1, k2, 1.0, seg.dt, cs[j])
            if self.skew:
                u = _correct(seg.u) if self.input_correction else np.ascontiguousarray(seg.u)
            else:
                u = self._input(seg, 0.0)[0]
            x0s = np.zeros((n_p, 2))
            if not self.initial_state:
                x0s[:, 0] = [u[0] / k1 for k1, _ in pairs]
            g4, h4, yy = ff_moments(cs, np.ascontiguousarray(u), x0s, seg.w, seg.y,
                                    self.initial_state)
            col = 1 + s * self.n_seg_params
            idx, which = [0], [0]
            if self.rate_bias:
                idx.append(col)
                which.append(1)
                col += 1
            if self.initial_state:
                idx += [col, col + 1]
                which += [2, 3]
            sc2 = float(self.scale[s]) ** 2
            for j in range(n_p):
                ata[j][np.ix_(idx, idx)] += sc2 * g4[j][np.ix_(which, which)]
                aty[j][idx] += sc2 * h4[j][which]
                yty[j] += sc2 * yy
        return [self._profile_solve(k1, k2, ata[j], aty[j], float(yty[j]))
                for j, (k1, k2) in enumerate(pairs)]

    def _profile_solve(self, k1: float, k2: float, ata: np.ndarray, aty: np.ndarray,
                       yty: float) -> tuple[float, np.ndarray]:
        d = np.sqrt(np.where(np.diag(ata) > 0, np.diag(ata), 1.0))
        try:
            coef = np.linalg.solve(ata / np.outer(d, d), aty / d) / d
        except np.linalg.LinAlgError:
            coef = np.linalg.lstsq(ata, aty, rcond=None)[0]
        cost = 0.5 * max(yty - 2.0 * float(np.sum(coef * aty))
                         + float(np.sum(coef * (ata @ coef))), 0.0)
        p = np.zeros(self.n_params)
        p[0], p[1], p[2] = math.log(k1), math.log(k2), coef[0]
        m = self.n_seg_params - int(self.skew)
        for s in range(len(self.segments)):
            lin = coef[1 + s * self.n_seg_params: 1 + (s + 1) * self.n_seg_params]
            q = np.zeros(self.n_seg_params)
            q[:m] = lin[:m]
            p[self.seg_slice(s)] = q
        return cost, p

    def fit_nuisance(self, model: RollModel) -> np.ndarray:
        """p with (k1, k2, k) of ``model`` and each segment's bias and initial state solved
        by linear least squares on its weighted samples (skew 0): e.g. to score a model
        on held-out data with the record's own nuisances."""
        p = np.zeros(self.n_params)
        p[0], p[1], p[2] = math.log(model.k1), math.log(model.k2), model.k
        m = self.n_seg_params - int(self.skew)
        for s, seg in enumerate(self.segments):
            c = np.empty(8)
            foh_coefficients(model.k1, model.k2, model.k, seg.dt, c)
            u = _correct(seg.u) if self.input_correction else seg.u
            x0 = np.zeros(2) if self.initial_state else np.array(
                [model.roll_gradient * u[0], 0.0])
            ff = free_forced(c, np.ascontiguousarray(u), x0)
            cols = []
            if self.rate_bias:
                cols.append(np.ones(u.size))
            if self.initial_state:
                cols += [ff[:, 1], ff[:, 2]]
            q = np.zeros(self.n_seg_params)
            if cols:
                a = np.column_stack(cols) * seg.w[:, None]
                coef = np.linalg.lstsq(a, (seg.y - ff[:, 0]) * seg.w, rcond=None)[0]
                q[:m] = coef
            p[self.seg_slice(s)] = q
        return p

    def coarse(self, fs: float) -> OEProblem:
        """The same problem on views decimated to ≤ ``fs`` (for the start search only)."""
        segs = []
        for seg in self.segments:
            q = max(1, int(math.floor((1.0 / seg.dt) / fs + 1e-9)))
            if q == 1:
                segs.append(seg)
                continue
            # the start grid's own coarse view (scipy's FIR decimation, as the starts were
            # tuned with; the fit itself runs on the analysis view)
            u = scipy.signal.decimate(seg.u, q, ftype="fir", zero_phase=True)
            y = scipy.signal.decimate(seg.y, q, ftype="fir", zero_phase=True)
            w = seg.w[::q][:u.size].copy()
            ne = min(u.size // 10, 5)
            w[:ne] = 0.0
            w[u.size - ne:] = 0.0
            segs.append(_Seg(u=np.ascontiguousarray(u), y=np.ascontiguousarray(y), w=w,
                             dt=seg.dt * q))
        out = OEProblem(segs, rate_bias=self.rate_bias, initial_state=self.initial_state,
                        skew=self.skew, input_correction=self.input_correction)
        out.scale = self.scale.copy()
        return out


@dataclass(frozen=True, eq=False)
class SegmentFit:
    """Per-record nuisance values and residual figures of an output-error fit.

    rate_bias [rad/s]; x0 = (φ0 [rad], φ̇0 [rad/s]) on the view's first sample (of the
    low-passed signals, when the fit low-passes);
    skew [s] (a_y late by it; 0 unless fitted); sigma: residual RMS [rad/s];
    n: samples that entered the cost; residual: ŷ − y on the view [rad/s].
    """

    rate_bias: float
    x0: tuple[float, float] | None
    skew: float
    sigma: float
    n: int
    residual: np.ndarray = field(repr=False)


@dataclass(frozen=True, eq=False)
class OEFit:
    """The output-error estimate and its uncertainty.

    model : the fitted :class:`RollModel` against the a_y as given (record frame).
    cov : robust covariance of (k1, k2, k), 3×3: the sandwich with the residual's smoothed
        spectrum (:func:`rollid.uncertainty.spectral_meat`).
    cov_white : the white-residual Cramér–Rao form σ²·(JᵀJ)⁻¹ of (k1, k2, k).
    p, names : the whole parameter vector (see :class:`OEProblem`) and its names.
    segments : per-record nuisance values.  smooth_hz : half-width of the window that
        smoothed the residual periodogram [Hz].
    fs_view : the rate the fit ran at [Hz].  cost : ½·Σ(weighted residual²).
    lowpass_hz : the zero-phase low-pass applied to both signals of the first record
        [Hz] (None: none), e.g. to refit synthetic data under the same criterion.
    success / message / nfev / njev : from ``least_squares``.
    """

    model: RollModel
    cov: np.ndarray
    cov_white: np.ndarray
    p: np.ndarray
    names: tuple[str, ...]
    segments: tuple[SegmentFit, ...]
    smooth_hz: float
    fs_view: float
    cost: float
    success: bool
    message: str
    nfev: int
    njev: int
    start: RollModel | None = None
    at_bound: tuple[str, ...] = ()
    lowpass_hz: float | None = None

    @property
    def sd(self) -> dict[str, float]:
        """Robust standard deviations of k1, k2, k."""
        d = np.sqrt(np.maximum(np.diag(self.cov), 0.0))
        return {"k1": float(d[0]), "k2": float(d[1]), "k": float(d[2])}


class OutputError:
    """Output-error fit of (k1, k2, k) with nuisance parameters (see the module doc).

    Parameters
    ----------
    fit_fs : highest rate [Hz] the fit runs at (a decimated view above it).
    rate_bias : fit a constant roll-rate bias per record.
    initial_state : fit (φ0, φ̇0) per record; otherwise start in steady state.
    skew : fit the channel skew τ per record (a_y late by τ), within ±``max_skew`` s.
    input_correction : pre-filter the input so that the FOH step is O(h⁴) accurate
        for a band-limited a_y.
    lowpass_hz : zero-phase low-pass [Hz] applied to both signals first; ``"auto"``
        (default): :data:`BAND_FACTOR` × a_y's :data:`BAND_POWER` band, at least
        :data:`LOWPASS_HZ` (see :func:`lowpass_cutoff`); None: off.
    max_nfev : most residual evaluations of ``least_squares``.
    smooth_hz : half-width [Hz] of the window smoothing the residual periodogram for the
        covariance (:data:`rollid.uncertainty.SMOOTH_HZ`).
    """

    def __init__(self, *, fit_fs: float = FIT_FS, rate_bias: bool = True,
                 initial_state: bool = True, skew: bool = False, max_skew: float = 0.1,
                 input_correction: bool = True, lowpass_hz: float | str | None = "auto",
                 max_nfev: int = 60, smooth_hz: float = SMOOTH_HZ) -> None:
        if not (fit_fs > 0 and math.isfinite(fit_fs)):
            raise ValueError(f"fit_fs must be a positive rate in Hz, got {fit_fs!r}")
        self.fit_fs, self.rate_bias, self.initial_state = float(fit_fs), rate_bias, initial_state
        self.skew, self.max_skew = skew, float(max_skew)
        self.input_correction, self.max_nfev = input_correction, int(max_nfev)
        if lowpass_hz is not None and lowpass_hz != "auto" and not (
                isinstance(lowpass_hz, (int, float)) and lowpass_hz > 0
                and math.isfinite(lowpass_hz)):
            raise ValueError(f"lowpass_hz must be a positive frequency in Hz, 'auto' or None, "
                             f"got {lowpass_hz!r}")
        self.lowpass_hz = lowpass_hz
        if not (smooth_hz > 0 and math.isfinite(smooth_hz)):
            raise ValueError(f"smooth_hz must be a positive frequency in Hz, got {smooth_hz!r}")
        self.smooth_hz = float(smooth_hz)

    def problem(self, data: Sequence[tuple]) -> OEProblem:
        """The least-squares problem for records given as (ay, roll_rate, dt, mask[, edge]).

        ``mask`` (or None) selects the samples that enter the cost; ``edge`` is the
        number of view samples left out at each end (default: 10 where this view was
        decimated, for the FIR's ends; pass it for a view decimated elsewhere).
        """
        segs = []
        for item in data:
            ay, rr, dt, mask = item[:4]
            edge = item[4] if len(item) > 4 else None
            ay = check_signal(ay, "ay")
            rr = check_signal(rr, "roll_rate", n=ay.size)
            u, y, h, q = decimated_view(ay, rr, dt, self.fit_fs)
            fc = lowpass_cutoff(u, h, self.lowpass_hz)
            if fc is not None and fc < 0.4 / h:
                # one zero-phase filter on both: the input-output relation is unchanged
                sos = butter(2, fc, "lowpass", fs=1.0 / h)     # designed once per process
                pad = min(u.size - 1, 3 * int(round(1.0 / (fc * h))))
                u = np.ascontiguousarray(scipy.signal.sosfiltfilt(sos, u, padlen=pad))
                y = np.ascontiguousarray(scipy.signal.sosfiltfilt(sos, y, padlen=pad))
            w = np.ones(u.size)
            if mask is not None:
                m = np.asarray(mask, bool)
                if m.size != ay.size:
                    raise ValueError("mask must have one entry per sample")
                w = m[::q][:u.size].astype(float) if q > 1 else m.astype(float)
            if edge is None:
                # the zero-phase FIR's ends see a zero-padded record: leave them out
                edge = 10 if q > 1 else 0
            ne = min(u.size // 10, int(edge))
            if ne > 0:
                w[:ne] = 0.0
                w[u.size - ne:] = 0.0
            spline = (scipy.interpolate.CubicSpline(np.arange(u.size), u, bc_type="natural")
                      if self.skew else None)
            segs.append(_Seg(u=u, y=y, w=w, dt=h, spline=spline,
                             lowpass_hz=fc if fc is not None and fc < 0.4 / h else None, q=q))
        return OEProblem(segs, rate_bias=self.rate_bias, initial_state=self.initial_state,
                         skew=self.skew, input_correction=self.input_correction)

    def fit(self, ay: np.ndarray, roll_rate: np.ndarray, dt: float, *,
            start: RollModel | None = None, mask: np.ndarray | None = None,
            edge: int | None = None) -> OEFit:
        """Fit one record (a_y [m/s²], roll rate [rad/s], sample interval [s])."""
        return self.fit_segments([(ay, roll_rate, dt, mask, edge)], start=start)

    def fit_segments(
        self, data: Sequence[tuple], *,
        start: RollModel | None = None, reweight: bool = True, search: bool = True,
        covariance: bool = True,
    ) -> OEFit:
        """Fit several records with shared (k1, k2, k); each keeps its own nuisances and
        is weighted by 1/σ of its own residual (a second pass, when ``reweight``).

        ``search=False`` starts from ``start`` alone (no grid), e.g. for refits;
        ``covariance=False`` leaves ``cov`` nan (a refit whose estimate alone is used).
        """
        return self.fit_problem(self.problem(data), start=start, reweight=reweight,
                                search=search, covariance=covariance)

    def fit_problem(
        self, prob: OEProblem, *, start: RollModel | None = None, reweight: bool = True,
        search: bool = True, covariance: bool = True,
    ) -> OEFit:
        """:meth:`fit_segments` on a problem made by :meth:`problem` (e.g. one whose views
        are reused with other weights, :meth:`OEProblem.with_masks`)."""
        p0 = self._start(prob, start, search)
        res = self._solve(prob, p0)
        if reweight and len(prob.segments) > 1:
            sig = self._sigmas(prob, res.x)
            prob.scale = 1.0 / np.where(sig > 0, sig, 1.0)
            prob.reset()
            res = self._solve(prob, res.x)
        return self._finish(prob, res, start, covariance)

    # -- internals ----------------------------------------------------------------------
    def _start(self, prob: OEProblem, start: RollModel | None, search: bool = True
               ) -> np.ndarray:
        use_grid = search or start is None or not start.is_stable
        cands = [(f, z) for f in START_FN_HZ for z in START_ZETA] if use_grid else []
        pairs = [((2 * math.pi * f) ** 2, 2 * z * 2 * math.pi * f) for f, z in cands]
        if start is not None and start.is_stable:
            pairs.append((start.k1, start.k2))
        # the grid on a coarse view (a start needs no accuracy), the winner on the fit's view
        if len(pairs) == 1:
            return prob.profile(*pairs[0])[1]
        costs = [c for c, _ in prob.coarse(START_FS).profiles(pairs)]
        best = pairs[min(range(len(pairs)), key=costs.__getitem__)]
        return prob.profile(*best)[1]

    def _solve(self, prob: OEProblem, p0: np.ndarray) -> scipy.optimize.OptimizeResult:
        # on the (p + 1)-row compressed problem: MINPACK's Levenberg–Marquardt sees the
        # same cost, gradient, Gauss–Newton model and column norms (x_scale="jac") as on
        # the n rows, so it takes the same steps, without an n × p Jacobian or its copies
        f, jac = prob.compressed_residuals, prob.compressed_jacobian
        res = scipy.optimize.least_squares(
            f, p0, jac=jac, method="lm", x_scale="jac", max_nfev=self.max_nfev * len(p0))
        if self.skew:
            # the skew stays within ±max_skew (a wild τ means the records are not aligned)
            sk = [prob.seg_slice(s).stop - 1 for s in range(len(prob.segments))]
            if np.any(np.abs(res.x[sk]) > self.max_skew):
                lo = np.full(p0.size, -np.inf)
                hi = np.full(p0.size, np.inf)
                lo[sk], hi[sk] = -self.max_skew, self.max_skew
                x0 = np.clip(p0, lo + 1e-9, hi - 1e-9)
                res = scipy.optimize.least_squares(
                    f, x0, jac=jac, method="trf", bounds=(lo, hi), x_scale="jac",
                    max_nfev=self.max_nfev * len(p0))
        return res

    @staticmethod
    def _sigmas(prob: OEProblem, p: np.ndarray) -> np.ndarray:
        per = prob.normal_equations(p)[3]
        out = []
        for s, seg in enumerate(prob.segments):
            k = int(np.count_nonzero(seg.w > 0))
            out.append(math.sqrt(float(per[s]) / k) if k else 0.0)
        return np.array(out)

    def _finish(self, prob: OEProblem, res: scipy.optimize.OptimizeResult,
                start: RollModel | None, covariance: bool = True) -> OEFit:
        # a singular problem (no roll dynamics in the data) gives inf/nan intervals, quietly
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            return self._finish_fit(prob, res, start, covariance)

    def _finish_fit(self, prob: OEProblem, res: scipy.optimize.OptimizeResult,
                    start: RollModel | None, covariance: bool = True) -> OEFit:
        p = res.x
        h = prob.normal_equations(p)[0]
        n_p = p.size
        try:
            hinv = np.linalg.inv(h)
        except np.linalg.LinAlgError:
            hinv = np.full((n_p, n_p), np.inf)
        # The covariance of the three shared parameters: sensitivities (JᵀJ)⁻¹-projected
        # (the nuisances are then accounted for, whatever their number), and per segment
        # (independent records) the residual's own smoothed spectrum as its covariance.
        # The projected rows J·proj come from one pass per segment, not from J itself.
        proj = hinv[:3, :].T if covariance else np.zeros((n_p, 0))
        meat = np.zeros((3, 3)) if covariance else np.full((3, 3), np.nan)
        resid = []
        for s, seg in enumerate(prob.segments):
            if covariance:
                r, xs = prob.rows(p, s, proj)
                meat += spectral_meat(xs, r, seg.dt, weights=seg.w, smooth_hz=self.smooth_hz)
            else:
                r = prob.residual(p, s)
            resid.append(r)
        n_fit = int(sum((seg.w > 0).sum() for seg in prob.segments))
        sigma2 = 2.0 * float(res.cost) / max(n_fit - n_p, 1)
        k1, k2 = _k12(p)
        d = np.diag([k1, k2, 1.0])
        cov = d @ meat @ d
        cov_white = d @ (sigma2 * hinv[:3, :3]) @ d
        segs = []
        for s, seg in enumerate(prob.segments):
            rs = resid[s] / prob.scale[s]
            b, x0, tau = prob.unpack(p, s)
            m = seg.w > 0
            segs.append(SegmentFit(
                rate_bias=b, x0=None if x0 is None else (float(x0[0]), float(x0[1])),
                skew=tau, sigma=math.sqrt(float(np.mean(rs[m] ** 2))) if m.any() else math.nan,
                n=int(m.sum()), residual=rs))
        return OEFit(model=prob.model(p), cov=cov, cov_white=cov_white, p=p,
                     names=tuple(prob.names()), segments=tuple(segs),
                     smooth_hz=self.smooth_hz,
                     fs_view=1.0 / prob.segments[0].dt, cost=float(res.cost),
                     success=bool(res.success), message=str(res.message),
                     nfev=int(res.nfev), njev=int(res.njev or 0), start=start,
                     at_bound=tuple(nm for nm, v, (lo, hi) in
                                    (("k1", p[0], LN_K1), ("k2", p[1], LN_K2))
                                    if not lo < v < hi),
                     lowpass_hz=prob.segments[0].lowpass_hz)
