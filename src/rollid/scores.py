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

from .record import InputError, Record
from .result import (
    SETTLE_BAND,
    SETTLE_MARGIN,
    SETTLE_ROLL_ERROR,
    ErrorFigures,
    ErrorSums,
    Identification,
    MethodResult,
    error_figures,
    error_part,
    peak_abs,
    series_blocks,
    start_index,
    window_start,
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


def _residual_part(i0: int, i: int, a: np.ndarray, b: np.ndarray
                   ) -> tuple[bool, float] | None:
    """One block's share of :class:`_Residual` (any |a − b| finite, its max ignoring nan),
    ``None`` for a block before the window from sample ``i0``."""
    k = max(0, i0 - i)
    if k >= a.size:
        return None
    e = np.abs(a[k:] - b[k:])
    return bool(np.isfinite(e).any()), float(np.max(e, where=~np.isnan(e), initial=0.0))


class _Residual:
    """max |φ̇ − φ̂̇| over ``t >= t0``, ignoring nan (nan when no sample is finite)."""

    def __init__(self, t: np.ndarray, t0: float) -> None:
        self.i0 = start_index(t, t0)
        self.peak, self.finite = 0.0, False

    def add(self, i: int, a: np.ndarray, b: np.ndarray) -> None:
        self.take(_residual_part(self.i0, i, a, b))

    def take(self, part: tuple[bool, float] | None) -> None:
        if part is not None:
            self.finite = self.finite or part[0]
            self.peak = max(self.peak, part[1])

    def value(self) -> float:
        return math.degrees(self.peak) if self.finite else math.nan


def _max_abs_difference(a: np.ndarray, b: np.ndarray, t: np.ndarray, t0: float) -> float:
    """max |a − b| [deg/s from rad/s] over ``t >= t0``, ignoring nan (nan when no sample is
    finite); by blocks, without full-length temporaries."""
    acc = _Residual(t, t0)
    for i, (x, y) in series_blocks([a, b], t.size):
        acc.add(i, x, y)
    return acc.value()


def score_series(r: MethodResult, record: Record, fused: bool, final: bool
                 ) -> tuple[Any, ...]:
    """The series :func:`method_scores` reads, side by side (``None`` where not read):
    k, the online roll angle and rate, the fused roll angle (``fused``: for a valid
    dynamic model), the final roll angle and rate (``final``: for a model used), the
    reference roll angle and the measured roll rate."""
    has_ref = record.roll_angle is not None
    fin = [r.source("roll_angle_final"), r.source("roll_rate_final")] \
        if has_ref and final else [None, None]
    return (r.source("k"), r.source("roll_angle"), r.source("roll_rate"),
            r.source("roll_angle_fused") if has_ref and fused else None, *fin,
            record.roll_angle, record.roll_rate)


class ScoreParts:
    """:func:`method_scores`'s sums, gathered block by block (:meth:`add`), each block
    from the start of the online window as known when it was read: the pass that finds
    the settle times (``identify._finish``, :func:`rollid.result.settle_times`) gathers
    them while the window still moves with the settle times.  :meth:`take` hands them
    to the figures only if every block was read with the final window's start, so the
    figures are the same sums in the same order as one pass over that window."""

    def __init__(self, t: np.ndarray, series: tuple[Any, ...]) -> None:
        self.t, self.series = t, series
        self.ran = self.phi_any = False
        self.fused_ok = self.final_ok = True
        # per block: start, size, online window start, final window start, the parts
        self.blocks: list[tuple[int, int, int, int, tuple[Any, ...]]] = []

    def visit(self, i: int, blocks: tuple[np.ndarray | None, ...],
              settle: dict[str, float]) -> None:
        """``settle_times``'s per-block call: the window from the settle times so far."""
        self.add(i, blocks, start_index(self.t, window_start(self.t, settle)),
                 start_index(self.t, window_start(self.t, settle, final=True)))

    def add(self, i: int, blocks: tuple[np.ndarray | None, ...], i0: int, i0_final: int
            ) -> None:
        k, phi, phid, fu, phf, phdf, a, ad = blocks
        self.ran = self.ran or bool(np.isfinite(k).any())
        # parts: residual, then online, fused, final errors (None where not read)
        parts: tuple[Any, ...] = (_residual_part(i0, i, ad, phid),)
        if a is not None:
            self.phi_any = self.phi_any or bool(np.isfinite(phi).any())
            on = error_part(i0, i, a, phi, ad, phid)
            fus = fin = None
            if fu is not None:
                self.fused_ok = self.fused_ok and bool(np.isfinite(fu).all())
                fus = error_part(i0, i, a, fu, None, None)
            if phf is not None:
                self.final_ok = self.final_ok and bool(np.isfinite(phf).all())
                fin = error_part(i0_final, i, a, phf, ad, phdf)
            parts += (on, fus, fin)
        self.blocks.append((i, ad.size, i0, i0_final, parts))

    def fits(self, r: MethodResult, series: tuple[Any, ...]) -> bool:
        """Gathered over the whole of these very series (identity: a result whose series
        were replaced does not fit)."""
        at = 0
        for i, size, *_ in self.blocks:
            if i != at:
                return False
            at += size
        return (at == r.t.size and r.t is self.t and len(series) == len(self.series)
                and all(x is None or x is y for x, y in zip(series, self.series, strict=True)))

    def take(self, resid: _Residual, sums: list[ErrorSums | None]) -> bool:
        """Add the parts to ``resid`` and ``sums`` (online, fused, final; ``None`` where
        not wanted; empty without a reference), if every block was read with their
        windows' starts (a block's part depends only on where in it the window starts)."""
        def cut(i: int, size: int, start: int) -> int:
            return min(max(start - i, 0), size)

        wants = [resid, *sums]
        for i, size, i0, i0_final, _ in self.blocks:
            used = (i0, i0, i0, i0_final)   # residual, online, fused, final
            for j, acc in enumerate(wants):
                # a block before the window adds nothing, whatever start it was read with
                if acc is not None and cut(i, size, acc.i0) < size and \
                        cut(i, size, used[j]) != cut(i, size, acc.i0):
                    return False
        for i, size, *_, parts in self.blocks:
            for acc, part in zip(wants, parts, strict=False):
                if acc is not None and cut(i, size, acc.i0) < size:
                    acc.take(part)
        return True


def method_scores(r: MethodResult, ident: Identification, t_from: float | None = None
                  ) -> MethodScores:
    """Error figures of one method; ``t_from`` [s, record time] overrides every window.

    One pass over the method's series by blocks (:func:`rollid.result.series_blocks`):
    a series that is computed when read (``Lazy``) is streamed, never held whole; or
    none, when the pass that found the settle times gathered the same sums
    (:class:`ScoreParts`)."""
    rec = ident.record
    used = used_roll_angle(r)
    notes: list[str] = []
    n = r.t.size
    t0 = r.error_start(t_from)
    ref = rec.roll_angle
    has_ref = ref is not None
    dynamic = used.model_used == "dynamic"
    final_used = used.model_used != "none"
    series = score_series(r, rec, dynamic, final_used)
    fused_src = series[3]
    resid = _Residual(r.t, t0)
    online = ErrorSums(r.t, t0)
    fused = ErrorSums(r.t, t0)
    final = ErrorSums(r.t, r.error_start(t_from, final=True))
    wanted = [online, fused if series[3] is not None else None,
              final if series[4] is not None else None] if has_ref else []
    # the sums of the settle pass, when they are this result's; else a pass of our own
    parts = r.score_parts
    if not (isinstance(parts, ScoreParts) and parts.fits(r, series)
            and parts.take(resid, wanted)):
        parts = ScoreParts(r.t, series)
        for i, b in series_blocks(series, n):
            parts.add(i, b, resid.i0, final.i0)
        ok = parts.take(resid, wanted)
        assert ok   # read with these very windows
    ran, phi_any, fused_ok, final_ok = parts.ran, parts.phi_any, parts.fused_ok, \
        parts.final_ok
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
