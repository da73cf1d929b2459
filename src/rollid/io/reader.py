"""From a measurement file to validated, uniform-rate SI :class:`Record` segments.

The steps, the same for every format, each reported in ``record.meta["notes"]``
(and doubts in ``record.meta["warnings"]``):

1. pick the channels (given names, else built-in aliases) and their units
   (``units=`` > the file's own > a unit in the name > the alias' source > SI,
   an assumption that is said);
2. per channel: drop NaN/empty samples, sort, merge duplicate time stamps (by
   averaging), detect saturated stretches, find gaps;
3. gaps longer than ``max_gap`` split the record into segments (``on_gap="split"``),
   are bridged anyway (``"bridge"``) or refused (``"error"``); shorter ones are
   bridged by linear interpolation and counted;
4. onto one uniform time base (the fastest of a_y and roll rate, or ``fs``) by
   linear interpolation, after a zero-phase low-pass where a channel is decimated;
   files already uniform are passed through untouched;
5. plausibility (a roll rate that looks like deg/s read as rad/s ...) and, with
   ``check=True``, the refusals: constant signal, no lateral excitation.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..record import (
    MIN_AY_RMS,
    MIN_SAMPLES,
    UNIFORM_TOLERANCE,
    InputError,
    Record,
    check_excitation,
    surely_uniform,
)
from .aliases import Alias, find_alias
from .formats import RawData, open_raw
from .ondisk import DEFAULT_BUDGET, ColumnSink, blocks, is_mapped, scratch
from .units import Unit, split_name_unit, unit_for_role, unit_from_suffix

__all__ = ["AY_MIN_STD", "DEFAULT_MAX_GAP", "check_excitation", "read_record", "read_records"]

#: Longest gap [s] bridged by interpolation by default (10 samples at 100 Hz).
DEFAULT_MAX_GAP = 0.1
#: Below this RMS of a_y about its mean [m/s²] there is no lateral excitation to learn from
#: (a good MEMS accelerometer's noise is about 0.01–0.02 m/s² RMS); the core's threshold.
AY_MIN_STD = MIN_AY_RMS

ROLES = ("ay", "roll_rate", "roll_angle", "speed", "steer", "yaw_rate", "ax")
REQUIRED = ("ay", "roll_rate")
_ROLE_WORDS = {
    "t": "time", "ay": "lateral acceleration", "roll_rate": "roll rate",
    "roll_angle": "roll angle", "speed": "speed", "steer": "steering angle",
    "yaw_rate": "yaw rate", "ax": "longitudinal acceleration",
}
_OPTION = {"t": "--time", "ay": "--ay", "roll_rate": "--roll-rate",
           "roll_angle": "--roll-angle", "speed": "--speed", "steer": "--steer",
           "yaw_rate": "--yaw-rate", "ax": "--ax"}
_ROLE_KEYS = {"t": "t", "time": "t", "ay": "ay", "roll_rate": "roll_rate", "roll-rate": "roll_rate",
              "rollrate": "roll_rate", "roll_angle": "roll_angle", "roll-angle": "roll_angle",
              "roll": "roll_angle", "speed": "speed", "steer": "steer", "steering": "steer",
              "yaw_rate": "yaw_rate", "yaw-rate": "yaw_rate", "yawrate": "yaw_rate",
              "ax": "ax"}

_SI_DEFAULT = {"t": "s", "ay": "m/s^2", "roll_rate": "rad/s", "roll_angle": "rad",
               "speed": "m/s", "steer": "rad", "yaw_rate": "rad/s", "ax": "m/s^2"}

# Magnitudes beyond which a unit is probably wrong, in SI, with the likely fix.
_IMPLAUSIBLE = {
    "roll_rate": (1.5, "a car body rolls at well under 1.5 rad/s (86 deg/s)", "deg/s"),
    "roll_angle": (0.35, "a car body rolls well under 0.35 rad (20 deg)", "deg"),
    "ay": (30.0, "a car's lateral acceleration stays under 30 m/s^2 (3 g)", "mg"),
    "speed": (110.0, "a car drives under 110 m/s (400 km/h)", "km/h"),
    "steer": (15.0, "a steering wheel turns less than 15 rad (860 deg)", "deg"),
    "yaw_rate": (3.0, "a car yaws at well under 3 rad/s (170 deg/s)", "deg/s"),
    "ax": (30.0, "a car's longitudinal acceleration stays under 30 m/s^2 (3 g)", "mg"),
}


@dataclass
class _Channel:
    role: str
    spec: str             # as given or found, maybe with a leading '-'
    name: str             # the channel in the file
    sign: float
    unit: Unit
    unit_text: str
    unit_origin: str
    how: str              # "given", or the alias' source
    alias: Alias | None = None
    t: np.ndarray = field(default_factory=lambda: np.empty(0))
    x: np.ndarray = field(default_factory=lambda: np.empty(0))
    peak: float = math.inf  # max |x| once cleaned


# -- public API ------------------------------------------------------------------

def read_records(
    path: str | Path,
    *,
    time: str | None = None,
    ay: str | None = None,
    roll_rate: str | None = None,
    roll_angle: str | None = None,
    speed: str | None = None,
    steer: str | None = None,
    yaw_rate: str | None = None,
    ax: str | None = None,
    units: dict[str, str] | None = None,
    ay_frame: str = "body",
    fs: float | None = None,
    on_gap: str = "split",
    max_gap: float = DEFAULT_MAX_GAP,
    check: bool = True,
    memory_budget: int | None = DEFAULT_BUDGET,
) -> list[Record]:
    """Read a measurement file as one :class:`Record` per contiguous segment.

    Parameters
    ----------
    path : CSV (.csv, .csv.gz, .tsv, .txt), Parquet, MDF3/MDF4 (.mdf, .mf4, .dat),
        CarMaker ERG (.erg with its .erg.info) or MATLAB .mat (v5 or v7.3).
    time, ay, roll_rate, roll_angle, speed, steer, yaw_rate, ax : channel names; ``None`` picks a
        built-in alias (see :mod:`rollid.io.aliases`).  A leading ``-`` negates the
        channel (e.g. ``ay="-acc_y_right"`` for a right-pointing y axis).
    units : role (or channel name) -> unit, overriding the file, e.g.
        ``{"roll_rate": "deg/s", "ay": "g"}``; see :func:`rollid.io.units.known_units`.
    ay_frame : "body" (chassis-fixed sensor, the paper's a_y,m) or "road".
    fs : sample rate [Hz] of the uniform time base; default the file's own (the
        faster of a_y and roll rate).  Also the rate of a file without time column.
    on_gap : gaps (and NaN runs) longer than ``max_gap`` [s]: "split" the record,
        "bridge" them by interpolation anyway, or "error".
    check : refuse segments with a constant a_y or roll rate or no lateral excitation.
    memory_budget : bytes of float64 channels (those used, time included) above which the
        record is read out of core: chunk by chunk into nameless temporary files that the
        Record maps read-only (:mod:`rollid.io.ondisk`; the same numbers, the resident
        memory of what is being worked on); ``None`` always reads into memory.

    Raises
    ------
    InputError
        For every problem with the file, naming the file and the channel.
    """
    src = str(path)
    if on_gap not in ("split", "bridge", "error"):
        raise InputError(f"on_gap must be 'split', 'bridge' or 'error', not {on_gap!r}",
                         source=src)
    if not (max_gap > 0 and math.isfinite(max_gap)):
        raise InputError(f"max_gap must be a positive time in s, got {max_gap!r}", source=src)
    if fs is not None and not (fs > 0 and math.isfinite(fs)):
        raise InputError(f"fs must be a positive sample rate in Hz, got {fs!r}", source=src)
    if ay_frame not in ("body", "road"):
        raise InputError(f"ay_frame must be 'body' or 'road', not {ay_frame!r}", source=src)
    with open_raw(path) as raw:
        raw.memory_budget = memory_budget
        notes: list[str] = [f"read {Path(src).name} as {raw.format.upper()}", *raw.notes]
        warnings: list[str] = list(raw.warnings)
        user_units = _user_units(units, raw, src)
        given = {"ay": ay, "roll_rate": roll_rate, "roll_angle": roll_angle, "speed": speed,
                 "steer": steer, "yaw_rate": yaw_rate, "ax": ax}
        chans = _pick_channels(raw, given, user_units, notes, warnings)
        if ay_frame == "road":   # the hint to pass --ay-frame road has been followed
            warnings[:] = [w for w in warnings if "--ay-frame road" not in w]
        bases = _TimeBases()
        # Everything needed is read before the file is closed (and its temporaries removed).
        tinfo = _load_time(raw, chans, time, user_units, fs, notes, warnings, bases)
    grouped: dict[str, list[str]] = {}
    for ch in chans.values():
        _clean_channel(ch, raw, grouped, warnings, bases)
    _flush(grouped, notes)
    _plausibility(chans, warnings)
    records = _segments(raw, chans, tinfo, fs, on_gap, max_gap, ay_frame, notes, warnings,
                        bases)
    del bases
    if check:
        records = _checked(records, src)
    return records


def read_record(path: str | Path, **options) -> Record:
    """Read ``path`` as a single :class:`Record`: the only segment, or the longest
    (with a note saying so).  Options as :func:`read_records`."""
    recs = read_records(path, **options)
    if len(recs) == 1:
        return recs[0]
    best = max(recs, key=lambda r: r.duration)
    best.meta["notes"].append(
        f"the file has {len(recs)} segments; using the longest, "
        f"{best.duration:.2f} s from t = {best.t[0]:.3f} s (read_records gives all)")
    return best


# -- channels and units -----------------------------------------------------------

def _user_units(units: dict[str, str] | None, raw: RawData, src: str) -> dict[str, str]:
    out: dict[str, str] = {}
    for key, val in (units or {}).items():
        role = _ROLE_KEYS.get(key.lower().replace(" ", ""))
        if role is None:
            raise InputError(f"unit given for '{key}', which is not a role "
                             f"(t, {', '.join(ROLES)})", source=src,
                             channel=key)
        out[role] = val
    return out


def _candidates(raw: RawData, wanted: str | None, role: str) -> str:
    names = raw.names
    close = difflib.get_close_matches(wanted, names, n=6, cutoff=0.4) if wanted else []
    # Names that look related to the role (its aliases' words) come next.
    words = {"ay": ("ay", "acc", "lat"), "roll_rate": ("roll", "rate", "gyro", "vel", "omega"),
             "roll_angle": ("roll", "phi"), "speed": ("speed", "vel", "v"),
             "steer": ("steer", "delta"), "yaw_rate": ("yaw", "wz", "rate"),
             "ax": ("ax", "acc", "lon"), "t": ("time", "t")}[role]
    related = [n for n in names if any(w in n.lower() for w in words) and n not in close]
    listed = close + related[: max(0, 10 - len(close))]
    if not listed:
        listed = names[:10]
    more = len(names) - len(listed)
    text = ", ".join(repr(n) for n in listed)
    return text + (f" (and {more} more)" if more > 0 else "")


def _find(raw: RawData, spec: str, role: str) -> str:
    """The file's channel called ``spec`` (exact, then case-insensitive, then without unit)."""
    if spec in raw.names:
        return spec
    low = [n for n in raw.names if n.lower() == spec.lower()]
    if len(low) == 1:
        return low[0]
    base = [n for n in raw.names if split_name_unit(n)[0].lower() == spec.lower()]
    if len(base) == 1:
        return base[0]
    if raw.masters:
        known = ", ".join(f"'{n}' ({what})" for n, what in list(raw.masters.items())[:4])
        hint = (f"; the file's time channels are its MDF masters, {known}: every channel is "
                "read on its own master, so --time is not needed")
        if role == "t":
            raise InputError(f"channel not found for the time (--time){hint}",
                             source=raw.source, channel=spec)
        if spec in raw.masters:
            raise InputError(f"is an MDF master (time) channel, not a {_ROLE_WORDS[role]}",
                             source=raw.source, channel=spec)
    raise InputError(f"channel not found for the {_ROLE_WORDS[role]} ({_OPTION[role]}); "
                     f"candidates: {_candidates(raw, spec, role)}",
                     source=raw.source, channel=spec)


