"""Which DBC signal carries which role, and how its value becomes SI.

Roles are given as ``MSG.SIGNAL`` (or a signal name that is unique in the DBC), else
guessed from the signal names (:data:`GUESSES`, first pattern that matches exactly one
signal wins).  Messages sent by a node called ``ROLLID`` and the ``--publish`` message are
never guessed from: they carry rollid's own estimates.  Units come from the DBC signal
(``"deg/s"``, ``"km/h"``, ...; parsed by :mod:`rollid.io.units`), else ``--unit
ROLE=UNIT``; a signal with neither is taken as SI and that assumption is printed.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any

from ..io.units import SI_UNIT, parse_unit
from ..record import InputError

__all__ = ["GUESSES", "ROLES", "RoleSignal", "resolve_roles"]

ROLES = ("ay", "roll_rate", "speed", "yaw_rate", "roll_angle")
REQUIRED = ("ay", "roll_rate")
DIMENSION = {"ay": "acceleration", "roll_rate": "angular rate", "speed": "speed",
             "yaw_rate": "angular rate", "roll_angle": "angle"}
OPTION = {"ay": "--ay", "roll_rate": "--roll-rate", "speed": "--speed",
          "yaw_rate": "--yaw-rate", "roll_angle": "--roll-angle"}

#: Signal-name patterns per role (case-insensitive ``re.search``), most specific first.
GUESSES: dict[str, tuple[str, ...]] = {
    "ay": (r"lat_?acc", r"acc(el)?_?y\b", r"(^|_)ay($|_)", r"lateral"),
    "roll_rate": (r"roll_?rate", r"roll_?vel", r"gyro_?x", r"rate_?x\b", r"(^|_)p($|_)"),
    "speed": (r"veh(icle)?_?(speed|spd|velocity)", r"(^|_)speed$", r"(^|_)v_?x($|_)",
              r"speed"),
    "yaw_rate": (r"yaw_?rate", r"yaw_?vel", r"gyro_?z", r"rate_?z\b"),
    "roll_angle": (r"roll_?angle", r"(^|_)roll$", r"(^|_)phi($|_)"),
}


@dataclass(frozen=True)
class RoleSignal:
    """One role on the bus: message, signal, unit and its factor to SI."""

    role: str
    message: str
    frame_id: int
    signal: str
    unit: str
    factor: float
    cycle_time: float | None     # s, from GenMsgCycleTime
    how: str                     # "option" | "guessed"
    unit_note: str = ""

    @property
    def name(self) -> str:
        return f"{self.message}.{self.signal}"


def _own(msg: Any, exclude: set[str]) -> bool:
    return msg.name in exclude or "ROLLID" in [s.upper() for s in (msg.senders or [])]


def _find(db: Any, spec: str, role: str, source: str) -> tuple[Any, Any]:
    if "." in spec:
        mname, sname = spec.split(".", 1)
        try:
            msg = db.get_message_by_name(mname)
        except KeyError:
            raise InputError(f"{OPTION[role]} {spec}: no message '{mname}' in the DBC",
                             source=source) from None
        for s in msg.signals:
            if s.name == sname:
                return msg, s
        raise InputError(f"{OPTION[role]} {spec}: message {mname} has no signal '{sname}'",
                         source=source)
    hits = [(m, s) for m in db.messages for s in m.signals if s.name == spec]
    if not hits:
        raise InputError(f"{OPTION[role]} {spec}: no signal '{spec}' in the DBC",
                         source=source)
    if len(hits) > 1:
        raise InputError(f"{OPTION[role]} {spec}: signal in several messages ("
                         + ", ".join(m.name for m, _ in hits) + "); give MSG.SIGNAL",
                         source=source)
    return hits[0]


def _guess(db: Any, role: str, exclude: set[str], taken: set[tuple[str, str]]
           ) -> tuple[Any, Any] | None:
    cands = [(m, s) for m in db.messages if not _own(m, exclude) for s in m.signals
             if (m.name, s.name) not in taken]
    for pat in GUESSES[role]:
        hits = [(m, s) for m, s in cands if re.search(pat, s.name, flags=re.IGNORECASE)]
        if len(hits) == 1:
            return hits[0]
        if len(hits) > 1:
            return None  # ambiguous: the user must say which
    return None


def resolve_roles(db: Any, specs: dict[str, str | None], *, source: str,
                  units: dict[str, str] | None = None,
                  exclude: set[str] | None = None) -> dict[str, RoleSignal]:
    """The signal of each role (given or guessed); a_y and roll rate are required."""
    units = dict(units or {})
    exclude = set(exclude or ())
    out: dict[str, RoleSignal] = {}
    taken: set[tuple[str, str]] = set()
    for role in ROLES:
        spec = specs.get(role)
        if spec:
            msg, sig = _find(db, spec, role, source)
            how = "option"
        else:
            hit = _guess(db, role, exclude, taken)
            if hit is None:
                if role in REQUIRED:
                    raise InputError(f"no signal for {role} found by name; give "
                                     f"{OPTION[role]} MSG.SIGNAL", source=source)
                continue
            msg, sig = hit
            how = "guessed"
        taken.add((msg.name, sig.name))
        dim = DIMENSION[role]
        text = units.get(role) or sig.unit or ""
        note = ""
        if text:
            u = parse_unit(text)
            if u is None:
                raise InputError(f"unknown unit '{text}' of {msg.name}.{sig.name} for {role}",
                                 source=source, channel=sig.name)
            if u.dimension != dim:
                raise InputError(f"unit '{text}' of {msg.name}.{sig.name} is not a {dim} "
                                 f"unit, but {role} needs one", source=source,
                                 channel=sig.name)
            factor, unit = u.factor, u.name
        else:
            factor, unit = 1.0, SI_UNIT[dim]
            note = f"no unit in the DBC: assumed {unit} (give --unit {role}=UNIT)"
        ct = msg.cycle_time
        out[role] = RoleSignal(role, msg.name, int(msg.frame_id), sig.name, unit,
                               float(factor), ct / 1000.0 if ct else None, how, note)
    return out


def grid_rate(roles: dict[str, RoleSignal], fs: float | None) -> float:
    """The estimators' rate: ``fs`` if given, else the fastest of a_y and roll rate by the
    DBC cycle times, else 100 Hz."""
    if fs is not None:
        if not (fs > 0 and math.isfinite(fs)):
            raise InputError(f"--fs must be a positive rate in Hz, got {fs!r}")
        return float(fs)
    cyc = [roles[r].cycle_time for r in REQUIRED if roles[r].cycle_time]
    return 1.0 / min(cyc) if cyc else 100.0
