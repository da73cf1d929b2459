"""95 % intervals for every figure of a roll model, from the covariance of (k1, k2, k).

One definition for all methods: given an estimate θ̂ = (k1, k2, k) and its covariance
C, each figure f(θ) (eigenfrequency, damping ratio, roll gradient, gain and phase at
1 Hz) gets the first-order (delta-method) standard deviation √(∇fᵀ·C·∇f) and the
interval f(θ̂) ± z·sd, z = 1.959964 (two-sided 95 % of the normal distribution).
∇f is taken by central differences of the closed-form figure (its own
derivative is not worth a hand formula; the step is 10⁻⁶ relative).

Where C comes from is the method's business: the output-error fit's robust covariance
(:mod:`rollid.estimators.oe`), or an online estimator's covariance scaled by its
residual variance (:mod:`rollid.estimators.rls`, :mod:`rollid.estimators.observer`).
``basis`` says which.

Coloured residuals.  Every estimator here is a (weighted) least-squares fit
θ̂ = argmin Σ r_i², linearised r ≈ r₀ + X·δθ, so cov(θ̂) = H⁻¹·Xᵀ·Σ·X·H⁻¹ with
H = XᵀX and Σ the residual's covariance matrix.  :func:`spectral_meat` estimates
Xᵀ·Σ·X with Σ the Toeplitz covariance of a stationary residual whose spectrum is the
residual's periodogram smoothed over ±``SMOOTH_HZ``: in the frequency domain,
Σ_f X̂(f)ᴴ·Ŝ(f)·X̂(f) (Ljung 1999, §9.3, the output-error covariance with coloured
noise; Brillinger 1981, §5.6, the smoothed periodogram).  For white noise it is the
Cramér–Rao form σ²·H.  The time-domain alternative, a Newey–West (Bartlett) kernel on
the scores X_i·r_i, was measured too narrow by 15–25 % here (``docs/oe.md``): the
scores of a fit sum to zero exactly and the information of a manoeuvre sits in a few
seconds of the record, so the kernel's lags cut into the very correlation it must sum.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numba as nb
import numpy as np

from .model import G, RollModel

__all__ = ["CI_KEYS", "SMOOTH_HZ", "Z95", "Columns", "figure_values", "intervals",
           "road_to_body_covariance", "input_correlation", "like_residual", "noise_floor",
           "sandwich", "spectral_meat", "spectral_meat_blocks", "spectral_meat_cross_blocks",
           "white_spectra"]

#: Two-sided 95 % quantile of the standard normal distribution.
Z95 = 1.959963984540054

#: Half-width [Hz] of the (Daniell) window that smooths the residual periodogram in
#: :func:`spectral_meat`.  Chosen on calibration seeds that the coverage benchmark does
#: not report (``benchmarks/interval_coverage.py --calibrate``); the residual spectra
#: seen here (sensor noise low-passed at 5 Hz, a_y noise through the roll resonance)
#: are smooth on that scale.
SMOOTH_HZ = 0.2

#: The figures that carry an interval, by their JSON key (the interval is key + "_ci95").
CI_KEYS = ("k1", "k2", "k", "f_n_Hz", "damping_ratio", "roll_gradient_deg_per_g",
           "gain_1Hz_deg_per_g", "phase_1Hz_deg")


def _figures() -> dict[str, Callable[[float, float, float], float]]:
    def gain(k1: float, k2: float, k: float) -> float:
        s = 2j * math.pi
        return math.degrees(abs(k / (s * s + k2 * s + k1))) * G

    def phase(k1: float, k2: float, k: float) -> float:
        s = 2j * math.pi
        h = k / (s * s + k2 * s + k1)
        return math.degrees(math.atan2(h.imag, h.real))

    return {
        "k1": lambda k1, k2, k: k1,
        "k2": lambda k1, k2, k: k2,
        "k": lambda k1, k2, k: k,
        "f_n_Hz": lambda k1, k2, k: math.sqrt(k1) / (2 * math.pi),
        "damping_ratio": lambda k1, k2, k: k2 / (2 * math.sqrt(k1)),
        "roll_gradient_deg_per_g": lambda k1, k2, k: math.degrees(k / k1) * G,
        "gain_1Hz_deg_per_g": gain,
        "phase_1Hz_deg": phase,
    }


_FIG = _figures()


def figure_values(theta: tuple[float, float, float]) -> dict[str, float]:
    """The figures of :data:`CI_KEYS` at θ = (k1, k2, k)."""
    return {key: f(*theta) for key, f in _FIG.items()}


def road_to_body_covariance(cov_road: np.ndarray) -> np.ndarray:
    """Covariance of the body-frame (k1, k2, k) from that of the road-frame one
    (k1 = k1' + g·k, k2 and k unchanged: a linear map)."""
    t = np.array([[1.0, 0.0, G], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    return t @ np.asarray(cov_road, float) @ t.T


def intervals(model: RollModel, cov: np.ndarray, *, basis: str = "",
              bias: np.ndarray | None = None) -> dict[str, Any]:
    """``{"k1_ci95": [lo, hi], ..., "basis": basis}`` for a body-frame model and the
    covariance of its (k1, k2, k); ``sd`` holds the standard deviations.

    ``bias``: an estimate b of the estimator's bias E[θ̂] − θ in (k1, k2, k) (body
    frame), e.g. the errors-in-variables bias of an equation-error fit from the
    channels' noise floors.  The interval of each figure is then widened on that side
    to also hold the bias-corrected value: [min(f(θ̂), f(θ̂ − b)) − z·sd,
    max(f(θ̂), f(θ̂ − b)) + z·sd] — the estimate stays the method's own, the interval
    covers it and its correction (``bias`` in the output: f(θ̂) − f(θ̂ − b) per figure).
    """
    cov = np.asarray(cov, float)
    theta = np.array([model.k1, model.k2, model.k])
    corr = None
    if bias is not None:
        b = np.asarray(bias, float)
        if b.shape == (3,) and np.all(np.isfinite(b)) and theta[0] - b[0] > 0:
            corr = theta - b
    out: dict[str, Any] = {}
    sds: dict[str, float] = {}
    biases: dict[str, float] = {}
    ok = cov.shape == (3, 3) and bool(np.all(np.isfinite(cov)))
    for key, f in _FIG.items():
        if not ok or model.k1 <= 0:
            out[f"{key}_ci95"] = [math.nan, math.nan]
            sds[key] = math.nan
            continue
        grad = np.empty(3)
        for j in range(3):
            e = 1e-6 * max(abs(theta[j]), 1e-9)
            tp, tm = theta.copy(), theta.copy()
            tp[j] += e
            tm[j] -= e
            grad[j] = (f(*tp) - f(*tm)) / (2 * e)
        val = f(*theta)
        sd = math.sqrt(max(float(grad @ cov @ grad), 0.0))
        sds[key] = sd
        lo = hi = val
        if corr is not None:
            vc = f(*corr)
            biases[key] = float(val - vc)
            lo, hi = min(val, vc), max(val, vc)
        out[f"{key}_ci95"] = [float(lo - Z95 * sd), float(hi + Z95 * sd)]
    out["sd"] = sds
    if corr is not None:
        out["bias"] = biases
    out["basis"] = basis
    return out


#: Length [s] of the segments :func:`spectral_meat` works in on a long record (Welch
#: averaging: sine windows, half overlapping, so that the squared windows sum to one on
#: every sample).  Long against the residual's correlation (a pair of samples l apart
#: keeps the weight cos(π·l/segment) ≥ 0.995 for l ≤ 2 s) and against 1/``SMOOTH_HZ``;
#: a record no longer than this is one segment, exactly the record-length form.
SEGMENT_S = 64.0

#: ``block(a, b) -> (x, r)``: x an (m, p) array or a :class:`Columns`
Block = Callable[[int, int], tuple[Any, np.ndarray]]


def _segments(n: int, nseg: int):
    """(a, b, window or None) covering samples [0, n): one rectangular segment when
    n ≤ nseg, else sine windows of nseg samples every nseg/2 samples, started half a
    segment before the record so that Σ window² = 1 on every sample."""
    if n <= nseg:
        yield 0, n, None
        return
    hop = nseg // 2
    base = np.sin(np.pi * (np.arange(2 * hop) + 0.5) / (2 * hop))
    for s0 in range(-hop, n, hop):
        a, b = max(s0, 0), min(s0 + 2 * hop, n)
        if b > a:
            yield a, b, base[a - s0:b - s0]


def _plan(n: int, dt: float, segment_s: float) -> tuple[int, int]:
    """(segment length, FFT length) [samples]; the FFT is ≥ twice the segment, so that
    the circular correlation within a segment is the linear one."""
    import scipy.fft

    nseg = max(2, int(round(segment_s / dt)) // 2 * 2)
    nseg = n if n <= nseg else nseg
    return nseg, scipy.fft.next_fast_len(2 * nseg, real=True)


def _spectrum_weights(block: Block, n: int, n_eff: float, dt: float, smooth_hz: float,
                      nseg: int, nf: int, gain: Gain | None = None) -> np.ndarray:
    """Per-bin weights w(f) of the half spectrum such that Σ_f w·|X̂(f)|² is xᵀ·Σ·x for
    one segment's (windowed, zero-padded) x: the residual's periodogram, averaged over
    the segments (Welch) and smoothed over ±smooth_hz (Daniell), normalised by the
    number of samples that entered the fit (``gain``: see :func:`spectral_meat_blocks`)."""
    import scipy.fft

    per = np.zeros(nf // 2 + 1)
    for a, b, win in _segments(n, nseg):
        r = block(a, b)[1]
        rf = scipy.fft.rfft(r if win is None else r * win, nf)
        per += rf.real ** 2 + rf.imag ** 2
    per /= n_eff
    if gain is None:
        return _daniell_weights(per, dt, smooth_hz, nf)
    g, good = _gain(gain, nf, dt)
    per = np.where(good, per / np.where(good, g * g, 1.0), 0.0)
    w = _daniell_weights(per, dt, smooth_hz, nf)
    return np.where(good, w / np.where(good, g * g, 1.0), 0.0)


#: ``gain(f) -> g``: the real amplitude response [-] at frequencies f [Hz] of a
#: zero-phase filter the data went through before they were handed over (see
#: :func:`spectral_meat_blocks`)
Gain = Callable[[np.ndarray], np.ndarray]
#: Below this |gain| a bin is taken as outside the band the data carry (weight 0).
GAIN_MIN = 0.5


def _gain(gain: Gain, nf: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    import scipy.fft

    g = np.asarray(gain(scipy.fft.rfftfreq(nf, dt)), float)
    return g, np.abs(g) >= GAIN_MIN


def _daniell_weights(per: np.ndarray, dt: float, smooth_hz: float, nf: int) -> np.ndarray:
    """A half-spectrum periodogram (real, or a complex cross periodogram) smoothed over
    ±smooth_hz (Daniell) and weighted for a full-spectrum sum over nf bins."""
    m = max(2, int(round(smooth_hz * nf * dt)))
    # Daniell window; the periodogram is even in f (a cross periodogram Hermitian), so
    # reflect it (conjugated) at 0 and at Nyquist
    lo, hi = per[1:m + 1][::-1], per[-m - 1:-1][::-1]
    if np.iscomplexobj(per):
        lo, hi = np.conj(lo), np.conj(hi)
    ext = np.concatenate([lo, per, hi])
    c = np.cumsum(np.concatenate([[0.0], ext]))
    spec = (c[2 * m + 1:] - c[:-2 * m - 1]) / (2 * m + 1)
    # full-spectrum sum from the half spectrum: inner bins count twice
    mult = np.full(spec.size, 2.0)
    mult[0] = 1.0
    if nf % 2 == 0:
        mult[-1] = 1.0
    return spec * mult / nf


@nb.njit(cache=True)
def _weighted_gram(a, b, w, symmetric):  # pragma: no cover - compiled
    """Re(Σ_f w_f·a_fi·conj(b_fj)) for complex a (nf, p), b (nf, q), w (nf,): the
    weighted cross products of two transforms in one pass over the frequencies, without
    the weighted copy and the four real/imaginary temporaries of the einsums it replaces
    (the same sums, in another order: rounding only); ``symmetric`` (a is b, w real):
    the upper triangle, mirrored."""
    nf, p = a.shape
    q = b.shape[1]
    out = np.zeros((p, q))
    for f in range(nf):
        wf = w[f]
        for i in range(p):
            wa = wf * a[f, i]
            for j in range(i if symmetric else 0, q):
                bj = b[f, j]
                out[i, j] += wa.real * bj.real + wa.imag * bj.imag
    if symmetric:
        for i in range(p):
            for j in range(i):
                out[i, j] = out[j, i]
    return out


def spectral_meat_blocks(block: Block, n: int, p: int, dt: float, *,
                         n_eff: float | None = None, smooth_hz: float = SMOOTH_HZ,
                         segment_s: float = SEGMENT_S, gain: Gain | None = None
                         ) -> np.ndarray:
    """:func:`spectral_meat` of a record handed over in pieces: ``block(a, b)`` returns
    (x[a:b] (m, p), r[a:b] (m,)) with the samples left out of the fit already zero.  No
    more than a segment (``segment_s``) of transforms exists at a time, so the caller
    can form its regressors piece by piece too (bounded memory on long records).  The
    x of a block may also be a :class:`Columns` (its columns formed a group at a time,
    and not at all where only the residual is read).

    ``gain``: x and r were both filtered by a zero-phase filter of amplitude response
    g(f) (e.g. decimated from a faster record, whose regressors carry nothing above
    the filter's flat band): the residual's periodogram and the products are divided
    by g² each, bins with |g| < :data:`GAIN_MIN` left out — the meat of the data before
    the filter in the band they carry.  ``n_eff`` (then the fit's samples over the
    decimation factor) need not be whole."""
    import scipy.fft

    n_eff = n if n_eff is None else float(n_eff)
    if n_eff < 2:
        return np.full((p, p), np.nan)
    nseg, nf = _plan(n, dt, segment_s)
    w = _spectrum_weights(block, n, n_eff, dt, smooth_hz, nseg, nf, gain)
    meat = np.zeros((p, p))
    for a, b, win in _segments(n, nseg):
        x = block(a, b)[0]
        if p > WIDE_COLUMNS:
            meat += _meat_wide(x if isinstance(x, Columns) else Columns.of(
                np.asarray(x, float).reshape(b - a, p)), win, w, nf)
            continue
        x = x(0, p) if isinstance(x, Columns) else np.asarray(x, float).reshape(b - a, p)
        xf = scipy.fft.rfft(x if win is None else x * win[:, None], nf, axis=0)
        # Re(X̂ᴴ·diag(w)·X̂); for a few columns by a compiled loop, not a BLAS product: a
        # tall, thin product wakes every BLAS thread for microseconds of work (measured:
        # 10× this function's own CPU time on a loaded machine)
        meat += _weighted_gram(xf, xf, w.astype(complex), True)
    return meat


#: Above this many columns (the lagged inputs of :func:`input_correlation`: 40 at the
#: defaults) a segment's meat is formed by :func:`_meat_wide`.
WIDE_COLUMNS = 8
#: Columns transformed at a time in :func:`_meat_wide` (a 9-min segment at 100 Hz:
#: ~15 MB of temporaries per group of 4).
_WIDE_GROUP = 4
#: Frequency rows per product in :func:`_meat_wide` (4096 × 40 columns: 1.3 MB).
_WIDE_ROWS = 1 << 12


class Columns:
    """A block's regressors (m, p) formed a group of columns at a time: ``x(j0, j1)`` is
    columns j0..j1−1 as an (m, j1 − j0) array (for :func:`spectral_meat_blocks`: a
    block's many columns never exist at once, and none where only its residual is
    read)."""

    def __init__(self, shape: tuple[int, int],
                 columns: Callable[[int, int], np.ndarray]) -> None:
        self.shape = (int(shape[0]), int(shape[1]))
        self._columns = columns

    @classmethod
    def of(cls, x: np.ndarray) -> Columns:
        """The columns of an array already formed."""
        return cls(x.shape, lambda j0, j1: x[:, j0:j1])

    def __call__(self, j0: int, j1: int) -> np.ndarray:
        return np.asarray(self._columns(j0, j1), float)


def _meat_wide(x: Columns, win: np.ndarray | None, w: np.ndarray, nf: int) -> np.ndarray:
    """Re(X̂ᴴ·diag(w)·X̂) of one segment's many columns ``x`` (m, p) without its
    whole-segment temporaries (memory, issue 13): the windowed, zero-padded transform
    of ``_WIDE_GROUP`` columns at a time into one real and one imaginary array (the
    transform of a column does not depend on its neighbours), then the products over
    ``_WIDE_ROWS`` frequencies at a time.  One call on all columns held the columns,
    their windowed copy, its padded copy, the complex transform and its weighted copy
    at once (about nine times the segment: 150 MB on a 1 h record at 100 Hz); this
    holds the real and imaginary parts (two times) and a column group's temporaries.
    The same sum, in another order (rounding only)."""
    import scipy.fft

    m, p = x.shape
    nfreq = nf // 2 + 1
    re = np.empty((nfreq, p))
    im = np.empty((nfreq, p))
    for j in range(0, p, _WIDE_GROUP):
        xs = x(j, min(j + _WIDE_GROUP, p))
        xf = scipy.fft.rfft(xs if win is None else xs * win[:, None], nf, axis=0)
        re[:, j:j + _WIDE_GROUP] = xf.real
        im[:, j:j + _WIDE_GROUP] = xf.imag
        del xf
    meat = np.zeros((p, p))
    for f0 in range(0, nfreq, _WIDE_ROWS):
        ww = w[f0:f0 + _WIDE_ROWS, None]
        r, i = re[f0:f0 + _WIDE_ROWS], im[f0:f0 + _WIDE_ROWS]
        meat += (r * ww).T @ r + (i * ww).T @ i
    return meat


def spectral_meat_cross_blocks(block_a: Block, block_b: Block, n: int, pa: int, pb: int,
                               dt: float, n_eff: float, n_pairs: int, *,
                               smooth_hz: float = SMOOTH_HZ, segment_s: float = SEGMENT_S,
                               gain_a: Gain | None = None
                               ) -> tuple[np.ndarray, np.ndarray]:
    """(:func:`spectral_meat_blocks` of fit a, E[(Σ_j a_j·ε_j)(Σ_i b_i·e_i)ᵀ]) for two
    least-squares fits on the same record — regressors a (pa columns) with residual ε,
    b (pb columns) with residual e, both on the record's time base (samples a fit left
    out are zero; a fit run at a lower rate has its samples in place and zeros between).
    The second is the cross term of the two estimates: as the meat, with the residuals'
    smoothed cross periodogram Ŝ_εe(f) = conj(Ε̂)·Ê / ``n_pairs`` in place of the
    periodogram, the lag-window estimate of their cross covariance γ(l) = E[ε_j·e_{j+l}]
    (Brillinger 1981, §7.4), summed as Σ_{j,i} a_j·b_iᵀ·γ(i − j) = Σ_f Re(Ŝ_εe·Â·B̂ᴴ).
    ``n_eff``: the samples that entered fit a (as in :func:`spectral_meat_blocks`, whose
    result the first is, to the last bit); ``n_pairs``: those where both residuals exist
    (the count behind a lag-0 product sum).  One pass over the segments for both: the
    transforms of a and ε serve both sums.  ``gain_a``: fit a's data were filtered
    (as ``gain`` of :func:`spectral_meat_blocks`; fit b's are its own samples)."""
    import scipy.fft

    n_eff = float(n_eff)
    if n_eff < 2 or n_pairs < 2:
        return np.full((pa, pa), np.nan), np.full((pa, pb), np.nan)
    nseg, nf = _plan(n, dt, segment_s)
    per = np.zeros(nf // 2 + 1)
    cross = np.zeros(nf // 2 + 1, complex)
    for a, b, win in _segments(n, nseg):
        ea, eb = block_a(a, b)[1], block_b(a, b)[1]
        fa = scipy.fft.rfft(ea if win is None else ea * win, nf)
        per += fa.real ** 2 + fa.imag ** 2
        cross += np.conj(fa) * scipy.fft.rfft(eb if win is None else eb * win, nf)
    if gain_a is None:
        wa = _daniell_weights(per / n_eff, dt, smooth_hz, nf)
        wc = _daniell_weights(cross / n_pairs, dt, smooth_hz, nf)
    else:
        # as _spectrum_weights: g² out of the periodogram and of the products, g out of
        # the cross periodogram and of the cross products (b unfiltered)
        g, good = _gain(gain_a, nf, dt)
        g1, g2 = np.where(good, g, 1.0), np.where(good, g * g, 1.0)
        wa = np.where(good, _daniell_weights(np.where(good, per / g2, 0.0) / n_eff, dt,
                                             smooth_hz, nf) / g2, 0.0)
        wc = np.where(good, _daniell_weights(np.where(good, cross / g1, 0.0) / n_pairs, dt,
                                             smooth_hz, nf) / g1, 0.0)
    meat = np.zeros((pa, pa))
    meat_ab = np.zeros((pa, pb))
    for a, b, win in _segments(n, nseg):
        xa = np.asarray(block_a(a, b)[0], float).reshape(b - a, pa)
        xb = np.asarray(block_b(a, b)[0], float).reshape(b - a, pb)
        fa = scipy.fft.rfft(xa if win is None else xa * win[:, None], nf, axis=0)
        fb = scipy.fft.rfft(xb if win is None else xb * win[:, None], nf, axis=0)
        # by a compiled loop, as spectral_meat_blocks (few columns); Re(Ŝ·Â·conj(B̂))
        meat += _weighted_gram(fa, fa, wa.astype(complex), True)
        meat_ab += _weighted_gram(fa, fb, np.asarray(wc, complex), False)
    return meat, meat_ab


def spectral_meat(x: np.ndarray, r: np.ndarray, dt: float, *, weights: np.ndarray | None = None,
                  smooth_hz: float = SMOOTH_HZ, segment_s: float = SEGMENT_S) -> np.ndarray:
    """Xᵀ·Σ·X for regressors/sensitivities ``x`` (n, p) and residual ``r`` (n,) on a
    uniform time base ``dt`` [s], Σ the Toeplitz covariance of a stationary residual
    with the smoothed periodogram of ``r`` as its spectrum (see the module doc).

    ``weights`` (n,) ≥ 0 selects the samples that entered the fit (0: left out; they
    must be zero in ``x`` and ``r`` too, or are zeroed here); the periodogram is
    normalised by their number.  Zero-padded to ≥ 2× the segment so the circular
    correlation is the linear one.  Records longer than ``segment_s`` are taken in
    half-overlapping sine-windowed segments (:data:`SEGMENT_S`): the periodogram is
    then their average (Welch) and the meat the sum of theirs, which drops only the
    weight of sample pairs far apart against the segment.
    """
    x = np.asarray(x, float)
    r = np.asarray(r, float)
    if x.ndim == 1:
        x = x[:, None]
    n, p = x.shape
    keep = None if weights is None else np.asarray(weights, float) > 0
    n_eff = n if keep is None else int(keep.sum())

    def block(a: int, b: int) -> tuple[np.ndarray, np.ndarray]:
        if keep is None:
            return x[a:b], r[a:b]
        k = keep[a:b]
        return np.where(k[:, None], x[a:b], 0.0), np.where(k, r[a:b], 0.0)

    return spectral_meat_blocks(block, n, p, dt, n_eff=n_eff, smooth_hz=smooth_hz,
                                segment_s=segment_s)


def sandwich(x: np.ndarray, r: np.ndarray, dt: float, *, weights: np.ndarray | None = None,
             smooth_hz: float = SMOOTH_HZ) -> np.ndarray:
    """H⁻¹·(Xᵀ·Σ·X)·H⁻¹, H = XᵀX: the least-squares covariance with a coloured residual."""
    x = np.asarray(x, float)
    if x.ndim == 1:
        x = x[:, None]
    if weights is not None:
        x = np.where((np.asarray(weights, float) > 0)[:, None], x, 0.0)
    hinv = np.linalg.inv(x.T @ x)
    return hinv @ spectral_meat(x, r, dt, weights=weights, smooth_hz=smooth_hz) @ hinv


#: Band of the spectrum, as fractions of the Nyquist frequency, whose level
#: :func:`noise_floor` takes as a channel's white measurement noise: far above roll
#: dynamics (< 5 Hz) at any rate a record has (≥ 20 Hz).
FLOOR_BAND = (0.55, 0.95)


def noise_floor(x: np.ndarray, dt: float, band: tuple[float, float] = FLOOR_BAND) -> float:
    """Variance per sample of a channel's white measurement noise, from its spectrum's
    level in ``band`` (fractions of Nyquist): the median over that band of the averaged
    periodogram of up to 512 Hann-windowed segments of 256 samples spread over the
    record (mean removed each), σ² = ⟨|X(f)|²⟩ / Σw².  Signal in that band (vibration)
    counts as noise, so a bias estimated from it errs on the large side; noise filtered
    before sampling counts less than it is.
    """
    x = np.asarray(x, float)
    n, m = x.size, 256
    if n < 2 * m:
        return math.nan
    starts = np.linspace(0, n - m, min(512, n // m)).astype(np.int64)
    seg = x[starts[:, None] + np.arange(m)]
    seg -= seg.mean(axis=1, keepdims=True)
    w = np.hanning(m + 2)[1:-1]
    p = (np.abs(np.fft.rfft(seg * w, axis=1)) ** 2).mean(axis=0) / float(w @ w)
    f = np.arange(p.size) / m          # cycles per sample: Nyquist is 0.5
    sel = (f >= 0.5 * band[0]) & (f <= 0.5 * band[1])
    # a bin of the average is σ²·χ²_k/k, k = 2·segments: its median is (1 − 2/(9k))³·σ²
    k = 2.0 * starts.size
    return float(np.median(p[sel]) / (1.0 - 2.0 / (9.0 * k)) ** 3)


def white_spectra(rng: np.random.Generator, n: int, count: int) -> np.ndarray:
    """The transforms (count, nf//2 + 1) of ``count`` white unit-variance series of the
    fast FFT length nf ≥ n that :func:`like_residual` shapes (drawn from ``rng`` in its
    order: its ``white``, shared by callers that draw the same noise)."""
    import scipy.fft

    nf = scipy.fft.next_fast_len(max(int(n), 1), real=True)
    return np.array([scipy.fft.rfft(rng.standard_normal(nf)) for _ in range(int(count))])


def like_residual(r: np.ndarray, dt: float, rng: np.random.Generator | None, *,
                  known: Callable[[np.ndarray], np.ndarray] | None = None,
                  smooth_hz: float = SMOOTH_HZ, count: int | None = None,
                  white: np.ndarray | None = None) -> np.ndarray:
    """A Gaussian series of ``r``'s length whose spectrum is ``r``'s periodogram (mean
    removed) smoothed over ±``smooth_hz`` (Daniell, as :func:`spectral_meat`): white
    noise shaped in the frequency domain, n_k = IDFT(W_f·√Ŝ(f)) — the frequency-domain
    parametric bootstrap of a stationary series (Hurvich & Zeger 1987; Dahlhaus & Janas
    1996, Ann. Statist. 24, §2), or phase-randomised surrogate data with a smoothed
    amplitude (Theiler et al. 1992, Physica D 58).  Its variance is r's (up to the
    smoothing); a residual correlated over the roll time scale gives noise correlated
    over it, which a noise floor measured far above the roll band cannot show.

    ``known(f)`` [f in Hz]: a part of r's spectrum (variance per sample, the units of
    |R̂(f)|²/n: σ² for white noise of variance σ²) that is accounted for elsewhere and
    is taken out, Ŝ ← max(Ŝ − known, 0) — e.g. the response to an input's noise that
    the caller adds to that input itself.  ``count``: that many independent series,
    (count, n), from one spectrum estimate.  ``white``: their white noise's transforms
    (:func:`white_spectra` of ``rng``, n, count: the same numbers), else drawn here.
    """
    import scipy.fft

    r = np.asarray(r, float)
    n = r.size
    # on a fast FFT length nf ≥ n (zero-padded periodogram; the noise is made nf long
    # and cut to n): a record's length is often a large prime times a few
    nf = scipy.fft.next_fast_len(max(n, 1), real=True)
    per = np.abs(scipy.fft.rfft(r - r.mean(), nf)) ** 2 / max(n, 1)
    m = max(1, int(round(smooth_hz * nf * dt)))
    m = min(m, per.size - 2) if per.size > 2 else 0
    if m > 0:
        ext = np.concatenate([per[1:m + 1][::-1], per, per[-m - 1:-1][::-1]])
        c = np.cumsum(np.concatenate([[0.0], ext]))
        per = (c[2 * m + 1:] - c[:-2 * m - 1]) / (2 * m + 1)
    if known is not None:
        per = np.maximum(per - known(scipy.fft.rfftfreq(nf, dt)), 0.0)
    per[0] = 0.0        # no offset: the mean was removed from r
    amp = np.sqrt(per)
    if white is None:
        if rng is None:
            raise ValueError("like_residual: give rng or white")
        white = white_spectra(rng, n, 1 if count is None else count)
    out = np.array([scipy.fft.irfft(wf * amp, nf)[:n] for wf in white])
    return out[0] if count is None else out


#: p-value below which :func:`input_correlation` says the model misses part of the
#: response.  Chosen on calibration seeds 1000-1007 of the coverage benchmark's cases: the
#: linear plant gave p ≥ 0.19, the simulator at 0.5 m/s² p ≥ 0.002, at 4 m/s² p < 10⁻¹⁰.
MODEL_ERROR_P = 1e-3


def input_correlation(u: np.ndarray, r: np.ndarray, dt: float, *,
                      weights: np.ndarray | None = None, lag_s: float = 2.0,
                      step_s: float = 0.05, segment_s: float = SEGMENT_S) -> dict[str, float]:
    """Is the residual correlated with the input?  (Ljung 1999, §16.6, residual analysis.)

    c = Σ_i r_i·u_{i−l} for lags l = 0, step, …, < lag_s, with its covariance under "r
    independent of u" from the residual's spectrum (as :func:`spectral_meat`), and
    χ² = cᵀ·cov⁻¹·c on the well-determined directions.  A fit makes r orthogonal to its
    sensitivities (filtered inputs), which only lowers χ²: the test is conservative.
    Returns ``{"chi2", "df", "p", "lag_s"}``.

    The lagged inputs are formed a segment at a time (:func:`spectral_meat_blocks`): a
    long record needs no (n × lags) matrix.  (The shortcut of one transform of u with the
    lags as phase factors, a Toeplitz covariance, was tried and dropped: it misses the
    windows' and the record's ends by a few samples per lag, which on a transient
    manoeuvre halved χ² in the nearly collinear lag directions.)
    """
    u = np.asarray(u, float)
    r = np.asarray(r, float)
    n = u.size
    keep = np.ones(n, bool) if weights is None else np.asarray(weights, float) > 0
    n_eff = int(keep.sum())
    if n_eff < 10:
        return {"chi2": math.nan, "df": 0, "p": math.nan, "lag_s": lag_s}
    uc = np.where(keep, u - float(np.mean(u[keep])), 0.0)
    rr = np.where(keep, r, 0.0)
    st = max(1, int(round(step_s / dt)))
    lags = np.arange(0, max(1, int(lag_s / dt)), st)
    lags = lags[lags < n]
    c = np.array([float(rr[lg:] @ uc[:n - lg]) for lg in lags])

    def block(a: int, b: int) -> tuple[Columns, np.ndarray]:
        def columns(j0: int, j1: int) -> np.ndarray:
            # x[i, j] = u_{i − lag_j} on the kept rows i of [a, b)
            x = np.zeros((b - a, j1 - j0))
            for j, lg in enumerate(lags[j0:j1]):
                lo = max(a - lg, 0)
                x[lo + lg - a:, j] = uc[lo:b - lg]
            x[~keep[a:b]] = 0.0
            return x

        return Columns((b - a, lags.size), columns), rr[a:b]

    # one segment while its lag columns are ≤ 16 MB (≤ 8.7 min at 100 Hz): segments cost
    # more transforms, and below that size memory is no concern
    seg = max(segment_s, (1 << 21) / lags.size * dt)
    if lags[0] == 0:
        cov = _lagged_meat(uc, keep, rr, lags, dt, n_eff, seg, block)
    else:
        cov = spectral_meat_blocks(block, n, lags.size, dt, n_eff=n_eff, segment_s=seg)
    return _chi2(c, cov, lag_s)


#: Above this many samples near the ends of the kept stretches (per segment) the meat of
#: :func:`_lagged_meat` is formed column by column instead (:func:`_meat_wide`).
_LAGGED_SPARSE_MAX = 1024


def _lagged_meat(uc: np.ndarray, keep: np.ndarray, rr: np.ndarray, lags: np.ndarray,
                 dt: float, n_eff: int, segment_s: float, block: Block,
                 smooth_hz: float = SMOOTH_HZ) -> np.ndarray:
    """:func:`spectral_meat_blocks` of the lagged inputs x_j[a] = keep_a·u_{a − l_j} (u
    zero before the record and where not kept; ``lags`` from 0) with residual ``rr``, the
    same sum formed from a few transforms per segment instead of one per lag.

    In a segment [A, B) with window W (a sine, or none), the meat is
    Σ_{a,b} x_i[a]·x_j[b]·Γ(a − b), Γ the residual's lag-window covariance (the inverse
    transform of the weights).  A column is x_j[a] = W(a)·κ(a)·u(a − l_j), κ the kept
    rows of the segment.  Where every lag's row is kept (κ_c(a') = Π_l κ(a' + l) = 1)
    the column is a shifted copy of one series, and the sine's addition theorem
    W(a' + l) = S(a')·cos θl + C(a')·sin θl splits the window:
    x_j[a] = cos θl_j·P(a − l_j) + sin θl_j·Q(a − l_j) + s_j[a], P = u·S·κ_c,
    Q = u·C·κ_c, and s_j is non-zero only within the longest lag of the ends of the kept
    stretches.  Then every product is a correlation of P, Q, s with Γ: P with P, P with
    Q, Q with Q at the lag differences (three inverse transforms), P and Q with the s
    (two), s with s on their few samples (Γ itself, one) — eight transforms per segment
    for any number of lags, against one per lag, and no products over frequencies.  The
    same sum in another order: equal to rounding (``tests/test_memory_layout.py``).
    Segments with many kept-stretch ends (> :data:`_LAGGED_SPARSE_MAX` samples in s)
    take the column-by-column form."""
    import scipy.fft

    n, p = uc.size, lags.size
    nseg, nf = _plan(n, dt, segment_s)
    w = _spectrum_weights(lambda a, b: (None, rr[a:b]), n, n_eff, dt, smooth_hz, nseg, nf)
    # w holds the half spectrum's multiplicities and 1/nf: the spectrum itself
    mult = np.full(w.size, 2.0)
    mult[0] = 1.0
    if nf % 2 == 0:
        mult[-1] = 1.0
    spec = w * (nf / mult)
    gam = scipy.fft.irfft(spec, nf)                  # Γ(l) at l mod nf
    d = (lags[:, None] - lags[None, :])              # l_i − l_j
    meat = np.zeros((p, p))
    hop = nseg // 2
    windowed = n > nseg
    starts = range(-hop, n, hop) if windowed else [0]
    theta = np.pi / (2 * hop) if windowed else 0.0
    cl, sl = np.cos(theta * lags), np.sin(theta * lags)
    if windowed:
        # the window's two parts over a whole segment (a segment is a slice of them)
        ph = theta * (np.arange(2 * hop) + 0.5)
        base_s, base_c = np.sin(ph), np.cos(ph)
    for s0 in starts:
        a0, b0 = max(s0, 0), min(s0 + 2 * hop, n) if windowed else n
        if b0 <= a0:
            continue
        m = b0 - a0
        kap = keep[a0:b0]
        # κ_c over the segment: every lag's row kept
        kc = kap.copy()
        for lg in lags[1:]:
            kc[:m - lg] &= kap[lg:]
            kc[max(m - lg, 0):] = False
        ucs = uc[a0:b0]
        if windowed:
            wa = base_s[a0 - s0:b0 - s0]
            pp, qq = ucs * wa * kc, ucs * base_c[a0 - s0:b0 - s0] * kc
        else:
            wa = None
            pp, qq = ucs * kc, None
        # the rest of each column: where its row is kept but not every lag's (the row
        # t of column l is dense where κ_c(t − l)); candidates: rows dense for no lag
        alld = kap.copy()
        for lg in lags[1:]:
            alld[lg:] &= kc[:m - lg]
            alld[:min(lg, m)] = False
        alld[:m] &= kc
        cand = np.flatnonzero(kap & ~alld)
        idx_s, val_s = [], []
        for lg in lags:
            src = cand - lg
            dense = np.zeros(cand.size, bool)
            inside = src >= 0
            dense[inside] = kc[src[inside]]
            t_s = cand[~dense & (src + a0 >= 0)]
            v = uc[t_s + a0 - lg] * (1.0 if wa is None else wa[t_s])
            nz = v != 0.0
            idx_s.append(t_s[nz])
            val_s.append(v[nz])
        union = np.unique(np.concatenate(idx_s)) if idx_s else np.zeros(0, int)
        if union.size > _LAGGED_SPARSE_MAX:
            meat += _meat_wide(block(a0, b0)[0], wa, w, nf)
            continue
        fp = scipy.fft.rfft(pp, nf)
        sp_p = spec * fp
        t_pp = scipy.fft.irfft(sp_p * np.conj(fp), nf)
        h_p = scipy.fft.irfft(sp_p, nf)             # (P ∗ Γ) at positions mod nf
        if qq is not None:
            fq = scipy.fft.rfft(qq, nf)
            sp_q = spec * fq
            # T_FG(l_i − l_j) = Σ_t F_t·(G ∗ Γ)_{t + l_i − l_j}
            t_pq = scipy.fft.irfft(np.conj(fp) * sp_q, nf)
            t_qq = scipy.fft.irfft(sp_q * np.conj(fq), nf)
            h_q = scipy.fft.irfft(sp_q, nf)
            dd = (np.outer(cl, cl) * t_pp[d % nf] + np.outer(cl, sl) * t_pq[d % nf]
                  + np.outer(sl, cl) * t_pq[(-d) % nf] + np.outer(sl, sl) * t_qq[d % nf])
        else:
            dd = t_pp[d % nf]
        # dense column i with the rest of column j: Σ_b s_j[b]·(x_i^dense ∗ Γ)(b), all
        # columns' rests at once (their entries in column order)
        e = np.zeros((p, p))
        sizes = np.array([ix.size for ix in idx_s])
        if sizes.sum():
            t_all = np.concatenate(idx_s)
            pos = (t_all[None, :] - lags[:, None]) % nf              # b − l_i − A
            conv = cl[:, None] * h_p[pos]
            if qq is not None:
                conv += sl[:, None] * h_q[pos]
            conv *= np.concatenate(val_s)[None, :]
            has = np.flatnonzero(sizes)
            e[:, has] = np.add.reduceat(conv, np.cumsum(sizes)[has] - sizes[has], axis=1)
        ss = np.zeros((p, p))
        if union.size:
            rm = np.zeros((p, union.size))
            for j in range(p):
                rm[j, np.searchsorted(union, idx_s[j])] = val_s[j]
            g_u = gam[(union[:, None] - union[None, :]) % nf]
            ss = rm @ g_u @ rm.T
        meat += dd + e + e.T + ss
    return meat


def _chi2(c: np.ndarray, cov: np.ndarray, lag_s: float) -> dict[str, float]:
    import scipy.stats

    ev, vec = np.linalg.eigh(cov)
    ok = ev > ev.max() * 1e-10
    chi2 = float(((vec.T @ c)[ok] ** 2 / ev[ok]).sum())
    df = int(ok.sum())
    return {"chi2": chi2, "df": df, "p": float(scipy.stats.chi2.sf(chi2, df)), "lag_s": lag_s}