def _resolve_unit(raw: RawData, role: str, name: str, alias: Alias | None,
                  user_units: dict[str, str], notes: list[str]) -> tuple[Unit, str, str]:
    src = raw.source
    in_file = raw.units.get(name)
    if role in user_units:
        text, origin = user_units[role], "given"
        if in_file and in_file.strip() and in_file.strip() != text:
            notes.append(f"{_ROLE_WORDS[role]} '{name}': the file says '{in_file}', using "
                         f"'{text}' as given")
    elif in_file and in_file.strip():
        text, origin = in_file, "from the file"
    elif unit_from_suffix(name):
        text, origin = unit_from_suffix(name), "from the channel name"
    elif alias is not None and alias.unit:
        text, origin = alias.unit, f"assumed ({alias.source} convention)"
    else:
        text = _SI_DEFAULT[role]
        origin = "assumed (SI; the file gives no unit)"
    # The suffix may guess wrong (a "_g" that is not gravity); never let it raise.
    try:
        unit = unit_for_role(text, role, source=src, channel=name)
    except InputError:
        if origin != "from the channel name":
            raise
        text = _SI_DEFAULT[role]
        origin = "assumed (SI; the file gives no unit)"
        unit = unit_for_role(text, role, source=src, channel=name)
    return unit, text, origin


