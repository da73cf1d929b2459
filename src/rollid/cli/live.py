"""`rollid live`: online identification on a CAN bus or a replayed CAN log."""

from __future__ import annotations

import enum
import functools
import json
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import typer

from .. import __version__
from ..io.safe_write import AtomicWrite, check_outputs, sidecar, table_outputs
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
    force: Annotated[bool, typer.Option(
        "--force", help="Replace a --jsonl or --checkpoint file rollid did not write.")
                     ] = False,
) -> None:
    """Identify the roll model online from CAN frames (a bus, or a replayed log)."""
    from ..live.dbc import grid_rate, resolve_roles
    from ..live.engine import LiveSettings
    from ..live.session import jsonl_writer, read_checkpoint

    # -- everything is checked before anything runs ------------------------------------
    db, pub_msg = _check_sources(dbc, replay, interface, publish)
    roles = resolve_roles(db, {"ay": ay, "roll_rate": roll_rate, "speed": speed,
                               "yaw_rate": yaw_rate, "roll_angle": roll_angle},
                          source=str(dbc), units=parse_units(unit),
                          exclude={publish} if publish else None)
    rate = grid_rate(roles, fs)
    methods = ("rls", "smo") if method == Method.all else (method.value,)
    settings = LiveSettings(fs=rate, methods=methods, observer_k=observer_k,
                            timeout=timeout, max_gap=max_gap, verdict_window=verdict_window)
    _check_live_outputs(dbc, replay, resume_state, jsonl, checkpoint, force)
    state = read_checkpoint(resume_state) if resume_state else None
    _say_picked(roles, rate, methods, observer_k)

    run = functools.partial(
        _run_live, db, roles, settings, state=state, resume_state=resume_state,
        replay=replay, interface=interface, channel=channel, bitrate=bitrate,
        pub_msg=pub_msg, publish_method=publish_method.value, output_rate=output_rate,
        realtime=replay is not None and not fast, duration=duration, max_frames=max_frames,
        idle_exit=idle_exit, checkpoint=checkpoint, checkpoint_every=checkpoint_every,
        show=not quiet and sys.stdout.isatty() and jsonl != "-")
    if jsonl == "-":
        summary = run(jsonl_writer(sys.stdout))
    elif jsonl:
        # The log appears, complete and with its sidecar, when the session ends (also on
        # Ctrl-C or SIGTERM, which end a session normally); an error or a kill leaves no
        # half-written file.  To watch the lines as they come, use --jsonl - (stdout).
        with AtomicWrite() as tx:
            tmp = tx.file(jsonl)
            with open(tmp, "w", encoding="utf-8") as fh:
                summary = run(jsonl_writer(fh))
            tx.file(sidecar(jsonl)).write_text(json.dumps({
                "written_by": f"rollid {__version__}", "file": Path(jsonl).name,
                "bytes": os.stat(tmp).st_size, "format": "jsonl",
                "lines": summary["lines"]}, indent=2) + "\n", encoding="utf-8")
    else:
        summary = run(None)
    _print_summary(summary)


def _check_sources(dbc: Path, replay: Path | None, interface: str | None,
                   publish: str | None) -> tuple[Any, Any]:
    """The bus or log and the DBC (with the message --publish sends), checked first."""
    from ..io.can import CAN_LOG_SUFFIXES, load_dbc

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
    return db, pub_msg


def _check_live_outputs(dbc: Path, replay: Path | None, resume_state: Path | None,
                        jsonl: str | None, checkpoint: Path | None, force: bool) -> None:
    """The same rules as every command's outputs (:func:`rollid.io.safe_write.check_outputs`):
    never an input, never a file rollid did not write unless --force.  The one exception:
    --checkpoint may be the --resume-state it continues."""
    outs = table_outputs(jsonl) if jsonl and jsonl != "-" else []
    outs += table_outputs(checkpoint) if checkpoint else []
    continued = (resume_state is not None and checkpoint is not None
                 and _same_file(resume_state, checkpoint))
    inputs = [dbc] + ([replay] if replay else []) + (
        [resume_state] if resume_state and not continued else [])
    check_outputs(inputs, outs, force=force)


def _say_picked(roles: dict[str, Any], rate: float, methods: tuple[str, ...],
                observer_k: float | None) -> None:
    for r, rs in roles.items():
        cyc = f", {1 / rs.cycle_time:g} Hz" if rs.cycle_time else ""
        _say(f"{r:10s} {rs.name} [{rs.unit}]{cyc} ({rs.how})"
             + (f"; {rs.unit_note}" if rs.unit_note else ""))
    _say(f"estimators at {rate:g} Hz: " + ", ".join(methods)
         + ("" if "smo" not in methods else
            (f" (Method 2's k = {observer_k:g} rad/m)" if observer_k else
             " (Method 2's k from Method 1)")))


def _open_bus(interface: str, channel: str | None, bitrate: int | None) -> Any:
    import can

    kw: dict[str, Any] = {"bitrate": bitrate} if bitrate else {}
    try:
        return can.Bus(interface=interface, channel=channel, **kw)
    except (can.CanError, OSError, ValueError, ImportError, NotImplementedError) as exc:
        text = " ".join(str(exc).split()) or type(exc).__name__
        raise InputError(f"cannot open the bus ({text})",
                         source=f"{interface}:{channel}") from None


def _open_replay(replay: Path) -> Any:
    import can

    try:
        return can.LogReader(str(replay))
    except Exception as exc:  # python-can raises format-specific errors
        raise InputError(f"cannot read the CAN log ({exc})", source=str(replay)) from None


def _run_live(db: Any, roles: dict[str, Any], settings: Any,
              emit: Callable[[dict[str, Any]], None] | None, *, state: Any,
              resume_state: Path | None, replay: Path | None, interface: str | None,
              channel: str | None, bitrate: int | None, pub_msg: Any, publish_method: str,
              output_rate: float, realtime: bool, duration: float | None,
              max_frames: int | None, idle_exit: float | None, checkpoint: Path | None,
              checkpoint_every: float | None, show: bool) -> dict[str, Any]:
    """Open the bus and/or the log, run the session until it stops, close the bus."""
    from ..live.session import LiveSession, Publisher, StopFlag, run_session

    bus = _open_bus(interface, channel, bitrate) if interface is not None else None
    try:
        publisher = Publisher(pub_msg, publish_method) if pub_msg is not None else None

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
        frames = _open_replay(replay) if replay is not None else None
        run = functools.partial(
            run_session, session, frames, bus=bus if frames is None else None,
            realtime=realtime, duration=duration, max_frames=max_frames,
            idle_exit=idle_exit, checkpoint=checkpoint, checkpoint_every=checkpoint_every)
        flag = StopFlag()
        flag.install()
        try:
            if not show:
                return run(flag=flag)
            from ..live.display import LiveTable

            with LiveTable() as table:
                summary = run(flag=flag, on_output=lambda: table.update(session))
                table.update(session, force=True)
            return summary
        finally:
            flag.restore()
    finally:
        if bus is not None:
            bus.shutdown()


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
