"""`rollid live` end to end on replayed simulator logs: offline numbers, faults, state."""

from __future__ import annotations

import json
import os
import signal
import threading
import time
from pathlib import Path

import can
import numpy as np
import pytest

from rollid.io.can import drive_frames, load_dbc
from rollid.sim import simulate


def _lines(path):
    return [json.loads(x) for x in Path(path).read_text().splitlines()]


def test_replay_equals_identify_on_the_csv(drive_dir, cli, tmp_path):
    """Item 5: Method 1 online at the last frame = `rollid identify` on the CSV.

    identify's preprocessing takes a roll-rate bias from the record mean (a whole-record,
    non-causal step); live cannot, so identify runs with --offsets none.  The MEMS
    sensor's resolution (0.01 m/s², 0.02 deg/s) is a multiple of the DBC's LSB, so the
    CAN frames carry the CSV values exactly and the estimates agree to rounding.
    """
    out = tmp_path / "out.jsonl"
    code, _, err = cli("live", "--replay", drive_dir / "drive.blf", "--dbc",
                       drive_dir / "drive.dbc", "--jsonl", out, "--fast")
    assert code == 0, err
    last = _lines(out)[-1]
    assert last["final"] and not last["held"]
    code, _, err = cli("identify", drive_dir / "drive.csv", "--offsets", "none", "--method",
                       "rls", "--no-check", "--json", tmp_path / "res.json")
    assert code == 0, err
    ref = json.loads((tmp_path / "res.json").read_text())["results"][0]["methods"]["rls"]
    for key in ("k1", "k2", "k"):
        assert last["rls"][key] == pytest.approx(ref[key], rel=1e-9), key
    assert last["smo"]["valid"] and last["smo"]["k_source"] == "rls-online"
    # Method 2 online = identify's causal Method 2 (k from Method 1 as it evolves)
    code, _, err = cli("identify", drive_dir / "drive.csv", "--offsets", "none", "--method",
                       "all", "--observer-k", "rls-online", "--no-check", "--json",
                       tmp_path / "res2.json")
    assert code == 0, err
    ref2 = json.loads((tmp_path / "res2.json").read_text())["results"][0]["methods"]["smo"]
    for key in ("k1", "k2", "k"):
        assert last["smo"][key] == pytest.approx(ref2[key], rel=1e-9), key
    # the ASCII log gives the same
    code, _, err = cli("live", "--replay", drive_dir / "drive.asc", "--dbc",
                       drive_dir / "drive.dbc", "--jsonl", tmp_path / "o2.jsonl", "--fast")
    assert code == 0, err
    assert _lines(tmp_path / "o2.jsonl")[-1]["rls"]["k1"] == pytest.approx(ref["k1"], rel=1e-9)


def test_finer_sensor_differs_only_by_the_dbc_quantisation(tmp_path, cli):
    """With a sensor finer than the DBC's LSB the frames quantise: live equals identify on
    the values the frames carry (decoded by cantools, not by live's own decoder) to
    rounding, and identify on the unquantised CSV within 1 %."""
    from rollid.io.can import write_can_log

    run = simulate("midsize_sedan", "paper", speed_kmh=80, fs=100, sensor="ins", seed=5,
                   duration=40.0)
    write_can_log(run, tmp_path / "d.blf")
    out = tmp_path / "o.jsonl"
    code, _, err = cli("live", "--replay", tmp_path / "d.blf", "--dbc", tmp_path / "drive.dbc",
                       "--jsonl", out, "--fast", "--method", "rls", "--output-rate", "1")
    assert code == 0, err
    live = _lines(out)[-1]["rls"]
    from rollid.identify import identify

    r = run.record
    db = load_dbc(tmp_path / "drive.dbc")
    msg = db.get_message_by_name("ESC_IMU")
    dec = [msg.decode(f.data) for f in can.LogReader(str(tmp_path / "d.blf"))
           if f.arbitration_id == msg.frame_id]
    q_ay = np.array([d["ESC_LatAccel"] for d in dec])
    q_rr = np.radians([d["ESC_RollRate"] for d in dec])
    assert q_ay.size == r.n
    assert np.max(np.abs(q_ay - r.ay)) > 1e-4       # the frames did quantise
    exact = identify(r.t, q_ay, q_rr, methods=("rls",), check=False, offsets="none")
    raw = identify(r.t, r.ay, r.roll_rate, methods=("rls",), check=False, offsets="none")
    for key in ("k1", "k2", "k"):
        assert live[key] == pytest.approx(getattr(exact["rls"].model, key), rel=1e-9)
        assert live[key] == pytest.approx(getattr(raw["rls"].model, key), rel=0.01)