def _pick_channels(raw: RawData, given: dict[str, str | None], user_units: dict[str, str],
                   notes: list[str], warnings: list[str]) -> dict[str, _Channel]:
    base_of = {n: split_name_unit(n)[0] for n in raw.names}
    chans: dict[str, _Channel] = {}
    for role in ROLES:
        spec = given.get(role)
        alias = None
        if spec:
            spec = spec.strip()
            sign = -1.0 if spec.startswith("-") and spec not in raw.names else 1.0
            name = _find(raw, spec[1:] if sign < 0 else spec, role)
            how = "given"
        else:
            hits = [h for h in find_alias(role, raw.names, base_of)
                    if h[0] not in [c.name for c in chans.values()]]
            if not hits:
                if role in REQUIRED:
                    raise InputError(
                        f"no {_ROLE_WORDS[role]} channel found under the built-in names; "
                        f"pass {_OPTION[role]} NAME. Candidates: {_candidates(raw, None, role)}",
                        source=raw.source, channel=_ROLE_WORDS[role])
                continue
            name, alias = hits[0]
            sign = 1.0
            how = f"built-in name, {alias.source}"
            if len(hits) > 1:
                notes.append(f"{_ROLE_WORDS[role]}: also found {', '.join(h[0] for h in hits[1:])}"
                             f"; pass {_OPTION[role]} to choose")
            if alias.hint:
                warnings.append(f"{_ROLE_WORDS[role]} '{name}': {alias.hint}")
        unit, text, origin = _resolve_unit(raw, role, name, alias, user_units, notes)
        for other in chans.values():
            if other.name == name:
                raise InputError(f"the same channel is chosen for the {_ROLE_WORDS[other.role]} "
                                 f"and the {_ROLE_WORDS[role]}", source=raw.source, channel=name)
        chans[role] = _Channel(role, ("-" if sign < 0 else "") + name, name, sign, unit, text,
                               origin, how, alias)
    return chans


# -- time ------------------------------------------------------------------------------

@dataclass
class _TimeInfo:
    name: str
    unit: str
    synthetic: bool = False


def _looks_like_time(name: str) -> bool:
    base = split_name_unit(name)[0].lower()
    return "time" in base or base.startswith("t_") or base in ("t", "zeit", "timestamp")


def _load_time(raw: RawData, chans: dict[str, _Channel], time: str | None,
               user_units: dict[str, str], fs: float | None, notes: list[str],
               warnings: list[str], bases: _TimeBases) -> _TimeInfo:
    """Give every chosen channel its time stamps [s] (in ``ch.t``) and its values."""
    src = raw.source
    tname: str | None = None
    alias = None
    master_given = None
    if time and raw.time_of is not None:
        spec = time.strip()
        masters = {m.lower(): m for m in raw.masters}
        in_names = spec in raw.names or spec.lower() in {n.lower() for n in raw.names}
        if spec.lower() in masters:
            master_given = masters[spec.lower()]   # MDF: the masters are the time
        elif not in_names and raw.masters and find_alias("t", [spec], {spec: spec}):
            # "--time t" on a file whose master is called "time": the same thing, said so.
            master_given = next(iter(raw.masters))
            notes.append(f"time: there is no channel '{spec}'; the time is the MDF master "
                         f"'{master_given}'")
        else:
            tname = _find(raw, spec, "t")
    elif time:
        tname = _find(raw, time, "t")
    elif raw.time_of is None:
        base_of = {n: split_name_unit(n)[0] for n in raw.names}
        used = {c.name for c in chans.values()}
        hits = [h for h in find_alias("t", raw.names, base_of) if h[0] not in used]
        if raw.time_candidates is not None:
            # MAT: a time vector of the channels' own length
            first = chans["ay"].name
            hits = [h for h in hits if h[0] in raw.time_candidates[first]] or \
                [(n, None) for n in raw.time_candidates[first]]
        if hits:
            tname, alias = hits[0]
        else:
            heur = [n for n in raw.names if _looks_like_time(n) and n not in used]
            tname = heur[0] if heur else None
    # One pass over the file for all the channels used (and only those).
    raw.prefetch([c.name for c in chans.values()] + ([tname] if tname else []))
    for ch in chans.values():
        ch.x = _scaled(raw.values(ch.name), ch.sign * ch.unit.factor, src, ch.name, ch.unit_text)
    if raw.time_of is not None and tname is None:
        for ch in chans.values():
            ch.t = np.asarray(raw.time_of(ch.name), dtype=np.float64)
            _check_time_scale(ch.t, f"MDF master of '{ch.name}'", "s", "from the file", src,
                              ch.name, bases)
        if master_given:
            notes.append(f"time: '{master_given}' is {raw.masters[master_given]}; each channel "
                         "on its own group's master (s)")
        else:
            notes.append("time: each channel's MDF master (s)")
        return _TimeInfo(master_given or "master time", "s")
    if tname is None:
        n = chans["ay"].x.size
        if fs is None:
            raise InputError("no time channel found under the built-in names; pass --time "
                             "NAME (or --fs HZ for an evenly sampled file without time). "
                             f"Candidates: {_candidates(raw, None, 't')}", source=src,
                             channel="time")
        for ch in chans.values():
            if ch.x.size != n:
                raise InputError(f"has {ch.x.size} samples, the lateral acceleration {n}; "
                                 "without a time channel they cannot be aligned",
                                 source=src, channel=ch.name)
            ch.t = np.arange(ch.x.size) / fs
        notes.append(f"time: none in the file; samples taken as evenly spaced at {fs:g} Hz")
        return _TimeInfo("sample index / fs", "s", synthetic=True)
    unit, text, origin = _resolve_unit(raw, "t", tname, alias, user_units, notes)
    notes.append(f"time: '{tname}' [{text}, {origin}]")
    tvals = _scaled(raw.values(tname), unit.factor, src, tname, text)
    _check_time_scale(tvals, tname, text, origin, src, tname, bases)
    for ch in chans.values():
        tv = tvals
        if raw.time_candidates is not None and ch.x.size != tvals.size:
            alt = raw.time_candidates.get(ch.name) or []
            if not alt:
                raise InputError(f"has {ch.x.size} samples but the time '{tname}' has "
                                 f"{tvals.size}, and no time vector of its length was found",
                                 source=src, channel=ch.name)
            tv = _scaled(raw.values(alt[0]), unit.factor, src, alt[0], text)
            notes.append(f"{_ROLE_WORDS[ch.role]} '{ch.name}': on its own time '{alt[0]}'")
        elif ch.x.size != tvals.size:
            raise InputError(f"has {ch.x.size} samples but the time '{tname}' has "
                             f"{tvals.size}", source=src, channel=ch.name)
        ch.t = tv
    return _TimeInfo(tname, text)


