"""Built-in channel names, so that common files need no options.

Each role has an ordered list of aliases; the first that a file contains wins
(and the others found are mentioned).  An alias may carry the unit its source
uses when the file does not say, and a hint printed with it (e.g. that an INS
lateral acceleration is usually gravity-compensated).  Matching is
case-insensitive and ignores a bracketed unit in the column name.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

__all__ = ["ALIASES", "Alias", "find_alias"]


@dataclass(frozen=True)
class Alias:
    """One known channel name (or a regular expression) for a role."""

    pattern: str
    source: str
    unit: str | None = None      # unit that source uses when the file has none
    hint: str | None = None      # said whenever this alias is picked
    regex: bool = False

    def matches(self, name: str) -> bool:
        if self.regex:
            return _compiled(self.pattern).fullmatch(name) is not None
        return name.lower() == self.pattern.lower()


_PATTERNS: dict[str, re.Pattern[str]] = {}


def _compiled(pattern: str) -> re.Pattern[str]:
    if pattern not in _PATTERNS:
        _PATTERNS[pattern] = re.compile(pattern, flags=re.IGNORECASE)
    return _PATTERNS[pattern]


_ROAD_AY = ("INS accelerations are often gravity-compensated (road frame), not what a "
            "chassis-fixed sensor reads; if so pass --ay-frame road")

ALIASES: dict[str, list[Alias]] = {
    "t": [
        Alias("t", "rollid", "s"),
        Alias("time", "generic"),
        Alias("Time", "CarMaker", "s"),
        Alias("timestamp", "generic"),
        Alias("time_s", "generic", "s"),
        Alias("t_s", "generic", "s"),
        Alias("Zeit", "generic"),
    ],
    "ay": [
        Alias("ay", "rollid", "m/s^2"),
        Alias("ay_m", "rollid", "m/s^2"),
        Alias("a_y", "generic"),
        Alias("a_y_m", "generic"),
        Alias("Car.ay", "CarMaker", "m/s^2"),
        Alias(r"Sensor\.Inertial\.[^.]+\.Acc_B\.y", "CarMaker inertial sensor", "m/s^2",
              regex=True),
        Alias("AccelY", "OxTS RT", "m/s^2", _ROAD_AY),
        Alias("Acc_Body_Y", "ADMA", "m/s^2"),
        Alias("Acc_Hor_Y", "ADMA", "m/s^2", _ROAD_AY),
        Alias("Acceleration_Y", "INS", "m/s^2", _ROAD_AY),
        Alias("acc_y", "IMU"),
        Alias("accel_y", "IMU"),
        Alias("lat_acc", "generic"),
        Alias("lateral_acceleration", "generic"),
    ],
    "roll_rate": [
        Alias("roll_rate", "rollid", "rad/s"),
        Alias("Car.RollVel", "CarMaker", "rad/s"),
        Alias(r"Sensor\.Inertial\.[^.]+\.Omega_B\.x", "CarMaker inertial sensor", "rad/s",
              regex=True),
        Alias("AngRateX", "OxTS RT", "deg/s"),
        Alias("Rate_Body_X", "ADMA", "deg/s"),
        Alias("Roll_Velocity", "INS"),
        Alias("RollRate", "generic"),
        Alias("roll_vel", "generic"),
        Alias("gyro_x", "IMU"),
        Alias("omega_x", "IMU"),
        Alias("wx", "IMU"),
        Alias("gx", "IMU"),
        Alias("p", "generic"),
    ],
    "roll_angle": [
        Alias("roll_angle", "rollid", "rad"),
        Alias("Car.Roll", "CarMaker", "rad"),
        Alias("AngleRoll", "OxTS RT", "deg"),
        Alias("INS_Roll", "ADMA", "deg"),
        Alias("Roll", "INS"),
        Alias("phi", "generic"),
        Alias("roll", "generic"),
    ],
    "speed": [
        Alias("speed", "rollid", "m/s"),
        Alias("Car.v", "CarMaker", "m/s"),
        Alias("Car.vx", "CarMaker", "m/s"),
        Alias("VelForward", "OxTS RT", "m/s"),
        Alias("Velocity_X", "INS"),
        Alias("vx", "generic"),
        Alias("v", "generic"),
        Alias("speed_mps", "generic", "m/s"),
    ],
    "yaw_rate": [
        Alias("yaw_rate", "rollid", "rad/s"),
        Alias("Car.YawRate", "CarMaker", "rad/s"),
        Alias("Car.YawVel", "CarMaker", "rad/s"),
        Alias(r"Sensor\.Inertial\.[^.]+\.Omega_B\.z", "CarMaker inertial sensor", "rad/s",
              regex=True),
        Alias("AngRateZ", "OxTS RT", "deg/s"),
        Alias("Rate_Body_Z", "ADMA", "deg/s"),
        Alias("Yaw_Velocity", "INS"),
        Alias("YawRate", "generic"),
        Alias("yaw_vel", "generic"),
        Alias("gyro_z", "IMU"),
        Alias("omega_z", "IMU"),
        Alias("wz", "IMU"),
        Alias("gz", "IMU"),
    ],
    "ax": [
        Alias("ax", "rollid", "m/s^2"),
        Alias("Car.ax", "CarMaker", "m/s^2"),
        Alias("Acc_Body_X", "ADMA", "m/s^2"),
        Alias("acc_x", "IMU"),
        Alias("accel_x", "IMU"),
        Alias("long_acc", "generic"),
        Alias("longitudinal_acceleration", "generic"),
    ],
    "steer": [
        Alias("steer", "rollid", "rad"),
        Alias("DM.Steer.Ang", "CarMaker", "rad"),
        Alias("Steer.WhlAng", "CarMaker", "rad"),
        Alias("steering_wheel_angle", "generic"),
        Alias("SteeringWheelAngle", "generic"),
        Alias("steering_angle", "generic"),
        Alias("steer_angle", "generic"),
        Alias("steering", "generic"),
        Alias("delta", "generic"),
    ],
}


def find_alias(role: str, names: list[str], base_of: dict[str, str]) -> list[tuple[str, Alias]]:
    """All channels in ``names`` that match an alias of ``role``, in alias priority order.

    ``base_of`` maps a channel name to its name without a bracketed unit.  Linear in the
    number of names (a file may have 100 000 columns): plain aliases are looked up in an
    index of lower-cased names, only the few regular expressions scan them.
    """
    index = _index(names, base_of)
    hits: list[tuple[str, Alias]] = []
    taken: set[str] = set()
    for alias in ALIASES[role]:
        if alias.regex:
            rx = _compiled(alias.pattern).fullmatch
            found = [n for n in names if rx(n) or (base_of.get(n, n) != n and rx(base_of[n]))]
        else:
            found = sorted(set(index.get(alias.pattern.lower(), [])), key=names.index) \
                if alias.pattern.lower() in index else []
        for name in found:
            if name not in taken:
                taken.add(name)
                hits.append((name, alias))
    return hits


_LAST_INDEX: list = [None, None, {}]


def _index(names: list[str], base_of: dict[str, str]) -> dict[str, list[str]]:
    """Lower-cased name (and name without unit) -> channels; kept for the file's next role."""
    if _LAST_INDEX[0] is names and _LAST_INDEX[1] is base_of:
        return _LAST_INDEX[2]
    index: dict[str, list[str]] = {}
    for name in names:
        index.setdefault(name.lower(), []).append(name)
    for name, base in base_of.items():
        if base != name:
            index.setdefault(base.lower(), []).append(name)
    _LAST_INDEX[:] = [names, base_of, index]
    return index
