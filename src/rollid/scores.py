"""Every error figure of an identification, computed once.

The CLI table, the JSON (:func:`rollid.io.results_dict`) and the HTML report all show
what :func:`method_scores` returns, so the three cannot disagree; where each figure's
window begins is :meth:`rollid.result.MethodResult.error_start`, the one definition.
Pure: arrays in, figures out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .record import InputError
from .result import (
    SETTLE_BAND,
    SETTLE_MARGIN,
    SETTLE_ROLL_ERROR,
    ErrorFigures,
    ErrorSums,
    Identification,
    MethodResult,
    error_figures,
    peak_abs,
    series_blocks,
)

__all__ = ["ERROR_WINDOW", "ROAD_ERROR_WINDOW", "SETTLED", "MethodScores", "method_scores",
           "road_scores", "scores", "used_roll_angle"]

#: When a method has settled (``MethodResult.settle_time``, from ``result.settle_times``),
#: in words: every output that names the settle time says it with this.
SETTLED = (f"k1, k2 and k all within ±{100 * SETTLE_BAND:g} % of their final values and the "
           f"online roll angle within {100 * SETTLE_ROLL_ERROR:g} % of the final model's peak "
           "roll angle, for the rest of the record")

#: The error window in words, printed beside every table of error figures.
ERROR_WINDOW = (
    f"errors of the online estimates from each method's settle time ({SETTLED}) "
    f"+ {SETTLE_MARGIN:g} s, or the whole "
    "record when it never settles; errors of the final model's roll angle over the whole "
    "record; --settle S puts every window's start S s after the record start; % of max |φ| "
    "of the reference over the whole record")


#: The roll to the horizontal (rollid.road) is judged from this long after the record start,
#: or a quarter of a shorter record: its filter starts from the first kinematic roll.
ROAD_SKIP_S = 5.0
ROAD_ERROR_WINDOW = (f"roll to the horizontal against a reference to the horizontal, from "
                     f"{ROAD_SKIP_S:g} s after the record start (a quarter of a shorter "
                     "record)")


@dataclass(frozen=True)
class UsedRollAngle:
    """The roll angle a method finally gives, and what it comes from.

    model_used : "dynamic", "gradient" or "none".
    description : one line for tables and figure legends.
    series : the series-file column stem ("roll_angle_final"), ``None`` for "none".
    """

    model_used: str
    description: str
    series: str | None


def used_roll_angle(r: MethodResult) -> UsedRollAngle:
    """What gives this method's roll angle (``roll_angle_final``)."""
    if r.model_used == "dynamic" and r.valid:
        return UsedRollAngle("dynamic", "dynamic model (final k1, k2, k) driven by a_y",
                             "roll_angle_final")
    if r.model_used == "gradient" and _flags(r.source("roll_angle_final"), r.t.size)[0]:
        return UsedRollAngle("gradient", f"roll gradient {r.gradient_deg_per_g:.3g} deg/g "
                             "fused with the roll rate", "roll_angle_final")
    return UsedRollAngle("none", "none: the record identifies nothing to compute it from",
                         None)


@dataclass(frozen=True)
class MethodScores:
    """A method's error figures against the reference (``None`` where not formed).

    online : the online estimate φ̂ (causal, parameters as they evolved);
    online_valid : whether that estimate belongs to a valid dynamic model (if not, its
        figures are not results: left out of the table, greyed in the report);
    fused : the online estimate fused with the measured roll rate (dynamic model only;
        for the gradient model it is the same series as ``final``);
    final : the roll angle of the model used over the whole record (the headline);
    notes : one line each on what was left out and why, and where numbers came from.
    """

    used: UsedRollAngle
    online: ErrorFigures | None = None
    online_valid: bool = False
    fused: ErrorFigures | None = None
    final: ErrorFigures | None = None
    notes: tuple[str, ...] = field(default_factory=tuple)
    #: max |φ̇_measured − φ̂̇| [deg/s] of the online estimate from ``residual_from`` [s]:
    #: the one check that needs no reference roll angle.
    roll_rate_residual_dps: float = math.nan
    residual_from: float = math.nan


def _flags(x: Any, n: int) -> tuple[bool, bool]:
    """(any sample finite, every sample finite) of a series (array or Lazy), by blocks."""
    some, every = False, True
    for _, (b,) in series_blocks([x], n):
        fin = np.isfinite(b)
        some = some or bool(fin.any())
        every = every and bool(fin.all())
    return some, every


class _Residual:
    """max |φ̇ − φ̂̇| over ``t >= t0``, ignoring nan (nan when no sample is finite)."""

    def __init__(self, t: np.ndarray, t0: float) -> None:
        self.i0 = int(np.searchsorted(t, t0, side="left")) if t0 == t0 else t.size
        self.peak, self.finite = 0.0, False

    def add(self, i: int, a: np.ndarray, b: np.ndarray) -> None:
        k = max(0, self.i0 - i)
        if k >= a.size:
            return
        e = np.abs(a[k:] - b[k:])
        self.finite = self.finite or bool(np.isfinite(e).any())
        self.peak = max(self.peak, float(np.max(e, where=~np.isnan(e), initial=0.0)))

    def value(self) -> float:
        return math.degrees(self.peak) if self.finite else math.nan


