"""Ground-floor signal helpers: band-pass, time shift, delay, spectra, folds.

Pure functions of arrays, beside :mod:`rollid.model` and :mod:`rollid.record` on the
ground floor: they import nothing of rollid but the record's checks, and every module
above (fits, preprocess, identifiability, roll_angle, identify) takes them from here.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.interpolate
import scipy.signal

from .record import check_signal

__all__ = ["apparent_delay", "bandpass", "blocked_folds", "coherent_shares", "dominant_tone",
           "integrate", "interleaved_folds", "mean_frequency", "sample_rate", "shift"]


def sample_rate(t: np.ndarray) -> float:
    """Sample rate [Hz] of a uniform time base."""
    return 1.0 / float((t[-1] - t[0]) / (t.size - 1))


def bandpass(x: np.ndarray, fs: float, lo: float | None, hi: float | None,
             order: int = 2) -> np.ndarray:
    """Zero-phase Butterworth band-pass (``lo`` or ``hi`` may be ``None``).

    ``scipy.signal.sosfiltfilt``: the same filter applied to input and output of
    a linear system leaves the input-output relation intact (LTI operators
    commute), which is why every analysis here filters a_y and roll rate alike.
    Zero phase matters: a causal filter would add its own delay to the skew.
    ``hi`` is clipped to 0.45·fs.
    """
    x = np.asarray(x, dtype=float)
    nyq = 0.5 * fs
    if hi is not None and hi >= 0.9 * nyq:
        hi = 0.9 * nyq
    if lo and hi:
        sos = scipy.signal.butter(order, [lo, hi], "bandpass", fs=fs, output="sos")
    elif lo:
        sos = scipy.signal.butter(order, lo, "highpass", fs=fs, output="sos")
    elif hi:
        sos = scipy.signal.butter(order, hi, "lowpass", fs=fs, output="sos")
    else:
        return x.copy()
    padlen = min(x.size - 1, 3 * (2 * sos.shape[0] + 1) * 10)
    return scipy.signal.sosfiltfilt(sos, x, padlen=padlen)


def shift(x: np.ndarray, dt: float, delay: float) -> np.ndarray:
    """The signal delayed by ``delay`` seconds: y(t) = x(t − delay).

    Sub-sample delays use a cubic spline through the samples (error O((ω·dt)⁴),
    0.01 % at 5 Hz and 100 Hz); outside the record the end values are held.
    A negative ``delay`` advances the signal.
    """
    x = check_signal(x, "x")
    if delay == 0.0:
        return np.array(x)
    n = x.size
    tq = np.arange(n) - delay / dt
    spline = scipy.interpolate.CubicSpline(np.arange(n), x, bc_type="natural")
    y = spline(np.clip(tq, 0, n - 1))
    return np.asarray(y, dtype=float)


def apparent_delay(u: np.ndarray, y: np.ndarray, fs: float, *, max_lag: float = 0.2) -> float:
    """Lag [s] at which ``y`` best matches ``u`` (cross-correlation peak, parabolic
    interpolation between samples).  Positive: ``y`` comes after ``u``."""
    u = np.asarray(u, float) - np.mean(u)
    y = np.asarray(y, float) - np.mean(y)
    m = int(math.ceil(max_lag * fs))
    n = u.size
    lags = np.arange(-m, m + 1)
    c = np.array([np.dot(u[max(0, -k):n - max(0, k)], y[max(0, k):n - max(0, -k)])
                  for k in lags])
    i = int(np.argmax(c))
    if 0 < i < c.size - 1:
        den = c[i - 1] - 2 * c[i] + c[i + 1]
        frac = 0.5 * (c[i - 1] - c[i + 1]) / den if den != 0 else 0.0
    else:
        frac = 0.0
    return float((lags[i] + frac) / fs)


def integrate(rate: np.ndarray, dt: float) -> np.ndarray:
    """Trapezoidal running integral, starting at 0."""
    return np.r_[0.0, np.cumsum(0.5 * (rate[1:] + rate[:-1]) * dt)]


def mean_frequency(x: np.ndarray, fs: float) -> float:
    """Power-weighted mean frequency [Hz] of x."""
    X = np.abs(np.fft.rfft(x)) ** 2
    f = np.fft.rfftfreq(x.size, 1.0 / fs)
    tot = float(X.sum())
    return float((f * X).sum() / tot) if tot > 0 else math.nan


def coherent_shares(ay: np.ndarray, rr: np.ndarray, fs: float, f_edge: float,
                    band: tuple[float, float]) -> tuple[float, float, float]:
    """(share of coherent a_y power at f ≥ f_edge, mean coherence below, above), Welch.

    Coherence γ²(f) = |S_uy|²/(S_uu·S_yy); a_y sensor noise is incoherent and does not
    count (Bendat & Piersol, *Random Data*, ch. 9).
    """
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


def interleaved_folds(n: int, fs: float, block: float) -> np.ndarray:
    """Fold index 0/1 per sample, alternating in blocks of ``block`` seconds.

    Interleaving (rather than halves) gives both folds the same mix of the
    manoeuvre: the first half of a frequency sweep alone is quasi-static.
    """
    nb = max(1, int(round(block * fs)))
    return (np.arange(n) // nb) % 2


def blocked_folds(n: int, k: int) -> list[tuple[int, int]]:
    """``k`` contiguous blocks [start, stop) covering ``n`` samples (blocked CV).

    A streaming estimator (RLS, observer) cannot skip samples inside its run, so its
    held-out test fits it on contiguous stretches and scores it on the block it never saw.
    """
    edges = np.linspace(0, n, k + 1).round().astype(int)
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:], strict=True)]


def dominant_tone(u: np.ndarray, y: np.ndarray, fs: float, band: tuple[float, float],
                  width: float = 0.2) -> tuple[float, float, complex]:
    """(f0, share, H): the frequency [Hz] where ``u`` has most of its power in ``band``,
    the share of its in-band power within ±``width``·f0 of it, and the transfer y/u there
    (cross spectrum over auto spectrum of the whole record, Hann window)."""
    u = np.asarray(u, float) - np.mean(u)
    y = np.asarray(y, float) - np.mean(y)
    w = np.hanning(u.size)
    U, Y = np.fft.rfft(u * w), np.fft.rfft(y * w)
    f = np.fft.rfftfreq(u.size, 1.0 / fs)
    p = np.abs(U) ** 2
    inb = (f >= band[0]) & (f <= band[1])
    if not inb.any() or not float(p[inb].sum()) > 0:
        return math.nan, 0.0, complex(math.nan)
    i = int(np.flatnonzero(inb)[np.argmax(p[inb])])
    f0 = float(f[i])
    near = inb & (np.abs(f - f0) <= width * f0)
    share = float(p[near].sum() / p[inb].sum())
    h = complex(np.sum(Y[near] * np.conj(U[near])) / np.sum(p[near]))
    return f0, share, h