def _scaled(values: np.ndarray, factor: float, src: str, name: str, unit: str) -> np.ndarray:
    """``values * factor`` as float64 (no copy when the factor is 1); a finite value that
    overflows in the conversion is refused, not turned into a gap."""
    x = np.asarray(values, dtype=np.float64)
    if factor == 1.0:
        return x
    if not is_mapped(x):
        return _scale_block(x, factor, 0, src, name, unit)
    sink = ColumnSink(True)   # out of core: converted block by block into another file
    for a, b in blocks(x.size):
        sink.append(_scale_block(x[a:b], factor, a, src, name, unit))
    return sink.finish()


def _scale_block(x: np.ndarray, factor: float, at: int, src: str, name: str,
                 unit: str) -> np.ndarray:
    with np.errstate(over="ignore", invalid="ignore"):
        y = x * factor
    over = np.isfinite(x) & ~np.isfinite(y)
    if over.any():
        i = int(np.flatnonzero(over)[0])
        raise InputError(f"value {x[i]:.6g} {unit} at sample {at + i} overflows when "
                         "converted to SI: corrupt data", source=src, channel=name)
    return y


# -- full-length temporaries of long (mapped) channels ----------------------------------
# The checks below need the steps, |x| or the finite samples of a whole channel.  For a
# channel read out of core they are made block by block into mapped temporaries
# (``ondisk.scratch``) and reduced there, with the same numbers as the one-array formulas.

def _diff(x: np.ndarray) -> np.ndarray:
    """``np.diff(x)``; a mapped temporary for a mapped ``x``."""
    if not is_mapped(x) or x.size < 2:
        return np.diff(x)
    out = scratch(x.size - 1)
    for a, b in blocks(x.size - 1):
        np.subtract(x[a + 1:b + 1], x[a:b], out=out[a:b])
    return out


def _abs(x: np.ndarray) -> np.ndarray:
    """``np.abs(x)``, a temporary the caller may reorder."""
    if not is_mapped(x):
        return np.abs(x)
    out = scratch(x.size)
    for a, b in blocks(x.size):
        np.abs(x[a:b], out=out[a:b])
    return out


def _take(a: np.ndarray, keep: np.ndarray, *, temporary: bool) -> np.ndarray:
    """``a[keep]``: for a mapped ``a``, a mapped temporary (``temporary``: writable, to be
    reordered) or a read-only mapped channel."""
    if not is_mapped(a):
        return a[keep]
    if temporary:
        out = scratch(int(np.count_nonzero(keep)))
        at = 0
        for i, j in blocks(a.size):
            part = a[i:j][keep[i:j]]
            out[at:at + part.size] = part
            at += part.size
        return out
    sink = ColumnSink(True)
    for i, j in blocks(a.size):
        sink.append(a[i:j][keep[i:j]])
    return sink.finish()


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    """``np.array_equal(a, b)`` without a full-length comparison for mapped arrays."""
    if a is b:
        return True
    if a.shape != b.shape:
        return False
    if not (is_mapped(a) or is_mapped(b)):
        return bool(np.array_equal(a, b))
    return all(np.array_equal(a[i:j], b[i:j]) for i, j in blocks(a.size))


def _median_step(t: np.ndarray) -> float:
    """``np.median(np.diff(t))`` with one temporary (reordered in place)."""
    return float(np.median(_diff(t), overwrite_input=True))


class _Steps:
    """The steps of a time base ``t`` whose stamps are all finite and strictly increasing:
    their smallest and largest (``min``, ``max`` of ``np.diff(t)``) and, when a caller
    needs it, their median.  The median (a partition of every step: 14 ms at 1 h and
    1 kHz) lies in [lo, hi]; a decision that is the same at both ends is the median's
    too (:meth:`settled`), so a uniform time base rarely needs it."""

    def __init__(self, t: np.ndarray, lo: float, hi: float) -> None:
        self._t = t
        self.lo = lo
        self.hi = hi
        self._median: float | None = None

    @property
    def median(self) -> float:
        """``np.median(np.diff(t))``."""
        if self._median is None:
            self._median = _median_step(self._t)
        return self._median

    def settled(self, f: Callable[[float], Any]) -> Any:
        """``f(median)`` for an ``f`` monotone in the step: ``f(lo)`` when ``f(hi)`` is the
        same, without the median."""
        a = f(self.lo)
        return a if a == f(self.hi) else f(self.median)

    @property
    def surely_uniform(self) -> bool:
        """Uniform (:func:`_uniform`) whatever the median
        (:func:`rollid.record.surely_uniform`)."""
        return surely_uniform(self.lo, self.hi)


class _TimeBases:
    """:class:`_Steps` of each time base of one read, found once: every channel of a file
    usually shares one time array (3.6 M stamps at 1 h and 1 kHz), which the time-scale
    check, each channel's order and duplicate checks and the uniformity test all read.
    Kept for the read only (it holds the arrays it has seen)."""

    def __init__(self) -> None:
        self._seen: dict[int, tuple[np.ndarray, _Steps | None]] = {}

    def of(self, t: np.ndarray) -> _Steps | None:
        """The steps of ``t``; ``None`` if a stamp is not finite or not after the one
        before it (the callers then take their general paths)."""
        hit = self._seen.get(id(t))
        if hit is not None and hit[0] is t:
            return hit[1]
        got = None
        if t.size >= 2:
            with np.errstate(invalid="ignore", over="ignore"):   # inf - inf: judged below
                step = _diff(t)
            lo = float(step.min())
            # steps all > 0 (min propagates a NaN step): t increases, so its ends bound it,
            # and finite ends mean finite stamps (an inf inside would make a step -inf/NaN)
            if lo > 0 and math.isfinite(float(t[0])) and math.isfinite(float(t[-1])):
                got = _Steps(t, lo, float(step.max()))
            del step
        self._seen[id(t)] = (t, got)
        return got


