"""Known-truth test plants for tests and benchmarks, independent of the estimators.

One generator, :func:`truth_drive`: a linear roll model driven by a continuous lateral
acceleration (by default shaped like the paper's identification drive: steering ramp,
steps, sine sweep 0.1–4 Hz), simulated on a grid ``oversample`` times finer than it is
sampled, so that what an estimator sees is the continuous plant between its samples and
not the discretisation any estimator assumes. The fine-grid simulation is the exact
first-order-hold solution for the piecewise-linear input on that grid (:mod:`rollid.lti`,
property-tested against ``scipy.signal.lsim``). The measurement can then carry white
noise, a constant bias, a skew between the channels and quantisation, each on its own.
:func:`linear_drive` is the noise-free special case kept for the many existing callers.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.signal

from . import lti
from .model import RollModel
from .record import InputError

__all__ = ["LinearDrive", "linear_drive", "paper_like_ay", "ramp_steps_sweep", "truth_drive"]


def paper_like_ay(t: np.ndarray, amplitude: float = 3.0) -> np.ndarray:
    """A smooth a_y,m [m/s²] like the paper's drive, scaled to ``t[-1]`` (100 s nominal).

    0–20 %: ramp up and back down; 20–40 %: steps smoothed by a 0.15 s lag
    (what a car's lateral response does to a steering step); 40–100 %: a linear
    sine sweep 0.1 → 4 Hz, faded in and out over 2 s.
    """
    t = np.asarray(t, dtype=float)
    dur = float(t[-1] - t[0]) if t.size > 1 else 1.0
    tau = (t - t[0]) / dur
    ay = np.zeros_like(t)
    # ramp: a triangle, rounded with a smoothstep so that ü stays bounded
    r = tau < 0.2
    x = tau[r] / 0.2
    tri = 1 - np.abs(2 * x - 1)
    ay[r] = amplitude * tri * tri * (3 - 2 * tri)
    # steps: levels held for 2.5 % of the drive each, through a first-order lag
    s = (tau >= 0.2) & (tau < 0.4)
    levels = np.array([1.0, -1.0, 0.5, -0.5, 1.0, 0.0, -1.0, 0.0])
    idx = np.minimum(((tau[s] - 0.2) / 0.025).astype(int), levels.size - 1)
    target = np.zeros_like(t)
    target[s] = amplitude * levels[idx]
    lag = 0.15
    dt = float(t[1] - t[0]) if t.size > 1 else 1.0
    decay = np.exp(-dt / lag)
    lagged = scipy.signal.lfilter([1 - decay], [1, -decay], target)
    ay[s] = lagged[s]
    # sweep: linear chirp with a fade-in; the last step's lag dies out underneath it
    w = tau >= 0.4
    ts = t[w] - t[w][0] if w.any() else t[w]
    tsw = ts[-1] if ts.size and ts[-1] > 0 else 1.0
    f0, f1 = 0.1, 4.0
    phase = 2 * np.pi * (f0 * ts + 0.5 * (f1 - f0) / tsw * ts * ts)
    fade = np.clip(ts / 2.0, 0, 1) * np.clip((tsw - ts) / 2.0, 0, 1)
    ay[w] = amplitude * np.sin(phase) * fade + lagged[w]
    return ay


def _smoothstep(t: np.ndarray, t0: float, width: float) -> np.ndarray:
    x = np.clip((t - t0) / width, 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(np.pi * x)


def ramp_steps_sweep(t: np.ndarray, duration: float = 100.0, amp: float = 3.0) -> np.ndarray:
    """a_y,m [m/s²] at times ``t`` (a closed form, any grid gives the same signal).

    The observer's test drive (SPEC §5, scaled to ``duration``): ramp to 4 m/s² and back,
    raised-cosine steps of ±amp, then a linear sweep 0.1-4 Hz of amplitude ``amp``.
    """
    t = np.asarray(t, dtype=float)
    s = duration / 100.0
    ay = 4.0 * np.clip((t - 2 * s) / (10 * s), 0, 1) - 4.0 * _smoothstep(t, 15 * s, s)
    for t0, da in ((20, amp), (25, -amp), (30, -amp), (35, amp)):
        ay += da * _smoothstep(t, t0 * s, 0.2)
    t1 = 40 * s
    tau = np.clip(t - t1, 0, None)
    phase = 2 * np.pi * (0.1 * tau + 0.5 * (4.0 - 0.1) / (duration - t1) * tau**2)
    ay += np.where(t >= t1, amp * np.sin(phase) * _smoothstep(t, t1, 1.0), 0.0)
    return ay


@dataclass(frozen=True)
class LinearDrive:
    """A simulated linear-plant drive: what the sensors give, and the truth behind it.

    ``ay`` and ``roll_rate`` are the measured channels (noise, bias, skew, quantisation
    as asked); ``roll_angle``, ``roll_rate_true``, ``roll_accel`` and ``ay_true`` are the
    true plant signals at the same instants ``t``.
    """

    t: np.ndarray
    ay: np.ndarray
    roll_angle: np.ndarray
    roll_rate: np.ndarray
    model: RollModel
    fs: float
    roll_rate_true: np.ndarray | None = None
    roll_accel: np.ndarray | None = None
    ay_true: np.ndarray | None = None


def _quantise(x: np.ndarray, q: float) -> np.ndarray:
    return x if q <= 0 else q * np.round(x / q)


def truth_drive(
    model: RollModel, fs: float = 100.0, duration: float = 100.0, *,
    ay: Callable[[np.ndarray], np.ndarray] | None = None, amplitude: float = 3.0,
    oversample: int = 16, straight: float = 0.0,
    noise_ay: float = 0.0, noise_rate: float = 0.0, bias_ay: float = 0.0,
    bias_rate: float = 0.0, skew: float = 0.0, quant_ay: float = 0.0,
    quant_rate: float = 0.0, seed: int | None = None,
) -> LinearDrive:
    """The continuous plant ``model`` sampled at ``fs`` [Hz] by imperfect sensors.

    ay : a_y,m [m/s²] as a function of time (vectorised), else :func:`paper_like_ay`
        of ``amplitude`` over ``duration``; ``straight`` [s] of a_y = 0 follow.
    oversample : fine simulation steps per output sample (the plant between samples).
    noise_ay, noise_rate : σ of white noise on a_y,m [m/s²] and the roll rate [rad/s].
    bias_ay, bias_rate : constant offsets [m/s², rad/s].
    skew : the a_y,m channel lags the roll rate by this much [s] (negative: leads); the
        fine grid is refined further so that it holds a whole number of fine steps.
    quant_ay, quant_rate : quantisation steps (round to nearest), 0 = none.
    seed : the noise generator's seed (noise needs one: the truth must be repeatable).
    """
    if (noise_ay or noise_rate) and seed is None:
        raise InputError("truth_drive: noise needs a seed")
    total = duration + straight
    n = int(round(total * fs)) + 1
    hf = 1.0 / (fs * oversample)
    lag = int(round(abs(skew) / hf)) if skew else 0
    if skew and abs(lag * hf - abs(skew)) > 1e-9 * max(abs(skew), hf):
        raise InputError(f"truth_drive: skew {skew!r} s is not a multiple of the fine step "
                         f"{hf!r} s; raise oversample")
    # fine grid, extended by the skew at the start so that the delayed channel exists
    pad = lag * (1 if skew > 0 else 0)
    nf = (n - 1) * oversample + 1 + pad
    tf = (np.arange(nf) - pad) * hf
    if ay is None:
        ayf = np.zeros(nf)
        on = (tf >= 0.0) & (tf <= duration)
        ayf[on] = paper_like_ay(tf[on], amplitude)
    else:
        ayf = np.asarray(ay(tf), dtype=float)
        ayf = np.where(tf <= duration, ayf, 0.0) if straight else ayf
    x = lti.simulate_foh(model.k1, model.k2, model.k, ayf, hf)
    sl = slice(pad, None, oversample)
    phi, phid, u_true = x[sl, 0].copy(), x[sl, 1].copy(), ayf[sl].copy()
    t = tf[sl].copy()
    # a_y,m read skew later than the roll rate: the value it had skew seconds before
    if skew > 0:
        u_meas = ayf[0:nf - pad:oversample].copy()
    elif skew < 0:
        u_meas = np.concatenate([ayf[lag::oversample], np.full(lag // oversample + 1,
                                                                 ayf[-1])])[:n]
    else:
        u_meas = u_true.copy()
    rate = phid.copy()
    if noise_ay or noise_rate:
        rng = np.random.default_rng(seed)
        u_meas = u_meas + noise_ay * rng.standard_normal(n)
        rate = rate + noise_rate * rng.standard_normal(n)
    u_meas = _quantise(u_meas + bias_ay, quant_ay)
    rate = _quantise(rate + bias_rate, quant_rate)
    accel = -model.k1 * phi - model.k2 * phid + model.k * u_true
    return LinearDrive(t=t, ay=u_meas, roll_angle=phi, roll_rate=rate, model=model, fs=fs,
                       roll_rate_true=phid, roll_accel=accel, ay_true=u_true)


def linear_drive(
    model: RollModel, fs: float = 100.0, duration: float = 100.0, amplitude: float = 3.0,
    oversample: int = 10, straight: float = 0.0,
) -> LinearDrive:
    """Noise-free :func:`truth_drive` of ``model`` on :func:`paper_like_ay` at ``fs`` [Hz].

    ``straight`` [s] of straight driving (a_y,m = 0) follow the drive.
    """
    return truth_drive(model, fs, duration, amplitude=amplitude, oversample=oversample,
                       straight=straight)
