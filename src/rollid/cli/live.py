"""`rollid live`: online identification on a CAN bus or a replayed CAN log."""

from __future__ import annotations

import enum
import json
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from ..record import InputError
from . import app
from ._common import err, parse_units


def _say(text: str) -> None:
    # no rich markup: units such as "[m/s^2]" must print as written
    err.print(text, markup=False, highlight=False)


class Method(enum.StrEnum):
    rls = "rls"
    smo = "smo"
    all = "all"


class PubMethod(enum.StrEnum):
    rls = "rls"
    smo = "smo"


def _same_file(a: Path, b: Path) -> bool:
    try:
        return a.resolve() == b.resolve()
    except OSError:
        return False


@app.command("live")
def live_cmd(
    dbc: Annotated[Path, typer.Option("--dbc", help="DBC file that decodes the frames.")],
    replay: Annotated[Path | None, typer.Option(
        "--replay", help="Replay a CAN log (.blf, .asc, .log, .trc) instead of a bus.")] = None,
    fast: Annotated[bool, typer.Option(
        "--fast", help="Replay as fast as possible (default: in recorded time).")] = False,
    interface: Annotated[str | None, typer.Option(
        "--interface", help="python-can interface: socketcan, pcan, vector, kvaser, "
        "virtual, ...")] = None,
    channel: Annotated[str | None, typer.Option("--channel", help="Bus channel, e.g. can0.")
                       ] = None,
    bitrate: Annotated[int | None, typer.Option("--bitrate", help="Bit rate [bit/s].")] = None,
    ay: Annotated[str | None, typer.Option("--ay", help="Lateral acceleration MSG.SIGNAL.")
                  ] = None,
    roll_rate: Annotated[str | None, typer.Option("--roll-rate", help="Roll rate MSG.SIGNAL.")
                         ] = None,
    speed: Annotated[str | None, typer.Option("--speed", help="Vehicle speed MSG.SIGNAL.")
                     ] = None,
    yaw_rate: Annotated[str | None, typer.Option("--yaw-rate", help="Yaw rate MSG.SIGNAL.")
                        ] = None,
    roll_angle: Annotated[str | None, typer.Option(
        "--roll-angle", help="Reference roll angle MSG.SIGNAL.")] = None,
    unit: Annotated[list[str] | None, typer.Option(
        "--unit", help="ROLE=UNIT for a signal whose DBC unit is missing or wrong.")] = None,
    fs: Annotated[float | None, typer.Option(
        "--fs", help="Estimator rate [Hz] (default: the a_y/roll-rate message rate from "
        "the DBC, else 100).")] = None,
    method: Annotated[Method, typer.Option("--method", help="Which identifier(s).")
                      ] = Method.all,
    observer_k: Annotated[float | None, typer.Option(
        "--observer-k", help="Method 2's k [rad/m] (default: Method 1's as it evolves).")
                          ] = None,
    output_rate: Annotated[float, typer.Option(
        "--output-rate", help="Output lines per second of bus time (0 = every grid "
        "sample).")] = 10.0,
    jsonl: Annotated[str | None, typer.Option(
        "--jsonl", help="Write one JSON line per output (FILE, or - for stdout).")] = None,
    publish: Annotated[str | None, typer.Option(
        "--publish", help="Send the estimates on the bus as this DBC message.")] = None,
    publish_method: Annotated[PubMethod, typer.Option(
        "--publish-method", help="Whose estimates --publish sends.")] = PubMethod.rls,
    checkpoint: Annotated[Path | None, typer.Option(
        "--checkpoint", help="Write the estimator state here on exit and on SIGUSR1 "
        "(.npz, atomic).")] = None,
    checkpoint_every: Annotated[float | None, typer.Option(
        "--checkpoint-every", help="Also checkpoint every this many seconds of bus time.")
                                ] = None,
    resume_state: Annotated[Path | None, typer.Option(
        "--resume-state", help="Start from a checkpoint written with the same options.")
                            ] = None,
    timeout: Annotated[float, typer.Option(
        "--timeout", help="A signal is stale after max(this, 3 cycle times) without a "
        "frame [s].")] = 0.1,
    max_gap: Annotated[float, typer.Option(
        "--max-gap", help="Longest a_y/roll-rate gap interpolated over [s].")] = 0.1,
    verdict_window: Annotated[float | None, typer.Option(
        "--verdict-window", help="Online identifiability verdict on windows of this "
        "length [s] (costs ~0.3 s per window).")] = None,
    duration: Annotated[float | None, typer.Option(
        "--duration", help="Stop after this much bus time [s].")] = None,
    max_frames: Annotated[int | None, typer.Option("--max-frames", help="Stop after N frames.")
                          ] = None,
    idle_exit: Annotated[float | None, typer.Option(
        "--idle-exit", help="On a bus: stop after this long without a frame [s].")] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No live table.")] = False,
) -> None:
    """Identify the roll model online from CAN frames (a bus, or a replayed log)."""
    from ..io.can import CAN_LOG_SUFFIXES, load_dbc
    from ..live.dbc import grid_rate, resolve_roles
    from ..live.engine import LiveSettings
    from ..live.session import (
        LiveSession,
        Publisher,
        StopFlag,
        jsonl_writer,
        read_checkpoint,
        run_session,
    )

    # -- everything is checked before anything runs ------------------------------------
    if replay is None and interface is None:
        raise InputError("give --interface (a bus) or --replay FILE (a CAN log)")
    if replay is not None and interface is not None and not publish:
        raise InputError("--replay and --interface together only with --publish (the "
                         "estimates of a replay sent on a bus)")
    if replay is not None:
        if replay.suffix.lower() not in CAN_LOG_SUFFIXES:
            raise InputError(f"unknown CAN log format '{replay.suffix}' (use "
                             f"{', '.join(CAN_LOG_SUFFIXES)})", source=str(replay))
        if not replay.is_file():
            raise InputError("CAN log not found", source=str(replay))
    db = load_dbc(dbc)
    pub_msg = None
    if publish:
        try:
            pub_msg = db.get_message_by_name(publish)
        except KeyError:
            raise InputError(f"--publish {publish}: no such message in the DBC",
                             source=str(dbc)) from None
        if interface is None:
            raise InputError("--publish needs a bus to send on (--interface, --channel)")
    roles = resolve_roles(db, {"ay": ay, "roll_rate": roll_rate, "speed": speed,
                               "yaw_rate": yaw_rate, "roll_angle": roll_angle},
                          source=str(dbc), units=parse_units(unit),
                          exclude={publish} if publish else None)
    rate = grid_rate(roles, fs)
    methods = ("rls", "smo") if method == Method.all else (method.value,)
    settings = LiveSettings(fs=rate, methods=methods, observer_k=observer_k,
                            timeout=timeout, max_gap=max_gap, verdict_window=verdict_window)
    inputs = [dbc] + ([replay] if replay else []) + ([resume_state] if resume_state else [])
    outs = [Path(jsonl)] if jsonl and jsonl != "-" else []
    outs += [checkpoint] if checkpoint else []
    for o in outs:
        for i in inputs:
            if o is not None and i is not None and _same_file(o, i) and not (
                    i == resume_state and o == checkpoint):
                raise InputError(f"output {o} would replace the input {i}")
    state = read_checkpoint(resume_state) if resume_state else None

    # -- the report of what was picked ---------------------------------------------------
    for r, rs in roles.items():
        cyc = f", {1 / rs.cycle_time:g} Hz" if rs.cycle_time else ""
        _say(f"{r:10s} {rs.name} [{rs.unit}]{cyc} ({rs.how})"
                  + (f"; {rs.unit_note}" if rs.unit_note else ""))
    _say(f"estimators at {rate:g} Hz: " + ", ".join(methods)
              + ("" if "smo" not in methods else
                 (f" (Method 2's k = {observer_k:g} rad/m)" if observer_k else
                  " (Method 2's k from Method 1)")))

    fh: Any = None
    emit = None
    if jsonl == "-":
        emit = jsonl_writer(sys.stdout)
    elif jsonl:
        try:
            fh = open(jsonl, "w", encoding="utf-8")  # noqa: SIM115 - closed in finally
        except OSError as exc:
            raise InputError(f"cannot write ({exc.strerror})", source=jsonl) from None
        emit = jsonl_writer(fh)
    bus = None
    try:
        if interface is not None:
            import can

            kw: dict[str, Any] = {}
            if bitrate:
                kw["bitrate"] = bitrate
            try:
                bus = can.Bus(interface=interface, channel=channel, **kw)
            except (can.CanError, OSError, ValueError, ImportError, NotImplementedError) as exc:
                text = " ".join(str(exc).split()) or type(exc).__name__
                raise InputError(f"cannot open the bus ({text})",
                                 source=f"{interface}:{channel}") from None
        publisher = Publisher(pub_msg, publish_method.value) if pub_msg is not None else None

        def send(fid: int, data: bytes) -> None:
            import can

            assert bus is not None
            bus.send(can.Message(arbitration_id=fid, data=data, is_extended_id=fid > 0x7FF),
                     timeout=0.0)

        session = LiveSession(db, roles, settings, output_rate=output_rate, emit=emit,
                              publisher=publisher, send=send if publisher else None)
        if state is not None:
            try:
                session.est.set_state(state)
            except (KeyError, ValueError) as exc:
                raise InputError(f"cannot resume ({exc})", source=str(resume_state)) from None
        frames = None
        if replay is not None:
            import can

            try:
                frames = can.LogReader(str(replay))
            except Exception as exc:  # python-can raises format-specific errors
                raise InputError(f"cannot read the CAN log ({exc})", source=str(replay)) \
                    from None
        show = not quiet and sys.stdout.isatty() and jsonl != "-"
        flag = StopFlag()
        flag.install()
        try:
            if show:
                from ..live.display import LiveTable

                with LiveTable() as table:
                    summary = run_session(
                        session, frames, bus=bus if frames is None else None,
                        realtime=replay is not None and not fast, duration=duration,
                        max_frames=max_frames,
                        idle_exit=idle_exit, checkpoint=checkpoint,
                        checkpoint_every=checkpoint_every, flag=flag,
                        on_output=lambda: table.update(session))
                    table.update(session, force=True)
            else:
                summary = run_session(session, frames, bus=bus if frames is None else None,
                                      realtime=replay is not None and not fast, duration=duration,
                                      max_frames=max_frames, idle_exit=idle_exit,
                                      checkpoint=checkpoint, checkpoint_every=checkpoint_every,
                                      flag=flag)
        finally:
            flag.restore()
    finally:
        if fh is not None:
            fh.close()
        if bus is not None:
            bus.shutdown()
    _print_summary(summary)


