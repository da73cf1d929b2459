"""95 % intervals for every figure of a roll model, from the covariance of (k1, k2, k).

One definition for all methods: given an estimate θ̂ = (k1, k2, k) and its covariance
C, each figure f(θ) (eigenfrequency, damping ratio, roll gradient, gain and phase at
1 Hz) gets the first-order (delta-method) standard deviation √(∇fᵀ·C·∇f) and the
interval f(θ̂) ± z·sd, z = 1.959964 (two-sided 95 % of the normal distribution).
∇f is taken by central differences of the closed-form figure (its own
derivative is not worth a hand formula; the step is 10⁻⁶ relative).

Where C comes from is the method's business: the output-error fit's robust
(sandwich, Newey–West) covariance (:mod:`rollid.estimators.oe`), or an online
estimator's covariance scaled by its residual variance.  ``basis`` says which.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from .model import G, RollModel

__all__ = ["CI_KEYS", "Z95", "figure_values", "intervals", "road_to_body_covariance"]

#: Two-sided 95 % quantile of the standard normal distribution.
Z95 = 1.959963984540054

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


def intervals(model: RollModel, cov: np.ndarray, *, basis: str = "") -> dict[str, Any]:
    """``{"k1_ci95": [lo, hi], ..., "basis": basis}`` for a body-frame model and the
    covariance of its (k1, k2, k); ``sd`` holds the standard deviations."""
    cov = np.asarray(cov, float)
    theta = np.array([model.k1, model.k2, model.k])
    out: dict[str, Any] = {}
    sds: dict[str, float] = {}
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
        out[f"{key}_ci95"] = [val - Z95 * sd, val + Z95 * sd]
    out["sd"] = sds
    out["basis"] = basis
    return out
