"""Preparing real measurements: timing, offsets, standstill and frames.

Pure functions, arrays in and values out, for what real loggers do to a_y,m and
the roll rate before any identification can be trusted:

- **Channel skew.**  A relative delay of a few milliseconds between a_y and the
  roll rate is indistinguishable, at low frequency, from the dynamic roll lag
  k2/k1 (the phase of G_φ(jω) ≈ −ω·k2/k1 for ω ≪ ω_n).  :func:`estimate_skew`
  measures it (jointly with the roll model, or against a known one), :func:`shift`
  compensates it with sub-sample resolution.
- **Standstill and offsets.**  :func:`detect_standstill` finds the stretches where
  the car stands still; :func:`estimate_offsets` takes the sensor offsets there and
  :func:`remove_offsets` subtracts them.  A lateral-acceleration bias b that is
  *not* removed maps into a roll-angle offset of (k/k1)·b: the roll model is
  driven by a_y and has no way to tell a bias from a steady corner, so no
  identification method can see it.  A roll-rate bias, in contrast, is visible
  (a car cannot keep rolling one way) and :func:`roll_rate_bias` removes it.
- **Acceleration frame.**  A chassis-fixed accelerometer reads
  a_y,m = a_y·cos φ + g·sin φ (the paper's input, "body" frame); many INS output
  the gravity-compensated a_y ("road" frame).  With small angles the same linear
  model holds for road-frame input with k1' = k1 − g·k (see
  :func:`model_road_to_body`), and the roll gradient seen against road-frame a_y is
  K0' = k/(k1 − g·k) = K0/(1 − g·K0).
- **Sensor axes.**  :func:`to_iso8855` turns IMU vectors from any axis convention
  (e.g. a phone's forward/right/down) into ISO 8855 (x forward, y left, z up).

Signs follow ISO 8855: a left turn gives a_y > 0 and rolls the body to the right,
which is a positive roll angle (right side down), so the roll gradient is positive.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .fits import as_record, fit_output_error
from .frames import (
    ay_body_to_road,
    ay_road_to_body,
    gradient_body_to_road,
    gradient_road_to_body,
    model_body_to_road,
    model_road_to_body,
)
from .model import RollModel
from .policy import DEFAULT_POLICY, Policy
from .record import InputError, Record, check_signal
from .signals import apparent_delay, bandpass, shift

__all__ = [
    "Offsets",
    "Saturation",
    "SkewEstimate",
    "apparent_delay",
    "ay_body_to_road",
    "ay_road_to_body",
    "bandpass",
    "detect_standstill",
    "estimate_offsets",
    "detect_saturation",
    "estimate_skew",
    "gradient_body_to_road",
    "gradient_road_to_body",
    "imu_to_iso8855",
    "model_body_to_road",
    "model_road_to_body",
    "remove_offsets",
    "roll_rate_bias",
    "shift",
    "to_iso8855",
]


# -- channel skew ------------------------------------------------------------

@dataclass(frozen=True)
class SkewEstimate:
    """Relative delay of the a_y channel behind the roll-rate channel.

    delay : [s], positive when a_y is stamped late (a_y_logged(t) = a_y(t − delay));
        compensate with ``shift(ay, dt, -delay)``.
    std : its standard deviation [s] from the fit's curvature (``nan`` for xcorr).
    identifiable : whether the data separate the delay from the roll dynamics.
    method : "fit" (joint with the dynamics), "model" (against a given model) or
        "xcorr" (apparent delay minus the model's own lag).
    figures : the numbers behind it.
    """

    delay: float
    std: float
    identifiable: bool
    method: str
    reasons: tuple[str, ...] = ()
    figures: dict[str, float] = field(default_factory=dict)


def estimate_skew(
    record: Record | np.ndarray, ay: np.ndarray | None = None,
    roll_rate: np.ndarray | None = None, *,
    model: RollModel | None = None, method: str = "fit",
    band: tuple[float, float] | None = None, max_skew: float | None = None,
    f_n_hint: float | None = None, policy: Policy = DEFAULT_POLICY,
) -> SkewEstimate:
    """Estimate the delay of a_y behind the roll rate.

    ``method="fit"`` minimises the roll-rate output error of the model
    G(s)·e^(−s·τ) over τ (and over k1, k2, k when ``model`` is ``None``), on
    band-passed signals.  A pure delay has a phase linear in ω at all
    frequencies while the roll dynamics' phase is not, so the two separate only
    when the excitation reaches around the roll eigenfrequency; on quasi-static
    data (lane change at 0.5 Hz) they do not, and ``identifiable`` is ``False``.
    ``method="xcorr"`` (needs ``model``) subtracts the model's own apparent lag
    from the apparent lag of the measured roll rate behind d a_y/dt.
    """
    rec = as_record(record if isinstance(record, Record) else None,
                    None if isinstance(record, Record) else record, ay, roll_rate)
    ay, roll_rate, fs = rec.ay, rec.roll_rate, rec.fs
    band = policy.dynamic_band if band is None else band
    max_skew = policy.skew_search if max_skew is None else max_skew
    if method == "xcorr":
        if model is None:
            raise InputError("estimate_skew(method='xcorr') needs a model: the apparent "
                             "delay contains the roll lag k2/k1 as well as the skew")
        bu = bandpass(ay, fs, *band)
        du = np.gradient(bu, 1.0 / fs)
        d_meas = apparent_delay(du, bandpass(roll_rate, fs, *band), fs)
        d_model = apparent_delay(du, model.simulate(bu, 1.0 / fs)[1], fs)
        return SkewEstimate(delay=d_model - d_meas, std=math.nan, identifiable=True,
                            method="xcorr",
                            figures={"apparent_delay_s": d_meas, "model_delay_s": d_model})
    if method != "fit":
        raise InputError(f"estimate_skew: method must be 'fit' or 'xcorr', not {method!r}")
    fit = fit_output_error(rec, band=band, f_n_hint=f_n_hint, skew=True,
                           max_skew=max_skew, model=model, policy=policy)
    reasons = []
    sd = fit.rel_sd.get("skew_s", math.nan)
    ok = True
    if fit.at_bound:
        ok = False
        reasons.append(f"fit ran into a bound ({', '.join(fit.at_bound)})")
    if not (sd < policy.skew_max_sd):
        ok = False
        reasons.append(f"skew not separable from the roll lag (sd {sd * 1e3:.1f} ms)")
    figs = {"skew_s": fit.skew, "skew_sd_s": sd, "cond": fit.cond}
    if fit.model is not None:
        figs.update(k1=fit.model.k1, k2=fit.model.k2, k=fit.model.k)
    return SkewEstimate(delay=fit.skew, std=sd, identifiable=ok,
                        method="model" if model is not None else "fit",
                        reasons=tuple(reasons), figures=figs)


# -- saturation -------------------------------------------------------------------

@dataclass(frozen=True)
class Saturation:
    """Samples where a channel is held at a limit (a sensor or logger clipping).

    mask : per channel ("ay", "roll_rate"), True where the sample is held at the limit.
    limits : per channel, the held levels found (low, high; nan where none).
    share : per channel, the share of samples clipped.
    """

    mask: dict[str, np.ndarray]
    limits: dict[str, tuple[float, float]]
    share: dict[str, float]

    @property
    def any(self) -> bool:
        """Whether any sample of any channel is clipped."""
        return any(m.any() for m in self.mask.values())

    def describe(self, record: Record) -> list[str]:
        """One sentence per clipped channel, naming it, its limit and the share held."""
        out = []
        for ch, m in self.mask.items():
            if m.any():
                lo, hi = self.limits[ch]
                lv = " and ".join(f"{v:+.4g}" for v in (lo, hi) if math.isfinite(v))
                unit = "m/s²" if ch == "ay" else "rad/s"
                out.append(f"channel '{record.name_of(ch)}' held at its limit {lv} {unit} for "
                           f"{self.share[ch]:.1%} of the samples (sensor or logger "
                           "saturation)")
        return out


def _held_runs(x: np.ndarray, level: float, need: int) -> np.ndarray:
    """Mask of runs of at least ``need`` consecutive samples exactly at ``level``."""
    at = x == level
    out = np.zeros(x.size, bool)
    if np.count_nonzero(at) < need:   # no run can be that long (a float extreme: 1 sample)
        return out
    d = np.diff(np.r_[0, at.astype(np.int8), 0])
    for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1), strict=True):
        if b - a >= need:
            out[a:b] = True
    return out


def detect_saturation(record: Record, *, policy: Policy = DEFAULT_POLICY) -> Saturation:
    """Find a_y and roll-rate samples held exactly at the record's extreme value.

    A clipping sensor repeats its rail value while the true signal goes beyond it; a
    real signal with noise never repeats its extreme for ``policy.clip_min_run_s``.  A
    noise-free steady corner does hold a_y constant at its maximum, but reaches it
    smoothly; so for a_y a held run counts only if it is entered or left at a corner:
    the a_y slope next to it is at least ``policy.clip_corner_share`` of the record's
    99th-percentile slope.  A roll rate held at a non-zero extreme is clipped (a body
    cannot roll at an exactly constant non-zero rate).
    """
    need = max(policy.clip_min_samples, int(math.ceil(policy.clip_min_run_s * record.fs)))
    masks: dict[str, np.ndarray] = {}
    limits: dict[str, tuple[float, float]] = {}
    for ch in ("ay", "roll_rate"):
        x = getattr(record, ch)
        m = np.zeros(record.n, bool)
        lv = [math.nan, math.nan]
        for i, level in enumerate((float(np.min(x)), float(np.max(x)))):
            if level == 0.0:
                continue
            runs = _held_runs(x, level, need)
            if not runs.any():
                continue
            if ch == "ay":
                # keep only runs entered or left at a corner: a true a_y reaches a steady
                # value smoothly (through the vehicle's lateral dynamics), a clipped one
                # hits the rail at speed
                slope = np.abs(np.diff(x)) * record.fs
                ref = float(np.percentile(slope, 99)) or 1.0
                d = np.diff(np.r_[0, runs.astype(np.int8), 0])
                for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1), strict=True):
                    edges = ([slope[a - 1]] if a > 0 else []) + \
                        ([slope[b - 1]] if b < x.size else [])
                    if not edges or max(edges) < policy.clip_corner_share * ref:
                        runs[a:b] = False
            if runs.any():
                m |= runs
                lv[i] = level
        masks[ch] = m
        limits[ch] = (lv[0], lv[1])
    return Saturation(masks, limits, {ch: float(m.mean()) for ch, m in masks.items()})


# -- standstill and offsets ----------------------------------------------------

def _moving_std(x: np.ndarray, n: int) -> np.ndarray:
    """Centred moving standard deviation over ``n`` samples (ends padded with the
    edge values, so the record's first and last samples are not penalised)."""
    k = np.ones(n) / n
    xp = np.pad(x, (n // 2, n - 1 - n // 2), mode="edge")
    m1 = np.convolve(xp, k, mode="valid")
    m2 = np.convolve(xp * xp, k, mode="valid")
    return np.sqrt(np.maximum(m2 - m1 * m1, 0.0))


def detect_standstill(
    t: np.ndarray, *, speed: np.ndarray | None = None, ay: np.ndarray | None = None,
    roll_rate: np.ndarray | None = None, v_max: float = 0.3, window: float = 0.5,
    ay_std_max: float = 0.05, rate_std_max: float = math.radians(0.3),
    min_duration: float = 1.0,
) -> np.ndarray:
    """Boolean mask of the samples where the vehicle stands still.

    With ``speed`` [m/s]: |v| < ``v_max``.  Without it, the signals' moving
    standard deviation over ``window`` seconds must stay below ``ay_std_max``
    [m/s²] and ``rate_std_max`` [rad/s] (an idling engine shakes the body by
    a few hundredths of m/s²; driving straight on a real road by more).  Only
    stretches of at least ``min_duration`` seconds count, so that one quiet
    sample in a drive does not pass as standstill.
    """
    t = check_signal(t, "t")
    n = t.size
    dt = float((t[-1] - t[0]) / (n - 1))
    still = np.ones(n, dtype=bool)
    if speed is not None:
        still &= np.abs(check_signal(speed, "speed", n=n)) < v_max
    else:
        if ay is None and roll_rate is None:
            raise InputError("detect_standstill needs speed, or ay and/or roll_rate")
        w = max(3, int(round(window / dt)))
        if ay is not None:
            still &= _moving_std(check_signal(ay, "ay", n=n), w) < ay_std_max
        if roll_rate is not None:
            still &= _moving_std(check_signal(roll_rate, "roll_rate", n=n), w) < rate_std_max
    # Keep only runs that last long enough.
    out = np.zeros(n, dtype=bool)
    d = np.diff(np.r_[0, still.astype(np.int8), 0])
    starts, stops = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    need = int(math.ceil(min_duration / dt))
    for a, b in zip(starts, stops, strict=True):
        if b - a >= need:
            out[a:b] = True
    return out


@dataclass(frozen=True)
class Offsets:
    """Sensor offsets taken at standstill (or assumed zero).

    ay : [m/s²] (what a_y reads standing still: sensor bias plus g·sin of the
        standing roll / floor bank; removing it makes standstill the zero of roll);
    roll_rate : [rad/s]; roll_angle : [rad] offset of a reference roll, if given;
    n_samples : standstill samples used; source : "standstill" or "none".
    """

    ay: float
    roll_rate: float
    roll_angle: float
    n_samples: int
    source: str
    notes: tuple[str, ...] = ()


AY_BIAS_NOTE = ("a lateral-acceleration bias b that remains maps to a roll-angle offset of "
                "(k/k1)*b that no identification method can see")


def estimate_offsets(
    ay: np.ndarray, roll_rate: np.ndarray, standstill: np.ndarray,
    roll_angle: np.ndarray | None = None, *, min_samples: int = 50,
) -> Offsets:
    """Mean of each channel over the standstill samples.

    With fewer than ``min_samples`` standstill samples the offsets are zero and
    ``source == "none"``; the notes then say what that leaves.
    """
    ay = check_signal(ay, "ay")
    roll_rate = check_signal(roll_rate, "roll_rate", n=ay.size)
    standstill = np.asarray(standstill, dtype=bool)
    n = int(standstill.sum())
    if n < min_samples:
        return Offsets(0.0, 0.0, 0.0, n, "none",
                       notes=("no standstill: a_y offset not removed; " + AY_BIAS_NOTE,))
    ra = 0.0
    if roll_angle is not None:
        ra = float(np.mean(check_signal(roll_angle, "roll_angle", n=ay.size)[standstill]))
    return Offsets(ay=float(np.mean(ay[standstill])),
                   roll_rate=float(np.mean(roll_rate[standstill])),
                   roll_angle=ra, n_samples=n, source="standstill",
                   notes=("a_y offset taken at standstill (the standing attitude is the "
                          "zero of roll); any other " + AY_BIAS_NOTE,))


def remove_offsets(
    ay: np.ndarray, roll_rate: np.ndarray, offsets: Offsets,
    roll_angle: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(ay − o.ay, roll_rate − o.roll_rate, roll_angle − o.roll_angle)."""
    ay = check_signal(ay, "ay")
    rr = check_signal(roll_rate, "roll_rate", n=ay.size)
    ra = None
    if roll_angle is not None:
        ra = readonly(check_signal(roll_angle, "roll_angle", n=ay.size) - offsets.roll_angle)
    return readonly(ay - offsets.ay), readonly(rr - offsets.roll_rate), ra


def readonly(x: np.ndarray) -> np.ndarray:
    """``x`` (a new array nobody else holds) made read-only, so that a :class:`Record`
    takes it as it is instead of copying it (29 MB per signal per hour at 1 kHz)."""
    x.setflags(write=False)
    return x


def roll_rate_bias(
    t: np.ndarray, roll_rate: np.ndarray, standstill: np.ndarray | None = None, *,
    max_roll_change: float = math.radians(3.0),
) -> tuple[float, float, str]:
    """Roll-rate bias [rad/s], a bound on its error [rad/s], and where it came from.

    At standstill: the mean there (bound: standard error of that mean).
    Otherwise the mean over the whole record: the body cannot keep rolling one
    way, so mean(φ̇) = (φ_end − φ_start)/T + bias, and the error is at most
    ``max_roll_change``/T (3° over a 60 s record: 0.05 °/s).
    """
    t = check_signal(t, "t")
    rr = check_signal(roll_rate, "roll_rate", n=t.size)
    if standstill is not None and np.count_nonzero(standstill) >= 50:
        s = rr[np.asarray(standstill, bool)]
        return float(np.mean(s)), float(np.std(s) / math.sqrt(s.size)), "standstill"
    dur = float(t[-1] - t[0])
    return float(np.mean(rr)), max_roll_change / dur, "record mean"


# -- sensor axes -----------------------------------------------------------------

_AXES = {"F": (1, 0, 0), "B": (-1, 0, 0), "L": (0, 1, 0), "R": (0, -1, 0),
         "U": (0, 0, 1), "D": (0, 0, -1)}


def to_iso8855(vec: np.ndarray, frame: str) -> np.ndarray:
    """Vectors (N, 3) given in ``frame`` rotated into ISO 8855 (x fwd, y left, z up).

    ``frame`` names the direction of the sensor's x, y, z axes with the letters
    F/B (forward/back), L/R (left/right), U/D (up/down): "FLU" is ISO 8855,
    "FRD" the aerospace / phone-in-car convention (comma2k19), "RFU" an Android
    phone lying flat with its top forward.  Rates (gyro) transform the same way
    as accelerations, because a proper rotation preserves the cross product:
    in FRD the x-rate is the ISO roll rate unchanged, and y, z flip sign.
    """
    frame = frame.upper()
    if len(frame) != 3 or any(c not in _AXES for c in frame):
        raise InputError(f"frame must be three of F/B/L/R/U/D, e.g. 'FRD', not {frame!r}")
    r = np.array([_AXES[c] for c in frame], dtype=float).T  # columns: sensor axes in ISO
    if not np.isclose(np.linalg.det(r), 1.0):
        raise InputError(f"frame {frame!r} is not a right-handed set of axes")
    v = np.asarray(vec, float)
    if v.ndim != 2 or v.shape[1] != 3:
        raise InputError(f"expected vectors of shape (N, 3), got {v.shape}")
    return v @ r.T


def imu_to_iso8855(acc: np.ndarray, gyro: np.ndarray, frame: str,
                   gravity_included: bool = True) -> tuple[np.ndarray, np.ndarray, str, str]:
    """(a_y, roll rate, a_y frame, statement) from raw IMU axes.

    A strapdown accelerometer measures specific force, gravity included: its
    lateral axis reads a_y·cos φ + g·sin φ, the body-frame a_y,m.  If the
    logger removed gravity (``gravity_included=False``) the result is road frame.
    The statement names the axes used, for the report.
    """
    a = to_iso8855(acc, frame)
    w = to_iso8855(gyro, frame)
    sign = {"L": "+", "R": "-"}
    ax = [i for i, c in enumerate(frame.upper()) if c in "LR"]
    rx = [i for i, c in enumerate(frame.upper()) if c in "FB"]
    if not ax or not rx:
        raise InputError(f"frame {frame!r} has no lateral or longitudinal axis")
    stmt = (f"sensor frame {frame.upper()} -> ISO 8855: a_y = {sign[frame.upper()[ax[0]]]}"
            f"acc[{ax[0]}], roll rate = {'+' if frame.upper()[rx[0]] == 'F' else '-'}"
            f"gyro[{rx[0]}]; a_y {'includes gravity (body frame)' if gravity_included else 'is gravity-free (road frame)'}")  # noqa: E501
    return a[:, 1].copy(), w[:, 0].copy(), ("body" if gravity_included else "road"), stmt