def _max_abs_difference(a: np.ndarray, b: np.ndarray, t: np.ndarray, t0: float) -> float:
    """max |a − b| [deg/s from rad/s] over ``t >= t0``, ignoring nan (nan when no sample is
    finite); by blocks, without full-length temporaries."""
    acc = _Residual(t, t0)
    for i, (x, y) in series_blocks([a, b], t.size):
        acc.add(i, x, y)
    return acc.value()


def method_scores(r: MethodResult, ident: Identification, t_from: float | None = None
                  ) -> MethodScores:
    """Error figures of one method; ``t_from`` [s, record time] overrides every window.

    One pass over the method's series by blocks (:func:`rollid.result.series_blocks`):
    a series that is computed when read (``Lazy``) is streamed, never held whole."""
    rec = ident.record
    used = used_roll_angle(r)
    notes: list[str] = []
    n = r.t.size
    t0 = r.error_start(t_from)
    ref, dref = rec.roll_angle, rec.roll_rate
    has_ref = ref is not None
    dynamic = used.model_used == "dynamic"
    final_used = used.model_used != "none"
    src = [r.source(k) for k in ("k", "roll_angle", "roll_rate")]
    fused_src = r.source("roll_angle_fused") if has_ref and dynamic else None
    final_src = [r.source("roll_angle_final"), r.source("roll_rate_final")] \
        if has_ref and final_used else [None, None]
    resid = _Residual(r.t, t0)
    online = ErrorSums(r.t, t0)
    fused = ErrorSums(r.t, t0)
    final = ErrorSums(r.t, r.error_start(t_from, final=True))
    ran = phi_any = False
    fused_ok = final_ok = True
    for i, (k, phi, phid, fu, phf, phdf, a, ad) in series_blocks(
            [*src, fused_src, *final_src, ref if has_ref else None, dref], n):
        ran = ran or bool(np.isfinite(k).any())
        resid.add(i, ad, phid)
        if not has_ref:
            continue
        phi_any = phi_any or bool(np.isfinite(phi).any())
        online.add(i, a, phi, ad, phid)
        if fu is not None:
            fused_ok = fused_ok and bool(np.isfinite(fu).all())
            fused.add(i, a, fu, None, None)
        if phf is not None:
            final_ok = final_ok and bool(np.isfinite(phf).all())
            final.add(i, a, phf, ad, phdf)
    if not r.valid and ran:
        notes.append("online estimate: no valid dynamic model (reasons above), so it and "
                     "its figures are not results")
    if r.diagnostics.get("k_source") == "rls" and ran:
        notes.append("observer's k taken from Method 1's final, whole-record estimate: this "
                     "observer run is not causal (--observer-k rls-online or a value for one "
                     "that is)")
    elif r.diagnostics.get("k_source") == "rls-online" and ran:
        notes.append("observer's k taken from Method 1's estimate as it evolved (causal)")
    extra = {"roll_rate_residual_dps": resid.value(), "residual_from": t0}
    if not has_ref:
        return MethodScores(used, online_valid=bool(r.valid), notes=tuple(notes), **extra)
    peak = peak_abs(ref)
    on = online.figures(peak) if phi_any else None
    fu_fig = fused.figures(peak) if fused_src is not None and fused_ok else None
    fi_fig = final.figures(peak) if final_used and final_ok else None
    return MethodScores(used, on, bool(r.valid) and on is not None, fu_fig, fi_fig,
                        tuple(notes), **extra)


def scores(ident: Identification, t_from: float | None = None) -> dict[str, MethodScores]:
    """:func:`method_scores` of every method."""
    return {name: method_scores(r, ident, t_from) for name, r in ident.methods.items()}


def settle_offset(ident: Identification, settle: float | None) -> float | None:
    """``--settle`` [s after the record start] as a record time [s]."""
    if settle is None:
        return None
    if not math.isfinite(settle):
        raise InputError(f"settle must be a finite time in s, got {settle!r}")
    return float(ident.record.t[0]) + float(settle)


def road_scores(ident: Identification) -> ErrorFigures | None:
    """Errors of the roll to the horizontal against a reference to the horizontal (an
    INS), over :data:`ROAD_ERROR_WINDOW`; ``None`` without road estimate, reference, or
    when the reference is body roll relative to the road (the methods' figures judge
    that).  The reference is the record's (offsets removed) with the bank it was handed
    on without put back."""
    road = ident.road
    rec = ident.record
    if road is None or rec.roll_angle is None or road.reference_frame != "horizontal":
        return None
    ref = rec.roll_angle + road.bank       # identify took the bank out for the methods
    t0 = float(rec.t[0]) + min(ROAD_SKIP_S, 0.25 * rec.duration)
    return error_figures(rec.t, ref, road.roll_horizontal, None, None, t0)
