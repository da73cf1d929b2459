"""A simulated drive as the CAN frames a production ESC/IMU would put on the bus.

``write_can_log(run, "drive.blf")`` encodes the logged channels of a
:class:`~rollid.sim.SimulationRun` with the shipped example DBC (``drive.dbc``, written
beside the log) and writes them with python-can's log writers (``.blf``, ``.asc``,
``.log``, ``.trc``).  Each message is sent at its DBC cycle time (``GenMsgCycleTime``):
a_y and roll rate together at 100 Hz, speed and yaw rate at 50 Hz, the reference roll
angle at 20 Hz.  Values are converted from SI to the DBC signal's unit, clipped to its
range (a sensor saturates, it does not wrap) and quantised by cantools' encoding, so a
replay sees what a car's bus carries.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from ..record import InputError
from .units import parse_unit

__all__ = ["CAN_LOG_SUFFIXES", "DRIVE_DBC", "DRIVE_MESSAGES", "drive_frames", "load_dbc",
           "write_can_log"]

#: Log formats python-can reads and writes.
CAN_LOG_SUFFIXES = (".blf", ".asc", ".log", ".trc")


def _dbc_resource() -> Path:
    return Path(str(resources.files("rollid.io").joinpath("drive.dbc")))


#: The shipped example DBC.
DRIVE_DBC = _dbc_resource()


@dataclass(frozen=True)
class _Sig:
    signal: str
    column: str | None      # simulation table column (SI); None = a counter / flag
    kind: str = "value"     # "value", "counter", "valid"


#: Message → signals filled from the simulation table (column names of SimulationRun.table).
DRIVE_MESSAGES: dict[str, tuple[_Sig, ...]] = {
    "ESC_IMU": (_Sig("ESC_LatAccel", "ay"), _Sig("ESC_RollRate", "roll_rate"),
                _Sig("ESC_IMU_Counter", None, "counter"), _Sig("ESC_IMU_Valid", None, "valid")),
    "ESC_WheelSpeed": (_Sig("ESC_VehicleSpeed", "speed"),
                       _Sig("ESC_Speed_Counter", None, "counter")),
    "ESC_YawRate": (_Sig("ESC_YawRate", "yaw_rate"), _Sig("ESC_SteeringAngle", "steer"),
                    _Sig("ESC_Yaw_Counter", None, "counter")),
    "INS_Attitude": (_Sig("INS_RollAngle", "roll_angle"),
                     _Sig("INS_Attitude_Counter", None, "counter")),
}


def load_dbc(path: str | Path) -> Any:
    """A cantools database from ``path``; an unreadable or invalid DBC is an InputError."""
    import cantools

    p = Path(path)
    if not p.is_file():
        raise InputError("DBC file not found", source=str(p))
    try:
        return cantools.database.load_file(str(p), database_format="dbc", strict=True)
    except Exception as exc:  # cantools raises several types (ParseError, Error, ...)
        text = " ".join(str(exc).split()) or type(exc).__name__
        raise InputError(f"DBC does not parse ({text[:200]})", source=str(p)) from None


def _to_dbc_unit(values: np.ndarray, unit: str | None, signal: str) -> np.ndarray:
    if not unit:
        return values
    u = parse_unit(unit)
    if u is None:
        raise InputError(f"unknown unit '{unit}' in the DBC", channel=signal)
    return values / u.factor


def drive_frames(table: Any, db: Any, fs: float,
                 messages: dict[str, tuple[_Sig, ...]] = DRIVE_MESSAGES
                 ) -> Iterator[tuple[float, int, bytes]]:
    """(timestamp [s], arbitration id, payload) of every frame, in time order.

    ``table`` has ``t`` and the SI columns; when it has ``t_true`` (a raw table with
    jitter or lost rows) frames are placed by the true sampling instant and stamped
    with ``t``.  A message at cycle time T takes every (T·fs)-th row; the messages are
    phase-shifted by one row each so that ECUs do not all send on the same instant.
    """
    t = np.asarray(table["t"], dtype=float)
    t_true = np.asarray(table["t_true"] if "t_true" in table else table["t"], dtype=float)
    row = np.rint((t_true - t_true[0]) * fs).astype(np.int64) if t.size else t.astype(int)
    per_msg = []
    for phase, (name, sigs) in enumerate(messages.items()):
        msg = db.get_message_by_name(name)
        cycle = (msg.cycle_time or 0) / 1000.0
        if cycle <= 0:
            raise InputError(f"message {name} has no GenMsgCycleTime in the DBC")
        stride = cycle * fs
        if abs(stride - round(stride)) > 1e-9 or round(stride) < 1:
            raise InputError(f"CAN output needs a logger rate (--fs) that is a multiple of "
                             f"{1.0 / cycle:g} Hz (message {name}), got {fs:g} Hz")
        stride = int(round(stride))
        phase %= stride
        sel = np.flatnonzero((row - phase) % stride == 0)
        cols: dict[str, np.ndarray] = {}
        for s in sigs:
            sig = msg.get_signal_by_name(s.signal)
            if s.kind == "counter":
                # an alive counter counts the frames sent, lost or not
                cols[s.signal] = ((row[sel] - phase) // stride) % (2 ** sig.length)
            elif s.kind == "valid":
                cols[s.signal] = np.ones(sel.size, dtype=np.int64)
            else:
                x = _to_dbc_unit(np.asarray(table[s.column], dtype=float)[sel], sig.unit,
                                 s.signal)
                lo = sig.minimum if sig.minimum is not None else -np.inf
                hi = sig.maximum if sig.maximum is not None else np.inf
                cols[s.signal] = np.clip(x, lo, hi)
        names = list(cols)
        for j, i in enumerate(sel):
            data = msg.encode({n: cols[n][j].item() for n in names}, scaling=True,
                              strict=False)
            per_msg.append((float(t[i]), msg.frame_id, bytes(data)))
    per_msg.sort(key=lambda f: (f[0], f[1]))
    yield from per_msg


def _writer(path: Path, fileobj: Any) -> Any:
    import can

    suffix = path.suffix.lower()
    if suffix == ".blf":
        return can.BLFWriter(fileobj)
    if suffix == ".asc":
        return can.ASCWriter(fileobj)
    if suffix == ".log":
        return can.CanutilsLogWriter(fileobj)
    if suffix == ".trc":
        return can.TRCWriter(fileobj)
    raise InputError(f"unknown CAN log format '{suffix}' (use {', '.join(CAN_LOG_SUFFIXES)})",
                     source=str(path))


def write_can_log(run: Any, path: str | Path, *, dbc: str | Path | None = None,
                  jitter: float = 0.0, dropout: float = 0.0) -> list[Path]:
    """Write ``run`` (a :class:`~rollid.sim.SimulationRun`) as a CAN log; return the files.

    The DBC (default the shipped ``drive.dbc``) is copied beside the log as ``drive.dbc``
    unless it already is there.  ``jitter`` [s RMS] and ``dropout`` (fraction of logger
    rows lost) as for :meth:`~rollid.sim.SimulationRun.raw_table`.  The log gets the sidecar
    ``<log>.meta.json`` that marks it as rollid's (:mod:`rollid.io.safe_write`), so a rerun
    may replace it without ``--force``.  Every file is written to a temporary beside it and
    moved into place when all are complete: a failed run leaves nothing half written.
    """
    import json

    import can

    from .. import __version__
    from .safe_write import AtomicWrite, sidecar

    path = Path(path)
    if path.suffix.lower() not in CAN_LOG_SUFFIXES:
        raise InputError(f"unknown CAN log format '{path.suffix}' "
                         f"(use {', '.join(CAN_LOG_SUFFIXES)})", source=str(path))
    src_dbc = Path(dbc) if dbc is not None else DRIVE_DBC
    db = load_dbc(src_dbc)
    raw = {k: v for k, v in (("jitter", jitter), ("dropout", dropout)) if v}
    table = run.raw_table(**raw) if raw else run.table
    frames = list(drive_frames(table, db, float(run.meta["fs"])))
    dbc_out = path.parent / "drive.dbc"
    copy_dbc = not (dbc_out.exists() and os.path.samefile(dbc_out, src_dbc))
    out = [path, sidecar(path)] + ([dbc_out] if copy_dbc else [])
    with AtomicWrite() as tx:
        tmp = tx.file(path)
        w = _writer(path, str(tmp))
        try:
            for ts, fid, data in frames:
                w.on_message_received(can.Message(timestamp=ts, arbitration_id=fid,
                                                  is_extended_id=False, data=data,
                                                  dlc=len(data), channel=0))
        finally:
            w.stop()
        tx.file(sidecar(path)).write_text(json.dumps({
            "written_by": f"rollid {__version__}", "file": path.name,
            "bytes": os.stat(tmp).st_size, "format": path.suffix.lower().lstrip("."),
            "dbc": dbc_out.name, "frames": len(frames)}, indent=2) + "\n", encoding="utf-8")
        if copy_dbc:
            shutil.copyfile(src_dbc, tx.file(dbc_out))
    return out

