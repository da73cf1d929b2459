"""Units at the edge: parse what files and users write, convert to SI.

Inside rollid everything is SI (s, m/s², rad, rad/s, m/s).  This module is the
one place that knows how the world spells units, so readers and the CLI agree.

Besides the usual spellings it knows ``deg314`` (alias ``deg*3.14/180``): angles
stored as degrees × 3.14/180, i.e. "radians" computed with π ≈ 3.14, as some
published data sets do.  Reading those as rad is a 0.05 % scale error.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from ..model import G
from ..record import InputError

__all__ = [
    "ROLE_DIMENSION", "SI_UNIT", "Unit", "known_units", "parse_unit", "split_name_unit",
    "unit_for_role", "unit_from_suffix",
]

#: What each role of a Record measures.
ROLE_DIMENSION: dict[str, str] = {
    "t": "time",
    "ay": "acceleration",
    "roll_rate": "angular rate",
    "roll_angle": "angle",
    "speed": "speed",
    "steer": "angle",
    "yaw_rate": "angular rate",
    "ax": "acceleration",
}

#: The SI unit of each dimension, as written in files rollid produces.
SI_UNIT: dict[str, str] = {
    "time": "s",
    "acceleration": "m/s^2",
    "angular rate": "rad/s",
    "angle": "rad",
    "speed": "m/s",
}


@dataclass(frozen=True)
class Unit:
    """A unit: canonical name, dimension and the factor that turns it into SI."""

    name: str
    dimension: str
    factor: float

    @property
    def is_si(self) -> bool:
        return self.factor == 1.0


_DEG = math.pi / 180.0
# π/3.14: stored value v = deg·3.14/180, so deg = v·180/3.14 and rad = v·π/3.14.
_DEG314 = math.pi / 3.14

# canonical name -> (dimension, factor to SI); spellings map onto these below.
_UNITS: dict[str, tuple[str, float]] = {
    "s": ("time", 1.0),
    "ms": ("time", 1e-3),
    "us": ("time", 1e-6),
    "ns": ("time", 1e-9),
    "min": ("time", 60.0),
    "h": ("time", 3600.0),
    "m/s^2": ("acceleration", 1.0),
    "g": ("acceleration", G),
    "mg": ("acceleration", G * 1e-3),
    "ft/s^2": ("acceleration", 0.3048),
    "rad": ("angle", 1.0),
    "mrad": ("angle", 1e-3),
    "deg": ("angle", _DEG),
    "deg314": ("angle", _DEG314),
    "rad/s": ("angular rate", 1.0),
    "mrad/s": ("angular rate", 1e-3),
    "deg/s": ("angular rate", _DEG),
    "deg314/s": ("angular rate", _DEG314),
    "rpm": ("angular rate", 2 * math.pi / 60.0),
    "m/s": ("speed", 1.0),
    "km/h": ("speed", 1 / 3.6),
    "mph": ("speed", 0.44704),
    "kn": ("speed", 1852.0 / 3600.0),
    "ft/s": ("speed", 0.3048),
}

# Other spellings (after normalisation: lower case, no spaces, ² -> ^2, ° -> deg).
_SPELLINGS: dict[str, str] = {
    "sec": "s", "second": "s", "seconds": "s",
    "msec": "ms", "millisecond": "ms", "milliseconds": "ms",
    "usec": "us", "microsecond": "us", "microseconds": "us", "nsec": "ns",
    "m/s2": "m/s^2", "m/s**2": "m/s^2", "ms^-2": "m/s^2", "ms-2": "m/s^2", "m*s^-2": "m/s^2",
    "m/sec^2": "m/s^2", "m/sec2": "m/s^2", "mps2": "m/s^2", "m/(s^2)": "m/s^2",
    "m/s/s": "m/s^2", "ms2": "m/s^2",
    "gn": "g", "g0": "g",
    "ft/s2": "ft/s^2",
    "radian": "rad", "radians": "rad",
    "degree": "deg", "degrees": "deg",
    "deg*3.14/180": "deg314", "deg·3.14/180": "deg314", "deg3.14/180": "deg314",
    "rad/sec": "rad/s", "radps": "rad/s", "rad*s^-1": "rad/s", "rads^-1": "rad/s",
    "rad/s1": "rad/s",
    "deg/sec": "deg/s", "degps": "deg/s", "dps": "deg/s", "degree/s": "deg/s",
    "degrees/s": "deg/s", "degree/sec": "deg/s", "degrees/sec": "deg/s",
    "deg*s^-1": "deg/s", "degs^-1": "deg/s",
    "mrad/sec": "mrad/s",
    "deg*3.14/180/s": "deg314/s", "deg/s*3.14/180": "deg314/s", "deg·3.14/180/s": "deg314/s",
    "deg/s·3.14/180": "deg314/s", "deg314ps": "deg314/s",
    "1/min": "rpm", "rev/min": "rpm",
    "mps": "m/s", "m/sec": "m/s", "m*s^-1": "m/s", "ms^-1": "m/s", "ms-1": "m/s",
    "kph": "km/h", "kmh": "km/h", "kmph": "km/h", "km/hr": "km/h", "kmperh": "km/h",
    "knot": "kn", "knots": "kn", "kt": "kn", "fps": "ft/s",
}


def _normalise(text: str) -> str:
    s = text.strip()
    # "[m/s^2]" or "(deg/s)" as written in headers
    if len(s) >= 2 and (s[0], s[-1]) in (("[", "]"), ("(", ")"), ("{", "}")):
        s = s[1:-1].strip()
    s = s.lower().replace(" ", "").replace("²", "^2").replace("°", "deg").replace("º", "deg")
    s = s.replace("µ", "u").replace("μ", "u").replace("×", "*").replace("⋅", "*")
    return s


def known_units(dimension: str | None = None) -> list[str]:
    """Canonical unit names, optionally only those of one dimension."""
    return [n for n, (d, _) in _UNITS.items() if dimension is None or d == dimension]


def parse_unit(text: str) -> Unit | None:
    """The :class:`Unit` spelled ``text``, or ``None`` if it is not known."""
    s = _normalise(text)
    name = s if s in _UNITS else _SPELLINGS.get(s)
    if name is None:
        return None
    dim, factor = _UNITS[name]
    return Unit(name, dim, factor)


def _a(word: str) -> str:
    return ("an " if word[0] in "aeiou" else "a ") + word


def unit_for_role(
    text: str, role: str, *, source: str | None = None, channel: str | None = None
) -> Unit:
    """Parse ``text`` as the unit of ``role`` and check it measures the right thing.

    Raises :class:`InputError` naming the channel for an unknown unit or one of
    the wrong dimension (an angle given for the lateral acceleration, ...).
    """
    dim = ROLE_DIMENSION[role]
    unit = parse_unit(text)
    if unit is None:
        raise InputError(f"unknown unit '{text}' for {role}; known {dim} units: "
                         f"{', '.join(known_units(dim))}", source=source, channel=channel)
    if unit.dimension != dim:
        raise InputError(f"unit '{text}' is {_a(unit.dimension)}, but {role} needs {_a(dim)} "
                         f"unit ({', '.join(known_units(dim))})", source=source, channel=channel)
    return unit


# Unit hints at the end of snake_case channel names ("acc_y_mps2", "gyro_x_radps",
# "roll_deg"): a weak source of truth, used only when the file itself says nothing.
_SUFFIX_UNITS: dict[str, str] = {
    "mps2": "m/s^2", "ms2": "m/s^2", "radps": "rad/s", "rads": "rad/s", "degps": "deg/s",
    "dps": "deg/s", "deg": "deg", "rad": "rad", "mps": "m/s", "kph": "km/h", "kmh": "km/h",
    "mph": "mph", "s": "s", "ms": "ms", "g": "g",
}
_BRACKET = re.compile(r"^(?P<name>.*?)\s*[\[(](?P<unit>[^\[\]()]+)[\])]\s*$")


def split_name_unit(column: str) -> tuple[str, str | None]:
    """``"ay [m/s^2]"`` -> ``("ay", "m/s^2")``; names without a bracketed unit unchanged."""
    m = _BRACKET.match(column)
    if m and m.group("name"):
        return m.group("name"), m.group("unit").strip()
    return column, None


def unit_from_suffix(name: str) -> str | None:
    """A unit suggested by a ``_mps2``-style suffix of a channel name, or ``None``."""
    if "_" not in name:
        return None
    suffix = name.rsplit("_", 1)[1].lower()
    return _SUFFIX_UNITS.get(suffix)
