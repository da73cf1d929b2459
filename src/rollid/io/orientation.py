"""Axes and signs at the edge: a record from a logger's conventions into ISO 8855.

Like units (:mod:`rollid.io.units`), a sensor's orientation and a channel's sign
convention belong to the file, not to the analysis: ``rollid identify`` and
``rollid batch`` (``--imu-frame``, ``--flip``, and the same keywords of
:func:`rollid.batch.map_file`) turn them into ISO 8855 here, before the core sees the
record, and add a note saying what they did.  The messages name the options, which are
the same in both commands.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..record import InputError

__all__ = ["FLIPPABLE", "apply_flips", "apply_imu_frame"]


def apply_imu_frame(rec: Any, frame: str | None) -> Any:
    """Turn the a_y and roll-rate channels of a sensor mounted in ``frame`` into ISO 8855.

    The a_y channel is taken to be the sensor's lateral axis and the roll-rate channel
    its longitudinal one; ``frame`` (e.g. "FRD") says where the sensor's x, y, z point.
    """
    if frame is None:
        return rec
    from ..preprocess import to_iso8855  # late: scipy, not needed to start the CLI

    f = frame.strip().upper()
    try:
        to_iso8855(np.zeros((1, 3)), f)
    except ValueError as exc:
        raise InputError(f"--imu-frame: {exc}") from None
    lat = [c for c in f if c in "LR"]
    lon = [c for c in f if c in "FB"]
    if not lat or not lon:
        raise InputError(f"--imu-frame {f}: needs a lateral (L/R) and a longitudinal (F/B) axis")
    s_ay = 1.0 if lat[0] == "L" else -1.0
    s_p = 1.0 if lon[0] == "F" else -1.0
    note = (f"--imu-frame {f}: ISO 8855 a_y = {'+' if s_ay > 0 else '-'}"
            f"'{rec.name_of('ay')}' (sensor axis {'y' if f[1] in 'LR' else 'x/z'} points "
            f"{'left' if lat[0] == 'L' else 'right'}), roll rate = {'+' if s_p > 0 else '-'}"
            f"'{rec.name_of('roll_rate')}' (longitudinal axis points "
            f"{'forward' if lon[0] == 'F' else 'back'})")
    meta = dict(rec.meta)
    meta["notes"] = [*meta.get("notes", []), note]
    return rec.replace(ay=s_ay * rec.ay, roll_rate=s_p * rec.roll_rate, meta=meta)


FLIPPABLE = ("ay", "roll_rate", "roll_angle")


def apply_flips(rec: Any, roles: list[str] | None) -> Any:
    """``--flip ROLE``: negate a channel whose sign convention is not ISO 8855's, and say so."""
    if not roles:
        return rec
    changes: dict[str, Any] = {}
    said = []
    for role in roles:
        r = role.strip().lower().replace("-", "_")
        if r not in FLIPPABLE:
            raise InputError(f"--flip wants one of {', '.join(FLIPPABLE)}, got '{role}'")
        if r in changes:
            raise InputError(f"--flip {r} given twice")
        val = getattr(rec, r)
        if val is None:
            raise InputError(f"--flip {r}: the record has no {r} channel",
                             source=rec.source)
        changes[r] = -val
        said.append(f"{r} = -'{rec.name_of(r)}'")
    meta = dict(rec.meta)
    meta["notes"] = [*meta.get("notes", []), "--flip: " + ", ".join(said)]
    return rec.replace(**changes, meta=meta)
