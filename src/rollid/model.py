"""The linear roll model as a value.

Sprung mass rolling about the roll axis on a flat road (Tafner et al. 2012, eq. 6)::

    J_xs·φ̈ + d_e·φ̇ + c_e·φ = m_s·h_r·a_y,m

normalised (eq. 9) to ``k1 = c_e/J_xs`` [1/s²], ``k2 = d_e/J_xs`` [1/s] and
``k = m_s·h_r/J_xs`` [rad/m, i.e. rad/s² per m/s²]::

    φ̈ = −k1·φ − k2·φ̇ + k·a_y,m,       G_φ(s) = k / (s² + k2·s + k1)

A :class:`RollModel` answers what a vehicle-dynamics engineer reads off it:
eigenfrequency, damping ratio, roll gradient, frequency response, step
response characteristic values and, given the roll inertia J_xs (and sprung
mass m_s), the physical stiffness, damping and roll lever.  It is immutable,
hashable and pickles, so it can travel to a Dask worker or into an FMU export.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import scipy.optimize

from . import lti
from .errors import InputError

__all__ = ["G", "PhysicalParameters", "RollModel", "StepInfo"]

#: Standard gravity [m/s²], used for deg/g figures.
G = 9.80665


@dataclass(frozen=True)
class StepInfo:
    """Characteristic values of the roll-angle response to a step in a_y,m.

    response_time : time to first reach 90 % of the steady-state roll angle [s]
        (ISO 7401's response time, here for roll).
    peak_time : time of the first maximum [s]; ``nan`` when there is no overshoot.
    overshoot : (peak − final)/final, 0 when there is none.
    """

    response_time: float
    peak_time: float
    overshoot: float


@dataclass(frozen=True)
class PhysicalParameters:
    """Physical roll parameters recovered with a known roll inertia J_xs.

    c_e : roll stiffness [N·m/rad]; d_e : roll damping [N·m·s/rad];
    ms_hr : sprung mass × roll lever [kg·m]; h_r : roll lever (CoG above roll
    axis) [m], only when the sprung mass is known.
    """

    J_xs: float
    c_e: float
    d_e: float
    ms_hr: float
    h_r: float | None = None


@dataclass(frozen=True)
class RollModel:
    """Linear roll model ``φ̈ = −k1·φ − k2·φ̇ + k·a_y,m``.

    Parameters
    ----------
    k1 : c_e/J_xs [1/s²]
    k2 : d_e/J_xs [1/s]
    k : m_s·h_r/J_xs [rad/m]
    """

    k1: float
    k2: float
    k: float

    def __post_init__(self) -> None:
        for name in ("k1", "k2", "k"):
            val = getattr(self, name)
            if not math.isfinite(val):
                raise InputError(f"RollModel: {name} must be finite, got {val!r}")
            object.__setattr__(self, name, float(val))

    # -- characteristic values ------------------------------------------------
    @property
    def poles(self) -> np.ndarray:
        """Roots of s² + k2·s + k1 [1/s] (complex)."""
        return np.roots([1.0, self.k2, self.k1]).astype(complex)

    @property
    def is_stable(self) -> bool:
        """True when both poles lie in the open left half-plane (k1 > 0, k2 > 0)."""
        return self.k1 > 0 and self.k2 > 0

    @property
    def natural_frequency(self) -> float:
        """Undamped roll eigenfrequency ω_n = √k1 [rad/s] (nan if k1 ≤ 0)."""
        return math.sqrt(self.k1) if self.k1 > 0 else math.nan

    @property
    def natural_frequency_hz(self) -> float:
        """Undamped roll eigenfrequency f_n = √k1 / 2π [Hz]."""
        return self.natural_frequency / (2 * math.pi)

    @property
    def damping_ratio(self) -> float:
        """ζ = k2 / (2√k1) [-]."""
        return self.k2 / (2 * self.natural_frequency) if self.k1 > 0 else math.nan

    @property
    def roll_gradient(self) -> float:
        """Steady-state roll angle per lateral acceleration, k/k1 [rad per m/s²]."""
        return self.k / self.k1 if self.k1 != 0 else math.nan

    @property
    def roll_gradient_deg_per_g(self) -> float:
        """Roll gradient [deg/g]."""
        return math.degrees(self.roll_gradient) * G

    @property
    def roll_gradient_deg_per_ms2(self) -> float:
        """Roll gradient [deg per m/s²]."""
        return math.degrees(self.roll_gradient)

    # -- frequency and step response -----------------------------------------
    def frequency_response(self, f_hz: float | np.ndarray) -> np.ndarray:
        """G_φ(j·2πf) = φ/a_y,m [rad per m/s²] at the frequencies ``f_hz`` [Hz]."""
        s = 2j * np.pi * np.asarray(f_hz, dtype=float)
        return self.k / (s * s + self.k2 * s + self.k1)

    def gain_phase(self, f_hz: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Gain [rad per m/s²] and phase [deg, negative = lag] of φ/a_y,m at ``f_hz``."""
        h = self.frequency_response(f_hz)
        return np.abs(h), np.degrees(np.unwrap(np.atleast_1d(np.angle(h)))).reshape(np.shape(h))

    def gain_deg_per_g(self, f_hz: float | np.ndarray) -> np.ndarray:
        """Gain of φ/a_y,m [deg/g] at ``f_hz``."""
        return np.degrees(np.abs(self.frequency_response(f_hz))) * G

    def step_response(self, t: np.ndarray) -> np.ndarray:
        """Roll angle [rad] after a unit step of a_y,m (1 m/s²) at t = 0."""
        t = np.asarray(t, dtype=float)
        y = np.full(t.shape, np.nan)
        if not self.is_stable:
            return y
        wn, z = self.natural_frequency, self.damping_ratio
        k0 = self.roll_gradient
        tt = np.maximum(t, 0.0)
        if z < 1 - 1e-9:
            wd = wn * math.sqrt(1 - z * z)
            y = 1 - np.exp(-z * wn * tt) * (np.cos(wd * tt) + z * wn / wd * np.sin(wd * tt))
        elif z > 1 + 1e-9:
            p1, p2 = np.real(self.poles)
            y = 1 + (p2 * np.exp(p1 * tt) - p1 * np.exp(p2 * tt)) / (p1 - p2)
        else:
            y = 1 - np.exp(-wn * tt) * (1 + wn * tt)
        return k0 * np.where(t >= 0, y, 0.0)

    def step_info(self) -> StepInfo:
        """Response time (90 %), peak time and overshoot of the roll-angle step response."""
        if not self.is_stable:
            return StepInfo(math.nan, math.nan, math.nan)
        wn, z = self.natural_frequency, self.damping_ratio
        k0 = self.roll_gradient
        if z < 1:
            wd = wn * math.sqrt(1 - z * z)
            tp = math.pi / wd
            overshoot = math.exp(-z * math.pi / math.sqrt(1 - z * z))
        else:
            tp, overshoot = math.nan, 0.0
        # The 90 % crossing lies before the peak (or anywhere when monotone).
        hi = tp if z < 1 else 50.0 / (z * wn - math.sqrt(max(z * z - 1, 0.0)) * wn)
        t90 = scipy.optimize.brentq(lambda tt: float(self.step_response(tt)) - 0.9 * k0,
                                    0.0, hi, xtol=1e-12)
        return StepInfo(response_time=t90, peak_time=tp, overshoot=overshoot)

    # -- physical values ------------------------------------------------------
    def physical(self, J_xs: float, m_s: float | None = None) -> PhysicalParameters:
        """c_e, d_e, m_s·h_r (and h_r if ``m_s`` is given) for roll inertia ``J_xs`` [kg·m²]."""
        if not (J_xs > 0 and math.isfinite(J_xs)):
            raise InputError(f"J_xs must be a positive roll inertia in kg·m², got {J_xs!r}")
        ms_hr = self.k * J_xs
        h_r = None
        if m_s is not None:
            if not (m_s > 0 and math.isfinite(m_s)):
                raise InputError(f"m_s must be a positive sprung mass in kg, got {m_s!r}")
            h_r = ms_hr / m_s
        return PhysicalParameters(J_xs=J_xs, c_e=self.k1 * J_xs, d_e=self.k2 * J_xs,
                                  ms_hr=ms_hr, h_r=h_r)

    @classmethod
    def from_physical(cls, J_xs: float, c_e: float, d_e: float, ms_hr: float) -> RollModel:
        """Build the model from roll inertia [kg·m²], stiffness [N·m/rad], damping
        [N·m·s/rad] and m_s·h_r [kg·m]."""
        return cls(k1=c_e / J_xs, k2=d_e / J_xs, k=ms_hr / J_xs)

    # -- state space and simulation -------------------------------------------
    def state_space(self) -> tuple[np.ndarray, np.ndarray]:
        """(A, B) of ẋ = A·x + B·a_y,m with x = [φ, φ̇]."""
        a = np.array([[0.0, 1.0], [-self.k1, -self.k2]])
        b = np.array([0.0, self.k])
        return a, b

    def discretize_foh(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Exact discretisation for an input linear between samples (first-order hold).

        Returns (Φ, Γ0, Γ1) with x[k+1] = Φ·x[k] + Γ0·u[k] + Γ1·(u[k+1] − u[k]), from
        the one LTI core (:mod:`rollid.lti`), valid for every k1 ≥ 0.
        """
        return lti.discretize_foh(self.k1, self.k2, self.k, dt)

    def simulate(
        self, ay: np.ndarray, dt: float, x0: tuple[float, float] = (0.0, 0.0)
    ) -> tuple[np.ndarray, np.ndarray]:
        """Roll angle φ [rad] and roll rate φ̇ [rad/s] driven by a sampled a_y,m [m/s²].

        The input is taken as linear between samples (first-order hold), which is
        exact for the piecewise-linear reconstruction and second-order accurate
        for a smooth signal.  ``x0`` = (φ0, φ̇0) at the first sample.
        """
        u = np.ascontiguousarray(ay, dtype=np.float64)
        if u.ndim != 1 or u.size == 0:
            raise InputError("RollModel.simulate: ay must be a non-empty 1-D array")
        if not (dt > 0 and math.isfinite(dt)):
            raise InputError(f"RollModel.simulate: dt must be positive, got {dt!r}")
        x = lti.simulate_foh(self.k1, self.k2, self.k, u, dt, x0)
        return x[:, 0].copy(), x[:, 1].copy()

    def steady_state(self, ay: float) -> float:
        """Steady roll angle [rad] at a constant a_y,m [m/s²]."""
        return self.roll_gradient * ay

    def with_(self, **changes: float) -> RollModel:
        """A copy with some parameters changed."""
        return replace(self, **changes)

    def summary(self) -> dict[str, float]:
        """The characteristic values as a flat dict with units in the keys."""
        gain1, phase1 = self.gain_phase(1.0)
        si = self.step_info()
        return {
            "k1_1/s2": self.k1,
            "k2_1/s": self.k2,
            "k_rad/m": self.k,
            "f_n_Hz": self.natural_frequency_hz,
            "zeta": self.damping_ratio,
            "roll_gradient_deg/g": self.roll_gradient_deg_per_g,
            "roll_gradient_deg/(m/s2)": self.roll_gradient_deg_per_ms2,
            "gain_1Hz_deg/g": float(np.degrees(gain1) * G),
            "phase_1Hz_deg": float(phase1),
            "response_time_90_s": si.response_time,
            "peak_time_s": si.peak_time,
            "overshoot": si.overshoot,
        }
