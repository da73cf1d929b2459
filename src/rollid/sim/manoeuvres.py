"""Steering inputs of the standard open-loop test manoeuvres, at constant speed.

Every manoeuvre is a steering-wheel angle δ_sw(t) [rad] scaled by the *amplitude* A:
the steering-wheel angle that gives the target lateral acceleration in steady-state
cornering at the test speed (found by :func:`rollid.sim.simulate` on the vehicle
itself, as a test engineer does with a preliminary steady-state run).  A negative
target mirrors the manoeuvre (right instead of left).

==============  =========================================================================
name            input
==============  =========================================================================
paper           Tafner et al. 2012 §6 identification drive (100 s): steering ramp, steps,
                sine sweep 0.1–4.0 Hz (logarithmic)
step            ISO 7401 step steer: 400 °/s to A, hold
sine            ISO 7401 continuous sinusoidal input at ``freq_hz`` (default 1 Hz)
random          ISO 7401 random steer: Gaussian, low-passed at ``bandwidth_hz`` (2 Hz),
                RMS A/2
single_sine     ISO 8725 one period of a sine at ``freq_hz`` (default 0.5 Hz)
pseudo_random   ISO 8726 pseudo-random steering: maximal-length binary sequence ±A,
                clock ``clock_s`` (0.4 s), transitions at 400 °/s
circle          ISO 4138 steady-state circular driving (constant steering-wheel angle)
ramp_steer      ISO 4138 ramp steer at constant speed: 0 → A over the run
straight        straight driving, no steering at all
==============  =========================================================================

A user-supplied steering series (time [s], steering-wheel angle [rad]) is a
:class:`Manoeuvre` made by :func:`from_series`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.signal

from ..record import InputError

__all__ = ["MANOEUVRES", "Manoeuvre", "from_series", "get_manoeuvre", "list_manoeuvres"]

#: Steering-wheel rate of "step" transitions [rad/s] (ISO 7401: 200-500 °/s).
STEER_RATE = math.radians(400.0)
#: Time of straight driving before any manoeuvre starts [s].
LEAD_IN = 1.0


def _ramp_to(t: np.ndarray, t0: float, rise: float) -> np.ndarray:
    """0 before t0, 1 after t0 + rise, linear in between."""
    return np.clip((t - t0) / max(rise, 1e-9), 0.0, 1.0)


def _steps(t: np.ndarray, times: list[float], levels: list[float], amp: float) -> np.ndarray:
    """Piecewise-constant levels (×amp) switching at ``times``, rate-limited to STEER_RATE."""
    out = np.zeros_like(t)
    prev = 0.0
    for t0, lev in zip(times, levels, strict=True):
        jump = (lev - prev) * amp
        out += jump * _ramp_to(t, t0, abs(jump) / STEER_RATE)
        prev = lev
    return out


def _paper(t: np.ndarray, amp: float, rng: np.random.Generator, *, sweep_start: float = 40.0,
           f0: float = 0.1, f1: float = 4.0) -> np.ndarray:
    # 0-2 s straight; 2-12 s ramp to A; hold; 15-20 s back to 0; steps of ±A and ±A/2 every
    # 2.5 s until 40 s; then a logarithmic sine sweep f0 -> f1 to the end.
    sw = amp * (_ramp_to(t, 2.0, 10.0) - _ramp_to(t, 15.0, 5.0))
    times = [20.0 + 2.5 * i for i in range(8)]
    sw += _steps(t, times, [1, 0, -1, 0, 0.5, 0, -0.5, 0], amp)
    t_end = float(t[-1])
    if t_end > sweep_start + 1.0:
        dur = t_end - sweep_start
        tt = np.clip(t - sweep_start, 0.0, None)
        k = math.log(f1 / f0) / dur
        phase = 2 * math.pi * f0 * (np.exp(k * tt) - 1.0) / k
        sw += np.where(t >= sweep_start, amp * np.sin(phase), 0.0)
    return sw


def _step(t: np.ndarray, amp: float, rng: np.random.Generator) -> np.ndarray:
    return amp * _ramp_to(t, LEAD_IN, abs(amp) / STEER_RATE)


def _sine(t: np.ndarray, amp: float, rng: np.random.Generator, *, freq_hz: float = 1.0
          ) -> np.ndarray:
    tt = t - LEAD_IN
    return np.where(tt >= 0, amp * np.sin(2 * math.pi * freq_hz * tt), 0.0)


def _single_sine(t: np.ndarray, amp: float, rng: np.random.Generator, *, freq_hz: float = 0.5
                 ) -> np.ndarray:
    tt = t - LEAD_IN
    return np.where((tt >= 0) & (tt <= 1.0 / freq_hz),
                    amp * np.sin(2 * math.pi * freq_hz * tt), 0.0)


def _random(t: np.ndarray, amp: float, rng: np.random.Generator, *, bandwidth_hz: float = 2.0
            ) -> np.ndarray:
    dt = float(t[1] - t[0])
    w = rng.standard_normal(t.size)
    sos = scipy.signal.butter(4, bandwidth_hz, fs=1.0 / dt, output="sos")
    # Forward-backward filtering: zero phase, so the signal is stationary from the start.
    x = scipy.signal.sosfiltfilt(sos, w)
    x *= (0.5 * amp) / max(float(np.std(x)), 1e-300)
    return x * _ramp_to(t, LEAD_IN, 1.0)


def _prbs(n_bits: int = 9) -> np.ndarray:
    # Maximal-length sequence of a 9-bit Fibonacci LFSR (taps 9, 5), period 511.
    reg = [1] * n_bits
    out = []
    for _ in range(2 ** n_bits - 1):
        out.append(reg[-1])
        fb = reg[8] ^ reg[4]
        reg = [fb, *reg[:-1]]
    return 2.0 * np.array(out, dtype=float) - 1.0


def _pseudo_random(t: np.ndarray, amp: float, rng: np.random.Generator, *,
                   clock_s: float = 0.4) -> np.ndarray:
    seq = _prbs()
    t_end = float(t[-1])
    n = int(max(0.0, t_end - LEAD_IN) // clock_s) + 1
    levels = [float(seq[i % seq.size]) for i in range(n)]
    times = [LEAD_IN + i * clock_s for i in range(n)]
    return _steps(t, times, levels, amp)


def _circle(t: np.ndarray, amp: float, rng: np.random.Generator) -> np.ndarray:
    return amp * _ramp_to(t, LEAD_IN, 2.0)


def _ramp_steer(t: np.ndarray, amp: float, rng: np.random.Generator) -> np.ndarray:
    return amp * _ramp_to(t, LEAD_IN, max(float(t[-1]) - LEAD_IN, 1e-3))


def _straight(t: np.ndarray, amp: float, rng: np.random.Generator) -> np.ndarray:
    return np.zeros_like(t)


@dataclass(frozen=True)
class Manoeuvre:
    """A steering programme.

    name, standard, description: what it is; duration: default length [s];
    quasi_static: True if it only excites the steady state (identifies the roll
    gradient but not k1, k2 separately); scaled: False for a user series that is
    used as given (no amplitude); build(t, amplitude, rng, **options) -> δ_sw [rad].
    """

    name: str
    standard: str
    description: str
    duration: float
    build: Callable[..., np.ndarray]
    quasi_static: bool = False
    scaled: bool = True
    options: dict[str, Any] = field(default_factory=dict)

    def steering(self, t: np.ndarray, amplitude: float, rng: np.random.Generator,
                 **options: Any) -> np.ndarray:
        """Steering-wheel angle [rad] at the times ``t`` [s]."""
        opts = {**self.options, **options}
        try:
            return np.asarray(self.build(t, amplitude, rng, **opts), dtype=np.float64)
        except TypeError as exc:
            raise InputError(f"manoeuvre '{self.name}': bad option ({exc})") from None


MANOEUVRES: dict[str, Manoeuvre] = {m.name: m for m in [
    Manoeuvre("paper", "Tafner et al. 2012, §6", "identification drive: ramp, steps, sine "
              "sweep 0.1-4 Hz", 100.0, _paper),
    Manoeuvre("step", "ISO 7401", "step steer at 400 deg/s", 8.0, _step),
    Manoeuvre("sine", "ISO 7401", "continuous sinusoidal steering (freq_hz, default 1 Hz)",
              11.0, _sine),
    Manoeuvre("random", "ISO 7401", "random steering, 2 Hz band, RMS A/2", 60.0, _random),
    Manoeuvre("single_sine", "ISO 8725", "one period of sinusoidal steering (freq_hz, "
              "default 0.5 Hz)", 6.0, _single_sine),
    Manoeuvre("pseudo_random", "ISO 8726", "pseudo-random binary steering ±A, clock 0.4 s",
              60.0, _pseudo_random),
    Manoeuvre("circle", "ISO 4138", "steady-state circular driving, constant steering",
              20.0, _circle, quasi_static=True),
    Manoeuvre("ramp_steer", "ISO 4138", "slow ramp steer to the target lateral acceleration",
              30.0, _ramp_steer, quasi_static=True),
    Manoeuvre("straight", "-", "straight driving, no steering (no excitation)", 20.0,
              _straight, quasi_static=True),
]}


def list_manoeuvres() -> list[str]:
    """Names of the built-in manoeuvres."""
    return list(MANOEUVRES)


def from_series(t: Any, steer: Any, *, name: str = "user") -> Manoeuvre:
    """A manoeuvre from a user's steering series: time [s] and steering-wheel angle [rad].

    Linear interpolation between the samples; before the first and after the last the
    end values are held.  The series is used as given (no amplitude scaling).
    """
    try:
        tt = np.asarray(t, dtype=np.float64)
        ss = np.asarray(steer, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"steering series is not numeric ({exc})", source=name) from None
    if tt.ndim != 1 or ss.shape != tt.shape or tt.size < 2:
        raise InputError("steering series needs two 1-D arrays of equal length >= 2 "
                         f"(time, steering-wheel angle); got shapes {tt.shape}, {ss.shape}",
                         source=name)
    if not (np.all(np.isfinite(tt)) and np.all(np.isfinite(ss))):
        raise InputError("steering series contains NaN or infinite values", source=name)
    if np.any(np.diff(tt) <= 0):
        raise InputError("steering series time is not strictly increasing", source=name)
    if np.max(np.abs(ss)) > 4 * math.pi:
        raise InputError(f"steering-wheel angle up to {np.max(np.abs(ss)):.1f} rad: expected "
                         "radians (is it in degrees?)", source=name)
    t0, s0 = tt.copy(), ss.copy()

    def build(t: np.ndarray, amp: float, rng: np.random.Generator) -> np.ndarray:
        return np.interp(t + t0[0], t0, s0)

    return Manoeuvre(name, "user", "user-supplied steering-wheel angle", float(t0[-1] - t0[0]),
                     build, scaled=False)


def get_manoeuvre(spec: Any) -> Manoeuvre:
    """A manoeuvre from a name, a :class:`Manoeuvre`, a (t, steer) pair, an (n, 2) array or a
    mapping with keys ``t`` and ``steer`` (SI: s, rad)."""
    if isinstance(spec, Manoeuvre):
        return spec
    if isinstance(spec, str):
        if spec not in MANOEUVRES:
            raise InputError(f"unknown manoeuvre {spec!r}; built-in manoeuvres are "
                             f"{', '.join(MANOEUVRES)}")
        return MANOEUVRES[spec]
    if isinstance(spec, dict):
        if "t" not in spec or "steer" not in spec:
            raise InputError("a steering series mapping needs keys 't' [s] and 'steer' [rad]")
        return from_series(spec["t"], spec["steer"])
    if isinstance(spec, tuple | list) and len(spec) == 2:
        return from_series(spec[0], spec[1])
    arr = np.asarray(spec)
    if arr.ndim == 2 and arr.shape[1] == 2:
        return from_series(arr[:, 0], arr[:, 1])
    raise InputError(f"cannot make a manoeuvre from {type(spec).__name__}: give a name, a "
                     "(t, steer) pair, an (n, 2) array or {'t': ..., 'steer': ...}")
