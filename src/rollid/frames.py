"""Acceleration frames of the roll model (ground floor, beside :mod:`rollid.model`).

A chassis-fixed accelerometer reads a_y,m = a_y·cos φ + g·sin φ (the paper's input,
"body" frame); many INS output the gravity-compensated a_y ("road" frame).  With
small angles the same linear model holds for road-frame input with k1' = k1 − g·k,
and the roll gradient seen against road-frame a_y is K0' = k/(k1 − g·k) = K0/(1 − g·K0).
"""

from __future__ import annotations

import numpy as np

from .model import G, RollModel

__all__ = ["ay_body_to_road", "ay_road_to_body", "gradient_body_to_road",
           "gradient_road_to_body", "model_body_to_road", "model_road_to_body"]


def ay_road_to_body(ay_road: np.ndarray, roll_angle: np.ndarray | float,
                    bank: np.ndarray | float = 0.0) -> np.ndarray:
    """What a chassis-fixed sensor reads: a_y,m = a_y·cos φ_t + g·sin φ_t.

    φ_t = roll_angle + bank is the body's roll with respect to gravity (body roll
    on the road plus the road's bank; ISO 8855 signs).  Pitch is neglected
    (its effect is cos θ − 1, 0.1 % at 2.5°).
    """
    phi = np.asarray(roll_angle, float) + np.asarray(bank, float)
    return np.asarray(ay_road, float) * np.cos(phi) + G * np.sin(phi)


def ay_body_to_road(ay_body: np.ndarray, roll_angle: np.ndarray | float,
                    bank: np.ndarray | float = 0.0) -> np.ndarray:
    """Inverse of :func:`ay_road_to_body`: a_y = (a_y,m − g·sin φ_t)/cos φ_t."""
    phi = np.asarray(roll_angle, float) + np.asarray(bank, float)
    return (np.asarray(ay_body, float) - G * np.sin(phi)) / np.cos(phi)


def model_road_to_body(model: RollModel) -> RollModel:
    """The body-frame model (the paper's) from one identified on road-frame a_y.

    With a_y,m = a_y + g·φ (small angles), φ̈ = −k1·φ − k2·φ̇ + k·a_y,m becomes
    φ̈ = −(k1 − g·k)·φ − k2·φ̇ + k·a_y: same k2 and k, k1' = k1 − g·k.  So
    k1 = k1' + g·k.  Exact for the linear model; the small-angle error is
    (φ − sin φ)/φ ≈ φ²/6 (0.02 % at 2°).
    """
    return RollModel(k1=model.k1 + G * model.k, k2=model.k2, k=model.k)


def model_body_to_road(model: RollModel) -> RollModel:
    """Inverse of :func:`model_road_to_body`: k1' = k1 − g·k."""
    return RollModel(k1=model.k1 - G * model.k, k2=model.k2, k=model.k)


def gradient_road_to_body(gradient_road: float) -> float:
    """K0 = k/k1 from K0' = k/(k1 − g·k): 1/K0 = 1/K0' + g, K0 = K0'/(1 + g·K0')."""
    return gradient_road / (1.0 + G * gradient_road)


def gradient_body_to_road(gradient_body: float) -> float:
    """K0' = k/(k1 − g·k) = K0/(1 − g·K0) [rad per m/s²]."""
    return gradient_body / (1.0 - G * gradient_body)
