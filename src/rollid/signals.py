"""Ground-floor signal helpers: band-pass, time shift, delay, spectra, folds.

Pure functions of arrays, beside :mod:`rollid.model` and :mod:`rollid.record` on the
ground floor: they import nothing of rollid but the record's checks, and every module
above (fits, preprocess, identifiability, roll_angle, identify) takes them from here.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numba as nb
import numpy as np
import scipy.interpolate
import scipy.signal

from .record import check_signal

__all__ = ["ANTIALIAS_PASS", "ANTIALIAS_STOP_DB", "Spectra", "antialias_taps",
           "apparent_delay", "bandpass", "butter", "blocked_folds", "coherent_shares", "decimate",
           "decimation_factor", "dominant_tone", "integrate", "interleaved_folds",
           "mean_frequencies", "mean_frequency", "pair_mean_frequencies", "sample_rate",
           "shift", "tone_of", "tone_signal", "transforms", "welch_nperseg", "welch_spectra"]


# -- decimation: the one anti-alias filter of the analysis view --------------------------

#: Passband edge of the anti-alias filter as a share of the *output* rate: flat (ripple
#: < 1e-4) up to 0.2·fs_out (20 Hz at 100 Hz), ANTIALIAS_STOP_DB down from the output
#: Nyquist frequency 0.5·fs_out on, so nothing aliases into the output's band.
ANTIALIAS_PASS = 0.2
ANTIALIAS_STOP_DB = 80.0


def decimation_factor(fs: float, max_fs: float) -> int:
    """``max(1, floor(fs / max_fs))``: the integer factor that brings ``fs`` to at most
    ``max_fs`` (e.g. 1 kHz → q = 10 for 100 Hz; 250 Hz → q = 2, 125 Hz); the output rate
    fs/q lies in [max_fs, 2·max_fs) when fs ≥ max_fs, and a record at or below ``max_fs``
    is left as it is (q = 1)."""
    if not (fs > 0 and max_fs > 0):
        raise ValueError(f"decimation_factor: rates must be positive, got {fs!r}, {max_fs!r}")
    return max(1, int(fs // max_fs))


def antialias_taps(q: int) -> np.ndarray:
    """The symmetric low-pass FIR (2·L + 1 taps, L = half-length) of :func:`decimate` by ``q``.

    Kaiser-windowed sinc with its −6 dB point midway between the passband edge
    ``ANTIALIAS_PASS``·fs_out and the output Nyquist frequency, β and length from Kaiser's
    formulas for ``ANTIALIAS_STOP_DB`` (about 17·q taps: 181 for q = 10).  Normalised to a
    DC gain of exactly 1 (pure numpy).
    """
    return _taps(int(q)).copy()


@functools.lru_cache(maxsize=16)
def _taps(q: int) -> np.ndarray:
    """:func:`antialias_taps`, designed once per factor (read-only): a design costs
    ~0.1 ms, as much as decimating a 20 000-sample chunk, and a streaming caller
    decimates chunk after chunk."""
    if q < 1:
        raise ValueError(f"decimate: q must be an integer >= 1, got {q!r}")
    if q == 1:
        return _frozen_copy(np.ones(1))
    a = ANTIALIAS_STOP_DB
    # transition width in rad/sample of the input rate: from ANTIALIAS_PASS·fs_out to 0.5·fs_out
    width = 2.0 * math.pi * (0.5 - ANTIALIAS_PASS) / q
    n = int(math.ceil((a - 7.95) / (2.285 * width))) + 1
    half = (n + 1) // 2
    beta = 0.1102 * (a - 8.7) if a > 50 else 0.5842 * (a - 21) ** 0.4 + 0.07886 * (a - 21)
    fc = 0.5 * (ANTIALIAS_PASS + 0.5) / q           # cut-off in cycles per input sample
    k = np.arange(-half, half + 1, dtype=float)
    h = 2.0 * fc * np.sinc(2.0 * fc * k) * np.kaiser(2 * half + 1, beta)
    return _frozen_copy(h / h.sum())


def _frozen_copy(a: np.ndarray) -> np.ndarray:
    a = np.array(a)
    a.flags.writeable = False
    return a


@nb.njit(cache=True)
def _fir_down(buf, left, h, q, m):  # pragma: no cover - compiled
    """y[j] = Σ_k h[k]·b[j·q + k] for j < m, the symmetric taps folded (h[k] = h[2L − k]),
    where b is ``buf`` after ``left`` copies of its first sample and followed by copies of
    its last one (the held ends, read in place: no padded copy of the record is made).
    Only the kept outputs are computed, each summed in the same order whatever the
    chunking (so chunked and whole-record outputs are bit-identical)."""
    half = h.size // 2
    n = buf.size
    y = np.empty(m)
    for j in range(m):
        o = j * q - left
        if o >= 0 and o + 2 * half < n:
            acc = h[half] * buf[o + half]
            for k in range(half):
                acc += h[k] * (buf[o + k] + buf[o + 2 * half - k])
        else:
            acc = h[half] * buf[min(max(o + half, 0), n - 1)]
            for k in range(half):
                acc += h[k] * (buf[min(max(o + k, 0), n - 1)]
                               + buf[min(max(o + 2 * half - k, 0), n - 1)])
        y[j] = acc
    return y


_STATE_HEADER = 3   # zf = [q, L, started (0/1), buffered input, left padding included ...]


def decimate(x: np.ndarray | None, q: int, zi: np.ndarray | None = None, *,
             final: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Anti-alias filter and keep every ``q``-th sample: ``y, zf = decimate(x, q, zi)``.

    The single decimation of rollid's analysis view: apply it equally to a_y, the roll
    rate and the reference roll angle, and the LTI relation between them is kept (the
    same linear filter on input and output of a linear system commutes with it).
    Zero phase: output ``y[j]`` is the filtered signal at input sample ``j·q`` (the view's
    time base is ``t[0] + j·q·dt``); ``ceil(n/q)`` outputs for ``n`` inputs.  The filter is
    :func:`antialias_taps` (symmetric FIR, flat to 0.2·fs_out, 80 dB from 0.5·fs_out);
    beyond the record's ends its first and last samples are held.  ``q == 1`` returns
    the input unchanged (no filter).

    Streaming like ``scipy.signal.lfilter``: ``zi=None`` starts a record; pass the
    returned ``zf`` with the next chunk and ``final=False`` on every chunk but the last
    (``x`` may be ``None`` or empty).  A zero-phase filter needs L = len(taps)//2 input
    samples after an output's centre, so a chunk's last outputs come with the next chunk
    (or the final call); the concatenated outputs of any chunking are bit-identical to
    one call on the whole record (one compiled loop, the same sums in the same order).
    The state is a small float64 array (it pickles; at most 2·L + q + 3 values).
    """
    q = int(q)
    h = _taps(q)
    half = h.size // 2
    x = np.zeros(0) if x is None else np.asarray(x, dtype=float)
    if x.ndim != 1:
        raise ValueError(f"decimate: x must be one-dimensional, got shape {x.shape}")
    if zi is None:
        started, buf = False, np.zeros(0)
    else:
        zi = np.asarray(zi, dtype=float)
        if zi.size < _STATE_HEADER or int(zi[0]) != q or int(zi[1]) != half:
            raise ValueError(f"decimate: zi is not a state of decimate(..., q={q})")
        started, buf = bool(zi[2]), zi[_STATE_HEADER:]
    if q == 1:
        return x.copy(), np.array([1.0, 0.0, 1.0 if started or x.size else 0.0])
    # the filter reads b = [L × first sample (record start)] + buf + x [+ L × last sample
    # (record end)]; the held ends are not copied in (a 1 h record at 1 kHz is 29 MB)
    left = 0
    tail = None
    if x.size:
        if started and buf.size:
            # b = buffered tail + x, read in two parts (no copy of the chunk): the outputs
            # whose window starts in the tail (a few) from the tail and x's first samples,
            # the others from x itself
            tail, buf = buf, np.ascontiguousarray(x)
        elif not started:
            buf, left = np.ascontiguousarray(x), half
        else:
            buf = np.ascontiguousarray(x)
        started = True
    t_n = 0 if tail is None else tail.size
    size = left + t_n + buf.size + (half if final and started else 0)
    m = (size - h.size) // q + 1 if size >= h.size else 0
    if not m:
        y = np.zeros(0)
    elif tail is None:
        y = _fir_down(np.ascontiguousarray(buf), left, h, q, m)
    else:
        j1 = min(m, -(-t_n // q))                   # outputs starting in the tail
        head = np.concatenate([tail, buf[:2 * half + q]])
        y = np.concatenate([_fir_down(head, 0, h, q, j1),
                            _fir_down(buf, t_n - j1 * q, h, q, m - j1)])
    if final:
        rest = np.zeros(0)
    elif tail is not None:
        rest = buf[m * q - t_n:] if m * q >= t_n else np.concatenate([tail[m * q:], buf])
    elif m * q >= left:
        rest = buf[m * q - left:]
    else:
        rest = np.concatenate([np.full(left - m * q, buf[0]), buf])
    zf = np.concatenate([[float(q), float(half), 1.0 if started and not final else 0.0],
                         rest])
    return y, zf


def sample_rate(t: np.ndarray) -> float:
    """Sample rate [Hz] of a uniform time base."""
    return 1.0 / float((t[-1] - t[0]) / (t.size - 1))


@functools.lru_cache(maxsize=256)
def _butter(order: int, wn: float | tuple[float, float], btype: str, fs: float, output: str
            ) -> tuple[np.ndarray, ...]:
    got = scipy.signal.butter(order, list(wn) if isinstance(wn, tuple) else wn, btype, fs=fs,
                              output=output)
    return tuple(got) if output == "ba" else (got,)


def butter(order: int, wn: float | tuple[float, float], btype: str = "lowpass", *,
           fs: float, output: str = "sos") -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """``scipy.signal.butter(order, wn, btype, fs=fs, output=output)`` (``output`` "sos"
    or "ba"), each design made once per process: a design costs ~1.5 ms CPU and an
    identify asks for the same few dozens of times (estimators built per fold and per
    bootstrap refit, band-passes of the checks).  The same arrays as scipy's, as fresh
    copies (callers may keep or change them)."""
    if output not in ("sos", "ba"):
        raise ValueError(f"butter: output must be 'sos' or 'ba', got {output!r}")
    key = (float(wn[0]), float(wn[1])) if isinstance(wn, tuple | list) else float(wn)
    got = [a.copy() for a in _butter(int(order), key, btype, float(fs), output)]
    return got[0] if output == "sos" else (got[0], got[1])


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
        sos = butter(order, (lo, hi), "bandpass", fs=fs)
    elif lo:
        sos = butter(order, lo, "highpass", fs=fs)
    elif hi:
        sos = butter(order, hi, "lowpass", fs=fs)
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
    return _weighted_mean_frequency(np.abs(np.fft.rfft(x)) ** 2, x.size, fs)


def _weighted_mean_frequency(p: np.ndarray, n: int, fs: float) -> float:
    f = np.fft.rfftfreq(n, 1.0 / fs)
    tot = float(p.sum())
    return float((f * p).sum() / tot) if tot > 0 else math.nan


def mean_frequencies(a: np.ndarray, b: np.ndarray, fs: float) -> tuple[float, float]:
    """(:func:`mean_frequency` of a, of b) for two real signals of one length, from one
    complex transform Z = F(a + i·b) (:func:`pair_mean_frequencies`)."""
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    if a.size != b.size:
        raise ValueError(f"mean_frequencies: lengths differ ({a.size}, {b.size})")
    return pair_mean_frequencies(np.fft.fft(a + 1j * b), fs)


def pair_mean_frequencies(z: np.ndarray, fs: float) -> tuple[float, float]:
    """(:func:`mean_frequency` of a, of b) from Z = F(a + i·b) of two real signals:
    A_k = (Z_k + Z*_{n−k})/2, B_k = (Z_k − Z*_{n−k})/2i (equal to two real transforms to
    rounding).  At a length with a large prime factor (a 1 h view: 360 001 = 157·2293)
    numpy's transform is a Bluestein one and a complex one costs what a real one does."""
    n = z.size
    k = np.arange(n // 2 + 1)
    zk, zc = z[k], np.conj(z[(n - k) % n])
    pa = np.abs(0.5 * (zk + zc)) ** 2
    pb = np.abs(0.5 * (zk - zc)) ** 2
    return _weighted_mean_frequency(pa, n, fs), _weighted_mean_frequency(pb, n, fs)


def transforms(rows: list[np.ndarray]) -> np.ndarray:
    """``numpy.fft.fft`` of equal-length complex signals in one call (a row each): numpy
    plans a transform once per call, and at a Bluestein length (a large prime factor)
    the plan costs about half a transform (1 h view: two rows 85 ms, one 65 ms)."""
    return np.fft.fft(np.stack(rows), axis=1)


class Spectra(NamedTuple):
    """Welch auto and cross spectral densities of an input u and an output y."""

    f: np.ndarray
    puu: np.ndarray
    pyy: np.ndarray
    puy: np.ndarray

    @property
    def coherence(self) -> np.ndarray:
        """γ²(f) = |S_uy|²/(S_uu·S_yy); 0 where there is no power at all."""
        with np.errstate(invalid="ignore", divide="ignore"):
            coh = np.abs(self.puy) ** 2 / (self.puu * self.pyy)
        return np.nan_to_num(coh, nan=0.0, posinf=0.0)


def welch_nperseg(n: int, fs: float) -> int:
    """Segment length of the coherence estimate: a quarter of the record, 64 to 4 s."""
    return int(min(max(64, n // 4), 4 * fs))


def welch_spectra(u: np.ndarray, y: np.ndarray, fs: float, nperseg: int | None = None
                  ) -> Spectra:
    """Welch's averaged periodograms of u, y and their cross spectrum (one-sided densities).

    As ``scipy.signal.welch``/``csd`` with their defaults (periodic Hann window, half
    overlap, each segment's mean removed, density scaling), in one pass of numpy FFTs:
    the segments are strided views, not copies, and u and y share them.
    """
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    nper = welch_nperseg(u.size, fs) if nperseg is None else int(nperseg)
    nper = min(nper, u.size)
    step = nper - nper // 2
    win = 0.5 - 0.5 * np.cos(2.0 * np.pi * np.arange(nper) / nper)   # periodic Hann
    scale = 1.0 / (fs * float(win @ win))
    segs = []
    for x in (u, y):
        fr = np.lib.stride_tricks.sliding_window_view(x, nper)[::step]
        fr = (fr - fr.mean(axis=1, keepdims=True)) * win
        segs.append(np.fft.rfft(fr, axis=1))
    fu, fy = segs
    puu = np.mean(fu.real ** 2 + fu.imag ** 2, axis=0) * scale
    pyy = np.mean(fy.real ** 2 + fy.imag ** 2, axis=0) * scale
    puy = np.mean(np.conj(fu) * fy, axis=0) * scale
    # one-sided: every bin but DC (and Nyquist for an even length) counts twice
    last = None if nper % 2 else -1
    for p in (puu, pyy, puy):
        p[1:last] *= 2.0
    return Spectra(np.fft.rfftfreq(nper, 1.0 / fs), puu, pyy, puy)


def coherent_shares(ay: np.ndarray, rr: np.ndarray, fs: float, f_edge: float,
                    band: tuple[float, float], spectra: Spectra | None = None
                    ) -> tuple[float, float, float]:
    """(share of coherent a_y power at f ≥ f_edge, mean coherence below, above), Welch.

    Coherence γ²(f) = |S_uy|²/(S_uu·S_yy); a_y sensor noise is incoherent and does not
    count (Bendat & Piersol, *Random Data*, ch. 9).  ``spectra``: :func:`welch_spectra`
    of (ay, rr) computed once for several edges.
    """
    sp = welch_spectra(ay, rr, fs) if spectra is None else spectra
    f, paa = sp.f, sp.puu
    # a band with no power at all (noise-free straight driving) is not coherent
    coh = sp.coherence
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
    return tone_of(np.fft.fft(tone_signal(u, y)), fs, band, width)


def tone_signal(u: np.ndarray, y: np.ndarray) -> np.ndarray:
    """What :func:`dominant_tone` transforms: u·w + i·y·w (means removed, Hann window w)."""
    u = np.asarray(u, float) - np.mean(u)
    y = np.asarray(y, float) - np.mean(y)
    w = np.hanning(u.size)
    return u * w + 1j * (y * w)


def tone_of(z: np.ndarray, fs: float, band: tuple[float, float], width: float = 0.2
            ) -> tuple[float, float, complex]:
    """:func:`dominant_tone` from the transform ``z`` of :func:`tone_signal`."""
    n = z.size
    # both real transforms from one complex one, Z = F(u·w + i·y·w): U_k = (Z_k + Z*_{n−k})/2,
    # Y_k = (Z_k − Z*_{n−k})/2i, in the band only (equal to rounding; numpy's complex
    # transform costs what one real one does at 360 001 samples, and keeps no plan)
    f = np.fft.rfftfreq(n, 1.0 / fs)
    k = np.flatnonzero((f >= band[0]) & (f <= band[1]))
    zk, zc = z[k], np.conj(z[(n - k) % n])
    U, Y = 0.5 * (zk + zc), -0.5j * (zk - zc)
    p = np.abs(U) ** 2
    if not k.size or not float(p.sum()) > 0:
        return math.nan, 0.0, complex(math.nan)
    f0 = float(f[k[int(np.argmax(p))]])
    near = np.abs(f[k] - f0) <= width * f0
    share = float(p[near].sum() / p.sum())
    h = complex(np.sum(Y[near] * np.conj(U[near])) / np.sum(p[near]))
    return f0, share, h