#: Plausible sample intervals of a vehicle measurement [s]: 10 kHz to 1 Hz.
TIME_STEP_RANGE = (1e-4, 1.0)
#: Time stamps beyond this many seconds are absolute (epoch) times.
EPOCH_LIKE_S = 1e8


def _check_time_scale(t: np.ndarray, tname: str, text: str, origin: str, src: str,
                      channel: str, bases: _TimeBases | None = None) -> None:
    """Refuse a time channel whose unit is evidently wrong, naming the fix.

    A time in ms labelled s steps by 10 "s" at 100 Hz; epoch nanoseconds read as s step by
    1e7 "s".  Both would end deep in the filters with an error that names nothing."""
    steps = (bases or _TimeBases()).of(t)
    lo, hi = TIME_STEP_RANGE
    if steps is not None:   # finite and increasing: the median step is the steps' median
        if t.size < 3:
            return
        big = max(float(t[-1]), -float(t[0]))
        if lo <= steps.lo and steps.hi <= hi and not (big > EPOCH_LIKE_S and
                                                      np.spacing(big) > steps.lo / 100):
            return   # every step in range and resolvable, so is their median (below)
        dt = steps.median
    else:
        ok = np.isfinite(t)
        finite = t if ok.all() else _take(t, ok, temporary=False)
        del ok
        if finite.size < 3:
            return
        step = _diff(finite)
        up = step > 0
        pos = step if up.all() else _take(step, up, temporary=True)
        del up, step
        if pos.size == 0:
            return   # no increasing stamps: the per-channel checks say what is wrong
        dt = float(np.median(pos, overwrite_input=True))   # pos is a temporary: reordered
        del pos
        big = max(float(np.max(finite)), -float(np.min(finite)))   # max |t| without |t|
    if lo <= dt <= hi:
        if big > EPOCH_LIKE_S and np.spacing(big) > dt / 100:
            raise InputError(f"time stamps of {big:.4g} s (absolute, epoch-like) cannot "
                             f"resolve the {dt:.3g} s step in float64; store the time "
                             "relative to the start", source=src, channel=channel)
        return
    fixes = []
    for unit, factor in (("ms", 1e-3), ("us", 1e-6), ("ns", 1e-9), ("min", 60.0)):
        if lo <= dt * factor <= hi:
            fixes.append(f"--unit t={unit}")
    epoch = big > EPOCH_LIKE_S
    what = " (epoch-like stamps)" if epoch else ""
    fix = (f"if the time is not in {text}, pass {' or '.join(fixes[:2])}" if fixes else
           "check the time channel")
    if origin == "given" and dt < lo:
        return   # a very fast logger the user vouches for
    raise InputError(f"the time steps by {dt:.4g} s (median, read as {text}, "
                     f"{origin}){what}: "
                     f"outside {lo * 1e3:g} ms ... {hi:g} s for a vehicle measurement; {fix}",
                     source=src, channel=channel)


# -- per channel: NaN, order, duplicates, saturation --------------------------------------

def _say(grouped: dict[str, list[str]], ch: _Channel, text: str) -> None:
    """Collect a per-channel note; the same note for several channels is said once."""
    grouped.setdefault(text, []).append(f"{_ROLE_WORDS[ch.role]} '{ch.spec}'")


def _flush(grouped: dict[str, list[str]], notes: list[str]) -> None:
    for text, words in grouped.items():
        notes.append(f"{', '.join(words)}: {text}")
    grouped.clear()


def _clean_channel(ch: _Channel, raw: RawData, grouped: dict[str, list[str]],
                   warnings: list[str], bases: _TimeBases | None = None) -> None:
    src, word = raw.source, f"{_ROLE_WORDS[ch.role]} '{ch.spec}'"
    t, x = ch.t, ch.x
    # a time base known finite and strictly increasing (and so is any subset of it) needs
    # no order or duplicate checks
    increasing = (bases or _TimeBases()).of(t) is not None
    # max and min propagate NaN and show ±inf: both finite means every sample is, and
    # the isfinite pass (and its mask) is not needed
    top = bottom = math.nan
    if increasing and x.size:
        top, bottom = float(np.max(x)), float(np.min(x))
    if not (math.isfinite(top) and math.isfinite(bottom)):
        ok = np.isfinite(x)
        if not increasing:
            ok &= np.isfinite(t)
        nok = int(np.count_nonzero(ok))
        if nok == 0:
            raise InputError("no finite samples (all empty or NaN)", source=src,
                             channel=ch.name)
        if nok < ok.size:   # copies only where something is dropped (long records: memory)
            _say(grouped, ch, f"{ok.size - nok} NaN/empty sample(s) skipped (treated as "
                 "gaps)")
            t, x = _take(t, ok, temporary=False), _take(x, ok, temporary=False)
        del ok
        if not increasing:
            t, x = _ordered(ch, t, x, src, word, grouped, warnings)
        if t.size >= 2:
            top, bottom = float(np.max(x)), float(np.min(x))
    if t.size < 2:
        raise InputError(f"too short: {t.size} usable sample(s)", source=src, channel=ch.name)
    _check_magnitude(ch, x, src, top, bottom)
    # Held steering angles and speeds are how manoeuvres are driven, not clipping; only
    # the channels the identification reads are checked.
    clip = _clipping(x, top, bottom) if ch.role in ("ay", "roll_rate", "roll_angle") else None
    if clip:
        warnings.append(f"{word}: {clip} - looks saturated (sensor range exceeded); "
                        "estimates there are biased")
    ch.t, ch.x, ch.peak = t, x, max(top, -bottom)


