"""One validated measurement: the single place where input is checked.

Every path into rollid (a file reader, the simulator, a user's arrays, a live
stream) ends in a :class:`Record`.  The per-sample kernels behind the
estimators never see anything but finite float64 arrays on a uniform time
base, because this is the only gate and it refuses everything else with a
message that names the source, the channel and the problem.

Units inside a Record are SI: s, m/s², rad, rad/s, m/s.
"""

from __future__ import annotations

import dataclasses
import math
import mmap
import weakref
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .errors import InputError

__all__ = ["InputError", "Record", "check_excitation", "check_signal", "check_time",
           "checked_signal", "surely_uniform"]

#: Relative jitter of the sample interval that still counts as uniform: the one tolerance
#: for "uniform" (the gate refuses more; the file readers resample more).
UNIFORM_TOLERANCE = 1e-3
#: Fewest samples an identification can work with (a few eigen-periods at 100 Hz).
MIN_SAMPLES = 50
#: Below these RMS levels (about the mean) a record carries no lateral excitation at all.
#: (Not the model check's band-limited threshold, ``Policy.min_ay_band_rms``.)
MIN_AY_RMS = 0.05         # m/s²
MIN_ROLL_RATE_RMS = 1e-4  # rad/s
# every optional or required signal a Record carries besides time, in one order
SIGNAL_ROLES = ("ay", "roll_rate", "roll_angle", "speed", "steer", "yaw_rate", "ax")


def _frozen(x: Any) -> bool:
    """True for a 1-D float64 array that no reference can modify."""
    if not (isinstance(x, np.ndarray) and x.dtype == np.float64 and x.ndim == 1):
        return False
    while isinstance(x, np.ndarray):
        if x.flags.writeable:
            return False
        x = x.base
    # a read-only map of a file (the readers' out-of-core channels, rollid.io.ondisk)
    return x is None or (isinstance(x, memoryview) and x.readonly
                         and isinstance(x.obj, mmap.mmap) and memoryview(x.obj).readonly)


def check_signal(
    x: Any, name: str, *, n: int | None = None, source: str | None = None
) -> np.ndarray:
    """Return ``x`` as a read-only float64 copy after checking it is a finite 1-D signal
    (``x`` itself if it is already a read-only float64 array that owns its data).  An
    array this returned, or a view of one (a chunk of a Record's channel, which the
    estimators check per chunk), is returned without a second pass over its samples
    (:func:`checked_signal`)."""
    if checked_signal(x):
        if n is not None and x.size != n:
            raise InputError(f"has {x.size} samples but the time base has {n} (mismatched "
                             "lengths)", source=source, channel=name)
        return x
    try:
        # An array nobody can write any more (read-only, owning its data or viewing only
        # read-only arrays) is shared, not copied: a 10 h record at 1 kHz is 290 MB a signal.
        arr = x if _frozen(x) else np.array(x, dtype=np.float64, copy=True)
    except (TypeError, ValueError) as exc:
        raise InputError(f"not numeric ({exc})", source=source, channel=name) from None
    if arr.ndim != 1:
        raise InputError(f"expected a 1-D signal, got shape {arr.shape}", source=source,
                         channel=name)
    if n is not None and arr.size != n:
        raise InputError(f"has {arr.size} samples but the time base has {n} (mismatched "
                         "lengths)", source=source, channel=name)
    bad = ~np.isfinite(arr)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        kind = "NaN" if np.isnan(arr[i]) else "infinite"
        raise InputError(f"{int(bad.sum())} non-finite value(s), first is {kind} at sample {i}",
                         source=source, channel=name)
    arr.setflags(write=False)
    _CHECKED_SIGNAL[id(arr)] = arr
    return arr


#: Arrays :func:`check_signal` returned (by identity, while they live): finite, 1-D,
#: float64 and read-only, as is every view of them.
_CHECKED_SIGNAL: weakref.WeakValueDictionary[int, np.ndarray] = weakref.WeakValueDictionary()


def checked_signal(x: Any) -> bool:
    """True when ``x`` is an array :func:`check_signal` returned or a read-only float64
    1-D view of one (a chunk of a Record's channel): finite, and nobody can change it, so
    it needs no check again (~2 ms per pass over 1 h at 1 kHz and signal, for each of
    the estimators' per-chunk checks)."""
    depth = 0
    while isinstance(x, np.ndarray) and depth < 4:
        if _CHECKED_SIGNAL.get(id(x)) is x:
            return True
        if x.flags.writeable or x.dtype != np.float64 or x.ndim != 1:
            return False
        x = x.base
        depth += 1
    return False


