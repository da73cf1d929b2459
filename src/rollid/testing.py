"""Known-truth test plants for tests and benchmarks.

A linear roll model driven by a lateral acceleration shaped like the paper's
identification drive (steering ramp, then steps, then a sine sweep 0.1–4 Hz),
simulated on a grid ten times finer than the output rate so that the sampled
signals are the continuous solution, not the discretisation being tested.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.signal

from .model import RollModel

__all__ = ["LinearDrive", "paper_like_ay", "linear_drive"]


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


@dataclass(frozen=True)
class LinearDrive:
    """A simulated linear-plant drive: time, inputs, true outputs, the plant."""

    t: np.ndarray
    ay: np.ndarray
    roll_angle: np.ndarray
    roll_rate: np.ndarray
    model: RollModel
    fs: float


def linear_drive(
    model: RollModel, fs: float = 100.0, duration: float = 100.0, amplitude: float = 3.0,
    oversample: int = 10, straight: float = 0.0,
) -> LinearDrive:
    """Simulate ``model`` on :func:`paper_like_ay` and sample it at ``fs`` [Hz].

    ``straight`` [s] of straight driving (a_y,m = 0) follow the drive.
    """
    n = int(round((duration + straight) * fs)) + 1
    nf = (n - 1) * oversample + 1
    tf = np.linspace(0.0, duration + straight, nf)
    drive = tf <= duration
    ayf = np.zeros_like(tf)
    ayf[drive] = paper_like_ay(tf[drive], amplitude)
    phi, phid = model.simulate(ayf, tf[1] - tf[0])
    sl = slice(None, None, oversample)
    return LinearDrive(t=tf[sl].copy(), ay=ayf[sl].copy(), roll_angle=phi[sl].copy(),
                       roll_rate=phid[sl].copy(), model=model, fs=fs)
