"""A live run: frames from a bus or a log, decoded, estimated, written out.

:class:`LiveSession` owns the decoder (cantools), the :class:`~.engine.LiveEstimator`,
the output clock and the counters; :meth:`LiveSession.process` handles one
``can.Message`` (the unit the latency benchmark times).  :func:`run_session` is the
loop around it: pacing for recorded-time replay, idle handling on a live bus, stop
conditions, checkpoints, and the summary.
"""

from __future__ import annotations

import json
import math
import os
import signal
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from ..record import InputError
from .dbc import RoleSignal
from .engine import LiveEstimator, LiveSettings

__all__ = ["Counters", "LiveSession", "Publisher", "read_checkpoint", "run_session",
           "write_checkpoint"]


@dataclass
class Counters:
    frames: int = 0
    decoded: int = 0
    unknown_ids: int = 0
    error_frames: int = 0
    remote_frames: int = 0
    decode_errors: int = 0
    bus_errors: int = 0
    published: int = 0
    publish_errors: int = 0
    lines: int = 0
    per_role: dict[str, int] = field(default_factory=dict)
    unknown_id_set: set[int] = field(default_factory=set)

    def as_dict(self) -> dict[str, Any]:
        return {"frames": self.frames, "decoded": self.decoded,
                "unknown_ids": self.unknown_ids,
                "unknown_id_list": sorted(self.unknown_id_set)[:32],
                "error_frames": self.error_frames, "remote_frames": self.remote_frames,
                "decode_errors": self.decode_errors, "bus_errors": self.bus_errors,
                "published": self.published, "publish_errors": self.publish_errors,
                "lines": self.lines, "samples_per_role": dict(self.per_role)}


class Publisher:
    """The estimates as one DBC message (``--publish MSG``), encoded with cantools.

    Signals are filled by name: ``k1``, ``k2``, ``k`` (a name ending in ``_k``), a name
    with ``roll`` (the fused roll angle, else the online one), ``f_n``/``freq``,
    ``zeta``/``damp``, ``grad`` (deg/g), ``verdict`` (0 unknown, 1 none, 2 gradient,
    3 dynamic), ``valid``, ``stale``, ``method`` (0 rls, 1 smo); others are sent as 0.
    Values are converted to the signal's unit and clipped to its range; an invalid
    estimate is sent as 0 with ``valid`` = 0.
    """

    VERDICT = {None: 0, "none": 1, "gradient": 2, "dynamic": 3}
    #: (pattern on the signal name without a "rollid" prefix, key), first match wins
    KEYS = (("verdict", "verdict"), ("valid", "valid"), ("stale", "stale"),
            ("method", "method"), (r"(^|_)k1($|_)", "k1"), (r"(^|_)k2($|_)", "k2"),
            (r"(^|_)k$", "k"), (r"roll_?angle|(^|_)roll($|_)|phi", "roll"),
            (r"f_?n|freq", "f_n_Hz"), (r"zeta|damp", "damping_ratio"),
            (r"grad", "roll_gradient_deg_per_g"))

    @classmethod
    def key_of(cls, name: str) -> str:
        """Which estimate a signal of the publish message carries ("" = none, sent as 0)."""
        import re

        n = re.sub(r"^rollid_?", "", name.lower())
        for pat, key in cls.KEYS:
            if re.search(pat, n):
                return key
        return ""

    def __init__(self, message: Any, method: str) -> None:
        from ..io.units import parse_unit

        self.msg = message
        self.method = method
        self.fill: list[tuple[str, str, float, float, float]] = []
        for s in message.signals:
            key = self.key_of(s.name)
            factor = 1.0
            if key == "roll" and s.unit:
                u = parse_unit(s.unit)
                factor = u.factor if u is not None and u.dimension == "angle" else 1.0
            lo = s.minimum if s.minimum is not None else -math.inf
            hi = s.maximum if s.maximum is not None else math.inf
            self.fill.append((s.name, key, factor, lo, hi))

    def encode(self, snap: dict[str, Any]) -> bytes:
        m = snap.get(self.method) or {}
        vals: dict[str, float] = {}
        for name, key, factor, lo, hi in self.fill:
            if key == "verdict":
                v: Any = self.VERDICT.get(snap.get("verdict"), 0)
            elif key == "valid":
                v = 1 if m.get("valid") and not snap.get("held") else 0
            elif key == "stale":
                v = 1 if snap.get("held") else 0
            elif key == "method":
                v = 0 if self.method == "rls" else 1
            elif key == "roll":
                r = m.get("roll_angle_fused_rad")
                if r is None:
                    r = m.get("roll_angle_rad")
                v = 0.0 if r is None else r / factor
            elif key:
                v = m.get(key)
                v = 0.0 if v is None else v
            else:
                v = 0
            vals[name] = min(max(v, lo), hi)
        return bytes(self.msg.encode(vals, scaling=True, strict=False))