def _print_summary(s: dict[str, Any]) -> None:
    _say(f"{s['reason']}: {s['frames']} frames in {s['wall_s']:.2f} s "
              f"({s['frames_per_s']:.0f} frames/s; {s['frames_per_cpu_s']:.0f} per CPU "
              f"second), {s['grid_samples']} grid samples, "
              f"{s['lines']} output lines")
    _say(f"unknown ids {s['unknown_ids']}, error frames {s['error_frames']}, "
              f"bus errors {s['bus_errors']}, decode errors {s['decode_errors']}, "
              f"grid restarts after gaps {s['grid_gaps']}, out-of-order samples "
              f"{s['dropped_out_of_order']}"
              + (f", timeouts {json.dumps(s['timeouts'])}" if s["timeouts"] else "")
              + (f", published {s['published']} (errors {s['publish_errors']})"
                 if s["published"] or s["publish_errors"] else ""))
    f = s["final"]
    for m in ("rls", "smo"):
        r = f.get(m)
        if r is None:
            continue
        if r["valid"]:
            _say(f"{m}: k1 = {r['k1']:.5g} 1/s², k2 = {r['k2']:.4g} 1/s, k = "
                      f"{r['k']:.4g} rad/m (f_n = {r['f_n_Hz']:.3g} Hz, ζ = "
                      f"{r['damping_ratio']:.3g}, {r['roll_gradient_deg_per_g']:.3g} deg/g)")
        else:
            _say(f"{m}: no valid estimate ({'; '.join(r['reasons'])})")
    if f.get("held"):
        _say("estimates held: stale " + ", ".join(f["stale"]) if f["stale"]
                  else "estimates held: no grid sample yet")