def _ordered(ch: _Channel, t: np.ndarray, x: np.ndarray, src: str, word: str,
             grouped: dict[str, list[str]], warnings: list[str]
             ) -> tuple[np.ndarray, np.ndarray]:
    """``t, x`` sorted by time (refused if the time jumps far back) and with duplicate
    stamps merged by averaging."""
    dt = _diff(t)
    if np.any(dt < 0):
        back = dt[dt < 0]
        pos = dt[dt > 0]
        nominal = float(np.median(pos)) if pos.size else 0.0
        if pos.size and float(-back.min()) > 10 * nominal:
            i = int(np.flatnonzero(dt < 0)[0])
            raise InputError(f"time jumps back by {-back.min():.4g} s at sample {i + 1} "
                             "(concatenated recordings?); split the file first",
                             source=src, channel=ch.name)
        order = np.argsort(t, kind="stable")
        t, x = t[order], x[order]
        warnings.append(f"{word}: {back.size} time stamp(s) out of order; sorted")
        dt = np.diff(t)
    ndup = int(np.count_nonzero(dt == 0))
    del dt
    if ndup:
        uniq, inv, counts = np.unique(t, return_inverse=True, return_counts=True)
        x = np.bincount(inv, weights=x) / counts
        t = uniq
        _say(grouped, ch, f"{ndup} duplicate time stamp(s) merged by averaging")
    return t, x


#: Magnitudes [SI] no car reaches even with a wrong unit (mg read as m/s², deg/s read as
#: rad/s stay below them): beyond them the data are corrupt, and refused before any
#: statistic overflows (a constant a_y of 1e308 has an infinite standard deviation).
HARD_LIMITS = {"ay": 1e4, "roll_rate": 1e4, "roll_angle": 1e4, "speed": 1e5, "steer": 1e5,
               "yaw_rate": 1e4, "ax": 1e4}


def _check_magnitude(ch: _Channel, x: np.ndarray, src: str, top: float, bottom: float
                     ) -> None:
    """Refuse impossible magnitudes (``top``, ``bottom``: max and min of ``x``)."""
    limit = HARD_LIMITS.get(ch.role)
    if limit is None:
        return
    peak = max(top, -bottom)   # |x| without a copy of x
    if peak > limit:
        i = int(np.argmax(np.abs(x)))
        fix = _IMPLAUSIBLE.get(ch.role, (0, "", ""))[2]
        raise InputError(f"the {_ROLE_WORDS[ch.role]} reaches {peak:.4g} (SI, read as "
                         f"{ch.unit_text}) at sample {i}, beyond {limit:g}, which no vehicle "
                         f"reaches even with a wrong unit: corrupt data"
                         + (f" (or pass --unit {ch.role}={fix} if the file holds {fix})"
                            if fix and ch.unit.name != fix else ""),
                         source=src, channel=ch.name)


def _clipping(x: np.ndarray, top: float | None = None, bottom: float | None = None
              ) -> str | None:
    """Describe stretches pinned at the extreme value that are entered and left steeply.

    A natural peak flattens out (steps into it shrink to the quantisation step, or for
    floating-point data to a small fraction of the signal's usual step); a clipped signal
    runs into the rail at full slope, sticks there and leaves it at full slope.  Both
    ends must be steep: a record that starts at rest (a run-in before a step) or comes to
    rest is pinned at its extreme too, but is not entered (or left) at full slope.
    ``top``, ``bottom``: ``x.max()`` and ``x.min()`` if known.
    """
    top = float(x.max()) if top is None else top
    bottom = float(x.min()) if bottom is None else bottom
    if x.size < 10 or top == bottom:   # np.ptp(x) == 0 (x is finite)
        return None
    steps = None
    steep_step = 0.0
    found = []
    for level in (top, bottom):
        at = x == level
        idx = np.flatnonzero(at)
        # runs of consecutive samples at the level
        starts = idx[np.r_[True, np.diff(idx) > 1]]
        ends = idx[np.r_[np.diff(idx) > 1, True]]
        steep = 0
        pinned = 0
        for s, e in zip(starts, ends, strict=True):
            if e - s + 1 < 3:
                continue
            if steps is None:
                # the steps are needed only once a stretch is held (a float signal's
                # extremes are single samples): |diff|, its smallest nonzero value and
                # median
                steps = _diff(x)
                np.abs(steps, out=steps)
                nz = _take(steps, steps > 0, temporary=True)
                quantum = float(nz.min()) if nz.size else 0.0
                # For float data the smallest step is ~1e-17: judge steepness by the
                # usual step too.
                steep_step = max(3 * quantum, 0.25 * _median_inplace(nz)) if nz.size else 0.0
                del nz
            enter = steps[s - 1] if s > 0 else 0.0
            leave = steps[e] if e < x.size - 1 else 0.0
            if min(enter, leave) >= steep_step:
                steep += 1
                pinned += int(e - s + 1)
        if steep:
            found.append(f"{pinned} samples in {steep} stretch(es) at {level:g}")
    if not found:
        return None
    return "; ".join(found) + " (SI)"


def _median_inplace(a: np.ndarray) -> float:
    """``np.median(a)`` that reorders ``a`` (a temporary) instead of copying it."""
    return float(np.median(a, overwrite_input=True))


def _plausibility(chans: dict[str, _Channel], warnings: list[str]) -> None:
    for role, ch in chans.items():
        if role not in _IMPLAUSIBLE or ch.x.size == 0:
            continue
        limit, why, fix = _IMPLAUSIBLE[role]
        if ch.unit.name == fix or ch.peak <= limit:
            continue   # no warning: its 99.9th percentile of |x| is at most max |x|
        # the |x| temporary is reordered, not copied again
        peak = float(np.percentile(_abs(ch.x), 99.9, overwrite_input=True))
        if peak > limit and ch.unit.name != fix:
            warnings.append(
                f"{_ROLE_WORDS[role]} '{ch.spec}' reaches {peak:.3g} (SI, read as "
                f"{ch.unit_text}) but {why}: the unit is probably wrong; if the file holds "
                f"{fix} pass --unit {role}={fix}")
    rr, ra = chans.get("roll_rate"), chans.get("roll_angle")
    if rr is not None and ra is not None and ra.x.size > 10 and rr.x.size > 10:
        ratio = _rate_ratio(ra.t, ra.x, rr.x)
        if ratio is not None:
            if ratio > 20 or ratio < 0.05:
                warnings.append(
                    f"the roll angle '{ra.spec}' changes {ratio:.3g} times as fast as the roll "
                    f"rate '{rr.spec}' says (read as {ra.unit_text} and {rr.unit_text}): one "
                    "of the units is probably wrong (deg vs rad = 57.3)")


#: Samples per block of :func:`_rate_ratio` (its temporaries stay in the CPU's cache).
RATIO_BLOCK = 1 << 16


