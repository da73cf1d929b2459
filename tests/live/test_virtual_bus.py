"""`rollid live` on a bus: python-can's virtual interface (a sender thread and the live
loop in one test), and SocketCAN vcan0 when the machine has it."""

from __future__ import annotations

import json
import math
import threading
import time
import uuid
from pathlib import Path

import can
import pytest

from rollid.io.can import drive_frames, load_dbc


def _wait_for_receiver(bus_kw, n_receivers, out):
    """Until `rollid live` has its bus open (frames sent before would be lost)."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < 30:
        if bus_kw["interface"] == "virtual":
            from can.interfaces import virtual

            if len(virtual.channels.get(bus_kw["channel"], ())) >= n_receivers:
                return
        elif out.exists():
            time.sleep(0.5)
            return
        time.sleep(0.01)


def _sender(bus_kw, frames, started, t_end, n_receivers, out):
    # the frames keep their recorded time stamps, as on an interface with hardware time
    # stamps; sent 40x faster than recorded
    kw = {**bus_kw, "preserve_timestamps": True} if bus_kw["interface"] == "virtual" else bus_kw
    bus = can.Bus(**kw)
    try:
        started.wait(10)
        _wait_for_receiver(bus_kw, n_receivers, out)
        t0 = time.monotonic()
        ts0 = frames[0][0]
        for ts, fid, data in frames:
            wait = (ts - ts0) / 40.0 - (time.monotonic() - t0)
            if wait > 0:
                time.sleep(wait)
            bus.send(can.Message(timestamp=ts, arbitration_id=fid, data=data,
                                 is_extended_id=False))
        bus.send(can.Message(arbitration_id=0x7FF, data=b"\\x00", is_extended_id=False))
    finally:
        t_end.append(time.monotonic())
        bus.shutdown()


def _drive(run_mems, dbc, t_from, t_to):
    db = load_dbc(dbc)
    return [f for f in drive_frames(run_mems.table, db, 100.0) if t_from <= f[0] <= t_to]


def _live_on(bus_kw, run_mems, drive_dir, tmp_path, cli, publish):
    frames = _drive(run_mems, drive_dir / "drive.dbc", 0.0, 40.0)
    started, t_end = threading.Event(), []
    out = tmp_path / "bus.jsonl"
    listener = can.Bus(**bus_kw) if publish else None
    # the sender itself, the listener and rollid live
    n = 3 if publish else 2
    th = threading.Thread(target=_sender, args=(bus_kw, frames, started, t_end, n, out),
                          daemon=True)
    th.start()
    args = ["live", "--interface", bus_kw["interface"], "--channel", bus_kw["channel"],
            "--dbc", drive_dir / "drive.dbc", "--jsonl", out, "--idle-exit", "1.0"]
    if publish:
        args += ["--publish", "ROLLID_Estimate"]
    started.set()
    code, _, err = cli(*args)
    th.join(timeout=30)
    got = []
    if listener is not None:
        while (m := listener.recv(timeout=0.05)) is not None:
            if m.arbitration_id == 0x400:
                got.append(m)
        listener.shutdown()
    return code, err, [json.loads(x) for x in Path(out).read_text().splitlines()], got, frames


def test_virtual_bus_with_publish(run_mems, drive_dir, tmp_path, cli):
    bus_kw = {"interface": "virtual", "channel": f"rollid-{uuid.uuid4().hex[:8]}"}
    code, err, lines, published, frames = _live_on(bus_kw, run_mems, drive_dir, tmp_path, cli,
                                                   publish=True)
    assert code == 0, err
    assert "no frame for 1 s" in err
    n_imu = sum(f[1] == 0x130 for f in frames)
    last = lines[-1]
    assert last["final"]
    assert abs(last["grid_samples"] - n_imu) <= 1          # every IMU frame became a sample
    assert "unknown ids 1" in err                            # the 0x7FF end marker
    # every output line also went onto the bus as the DBC message, with its numbers
    assert last["rls"]["valid"], last["rls"]["reasons"]
    assert len(published) == len(lines) >= 300
    db = load_dbc(drive_dir / "drive.dbc")
    for msg, line in zip(published, lines, strict=True):
        dec = db.decode_message(0x400, msg.data, decode_choices=False)
        ok = line["rls"]["valid"] and not line["held"]
        assert dec["ROLLID_Valid"] == int(ok) and dec["ROLLID_Stale"] == int(line["held"])
        if line["rls"]["k1"] is not None:
            assert dec["ROLLID_k1"] == pytest.approx(line["rls"]["k1"], abs=0.005 + 1e-9)
            assert dec["ROLLID_k"] == pytest.approx(line["rls"]["k"], abs=0.0005 + 1e-9)
        phi = line["rls"]["roll_angle_fused_rad"]
        assert dec["ROLLID_RollAngle"] == pytest.approx(math.degrees(phi), abs=0.0005 + 1e-9)


def _has_vcan0() -> bool:
    return Path("/sys/class/net/vcan0").exists()


@pytest.mark.skipif(not _has_vcan0(), reason="no vcan0 on this machine (needs "
                    "`ip link add dev vcan0 type vcan && ip link set up vcan0`)")
def test_socketcan_vcan0(run_mems, drive_dir, tmp_path, cli):
    code, err, lines, _, frames = _live_on({"interface": "socketcan", "channel": "vcan0"},
                                           run_mems, drive_dir, tmp_path, cli, publish=False)
    assert code == 0, err
    assert abs(lines[-1]["grid_samples"] - sum(f[1] == 0x130 for f in frames)) <= 1