def test_bad_dbc_and_missing_signal_exit_2(drive_dir, cli, tmp_path):
    bad = tmp_path / "bad.dbc"
    bad.write_text("BO_ 12 X: 8 Y\n SG_ broken : 0|16@ (x) [\n")
    code, out, err = cli("live", "--replay", drive_dir / "drive.blf", "--dbc", bad, "--fast")
    assert code == 2 and "does not parse" in err and "bad.dbc" in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    code, _, err = cli("live", "--replay", drive_dir / "drive.blf", "--dbc",
                       drive_dir / "drive.dbc", "--roll-rate", "ESC_IMU.Nope", "--fast",
                       "--jsonl", tmp_path / "x.jsonl")
    assert code == 2 and "ESC_IMU" in err and "Nope" in err
    assert not (tmp_path / "x.jsonl").exists()          # nothing ran
    code, _, err = cli("live", "--replay", drive_dir / "drive.blf", "--dbc",
                       drive_dir / "drive.dbc", "--publish", "NoSuchMsg", "--fast")
    assert code == 2 and "NoSuchMsg" in err
    code, _, err = cli("live", "--replay", tmp_path / "none.blf", "--dbc",
                       drive_dir / "drive.dbc")
    assert code == 2 and "not found" in err


def _write(frames, path):
    with can.BLFWriter(str(path)) as w:
        for f in frames:
            w.on_message_received(f)


def test_faults_timeout_unknown_ids_error_frames(run_mems, drive_dir, tmp_path, cli):
    """The IMU message stops at 20 s while the others go on: the estimates are held and
    flagged, not extrapolated; unknown ids and error frames are counted."""
    db = load_dbc(drive_dir / "drive.dbc")
    frames = []
    for t, fid, data in drive_frames(run_mems.table, db, 100.0):
        if fid == 0x130 and t > 20.0:
            continue
        frames.append(can.Message(timestamp=t, arbitration_id=fid, data=data,
                                  is_extended_id=False))
        if fid == 0x1A0:
            frames.append(can.Message(timestamp=t, arbitration_id=0x555, data=b"\x01\x02",
                                      is_extended_id=False))
    frames.insert(100, can.Message(timestamp=frames[100].timestamp, is_error_frame=True))
    _write(frames, tmp_path / "f.blf")
    out = tmp_path / "o.jsonl"
    code, _, err = cli("live", "--replay", tmp_path / "f.blf", "--dbc", drive_dir / "drive.dbc",
                       "--jsonl", out, "--fast")
    assert code == 0, err
    lines = _lines(out)
    after = [x for x in lines if x["t"] > 20.2]
    first = after[0]
    assert first["t_grid"] == pytest.approx(20.0, abs=1e-6)
    assert after and all(x["held"] and {"ay", "roll_rate"} <= set(x["stale"]) for x in after)
    for x in after:                      # held, not moved on, not extrapolated
        assert x["rls"]["k1"] == first["rls"]["k1"]
        assert x["rls"]["roll_angle_rad"] == first["rls"]["roll_angle_rad"]
        assert x["t_grid"] == first["t_grid"]
    assert not any(x["held"] for x in lines if 1.0 < x["t"] <= 20.0)
    assert "unknown ids" in err and "error frames 1" in err
    n_unknown = sum(f.arbitration_id == 0x555 for f in frames)
    assert f"unknown ids {n_unknown}" in err
    assert '"ay": 1' in err or "timeouts" in err


def test_checkpoint_resume_equals_one_run(drive_dir, tmp_path, cli):
    """A log cut in two, the second half resumed from the first's checkpoint, gives the
    numbers of one run over the whole log (time stamps as a car logger's: epoch s)."""
    frames = list(can.LogReader(str(drive_dir / "drive.blf")))
    for f in frames:
        f.timestamp += 1.7e9
    half = len(frames) // 2
    _write(frames, tmp_path / "all.blf")
    _write(frames[:half], tmp_path / "a.blf")
    _write(frames[half:], tmp_path / "b.blf")
    dbc = drive_dir / "drive.dbc"
    args = ("--dbc", dbc, "--fast", "--quiet")
    code, _, err = cli("live", "--replay", tmp_path / "all.blf", "--jsonl",
                       tmp_path / "full.jsonl", *args)
    assert code == 0, err
    code, _, err = cli("live", "--replay", tmp_path / "a.blf", "--checkpoint",
                       tmp_path / "st.npz", "--jsonl", tmp_path / "a.jsonl", *args)
    assert code == 0, err
    code, _, err = cli("live", "--replay", tmp_path / "b.blf", "--resume-state",
                       tmp_path / "st.npz", "--jsonl", tmp_path / "b.jsonl", *args)
    assert code == 0, err
    full, b = _lines(tmp_path / "full.jsonl")[-1], _lines(tmp_path / "b.jsonl")[-1]
    for m in ("rls", "smo"):
        for key in ("k1", "k2", "k", "roll_angle_rad", "roll_angle_fused_rad"):
            assert b[m][key] == pytest.approx(full[m][key], rel=1e-12, abs=1e-15), (m, key)
    assert b["grid_samples"] == full["grid_samples"]
    # other settings: refused before anything runs
    code, _, err = cli("live", "--replay", tmp_path / "b.blf", "--resume-state",
                       tmp_path / "st.npz", "--fs", "50", *args)
    assert code == 2 and "other settings" in err


