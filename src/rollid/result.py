"""What an identification returns: plain values that pickle.

:class:`MethodResult` is one method's answer on one record (final model,
validity and reasons, parameter histories, roll-angle series);
:class:`Identification` holds one per method together with the record.
:func:`error_figures` compares a roll-angle estimate with a reference.
"""

from __future__ import annotations

import dataclasses
import math
import weakref
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .model import G, RollModel
from .policy import DEFAULT_POLICY
from .record import Record

__all__ = ["ErrorFigures", "Identification", "Lazy", "MethodResult", "constant_series",
           "error_figures", "roll_settle_time", "settle_time", "settle_times", "stack_rows"]

# The settle time has one definition (``settle_times``), with the band and error of the
# policy; these names are the default policy's values, kept for callers that quote them.
SETTLE_BAND = DEFAULT_POLICY.settle_band
SETTLE_ROLL_ERROR = DEFAULT_POLICY.settle_roll_error
#: Error figures start this long after the settle time [s]: the roll-angle estimate carries
#: the pre-settle parameters for a few roll time constants (1/(ζ·ω_n) ≈ 0.2 s for a car).
SETTLE_MARGIN = DEFAULT_POLICY.settle_margin


#: Samples per block of the reductions below: a figure over a 1 h record at 1 kHz makes
#: no full-length temporary (each would be 29 MB), only 0.5 MB ones.
BLOCK = 1 << 16


def _blocks(n: int, start: int = 0):
    return ((i, min(i + BLOCK, n)) for i in range(start, n, BLOCK))


def _last_outside(t: np.ndarray, outside: Callable[[int, int], np.ndarray]) -> float:
    """The time after the last sample for which ``outside(i, j)`` (a mask of samples
    ``i:j``) is True: ``t[0]`` when there is none, nan when it is the last sample."""
    n = t.size
    last = -1
    for i, j in reversed(list(_blocks(n))):
        hit = np.flatnonzero(outside(i, j))
        if hit.size:
            last = i + int(hit[-1])
            break
    if last < 0:
        return float(t[0])
    return float(t[last + 1]) if last + 1 < n else math.nan


def _peak_abs(x: np.ndarray, start: int = 0) -> float:
    """max |x[start:]| without an |x| copy (nan if any sample is nan)."""
    peaks = [max(float(np.max(x[i:j])), -float(np.min(x[i:j])))
             for i, j in _blocks(x.size, start)]
    return float(np.max(peaks)) if peaks else math.nan


def settle_time(t: np.ndarray, history: np.ndarray, band: float = SETTLE_BAND) -> float:
    """First time [s] after which ``history`` stays within ±band·|final| of its final value.

    ``nan`` if the final value is not finite or the history never settles.
    """
    history = np.asarray(history)
    final = history[-1]
    if not np.isfinite(final) or final == 0:
        return math.nan
    tol = band * abs(final)
    return _last_outside(t, lambda i, j: ~(np.abs(history[i:j] - final) <= tol))


def roll_settle_time(t: np.ndarray, online: np.ndarray, final: np.ndarray,
                     error: float = SETTLE_ROLL_ERROR) -> float:
    """First time [s] after which the online roll angle stays within ``error`` · max|final|
    of the final model's roll angle ``final`` (``nan`` without a final roll angle)."""
    online, final = np.asarray(online), np.asarray(final)
    # an online roll angle not yet defined (nan before the first estimate) is not settled
    peak = _peak_abs(final)       # nan when any final sample is not finite
    if not peak > 0 or not math.isfinite(peak):
        return math.nan
    tol = error * peak
    return _last_outside(t, lambda i, j: ~(np.abs(online[i:j] - final[i:j]) <= tol))


def settle_times(t: np.ndarray, histories: dict[str, np.ndarray], online: np.ndarray,
                 final: np.ndarray, *, band: float = SETTLE_BAND,
                 error: float = SETTLE_ROLL_ERROR) -> dict[str, float]:
    """The settle times of one method, the one definition every output uses.

    Per parameter (``k1``, ``k2``, ``k``): the time after which its online history stays
    within ±``band`` of its final value; ``roll_angle``: the time after which the online
    roll angle stays within ``error`` of the peak of the final model's roll angle.  A
    method has settled (``MethodResult.settle_time``) at the latest of these.
    """
    out = {name: settle_time(t, h, band) for name, h in histories.items()}
    out["roll_angle"] = roll_settle_time(t, online, final, error)
    return out