#: Time bases that passed :func:`check_time` (by identity; read-only arrays nobody can
#: change): ``Record.replace`` keeps the time base, and is called for every preprocessing
#: step, so the same 3.6 M stamps of a 1 h record are not checked again each time.
_CHECKED_TIME: weakref.WeakValueDictionary[int, np.ndarray] = weakref.WeakValueDictionary()
#: (min, max) of the steps of each time base in ``_CHECKED_TIME`` (or bounds of them: a
#: stretch inherits its record's), by id while the array lives: a stretch of a time base
#: whose steps' range settles uniformity (:func:`surely_uniform`) needs no look at its
#: own steps.
_STEP_RANGE: dict[int, tuple[float, float]] = {}


def _checked(t: np.ndarray, lo: float, hi: float) -> None:
    """Register ``t`` as checked, its steps within [lo, hi]."""
    _CHECKED_TIME[id(t)] = t
    _STEP_RANGE[id(t)] = (lo, hi)
    weakref.finalize(t, _STEP_RANGE.pop, id(t), None)


def _step_range(t: np.ndarray) -> tuple[float, float] | None:
    """The registered step bounds of a checked time base, else None."""
    if _CHECKED_TIME.get(id(t)) is t:
        return _STEP_RANGE.get(id(t))
    return None


def check_time(t: Any, *, source: str | None = None, name: str = "time") -> np.ndarray:
    """Check a time base: finite, strictly increasing, uniform, long enough."""
    if isinstance(t, np.ndarray) and _CHECKED_TIME.get(id(t)) is t and _frozen(t):
        return t
    t = check_signal(t, name, source=source)
    if t.size < MIN_SAMPLES:
        raise InputError(f"too short: {t.size} samples, at least {MIN_SAMPLES} needed",
                         source=source, channel=name)
    # one full-length temporary (the steps), reordered in place by the median: a 1 h
    # record at 1 kHz is 29 MB per signal, and a Record is made for every stretch
    dt = np.diff(t)
    if not dt.min() > 0:
        i = int(np.argmax(dt <= 0))
        raise InputError(f"time is not strictly increasing at sample {i + 1} "
                         f"({t[i]!r} -> {t[i + 1]!r})", source=source, channel=name)
    lo, hi = float(dt.min()), float(dt.max())
    if not surely_uniform(lo, hi):
        _check_uniform(dt, lo, hi, source, name)
    del dt
    _checked(t, lo, hi)
    return t


def surely_uniform(lo: float, hi: float) -> bool:
    """True when steps in [lo, hi] pass the uniformity test whatever their median ts:
    ts lies in [lo, hi], so max |dt − ts| / ts <= (hi − lo) / lo (also as rounded: each
    operation is monotone).  The median (a partition of every step: ~10 ms per million)
    is needed only when this fails."""
    return (hi - lo) / lo <= UNIFORM_TOLERANCE


def _check_uniform(dt: np.ndarray, lo: float, hi: float, source: str | None, name: str
                   ) -> None:
    """The uniformity test on the steps ``dt`` (reordered in place), min ``lo``, max ``hi``."""
    ts = float(np.median(dt, overwrite_input=True))
    dev = max(hi - ts, ts - lo) / ts      # max |dt - ts| / ts, without |dt - ts| arrays
    if dev > UNIFORM_TOLERANCE:
        raise InputError(f"time base is not uniform (sample interval varies by {dev:.1%}); "
                         "resample it first (the file readers do this)", source=source,
                         channel=name)