def _rate_ratio(t: np.ndarray, phi: np.ndarray, rate: np.ndarray) -> float | None:
    """std(dφ/dt) / std(rate): how fast the roll angle changes against what the roll rate
    says (``None`` when the rate is constant or a step rate is not finite).

    Block by block, with no full-length temporary: sums of (x − c) and (x − c)² about
    the first value c (one pass; the variance loses ~(mean − c)²/var·1e-16 of its
    digits, nothing next to the factor-20 thresholds this feeds)."""
    s_rr = _shifted_std(rate[i:j] for i, j in blocks(rate.size, RATIO_BLOCK))
    if not s_rr > 0:
        return None
    s_d = _shifted_std(_step_rates(t, phi))   # NaN if a step rate is not finite
    return s_d / s_rr if math.isfinite(s_d) else None


def _step_rates(t: np.ndarray, phi: np.ndarray) -> Iterator[np.ndarray]:
    """dφ/dt of each step, a block at a time."""
    for i, j in blocks(phi.size - 1, RATIO_BLOCK):
        d = np.diff(phi[i:j + 1])
        d /= np.diff(t[i:j + 1])
        yield d


def _shifted_std(parts) -> float:
    """Population standard deviation of the concatenated ``parts`` in one pass (NaN if
    one is not finite)."""
    n, s1, s2, c = 0, 0.0, 0.0, None
    for x in parts:
        if c is None:
            c = float(x[0])
        y = x - c
        s1 += float(np.sum(y))
        s2 += float(np.dot(y, y))
        n += x.size
    if not n or not (math.isfinite(s1) and math.isfinite(s2)):
        return math.nan
    m = s1 / n
    return math.sqrt(max(s2 / n - m * m, 0.0))


# -- segments and the uniform grid ---------------------------------------------------------