# -- per-sample series that are not kept ---------------------------------------------------
# A result of a 1 h record at 1 kHz holds 3.6 M samples per series (29 MB each); a method
# has nine. What is a pure function of the record and the final model (the final model's
# roll angle, the fused roll angle, the online roll angle of a fixed-k observer) or a
# constant (the offline fit's "histories", a series of nan) is not stored: it is computed
# when asked for (the writers and the report ask once per output) and shared while anyone
# holds it.

def constant_series(value: float, n: int) -> np.ndarray:
    """``n`` samples of ``value`` as a read-only view of one float (0 bytes per sample)."""
    return np.broadcast_to(np.float64(value), (int(n),))


class Lazy:
    """A series computed by ``fn(*args)`` when asked for; ``fn`` may return a 2-D array
    whose rows are several series (:meth:`part` names one row).

    The result is not stored: a weak reference keeps it while any caller holds it (or
    holds one of its rows, a view of it), so reading series of one computation while
    one of them is held computes it once, and a series nobody holds costs no memory.
    ``fn`` must be a module-level function and ``args`` picklable (results pickle: the
    batch runner sends them between processes); an argument that is itself a
    :class:`Lazy` is computed first.
    """

    __slots__ = ("args", "fn", "index", "_ref")

    def __init__(self, fn: Callable[..., Any], *args: Any, index: int | None = None) -> None:
        self.fn, self.args, self.index = fn, args, index
        self._ref: weakref.ref | None = None

    def part(self, index: int) -> Lazy:
        """Row ``index`` of the 2-D array ``fn`` returns."""
        return Lazy(_row, self, index, index=-1)

    def known(self, value: np.ndarray) -> np.ndarray:
        """Take ``value`` (which must be what ``fn(*args)`` returns, e.g. computed with
        other outputs of the same run) as the held result; returns it read-only."""
        value.flags.writeable = False
        self._ref = weakref.ref(value)
        return value

    def get(self) -> np.ndarray:
        """The whole value (the held one when there is one)."""
        held = self._ref() if self._ref is not None else None
        if held is not None:
            return held
        val = np.asarray(self.fn(*(a() if isinstance(a, Lazy) else a for a in self.args)))
        val.flags.writeable = False   # shared by every caller while held
        self._ref = weakref.ref(val)
        return val

    def __call__(self) -> np.ndarray:
        if self.index == -1:               # a row: the parent keeps the reference
            return _row(*self.args)
        return self.get()

    def __getstate__(self) -> tuple[Any, ...]:
        return (self.fn, self.args, self.index)

    def __setstate__(self, state: tuple[Any, ...]) -> None:
        self.fn, self.args, self.index = state
        self._ref = None


def _row(parent: Lazy, index: int) -> np.ndarray:
    # a view: holding it keeps the whole computation (and so its other rows) alive
    return parent.get()[index]


def stack_rows(*series: np.ndarray) -> np.ndarray:
    """Series of equal length as the rows of one C-contiguous 2-D array (for
    :meth:`Lazy.part`)."""
    out = np.empty((len(series), np.asarray(series[0]).size))
    for i, x in enumerate(series):
        out[i] = x
    return out


class _Series:
    """A dataclass field that may hold a :class:`Lazy`: reading it gives the array."""

    def __init__(self, default: Any = dataclasses.MISSING) -> None:
        self.default = default

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, obj: Any, owner: type | None = None) -> Any:
        if obj is None:
            if self.default is dataclasses.MISSING:
                raise AttributeError(self.name)   # no default: a required field
            return self.default
        val = obj.__dict__[self.name]
        return val() if isinstance(val, Lazy) else val

    def __set__(self, obj: Any, value: Any) -> None:
        obj.__dict__[self.name] = value


@dataclass(frozen=True)
class ErrorFigures:
    """Roll-angle and roll-rate errors against a reference, after ``t_from`` [s].

    max_phi_deg : max |φ − φ̂| [deg]; max_phi_pct : that, in % of max |φ|;
    rms_phi_deg : RMS of φ − φ̂ [deg]; max_phidot_dps : max |φ̇ − φ̂̇| [deg/s].
    """

    t_from: float
    max_phi_deg: float
    max_phi_pct: float
    rms_phi_deg: float
    max_phidot_dps: float

    def as_dict(self) -> dict[str, float]:
        return {
            "t_from_s": self.t_from,
            "max_abs_e_phi_deg": self.max_phi_deg,
            "max_abs_e_phi_pct": self.max_phi_pct,
            "rms_e_phi_deg": self.rms_phi_deg,
            "max_abs_e_phidot_deg_s": self.max_phidot_dps,
        }