def test_ctrl_c_ends_cleanly_with_summary(drive_dir, tmp_path, cli):
    """SIGINT during a replay in recorded time: summary, exit 0, every JSON line whole,
    checkpoint written.  (In-process: the signal is sent to this process by a timer
    thread once the first lines are out; the handler runs in the main thread.)"""
    out = tmp_path / "o.jsonl"

    def written() -> int:
        # the log is written into a temporary beside it until the session ends
        return sum(p.stat().st_size for p in tmp_path.glob(".rollid-tmp-*"))

    def interrupt():
        t0 = time.monotonic()
        while time.monotonic() - t0 < 30 and written() < 3000:
            time.sleep(0.02)
        os.kill(os.getpid(), signal.SIGINT)

    th = threading.Thread(target=interrupt, daemon=True)
    th.start()
    code, _, err = cli("live", "--replay", drive_dir / "drive.blf", "--dbc",
                       drive_dir / "drive.dbc", "--jsonl", out, "--output-rate", "50",
                       "--checkpoint", tmp_path / "st.npz")
    th.join(timeout=5)
    assert code == 0, err
    assert "stopped (SIGINT)" in err and "frames" in err
    text = out.read_text()
    assert text.endswith("\n")
    lines = [json.loads(x) for x in text.splitlines()]
    assert lines[-1]["final"] and lines[-1]["t"] < 20.0
    assert (tmp_path / "st.npz").is_file()
    assert not list(tmp_path.glob(".rollid-tmp-*"))


def test_bank_online_on_a_banked_road(tmp_path, cli):
    """Speed and yaw rate on the bus: the roll to the horizontal and the road bank online.
    A 3° banked road (simulator truth), the bank read at the end of a 60 s drive."""
    from rollid.io.can import write_can_log

    run = simulate("midsize_sedan", "paper", speed_kmh=80, fs=100, sensor="mems", seed=2,
                   duration=60.0, bank_angle=np.radians(3.0))
    write_can_log(run, tmp_path / "b.blf")
    out = tmp_path / "o.jsonl"
    code, _, err = cli("live", "--replay", tmp_path / "b.blf", "--dbc", tmp_path / "drive.dbc",
                       "--jsonl", out, "--fast", "--method", "rls", "--output-rate", "1")
    assert code == 0, err
    lines = _lines(out)
    bank = np.degrees([x["bank_rad"] for x in lines if x["t"] > 30.0])
    assert np.all(np.abs(bank - 3.0) < 0.5), bank


def test_outputs_are_checked_and_written_atomically(drive_dir, cli, tmp_path):
    """--jsonl and --checkpoint follow every command's output rules: a file rollid did
    not write is refused (exit 2, unchanged) unless --force, rollid's own is replaced on a
    rerun, and each output appears with its sidecar and no temporary beside it."""
    args = ("live", "--replay", drive_dir / "drive.blf", "--dbc", drive_dir / "drive.dbc",
            "--fast", "--method", "rls", "--output-rate", "1")
    out, ckpt = tmp_path / "o.jsonl", tmp_path / "st.npz"
    out.write_text("someone else's notes\n")
    code, _, err = cli(*args, "--jsonl", out)
    assert code == 2 and "o.jsonl" in err and "not written by rollid" in err
    assert len(err.strip().splitlines()) == 1
    assert out.read_text() == "someone else's notes\n"
    code, _, err = cli(*args, "--jsonl", out, "--force", "--checkpoint", ckpt)
    assert code == 0, err
    first = _lines(out)
    assert first and first[-1]["final"]
    assert json.loads((tmp_path / "o.jsonl.meta.json").read_text())["lines"] == len(first)
    assert json.loads((tmp_path / "st.npz.meta.json").read_text())["file"] == "st.npz"
    code, _, err = cli(*args, "--jsonl", out, "--checkpoint", ckpt)   # rollid's own: replaced
    assert code == 0, err
    assert _lines(out) == first
    assert not [p.name for p in tmp_path.iterdir() if p.name.startswith(".rollid-tmp-")]
    code, _, err = cli(*args, "--jsonl", drive_dir / "drive.dbc", "--force")
    assert code == 2 and "replace" in err                 # never an input, not even forced