def _intervals(ch: _Channel, on_gap: str, max_gap: float, src: str,
               grouped: dict[str, list[str]]) -> list[tuple[float, float]]:
    dt = np.diff(ch.t)
    nominal = float(np.median(dt))
    limit = max(max_gap, 2.5 * nominal)
    small = (dt > 1.5 * nominal) & (dt <= limit)
    long = dt > limit
    if on_gap == "bridge":
        small, long = small | long, np.zeros_like(long)
    if small.any():
        _say(grouped, ch, f"{int(small.sum())} gap(s) up to {dt[small].max():.3g} s "
             f"(nominal step {nominal:.3g} s) bridged by linear interpolation")
    if long.any() and on_gap == "error":
        i = int(np.flatnonzero(long)[0])
        raise InputError(f"gap of {dt[i]:.3g} s at t = {ch.t[i]:.3f} s, longer than "
                         f"max_gap {max_gap:g} s (use on_gap='split' or 'bridge')",
                         source=src, channel=ch.name)
    cuts = np.flatnonzero(long)
    if cuts.size:
        _say(grouped, ch, f"{cuts.size} gap(s) longer than {limit:.3g} s "
             f"(longest {dt[cuts].max():.3g} s): the record is split there")
    bounds = [ch.t[0], *np.ravel(np.column_stack([ch.t[cuts], ch.t[cuts + 1]])), ch.t[-1]]
    return [(float(bounds[2 * i]), float(bounds[2 * i + 1])) for i in range(len(bounds) // 2)]


def _intersect(a: list[tuple[float, float]], b: list[tuple[float, float]]):
    out = []
    for a0, a1 in a:
        for b0, b1 in b:
            lo, hi = max(a0, b0), min(a1, b1)
            if hi > lo:
                out.append((lo, hi))
    return out


def _nice_rate(f: float) -> float:
    # A clock drifting by 0.02 % should not give a 99.98 Hz grid.
    r = round(f)
    return float(r) if r > 0 and abs(r - f) / f < 1e-3 else f


def _uniform(t: np.ndarray, ts: float | None = None, steps: _Steps | None = None) -> bool:
    """Steps within :data:`UNIFORM_TOLERANCE` of their median ``ts`` (given, or computed).
    max |dt - ts| is max(max dt - ts, ts - min dt): rounding is monotonic, so the same
    value without the |dt - ts| temporaries.  ``steps``: ``t``'s steps, if known."""
    if steps is not None:
        ts, lo, hi = steps.median, steps.lo, steps.hi
    else:
        if ts is None:
            ts = _median_step(t)
        if not ts > 0:
            return False
        hi = max(float(np.max(t[i + 1:j + 1] - t[i:j])) for i, j in blocks(t.size - 1))
        lo = min(float(np.min(t[i + 1:j + 1] - t[i:j])) for i, j in blocks(t.size - 1))
    return max(hi - ts, ts - lo) / ts <= UNIFORM_TOLERANCE


def _pass_through_rate(t: np.ndarray, known: _Steps | None, fs: float | None
                       ) -> str | None:
    """The rate of a uniform time base ``t`` as the note says it (six digits), when its
    samples can be used as stored (and at ``fs``, if asked for); else None.  Without an
    ``fs``, steps whose range settles uniformity (:attr:`_Steps.surely_uniform`) need no
    median: the rate said is the same at both ends of that range."""
    if fs is None and known is not None and known.surely_uniform:
        return known.settled(lambda step: f"{1.0 / step:.6g}")
    step = known.median if known is not None else _median_step(t)
    if _uniform(t, step, known) and (fs is None or abs(1.0 / step - fs) / fs < 1e-6):
        return f"{1.0 / step:.6g}"
    return None


def _segments(raw: RawData, chans: dict[str, _Channel], tinfo: _TimeInfo, fs: float | None,
              on_gap: str, max_gap: float, ay_frame: str, notes: list[str],
              warnings: list[str], bases: _TimeBases | None = None) -> list[Record]:
    src = raw.source
    bases = bases or _TimeBases()
    # Pass-through: every channel on the same, already uniform time base at the wanted rate.
    t_ay = chans["ay"].t
    if all(_same(c.t, t_ay) for c in chans.values()):
        rate_text = _pass_through_rate(t_ay, bases.of(t_ay), fs)
        if rate_text is not None:
            notes.append(f"time base uniform at {rate_text} Hz: samples used as stored, no "
                         "resampling")
            return [_record(raw, chans, tinfo, t_ay, {r: c.x for r, c in chans.items()},
                            ay_frame, notes, warnings, 0, 1)]
    steps: dict[int, float] = {}   # the median step of each distinct time base
    for c in chans.values():
        if id(c.t) not in steps:
            known = bases.of(c.t)   # cleaned stamps are increasing: known from the checks
            steps[id(c.t)] = known.median if known is not None else _median_step(c.t)
    rate = {r: 1.0 / steps[id(c.t)] for r, c in chans.items()}
    spans = None
    grouped: dict[str, list[str]] = {}
    for ch in chans.values():
        iv = _intervals(ch, on_gap, max_gap, src, grouped)
        spans = iv if spans is None else _intersect(spans, iv)
    _flush(grouped, notes)
    grid_fs = fs if fs is not None else _nice_rate(max(rate["ay"], rate["roll_rate"]))
    if fs is None and abs(rate["ay"] - rate["roll_rate"]) / grid_fs > 0.01:
        notes.append(f"multi-rate: lateral acceleration at {rate['ay']:.4g} Hz, roll rate at "
                     f"{rate['roll_rate']:.4g} Hz; the faster sets the grid")
    notes.append(f"resampled onto a uniform {grid_fs:.6g} Hz time base by linear interpolation"
                 + ("" if fs is None else " (rate as requested)"))
    for role, ch in chans.items():
        if rate[role] > 1.5 * grid_fs:
            ch.x = _lowpass(ch.x, rate[role], 0.4 * grid_fs)
            notes.append(f"{_ROLE_WORDS[role]} '{ch.spec}' ({rate[role]:.4g} Hz): zero-phase "
                         f"low-pass at {0.4 * grid_fs:.3g} Hz before decimating (anti-aliasing)")
    t0 = max(c.t[0] for c in chans.values())
    t1 = min(c.t[-1] for c in chans.values())
    if any(c.t[0] < t0 - 1e-12 or c.t[-1] > t1 + 1e-12 for c in chans.values()):
        notes.append(f"trimmed to the span all channels cover, {t0:.3f} ... {t1:.3f} s")
    records: list[Record] = []
    kept = []
    for lo, hi in spans or []:
        n = int(math.floor((hi - lo) * grid_fs * (1 + 1e-12) + 1e-9)) + 1
        if n < MIN_SAMPLES:
            if len(spans) > 1:
                notes.append(f"segment {lo:.3f} ... {hi:.3f} s dropped: {n} samples, fewer than "
                             f"{MIN_SAMPLES}")
            continue
        kept.append((lo, n))
    if not kept:
        longest = max(((hi - lo) for lo, hi in spans or [(0.0, 0.0)]), default=0.0)
        raise InputError(f"too short: the longest stretch without gaps is {longest:.3g} s, "
                         f"fewer than {MIN_SAMPLES} samples at {grid_fs:.4g} Hz", source=src,
                         channel=chans["ay"].spec)
    if len(kept) > 1:
        notes.append(f"{len(kept)} segments")
    out_of_core = any(is_mapped(c.x) for c in chans.values())
    for i, (lo, n) in enumerate(kept):
        if out_of_core:
            t, vals = _resampled_on_disk(chans, lo, n, grid_fs)
        else:
            t = lo + np.arange(n) / grid_fs
            vals = {r: np.interp(t, c.t, c.x) for r, c in chans.items()}
        records.append(_record(raw, chans, tinfo, t, vals, ay_frame, notes, warnings, i,
                               len(kept)))
    return records


def _resampled_on_disk(chans: dict[str, _Channel], lo: float, n: int, grid_fs: float
                       ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The uniform grid and the channels on it, block by block into mapped files: the same
    numbers as ``np.interp`` on the whole grid (each grid point is interpolated alone)."""
    tsink = ColumnSink(True)
    sinks = {r: ColumnSink(True) for r in chans}
    for a, b in blocks(n):
        tb = lo + np.arange(a, b) / grid_fs
        tsink.append(tb)
        for r, c in chans.items():
            sinks[r].append(np.interp(tb, c.t, c.x))
    return tsink.finish(), {r: s.finish() for r, s in sinks.items()}


def _lowpass(x: np.ndarray, fs: float, fc: float) -> np.ndarray:
    import scipy.signal

    sos = scipy.signal.butter(4, fc, fs=fs, output="sos")
    if x.size <= 3 * (2 * sos.shape[0] + 1):
        return x
    return scipy.signal.sosfiltfilt(sos, x)


def _record(raw: RawData, chans: dict[str, _Channel], tinfo: _TimeInfo, t: np.ndarray,
            vals: dict[str, np.ndarray], ay_frame: str, notes: list[str], warnings: list[str],
            seg: int, nseg: int) -> Record:
    picked = [f"{_ROLE_WORDS[r]}: '{c.spec}' [{c.unit_text}, {c.unit_origin}; {c.how}]"
              for r, c in chans.items()]
    meta = {
        "format": raw.format,
        "file": raw.source,
        "segment": seg,
        "segments": nseg,
        "picked": picked,
        "notes": list(notes),
        "warnings": list(warnings),
    }
    units = {"t": tinfo.unit, **{r: c.unit_text for r, c in chans.items()}}
    channels = {"t": tinfo.name, **{r: c.spec for r, c in chans.items()}}
    t = _hand_over(t)
    vals = {r: _hand_over(v) for r, v in vals.items()}
    return Record(t=t, ay=vals["ay"], roll_rate=vals["roll_rate"],
                  roll_angle=vals.get("roll_angle"), speed=vals.get("speed"),
                  steer=vals.get("steer"), yaw_rate=vals.get("yaw_rate"),
                  ax=vals.get("ax"), ay_frame=ay_frame, source=raw.source,
                  channels=channels, units=units, meta=meta)


def _hand_over(a: np.ndarray) -> np.ndarray:
    """Make an array the reader owns read-only, so that the Record takes it without a copy
    (the reader writes none of its arrays after this point)."""
    if isinstance(a, np.ndarray) and a.flags.owndata and a.dtype == np.float64:
        a.setflags(write=False)
    return a


def _checked(records: list[Record], src: str) -> list[Record]:
    kept, first_err = [], None
    for rec in sorted(records, key=lambda r: -r.duration):
        try:
            check_excitation(rec)
        except InputError as exc:
            first_err = first_err or exc
            continue
        kept.append(rec)
    if not kept:
        assert first_err is not None
        raise first_err
    kept.sort(key=lambda r: r.t[0])
    if len(kept) < len(records):
        for rec in kept:
            rec.meta["notes"].append(f"{len(records) - len(kept)} segment(s) without lateral "
                                     "excitation dropped")
    return kept