def error_figures(
    t: np.ndarray,
    phi_ref: np.ndarray,
    phi_est: np.ndarray,
    phidot_ref: np.ndarray | None,
    phidot_est: np.ndarray | None,
    t_from: float = 0.0,
) -> ErrorFigures:
    """Error figures of an estimate against a reference from ``t_from`` on.

    The % figure is relative to max |φ| over the whole record, as in the paper.
    """
    t, phi_ref, phi_est = np.asarray(t), np.asarray(phi_ref), np.asarray(phi_est)
    if phidot_ref is not None and phidot_est is not None:
        phidot_ref, phidot_est = np.asarray(phidot_ref), np.asarray(phidot_est)
    # t increases: the window is a suffix of the record, taken by blocks (no copies)
    i0 = int(np.searchsorted(t, t_from, side="left")) if t_from == t_from else t.size
    if i0 >= t.size:
        nan = math.nan
        return ErrorFigures(t_from, nan, nan, nan, nan)
    peak = _peak_abs(phi_ref)
    emax, ss, edmax = [], 0.0, []
    for i, j in _blocks(t.size, i0):
        e = phi_ref[i:j] - phi_est[i:j]
        emax.append(float(np.max(np.abs(e))))
        ss += float(np.dot(e, e))
        if phidot_ref is not None and phidot_est is not None:
            edmax.append(float(np.max(np.abs(phidot_ref[i:j] - phidot_est[i:j]))))
    max_e = float(np.max(emax))
    max_ed = math.degrees(float(np.max(edmax))) if edmax else math.nan
    return ErrorFigures(
        t_from=float(t_from),
        max_phi_deg=math.degrees(max_e),
        max_phi_pct=100.0 * max_e / peak if peak > 0 else math.nan,
        rms_phi_deg=math.degrees(math.sqrt(ss / (t.size - i0))),
        max_phidot_dps=max_ed,
    )


