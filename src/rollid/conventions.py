"""Mistakes a record shows by itself: sign conventions, units, sensor frames.

:func:`convention_notes` looks at a record's a_y and roll rate and names the likely
mistake and its fix in one line each.  A car rolls out of the turn, so the roll angle
(the integrated roll rate) follows a_y with a positive gradient of a few deg/g; a
negative one means one channel is not in ISO 8855 (x forward, y left, z up).  Pure:
a :class:`~rollid.record.Record` in, lines of text out; it changes nothing.
"""

from __future__ import annotations

import math
import re

import numpy as np

from .fits import gradient_regression
from .model import G
from .policy import DEFAULT_POLICY
from .record import Record
from .signals import bandpass, integrate

__all__ = ["ConventionCheck", "check_conventions", "convention_notes"]

#: Below this band-passed a_y RMS [m/s²] the record says nothing about signs or units.
MIN_AY_RMS = 0.05
#: Correlation of band-passed a_y with the band-passed integrated roll rate below which a
#: sign convention is named (a car on any real drive gives > 0.5; noise alone ~0).
SIGN_RHO = -0.5
#: A roll gradient against the a_y as read above this [deg/g] is not a passenger car's
#: (0.3-15 deg/g); if a_y were in g it would read 9.81 times its true value.
G_UNIT_GRADIENT = 20.0
#: ... and a_y whose peak is below this [as read] fits a car's lateral acceleration in g.
G_UNIT_PEAK = 1.5
#: Channel-name words that say an axis points right or down (a phone/aerospace frame).
_FRD_WORDS = re.compile(r"right|down|\bfrd\b|_frd|frd_|\bned\b|_ned|ned_", re.IGNORECASE)


class ConventionCheck:
    """The figures behind the notes: ``rho`` (correlation of B·a_y with B·∫φ̇),
    ``gradient_deg_per_g`` (against the a_y as read), ``ay_rms`` (band-passed) and
    ``ay_peak`` (max |a_y| as read)."""

    def __init__(self, rho: float, gradient_deg_per_g: float, ay_rms: float,
                 ay_peak: float, r2: float) -> None:
        self.rho = rho
        self.gradient_deg_per_g = gradient_deg_per_g
        self.ay_rms = ay_rms
        self.ay_peak = ay_peak
        self.r2 = r2

    def as_dict(self) -> dict[str, float]:
        return {"rho": self.rho, "gradient_as_read_deg_per_g": self.gradient_deg_per_g,
                "ay_rms_mps2": self.ay_rms, "ay_peak": self.ay_peak, "r2": self.r2}


def check_conventions(record: Record) -> ConventionCheck:
    """The sign and scale of a_y against the integrated roll rate, in the gradient band."""
    t, ay, rr, fs = record.t, record.ay, record.roll_rate, record.fs
    lo, hi = DEFAULT_POLICY.gradient_band
    hi = min(hi, 0.4 * fs)
    x = bandpass(ay, fs, lo, hi, order=4)
    y = bandpass(integrate(rr, 1.0 / fs), fs, lo, hi, order=4)
    den = math.sqrt(float(x @ x) * float(y @ y))
    rho = float(x @ y) / den if den > 0 else math.nan
    # the gradient against the a_y as given (a unit mistake scales exactly this one):
    # gradient_fit's regression, on the same band-passed signals
    _, _, k, _, _, r2 = gradient_regression(x, y, bandpass(t - t[0], fs, lo, hi, order=4))
    return ConventionCheck(rho, math.degrees(k) * G, float(np.std(x)),
                           float(np.max(np.abs(ay))), r2)


def convention_notes(record: Record) -> list[str]:
    """One line per likely mistake (sign convention, a_y in g, a forward-right-down frame),
    each with its fix; empty when the record looks right or cannot tell."""
    if record.duration < 4.0:   # a fifth of the band's lowest period: nothing to judge
        return []
    chk = check_conventions(record)
    if not (chk.ay_rms >= MIN_AY_RMS and math.isfinite(chk.rho)):
        return []
    notes: list[str] = []
    ay_name, rr_name = record.name_of("ay"), record.name_of("roll_rate")
    if chk.rho <= SIGN_RHO:
        line = (f"sign convention: a_y '{ay_name}' and the roll angle from the roll rate "
                f"'{rr_name}' are anti-correlated (rho = {chk.rho:.2f}, gradient "
                f"{chk.gradient_deg_per_g:.3g} deg/g as read): a car rolls out of the turn, so "
                "one channel is most likely not in ISO 8855 (x forward, y left, z up)")
        frd = [n for n in (ay_name, rr_name) if _FRD_WORDS.search(n)]
        if frd:
            line += (f"; the name '{frd[0]}' says an axis points right or down: a "
                     "forward-right-down (FRD) phone/IMU frame — use --imu-frame FRD")
        else:
            line += ("; fix: --imu-frame FRD for a forward-right-down phone or IMU, else "
                     "flip one channel with --flip ay or --flip roll_rate")
        notes.append(line)
    unit = str(record.units.get("ay", "")).strip().lower()
    if (unit not in ("g", "1g", "g0") and abs(chk.gradient_deg_per_g) >= G_UNIT_GRADIENT
            and chk.ay_peak <= G_UNIT_PEAK and chk.r2 >= 0.5):
        notes.append(f"unit: a_y '{ay_name}' looks like it is in g, not m/s²: it peaks at "
                     f"{chk.ay_peak:.3g} and the roll gradient against it is "
                     f"{abs(chk.gradient_deg_per_g):.3g} deg/g as read "
                     f"({abs(chk.gradient_deg_per_g) / G:.3g} deg/g if it is in g); if so, "
                     "--unit ay=g")
    return notes
