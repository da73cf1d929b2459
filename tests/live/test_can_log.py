"""The simulator's CAN logs: rates, quantisation and decoding."""

from __future__ import annotations

import can
import numpy as np
import pytest

from rollid.io.can import DRIVE_DBC, drive_frames, load_dbc, write_can_log
from rollid.live.dbc import resolve_roles
from rollid.live.engine import LiveSettings
from rollid.live.session import LiveSession
from rollid.record import InputError


@pytest.mark.parametrize("suffix", ["blf", "asc"])
def test_log_has_the_dbc_rates_and_quantised_values(drive_dir, run_mems, suffix):
    db = load_dbc(drive_dir / "drive.dbc")
    frames = list(can.LogReader(str(drive_dir / f"drive.{suffix}")))
    ids = np.array([f.arbitration_id for f in frames])
    dur = run_mems.record.duration
    for name, hz in (("ESC_IMU", 100), ("ESC_WheelSpeed", 50), ("ESC_YawRate", 50),
                     ("INS_Attitude", 20)):
        msg = db.get_message_by_name(name)
        assert msg.cycle_time == 1000 / hz
        assert abs(np.sum(ids == msg.frame_id) - dur * hz) <= 1
    imu = [f for f in frames if f.arbitration_id == 0x130]
    t = np.array([f.timestamp for f in imu])
    np.testing.assert_allclose(np.diff(t), 0.01, atol=1e-6)
    msg = db.get_message_by_name("ESC_IMU")
    dec = [msg.decode(f.data) for f in imu]
    ay = np.array([d["ESC_LatAccel"] for d in dec])
    rr = np.radians([d["ESC_RollRate"] for d in dec])
    tab = run_mems.table
    # within half an LSB of the DBC (0.001 m/s², 0.01 deg/s), never more
    assert np.max(np.abs(ay - tab["ay"].to_numpy()[:ay.size])) <= 0.0005 + 1e-9
    assert np.max(np.abs(rr - tab["roll_rate"].to_numpy()[:rr.size])) <= \
        np.radians(0.005) + 1e-9
    # the alive counter counts frames
    cnt = [d["ESC_IMU_Counter"] for d in dec[:20]]
    assert cnt == [i % 16 for i in range(20)]


def test_fast_decoder_equals_cantools():
    db = load_dbc(DRIVE_DBC)
    roles = resolve_roles(db, {}, source="drive.dbc")
    sess = LiveSession(db, roles, LiveSettings())
    rng = np.random.default_rng(0)
    for fid, (m, sigs, plan, _) in sess.ids.items():
        assert plan is not None
        for _ in range(200):
            data = bytes(rng.integers(0, 256, m.length, dtype=np.uint8))
            ref = m.decode(data, decode_choices=False)
            word = int.from_bytes(data, "little")
            for (sname, _, _), (start, mask, sign, scale, off) in zip(sigs, plan, strict=True):
                raw = (word >> start) & mask
                if raw & sign:
                    raw -= sign << 1
                assert raw * scale + off == pytest.approx(ref[sname], abs=1e-12), (fid, sname)


def test_rates_that_do_not_divide_are_refused(run_mems, tmp_path):
    db = load_dbc(DRIVE_DBC)
    with pytest.raises(InputError, match="multiple of"):
        list(drive_frames(run_mems.table, db, 30.0))
    with pytest.raises(InputError, match="format"):
        write_can_log(run_mems, tmp_path / "x.mf4")
    assert not list(tmp_path.iterdir())


def test_simulate_cli_writes_blf_and_dbc(tmp_path, cli):
    code, out, err = cli("simulate", "--out", tmp_path / "d.blf", "--duration", "5",
                         "--dropout", "0.05", "--jitter", "1")
    assert code == 0, err
    assert (tmp_path / "d.blf").is_file() and (tmp_path / "drive.dbc").is_file()
    assert "wrote" in out and "drive.dbc" in out
    frames = list(can.LogReader(str(tmp_path / "d.blf")))
    n_imu = sum(f.arbitration_id == 0x130 for f in frames)
    assert 400 < n_imu < 500        # 5 % of the logger rows lost
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_can_log_is_marked_and_a_rerun_replaces_it(tmp_path, run_mems, cli) -> None:
    # the sidecar marks the log as rollid's: a rerun over it needs no --force, a foreign
    # log of the same name is still refused
    from rollid.io.safe_write import is_rollid_file, sidecar

    files = write_can_log(run_mems, tmp_path / "x.blf")
    assert files[:2] == [tmp_path / "x.blf", sidecar(tmp_path / "x.blf")]
    assert is_rollid_file(tmp_path / "x.blf")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["drive.dbc", "x.blf",
                                                           "x.blf.meta.json"]
    code, out, err = cli("simulate", "--out", tmp_path / "x.blf", "--duration", "5")
    assert code == 0, err
    (tmp_path / "y.blf").write_bytes(b"not rollid's")
    code, out, err = cli("simulate", "--out", tmp_path / "y.blf", "--duration", "5")
    assert code == 2 and "y.blf" in err and len(err.strip().splitlines()) == 1, err
    assert (tmp_path / "y.blf").read_bytes() == b"not rollid's"