@dataclass(frozen=True, eq=False)
class MethodResult:
    """One identification method's answer on one record.

    Attributes
    ----------
    method : "rls" (Method 1), "smo" (Method 2, sliding-mode observer) or "oe" (Method 3,
        offline output-error fit: its histories are constant and its "online" series is
        the final model's).
    config : the configuration name ("default", "paper", ...).
    model : the final identified :class:`RollModel`, or ``None`` when invalid.
    valid : whether ``model`` may be used; ``reasons`` says why not (or notes).
    t : time [s] of the histories and series below (the record's time base).
    k1, k2, k : parameter histories [1/s², 1/s, rad/m], ``nan`` where undefined.
    settle : per parameter (``k1``, ``k2``, ``k``) the time [s] after which it stays
        within ±``Policy.settle_band`` (5 %) of its final value, and ``roll_angle``: the
        time after which the online roll angle stays within ``Policy.settle_roll_error``
        (5 %) of the peak of the final model's roll angle (``nan`` when it never does,
        or when there is no final model); see :func:`settle_times`.
    roll_angle, roll_rate : online, causal φ̂ [rad] and φ̂̇ [rad/s] computed
        with the parameters as they evolved.
    roll_angle_final, roll_rate_final : φ̂, φ̂̇ over the whole record from the
        model finally used: for "dynamic", re-simulated with the final model; for
        "gradient", K0·a_y fused with the integrated roll rate (φ̂̇ is then the
        measured roll rate); ``nan`` for "none".
    roll_angle_fused : the online φ̂ of the model used, fused causally with the
        measured roll rate (complementary filter: roll rate above, model below
        1/(2π·0.3 s) for a dynamic model; the gradient fusion for "gradient");
        ``nan`` for "none".
    identifiable : "dynamic", "gradient" or "none": what the record supports.
    model_used : "dynamic", "gradient" or "none": what gives the roll angle, after the
        honest model choice (a dynamic model must beat the static one on held-out data).
    gradient : roll gradient k/k1 [rad per m/s², body frame] of the model used (from
        the dynamic model, or the static fit); ``nan`` for "none".
    diagnostics : figures behind the verdicts (conditioning, coherence, ...).
    uncertainty : 95 % intervals of the figures of ``model`` (``"k1_ci95": [lo, hi]``, ...,
        see :mod:`rollid.uncertainty`), with ``"sd"`` and ``"basis"``; empty when none.
    """

    method: str
    config: str
    model: RollModel | None
    valid: bool
    reasons: tuple[str, ...]
    t: np.ndarray
    # each series may be given as a Lazy (computed when read, not kept; see Lazy)
    k1: np.ndarray = _Series()
    k2: np.ndarray = _Series()
    k: np.ndarray = _Series()
    settle: dict[str, float]
    roll_angle: np.ndarray = _Series()
    roll_rate: np.ndarray = _Series()
    roll_angle_final: np.ndarray = _Series()
    roll_rate_final: np.ndarray = _Series()
    roll_angle_fused: np.ndarray | None = _Series(None)
    identifiable: str = "dynamic"
    model_used: str = "dynamic"
    gradient: float = math.nan
    diagnostics: dict[str, Any] = field(default_factory=dict)
    uncertainty: dict[str, Any] = field(default_factory=dict)

    def replace(self, **changes: Any) -> MethodResult:
        """A copy with some fields changed; series given lazily stay lazy
        (``dataclasses.replace`` would compute them all)."""
        kept = {f.name: self.__dict__[f.name] for f in dataclasses.fields(self)}
        return type(self)(**{**kept, **changes})

    @property
    def gradient_deg_per_g(self) -> float:
        """Roll gradient of the model used [deg/g]."""
        return math.degrees(self.gradient) * G

    @property
    def settle_time(self) -> float:
        """Time [s] by which the method has settled: its parameters within their band
        and its online roll angle within its error (max over :attr:`settle`)."""
        vals = list(self.settle.values())
        return math.nan if any(math.isnan(v) for v in vals) else max(vals)

    def error_start(self, t_from: float | None = None, final: bool = False) -> float:
        """The one definition of where error figures begin [s, record time].

        ``t_from`` when given (the same for every method and series); else, for the
        online (and online, fused) estimates, the settle time plus ``SETTLE_MARGIN``
        (the whole record when a method never settles); for the final model's roll
        angle, which uses no pre-settle parameter, the whole record.
        """
        if t_from is not None:
            return float(t_from)
        start = float(self.t[0])
        if final:
            return start
        ts = self.settle_time + SETTLE_MARGIN
        return start if math.isnan(ts) else max(start, float(ts))

    def errors(
        self, roll_angle_ref: np.ndarray, roll_rate_ref: np.ndarray | None = None,
        t_from: float | None = None, final: bool = False, fused: bool = False,
    ) -> ErrorFigures:
        """Error figures against a reference roll angle [rad] (and roll rate [rad/s]).

        ``t_from`` defaults to :meth:`error_start`; ``final`` selects the
        series re-simulated with the final model instead of the online one,
        ``fused`` the online one fused with the roll rate.
        """
        if t_from is None:
            t_from = self.error_start(final=final)
        if fused and self.roll_angle_fused is not None:
            # the fusion gives no roll-rate estimate of its own: φ̂̇ is the measured one
            return error_figures(self.t, roll_angle_ref, self.roll_angle_fused, None, None,
                                 t_from)
        phi = self.roll_angle_final if final else self.roll_angle
        phid = self.roll_rate_final if final else self.roll_rate
        return error_figures(self.t, roll_angle_ref, phi, roll_rate_ref, phid, t_from)


@dataclass(frozen=True, eq=False)
class Identification:
    """All methods' answers on one record.

    record : the record as the methods saw it (offsets removed, skew compensated;
        the reference roll angle offset-corrected alike); ``original`` is the one
        given, untouched. ``notes`` say what was done to it and what that leaves.
    identifiability : the per-record verdict (``Identifiability.as_dict()`` form).
    """

    record: Record
    methods: dict[str, MethodResult]
    original: Record | None = None
    notes: tuple[str, ...] = ()
    identifiability: dict[str, Any] = field(default_factory=dict)
    #: roll to the horizontal and road bank (:class:`rollid.road.RoadEstimate`), when the
    #: record had speed and yaw rate
    road: Any = None

    def __getitem__(self, method: str) -> MethodResult:
        return self.methods[method]

    def __iter__(self):
        return iter(self.methods.values())

    def errors(self, t_from: float | None = None, final: bool = False) -> dict[str, ErrorFigures]:
        """Error figures per method against the record's reference roll angle.

        Raises ``ValueError`` when the record has no reference roll angle.
        """
        rec = self.record
        if rec.roll_angle is None:
            raise ValueError(f"{rec.source}: no reference roll angle to compare with")
        return {name: r.errors(rec.roll_angle, rec.roll_rate, t_from, final)
                for name, r in self.methods.items()}