def _fast_plan(msg: Any, names: list[str]) -> list[tuple[int, int, int, float, float]] | None:
    """(start, mask, sign bit, scale, offset) per signal when all are plain little-endian
    integers (what most ESC/IMU messages are); None = decode with cantools."""
    plan = []
    for n in names:
        s = msg.get_signal_by_name(n)
        if (s.byte_order != "little_endian" or s.is_float or s.multiplexer_ids
                or s.is_multiplexer):
            return None
        sign = (1 << (s.length - 1)) if s.is_signed else 0
        plan.append((int(s.start), (1 << s.length) - 1, sign, float(s.scale),
                     float(s.offset)))
    return plan


class LiveSession:
    """Decoder + estimator + output clock; one :meth:`process` call per frame."""

    def __init__(self, db: Any, roles: dict[str, RoleSignal], settings: LiveSettings, *,
                 output_rate: float = 10.0, emit: Callable[[dict[str, Any]], None] | None = None,
                 publisher: Publisher | None = None,
                 send: Callable[[int, bytes], None] | None = None) -> None:
        self.db = db
        self.roles = roles
        self.settings = settings
        self.est = LiveEstimator(settings, {r: rs.cycle_time for r, rs in roles.items()})
        self.count = Counters(per_role=dict.fromkeys(roles, 0))
        # frame id → (message, [(signal, role, factor)], fast plan or None, length)
        ids: dict[int, tuple[Any, list[tuple[str, str, float]]]] = {}
        for r, rs in roles.items():
            m = db.get_message_by_frame_id(rs.frame_id)
            ids.setdefault(rs.frame_id, (m, []))[1].append((rs.signal, r, rs.factor))
        self.ids: dict[int, tuple[Any, list[tuple[str, str, float]], Any, int]] = {
            fid: (m, sigs, _fast_plan(m, [n for n, _, _ in sigs]), int(m.length))
            for fid, (m, sigs) in ids.items()}
        # a message that carries exactly a_y and roll rate (the usual IMU message): one
        # call per frame; (index of a_y, index of roll rate) in its signal list
        self.pair: dict[int, tuple[int, int]] = {}
        for fid, (_, sigs, plan, _) in self.ids.items():
            rl = [r for _, r, _ in sigs]
            if plan is not None and sorted(rl) == ["ay", "roll_rate"]:
                self.pair[fid] = (rl.index("ay"), rl.index("roll_rate"))
        if not (output_rate >= 0 and math.isfinite(output_rate)):
            raise InputError(f"output rate must be >= 0 Hz, got {output_rate!r}")
        self.output_dt = 1.0 / output_rate if output_rate > 0 else 0.0
        self.next_out = math.nan
        self.now = math.nan
        self.emit = emit
        self.publisher = publisher
        self.send = send
        self.last: dict[str, Any] | None = None

    def process(self, msg: Any) -> None:
        """One received ``can.Message``."""
        c = self.count
        c.frames += 1
        t = float(msg.timestamp)
        if msg.is_error_frame:
            c.error_frames += 1
            return
        if self.now != self.now or t > self.now:
            self.now = t
        elif t < self.now - self.settings.max_gap:
            # a new time base (see .align): the output clock follows it
            self.now = t
            self.next_out = math.nan
        if msg.is_remote_frame:
            c.remote_frames += 1
            return
        entry = self.ids.get(msg.arbitration_id)
        if entry is None:
            c.unknown_ids += 1
            if len(c.unknown_id_set) < 4096:
                c.unknown_id_set.add(msg.arbitration_id)
            self._clock()
            return
        m, sigs, plan, length = entry
        est = self.est
        data = msg.data
        if plan is not None:
            # the same arithmetic as cantools (raw·scale + offset), without its generality
            if len(data) < length:
                c.decode_errors += 1
                self._clock()
                return
            word = int.from_bytes(data, "little")
            c.decoded += 1
            pair = self.pair.get(msg.arbitration_id)
            if pair is not None:
                v = []
                for (_, _, factor), (start, mask, sign, scale, offset) in zip(
                        sigs, plan, strict=True):
                    raw = (word >> start) & mask
                    if raw & sign:
                        raw -= sign << 1
                    v.append((raw * scale + offset) * factor)
                pr = c.per_role
                pr["ay"] += 1
                pr["roll_rate"] += 1
                est.feed_pair(t, v[pair[0]], v[pair[1]])
                self._clock()
                return
            for (_, role, factor), (start, mask, sign, scale, offset) in zip(
                    sigs, plan, strict=True):
                raw = (word >> start) & mask
                if raw & sign:
                    raw -= sign << 1
                c.per_role[role] += 1
                est.feed(role, t, (raw * scale + offset) * factor)
            self._clock()
            return
        try:
            vals = m.decode(data, decode_choices=False)
        except Exception:  # short frame, bad multiplexer: cantools raises several types
            c.decode_errors += 1
            self._clock()
            return
        c.decoded += 1
        for sname, role, factor in sigs:
            v = vals.get(sname)
            if v is None:
                continue
            c.per_role[role] += 1
            est.feed(role, t, float(v) * factor)
        self._clock()

    def _clock(self) -> None:
        """Emit the outputs due at the current bus time."""
        if self.output_dt == 0.0:
            if self.est.n_grid and (self.last is None or
                                    self.last["grid_samples"] != self.est.n_grid):
                self._output(self.now)
            return
        if self.next_out != self.next_out:
            self.next_out = self.now + self.output_dt
            return
        if self.now >= self.next_out:
            self._output(self.next_out if self.now - self.next_out < self.output_dt
                         else self.now)
            self.next_out += self.output_dt * max(1.0, math.floor(
                (self.now - self.next_out) / self.output_dt) + 1.0)

    def advance(self, now: float) -> None:
        """Bus time goes on without frames (a live bus that fell silent)."""
        if now > self.now:
            self.now = now
            self._clock()

    def _output(self, t: float, final: bool = False) -> dict[str, Any]:
        snap = self.est.snapshot(t)
        snap["frames"] = self.count.frames
        if final:
            snap["final"] = True
        self.last = snap
        if self.emit is not None:
            self.emit(snap)
            self.count.lines += 1
        if self.publisher is not None and self.send is not None:
            try:
                self.send(self.publisher.msg.frame_id, self.publisher.encode(snap))
                self.count.published += 1
            except Exception:  # a full transmit queue or a bus-off must not end the run
                self.count.publish_errors += 1
        return snap

    def finish(self) -> dict[str, Any]:
        """The final line (always written, also after Ctrl-C)."""
        t = self.now if self.now == self.now else 0.0
        return self._output(t, final=True)


