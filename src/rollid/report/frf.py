"""The frequency response estimated from the data itself (Welch H1), to check a model against.

Two ways to get at G_φ(s) = k/(s² + k2·s + k1) without any model:

* with a reference roll angle: H1 of φ over a_y,m;
* without one: H1 of φ̇ over d(a_y,m)/dt.  Multiplying input and output by s
  leaves the transfer unchanged, so this estimates the same G_φ from the
  measured signals alone (the coordinates of the paper's eq. 11).

The derivative is a plain central difference (``numpy.gradient``).  Its transfer
is j·sin(ωT)/T rather than jω, so the estimate is multiplied by sinc(ωT) to undo
that bias exactly (0.2 % at 1/10 of the sample rate and growing towards Nyquist).

H1 = P_xy / P_xx is unbiased by noise on the output; noise on the input biases
it low, which the coherence γ² = |P_xy|² / (P_xx·P_yy) flags.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.signal

from ..record import InputError, Record

__all__ = ["FrequencyResponseEstimate", "estimate_frf"]

#: Coherence above which an estimate point is drawn as trustworthy and used in fit figures.
COHERENCE_OK = 0.8


@dataclass(frozen=True, eq=False)
class FrequencyResponseEstimate:
    """A non-parametric estimate of G_φ(j·2πf) = φ/a_y,m.

    f : frequencies [Hz] (the zero bin is dropped).
    h : complex estimate [rad per m/s²].
    coherence : magnitude-squared coherence γ² [-] of the input/output pair used.
    kind : "roll_angle/ay" or "roll_rate/d(ay)/dt" (which signal pair it came from).
    nperseg : Welch segment length [samples]; resolution : f spacing [Hz];
    fs : sample rate of the record [Hz].
    """

    f: np.ndarray
    h: np.ndarray
    coherence: np.ndarray
    kind: str
    nperseg: int
    resolution: float
    fs: float

    @property
    def compare_band(self) -> tuple[float, float]:
        """Default band [Hz] of :meth:`compare`: up to fs/20, at most 10 Hz.

        Above it, what a sampled record says about a continuous system depends on the
        hold and anti-alias filtering (a first-order hold alone costs sinc²(f/fs), 1 % at
        fs/20), so a model-vs-data difference there says nothing about the model.
        """
        return 0.0, min(self.fs / 20.0, 10.0)

    @property
    def label(self) -> str:
        """A short mathtext label for a legend."""
        if self.kind == "roll_angle/ay":
            return r"data: H1 of $\varphi / a_{y,m}$"
        return r"data: H1 of $\dot\varphi / \dot a_{y,m}$"

    def good(self, threshold: float = COHERENCE_OK) -> np.ndarray:
        """Mask of the points whose coherence reaches ``threshold``."""
        return self.coherence >= threshold

    def compare(
        self, model_h: np.ndarray, threshold: float = COHERENCE_OK,
        f_range: tuple[float, float] | None = None,
    ) -> dict[str, float]:
        """Median and max gain error [%] and phase error [deg] of a model where coherence is high.

        ``model_h`` is the model's response at ``self.f``; ``f_range`` [Hz] defaults to
        :attr:`compare_band`.  ``n_points`` = 0 (and the errors ``nan``) when no point
        qualifies.
        """
        lo, hi = self.compare_band if f_range is None else f_range
        sel = self.good(threshold) & (np.abs(model_h) > 0) & (self.f >= lo) & (self.f <= hi)
        if not sel.any():
            nan = math.nan
            return {"n_points": 0, "median_gain_err_pct": nan, "max_gain_err_pct": nan,
                    "median_phase_err_deg": nan, "max_phase_err_deg": nan}
        ratio = self.h[sel] / model_h[sel]
        gain_err = 100.0 * np.abs(np.abs(ratio) - 1.0)
        phase_err = np.abs(np.degrees(np.angle(ratio)))
        return {"n_points": int(sel.sum()),
                "median_gain_err_pct": float(np.median(gain_err)),
                "max_gain_err_pct": float(np.max(gain_err)),
                "median_phase_err_deg": float(np.median(phase_err)),
                "max_phase_err_deg": float(np.max(phase_err))}


def default_nperseg(n: int) -> int:
    """Welch segment length: the largest power of two ≤ n/4.

    Four segments' worth of data with 50 % overlap gives seven averages, enough
    for a usable coherence, while a 100 s drive at 100 Hz still resolves 0.05 Hz
    (the paper's Bode plot starts at 0.1 rad/s ≈ 0.016 Hz; lower needs a longer drive).
    """
    return max(16, 2 ** int(math.floor(math.log2(max(n // 4, 16)))))


def estimate_frf(
    record: Record, *, nperseg: int | None = None, use_reference: bool | None = None
) -> FrequencyResponseEstimate:
    """Welch H1 estimate of φ/a_y,m from ``record``.

    ``use_reference`` None picks the roll-angle pair when the record has a
    reference roll angle and the roll-rate/d(a_y)/dt pair otherwise; True or
    False forces one (True without a reference raises ``ValueError``).
    """
    if use_reference is None:
        use_reference = record.roll_angle is not None
    if use_reference and record.roll_angle is None:
        raise InputError(f"{record.source}: no reference roll angle for the H1 estimate")
    n = record.n
    nper = default_nperseg(n) if nperseg is None else int(nperseg)
    nper = min(nper, n)
    fs = record.fs
    if use_reference:
        x, y, kind = record.ay, record.roll_angle, "roll_angle/ay"
    else:
        x = np.gradient(record.ay, record.dt)
        y, kind = record.roll_rate, "roll_rate/d(ay)/dt"
    kw = dict(fs=fs, window="hann", nperseg=nper, noverlap=nper // 2, detrend="constant")
    f, pxy = scipy.signal.csd(x, y, **kw)
    _, pxx = scipy.signal.welch(x, **kw)
    _, pyy = scipy.signal.welch(y, **kw)
    f, pxy, pxx, pyy = f[1:], pxy[1:], pxx[1:], pyy[1:]
    with np.errstate(divide="ignore", invalid="ignore"):
        h = pxy / pxx
        coh = np.abs(pxy) ** 2 / (pxx * pyy)
    coh = np.nan_to_num(np.clip(coh, 0.0, 1.0), nan=0.0)
    if not use_reference:
        # np.sinc(x) = sin(πx)/(πx); with x = ωT/π = 2f/fs it is sin(ωT)/(ωT).
        h = h * np.sinc(2.0 * f / fs)
    return FrequencyResponseEstimate(f=f, h=h, coherence=coh, kind=kind, nperseg=nper,
                                     resolution=float(fs / nper), fs=float(fs))