@dataclass(frozen=True, eq=False)
class Record:
    """A uniform-rate measurement of one drive (or one segment of it), in SI units.

    Attributes
    ----------
    t : time [s], strictly increasing and uniform.
    ay : lateral acceleration [m/s²], as read by a chassis-fixed sensor when
        ``ay_frame == "body"`` (the paper's a_y,m, including g·sin φ), or
        gravity-compensated when ``ay_frame == "road"``.
    roll_rate : roll rate [rad/s].
    roll_angle : optional reference roll angle [rad] (ground truth, INS).
    speed : optional longitudinal speed [m/s].
    steer : optional steering-wheel angle [rad].
    yaw_rate : optional yaw rate r [rad/s] (with speed: road bank, roll to the horizontal).
    ax : optional longitudinal acceleration a_x,m [m/s²] as a chassis-fixed sensor reads it
        (with speed: pitch, for the Euler kinematics of the roll to the horizontal).
    source : where it came from (file name, "simulation", ...), used in messages.
    channels : the original channel name behind each role ("ay" -> "Car.ay").
    units : the unit each role was read in ("roll_rate" -> "deg/s").
    meta : anything else worth keeping (vehicle, manoeuvre, true parameters).
    """

    t: np.ndarray
    ay: np.ndarray
    roll_rate: np.ndarray
    roll_angle: np.ndarray | None = None
    speed: np.ndarray | None = None
    steer: np.ndarray | None = None
    yaw_rate: np.ndarray | None = None
    ax: np.ndarray | None = None
    ay_frame: str = "body"
    source: str = "arrays"
    channels: dict[str, str] = field(default_factory=dict)
    units: dict[str, str] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        src = self.source
        t = check_time(self.t, source=src, name=self.channels.get("t", "time"))
        object.__setattr__(self, "t", t)
        for role in SIGNAL_ROLES:
            val = getattr(self, role)
            if val is None:
                continue
            object.__setattr__(self, role, check_signal(val, self.channels.get(role, role),
                                                        n=t.size, source=src))
        if self.ay_frame not in ("body", "road"):
            raise InputError(f"ay_frame must be 'body' or 'road', not {self.ay_frame!r}",
                             source=src, channel=self.channels.get("ay", "ay"))
        object.__setattr__(self, "channels", dict(self.channels))
        object.__setattr__(self, "units", dict(self.units))
        object.__setattr__(self, "meta", dict(self.meta))

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.t.size)

    @property
    def dt(self) -> float:
        """Sample interval [s]."""
        return float((self.t[-1] - self.t[0]) / (self.t.size - 1))

    @property
    def fs(self) -> float:
        """Sample rate [Hz]."""
        return 1.0 / self.dt

    @property
    def duration(self) -> float:
        """Length of the record [s]."""
        return float(self.t[-1] - self.t[0])

    def name_of(self, role: str) -> str:
        """The channel name to quote in a message about ``role``."""
        return self.channels.get(role, role)

    def replace(self, **changes: Any) -> Record:
        """A new Record with some fields changed, validated like any other."""
        return dataclasses.replace(self, **changes)

    def slice(self, start: int, stop: int) -> Record:
        """The samples ``start:stop`` as a new Record (same source and metadata).

        A contiguous stretch of a validated record is finite and strictly increasing
        already: only what a stretch can fail on its own is checked (its length, and its
        steps' uniformity, whose median is taken only when their range does not settle
        it: :func:`surely_uniform`); anything else is validated like any new Record
        (the same verdicts and messages).  A held-out fold of a 1 h record at 1 kHz:
        well under 1 ms instead of ~20 ms."""
        parts = {r: (None if getattr(self, r) is None else getattr(self, r)[start:stop])
                 for r in ("t", *SIGNAL_ROLES)}
        t = parts["t"]
        if t.size >= MIN_SAMPLES and t.base is not None and _frozen(t):
            # the record's steps bound the stretch's: when they settle it, no look at them
            bounds = _step_range(self.t)
            if bounds is None or not surely_uniform(*bounds):
                dt = np.diff(t)
                bounds = (float(dt.min()), float(dt.max()))
                del dt
            if surely_uniform(*bounds):
                return self._trusted(parts, bounds)
        return self.replace(**parts)

    def _trusted(self, parts: dict[str, Any], bounds: tuple[float, float]) -> Record:
        """A copy with the arrays in ``parts`` (read-only views of this record's own,
        which passed the gate; the new time base's steps within ``bounds``) not
        validated again."""
        new = object.__new__(type(self))
        for f in dataclasses.fields(self):
            object.__setattr__(new, f.name, parts.get(f.name, getattr(self, f.name)))
        for name in ("channels", "units", "meta"):
            object.__setattr__(new, name, dict(getattr(self, name)))
        _checked(new.t, *bounds)
        return new


#: Samples per block of the whole-record reductions below (0.5 MB per temporary).
BLOCK = 1 << 16


def rms_about_mean(x: np.ndarray) -> float:
    """Standard deviation that cannot overflow: computed on ``x`` scaled to at most 1
    (``np.std`` of a constant 1e308 is inf or NaN, which would pass any ``<`` test).
    Summed by blocks (two passes: mean, then squares about it), so that no copy of a long
    signal is made."""
    n = x.size
    scale = max(float(np.max(x)), -float(np.min(x))) if n else 0.0
    if scale == 0.0 or not np.isfinite(scale):
        return 0.0 if scale == 0.0 else float("nan")
    total = 0.0
    for i in range(0, n, BLOCK):
        total += float(np.sum(x[i:i + BLOCK] / scale))
    mean = total / n
    ss = 0.0
    for i in range(0, n, BLOCK):
        d = x[i:i + BLOCK] / scale - mean
        ss += float(np.dot(d, d))
    return math.sqrt(ss / n) * scale


def check_excitation(record: Record) -> None:
    """Refuse a record with nothing to identify: an a_y that does not vary (no lateral
    excitation) or a roll rate that is constant. Raises :class:`InputError`."""
    ay_rms = rms_about_mean(record.ay)
    if ay_rms < MIN_AY_RMS:
        raise InputError(f"no lateral excitation: a_y varies by only {ay_rms:.3g} m/s² RMS "
                         f"about its mean (at least {MIN_AY_RMS} needed, e.g. steering steps, "
                         "a slalom or a sine sweep)", source=record.source,
                         channel=record.name_of("ay"))
    p_rms = rms_about_mean(record.roll_rate)
    if p_rms < MIN_ROLL_RATE_RMS:
        raise InputError(f"constant signal: the roll rate is constant ({p_rms:.3g} rad/s RMS "
                         "about its mean): nothing to identify", source=record.source,
                         channel=record.name_of("roll_rate"))