# -- checkpoints --------------------------------------------------------------------

def write_checkpoint(path: str | Path, est: LiveEstimator) -> None:
    """The estimator state as .npz with its sidecar (the mark that lets the next checkpoint
    replace it), both written to temporaries and moved into place together (atomic)."""
    from .. import __version__
    from ..io.safe_write import AtomicWrite, sidecar

    p = Path(path)
    with AtomicWrite() as tx:
        tmp = tx.file(p)
        with open(tmp, "wb") as fh:
            np.savez(fh, **est.get_state())
        tx.file(sidecar(p)).write_text(json.dumps({
            "written_by": f"rollid {__version__}", "file": p.name,
            "bytes": os.stat(tmp).st_size, "format": "rollid live checkpoint (npz)"},
            indent=2) + "\n", encoding="utf-8")


def read_checkpoint(path: str | Path) -> dict[str, np.ndarray]:
    from ..record import InputError

    p = Path(path)
    try:
        with np.load(p, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise InputError("checkpoint not found", source=str(p)) from None
    except (OSError, ValueError, EOFError) as exc:
        raise InputError(f"not a rollid live checkpoint ({exc})", source=str(p)) from None


# -- the loop -------------------------------------------------------------------------

class StopFlag:
    """Set by SIGINT/SIGTERM (and SIGUSR1 asks for a checkpoint), checked per frame."""

    def __init__(self) -> None:
        self.stop = False
        self.reason = ""
        self.checkpoint = False
        self._old: dict[int, Any] = {}

    def install(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old[sig] = signal.signal(sig, self._on_stop)
        if hasattr(signal, "SIGUSR1"):
            self._old[signal.SIGUSR1] = signal.signal(signal.SIGUSR1, self._on_ckpt)

    def restore(self) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old.clear()

    def _on_stop(self, signum: int, frame: Any) -> None:
        self.stop = True
        self.reason = signal.Signals(signum).name

    def _on_ckpt(self, signum: int, frame: Any) -> None:
        self.checkpoint = True


class _Checkpoints:
    """When the estimator's state is written: on request (SIGUSR1) and every
    ``every`` seconds of bus time after the first look."""

    def __init__(self, path: str | Path, every: float | None, flag: StopFlag) -> None:
        self.path, self.every, self.flag = path, every, flag
        self.last = math.nan

    def due(self, session: LiveSession) -> None:
        now = session.now
        if self.flag.checkpoint:                      # asked for (SIGUSR1)
            write_checkpoint(self.path, session.est)
            self.flag.checkpoint = False
            self.last = now
        elif self.every:
            if self.last != self.last:
                self.last = now
            elif now - self.last >= self.every:
                write_checkpoint(self.path, session.est)
                self.last = now


class _Run:
    """One :func:`run_session`: the per-frame step (pacing, processing, checkpoints, stop
    conditions) and the two sources that feed it, a log or a live bus."""

    def __init__(self, session: LiveSession, *, realtime: bool, duration: float | None,
                 max_frames: int | None, ckpt: _Checkpoints | None, flag: StopFlag,
                 on_output: Callable[[], None] | None) -> None:
        self.session, self.realtime, self.duration = session, realtime, duration
        self.max_frames, self.ckpt, self.flag, self.on_output = max_frames, ckpt, flag, \
            on_output
        self.wall0 = time.perf_counter()
        self.t_log0 = math.nan
        self.last_frame_t = math.nan
        self.last_frame_wall = time.monotonic()

    def _output(self) -> None:
        if self.on_output is not None:
            self.on_output()

    def _pace(self, t: float) -> None:
        """Recorded-time replay: wait until the frame's time has come (or a stop)."""
        wait = (t - self.t_log0) - (time.perf_counter() - self.wall0)
        while wait > 0 and not self.flag.stop:
            time.sleep(min(wait, 0.05))
            wait = (t - self.t_log0) - (time.perf_counter() - self.wall0)

    def handle(self, msg: Any) -> bool:
        """One frame; False when a stop condition is reached."""
        t = float(msg.timestamp)
        if self.t_log0 != self.t_log0:
            self.t_log0 = t
        if self.realtime:
            self._pace(t)
        self.session.process(msg)
        self.last_frame_t = t
        self._output()
        if self.ckpt is not None:
            self.ckpt.due(self.session)
        if self.max_frames is not None and self.session.count.frames >= self.max_frames:
            return False
        return not (self.duration is not None
                    and self.session.now - self.t_log0 >= self.duration)

    def from_log(self, frames: Iterable[Any]) -> str:
        it = iter(frames)
        while not self.flag.stop:       # (checked before a frame is taken from the log)
            msg = next(it, None)
            if msg is None:
                return "end of log"
            if not self.handle(msg):
                return "stop condition reached"
        return f"stopped ({self.flag.reason})"

    def _idle(self, idle_exit: float | None) -> bool:
        """No frame within the poll: the clock advances by the idle time (stale
        signals age); True when the bus has been idle for ``idle_exit``."""
        idle = time.monotonic() - self.last_frame_wall
        if self.last_frame_t == self.last_frame_t:
            self.session.advance(self.last_frame_t + idle)
            self._output()
        if self.ckpt is not None:
            self.ckpt.due(self.session)
        return idle_exit is not None and idle >= idle_exit

    def from_bus(self, bus: Any, idle_exit: float | None) -> str:
        import can

        while not self.flag.stop:
            try:
                msg = bus.recv(timeout=0.05)
            except can.CanError:
                self.session.count.bus_errors += 1
                time.sleep(0.01)
                continue
            if msg is None:
                if self._idle(idle_exit):
                    return f"no frame for {idle_exit:g} s"
                continue
            self.last_frame_wall = time.monotonic()
            if not self.handle(msg):
                return "stop condition reached"
        return f"stopped ({self.flag.reason})"


def run_session(session: LiveSession, frames: Iterable[Any] | None = None, *,
                bus: Any = None, realtime: bool = False, duration: float | None = None,
                max_frames: int | None = None, idle_exit: float | None = None,
                checkpoint: str | Path | None = None, checkpoint_every: float | None = None,
                flag: StopFlag | None = None,
                on_output: Callable[[], None] | None = None) -> dict[str, Any]:
    """Run until the log ends, a stop condition or a signal; returns the summary.

    frames : an iterable of ``can.Message`` (a log reader), or None with ``bus``.
    realtime : replay in recorded time (sleep until each frame's time has come).
    duration : stop after this much bus time [s] from the first frame.
    idle_exit : on a bus, stop after this long [s] without any frame.
    """
    flag = flag or StopFlag()
    cpu0 = time.process_time()
    ckpt = None if checkpoint is None else _Checkpoints(checkpoint, checkpoint_every, flag)
    run = _Run(session, realtime=realtime, duration=duration, max_frames=max_frames,
               ckpt=ckpt, flag=flag, on_output=on_output)
    try:
        if frames is not None:
            reason = run.from_log(frames)
        else:
            assert bus is not None
            reason = run.from_bus(bus, idle_exit)
    except KeyboardInterrupt:  # signal handler not installed (not the main thread)
        reason = "stopped (SIGINT)"
    wall = time.perf_counter() - run.wall0
    cpu = time.process_time() - cpu0
    final = session.finish()
    run._output()
    if checkpoint is not None:
        write_checkpoint(checkpoint, session.est)
    return _summary(session, reason, wall, cpu, final)


def _summary(session: LiveSession, reason: str, wall: float, cpu: float,
             final: Any) -> dict[str, Any]:
    est = session.est
    return {"reason": reason, "wall_s": wall, "cpu_s": cpu,
            "frames_per_s": session.count.frames / wall if wall > 0 else math.nan,
            # per CPU second of this process: what one core of its own would do
            "frames_per_cpu_s": session.count.frames / cpu if cpu > 0 else math.nan,
            **session.count.as_dict(), "grid_samples": est.n_grid,
            "grid_gaps": est.align.gaps, "dropped_out_of_order": est.align.dropped,
            "timeouts": {r: n for r, n in est.stale_events.items() if n},
            "final": final}


def jsonl_writer(fh: TextIO) -> Callable[[dict[str, Any]], None]:
    """One complete JSON object per line, written with one call and flushed."""
    def emit(snap: dict[str, Any]) -> None:
        fh.write(json.dumps(snap, allow_nan=False, separators=(",", ":")) + "\n")
        fh.flush()
    return emit
