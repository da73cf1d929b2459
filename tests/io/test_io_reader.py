"""What the reader does to imperfect files: each behaviour against a known truth."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from rollid.io import read_record, read_records
from rollid.record import InputError


def _f(t):
    # smooth, known signals: second derivative bounded, so interpolation error is bounded too
    ay = 3.0 * np.sin(2 * np.pi * 0.5 * t) + 1.0 * np.sin(2 * np.pi * 1.3 * t)
    rr = 0.05 * np.cos(2 * np.pi * 0.5 * t + 0.3)
    return ay, rr


def _csv(path, t, ay, rr, **extra):
    cols = {"t [s]": t, "ay [m/s^2]": ay, "roll_rate [rad/s]": rr, **extra}
    pd.DataFrame(cols).to_csv(path, index=False)
    return path


def _grid_truth(rec):
    return _f(rec.t)


def test_jittered_time_is_resampled_onto_uniform_grid(tmp_path, rng):
    t = np.arange(2000) * 0.01 + rng.uniform(-0.002, 0.002, 2000)
    ay, rr = _f(t)
    rec = read_record(_csv(tmp_path / "j.csv", t, ay, rr))
    assert rec.fs == pytest.approx(100.0)
    assert np.allclose(np.diff(rec.t), 0.01, rtol=0, atol=1e-12)
    ay_true, rr_true = _grid_truth(rec)
    # linear interpolation error <= max|f''| h^2 / 8 with h <= 14 ms
    bound = (3 * (np.pi) ** 2 + (2 * np.pi * 1.3) ** 2) * 0.014 ** 2 / 8
    assert np.max(np.abs(rec.ay - ay_true)) < bound
    assert any("resampled onto a uniform 100 Hz" in n for n in rec.meta["notes"])


def test_duplicate_stamps_are_averaged(tmp_path):
    t = np.arange(500) * 0.01
    ay, rr = _f(t)
    t2 = np.insert(t, 101, t[100])
    ay2 = np.insert(ay, 101, ay[100] + 1.0)      # second sample at the same instant
    rr2 = np.insert(rr, 101, rr[100])
    rec = read_record(_csv(tmp_path / "d.csv", t2, ay2, rr2))
    assert rec.n == 500
    assert rec.ay[100] == pytest.approx(ay[100] + 0.5, abs=1e-12)
    assert any("1 duplicate time stamp(s) merged by averaging" in n for n in rec.meta["notes"])


def test_short_gap_is_bridged_and_said(tmp_path):
    t = np.arange(1000) * 0.01
    ay, rr = _f(t)
    keep = np.ones(t.size, bool)
    keep[300:305] = False                          # 60 ms without samples
    rec = read_record(_csv(tmp_path / "g.csv", t[keep], ay[keep], rr[keep]))
    assert rec.n == 1000
    i = 302
    lin = ay[299] + (ay[305] - ay[299]) * (t[i] - t[299]) / (t[305] - t[299])
    assert rec.ay[i] == pytest.approx(lin, abs=1e-9)
    assert any("bridged by linear interpolation" in n for n in rec.meta["notes"])


def test_long_gap_splits_bridges_or_refuses(tmp_path):
    t = np.arange(3000) * 0.01
    ay, rr = _f(t)
    keep = (t < 10.0) | (t >= 10.5)
    path = _csv(tmp_path / "long.csv", t[keep], ay[keep], rr[keep])
    recs = read_records(path)
    assert len(recs) == 2
    assert recs[0].t[-1] == pytest.approx(t[keep][t[keep] < 10][-1])
    assert recs[1].t[0] == pytest.approx(10.5)
    assert [r.meta["segment"] for r in recs] == [0, 1]
    one = read_record(path)
    assert one.t[0] == pytest.approx(10.5)        # the longer one, with a note
    assert any("using the longest" in n for n in one.meta["notes"])
    bridged = read_records(path, on_gap="bridge")
    assert len(bridged) == 1 and bridged[0].n == 3000
    with pytest.raises(InputError, match="gap of 0.51 s") as exc:
        read_records(path, on_gap="error")
    assert "long.csv" in str(exc.value)


def test_nan_runs_are_gaps_never_silently_filled(tmp_path):
    t = np.arange(2000) * 0.01
    ay, rr = _f(t)
    rr = rr.copy()
    rr[500:503] = np.nan                            # short: bridged
    rr[1200:1300] = np.nan                          # 1 s: split
    recs = read_records(_csv(tmp_path / "n.csv", t, ay, rr))
    assert len(recs) == 2
    notes = " ".join(recs[0].meta["notes"])
    assert "103 NaN/empty sample(s) skipped" in notes and "bridged" in notes and "split" in notes
    assert np.all(np.isfinite(recs[0].roll_rate))


def test_clipped_sensor_is_reported_and_quantised_peaks_are_not(tmp_path):
    t = np.arange(2000) * 0.01
    ay, rr = _f(t)
    clipped = read_record(_csv(tmp_path / "c.csv", t, np.clip(ay, -3.5, 3.5), rr))
    warn = " ".join(clipped.meta["warnings"])
    assert "saturated" in warn and "3.5" in warn
    quantised = read_record(_csv(tmp_path / "q.csv", t, np.round(ay, 2), np.round(rr, 4)))
    assert not any("saturated" in w for w in quantised.meta["warnings"])


def test_degrees_read_as_radians_gives_a_warning_with_the_fix(tmp_path):
    t = np.arange(1000) * 0.01
    ay, rr = _f(t)
    path = tmp_path / "deg.csv"
    pd.DataFrame({"t": t, "ay": ay, "RollRate": np.degrees(rr) * 20}).to_csv(path, index=False)
    rec = read_record(path)
    assert any("--unit roll_rate=deg/s" in w for w in rec.meta["warnings"])
    ok = read_record(path, units={"roll_rate": "deg/s"})
    assert not any("--unit roll_rate" in w for w in ok.meta["warnings"])
    np.testing.assert_allclose(ok.roll_rate, rr * 20, rtol=1e-12)


def test_sign_flip_and_picked_channels(tmp_path):
    t = np.arange(600) * 0.01
    ay, rr = _f(t)
    path = tmp_path / "imu.csv"
    pd.DataFrame({"time_s": t, "acc_y_right_mps2": -ay, "gyro_x_radps": rr}).to_csv(path,
                                                                                    index=False)
    rec = read_record(path, ay="-acc_y_right_mps2", roll_rate="gyro_x_radps")
    np.testing.assert_allclose(rec.ay, ay, rtol=1e-12)
    assert rec.channels["ay"] == "-acc_y_right_mps2"
    assert rec.units["ay"] == "m/s^2"              # from the name suffix, and it says so
    assert any("from the channel name" in p for p in rec.meta["picked"])


def test_downsampling_low_passes_first(tmp_path):
    t = np.arange(20000) * 0.001                    # 1 kHz
    ay, rr = _f(t)
    hf = 0.5 * np.sin(2 * np.pi * 95 * t)           # above the new Nyquist of 50 Hz: would alias
    rec = read_record(_csv(tmp_path / "k.csv", t, ay + hf, rr), fs=100.0)
    assert rec.fs == pytest.approx(100.0)
    ay_true, _ = _grid_truth(rec)
    inner = slice(50, -50)
    assert np.max(np.abs(rec.ay - ay_true)[inner]) < 0.05   # aliasing would leave ~0.5
    assert any("anti-aliasing" in n for n in rec.meta["notes"])


def test_time_in_ms_and_file_without_time(tmp_path):
    t = np.arange(800) * 0.01
    ay, rr = _f(t)
    path = tmp_path / "ms.csv"
    pd.DataFrame({"time [ms]": t * 1000, "ay": ay, "roll_rate": rr}).to_csv(path, index=False)
    rec = read_record(path)
    assert rec.fs == pytest.approx(100.0) and rec.units["t"] == "ms"
    bare = tmp_path / "bare.csv"
    pd.DataFrame({"ay": ay, "roll_rate": rr}).to_csv(bare, index=False)
    with pytest.raises(InputError, match="no time channel"):
        read_record(bare)
    rec2 = read_record(bare, fs=100.0)
    np.testing.assert_allclose(rec2.t, t, atol=1e-12)


# -- refusals: each names the file and the channel --------------------------------------

def _ok_csv(tmp_path, name="ok.csv", n=1000, **cols):
    t = np.arange(n) * 0.01
    ay, rr = _f(t)
    data = {"t": t, "ay": ay, "roll_rate": rr, **cols}
    path = tmp_path / name
    pd.DataFrame(data).to_csv(path, index=False)
    return path


@pytest.mark.parametrize(("case", "message", "channel"), [
    ("missing file", "file not found", None),
    ("unknown format", "unknown format '.xyz'", None),
    ("channel not found", "channel not found for the roll rate", "rollrate_typo"),
    ("no ay alias", "no lateral acceleration channel found", "lateral acceleration"),
    ("unknown unit", "unknown unit 'furlongs'", "roll_rate"),
    ("too short", "too short", "t"),
    ("constant", "constant signal", "roll_rate"),
    ("no excitation", "no lateral excitation", "ay"),
    ("broken parquet", "cannot be read as PARQUET", None),
])
def test_bad_input_messages(tmp_path, case, message, channel):
    kw = {}
    t = np.arange(1000) * 0.01
    if case == "missing file":
        path = tmp_path / "nope.csv"
    elif case == "unknown format":
        path = tmp_path / "data.xyz"
        path.write_text("1,2,3\n")
    elif case == "channel not found":
        path = _ok_csv(tmp_path)
        kw = {"roll_rate": "rollrate_typo"}
    elif case == "no ay alias":
        path = tmp_path / "x.csv"
        pd.DataFrame({"t": t, "foo": t, "roll_rate": t}).to_csv(path, index=False)
    elif case == "unknown unit":
        path = tmp_path / "u.csv"
        pd.DataFrame({"t": t, "ay": np.sin(t), "roll_rate [furlongs]": t}).to_csv(path,
                                                                                  index=False)
    elif case == "too short":
        path = _ok_csv(tmp_path, n=20)
    elif case == "constant":
        path = tmp_path / "c.csv"
        pd.DataFrame({"t": t, "ay": np.sin(t), "roll_rate": np.zeros_like(t)}).to_csv(
            path, index=False)
    elif case == "no excitation":
        path = tmp_path / "s.csv"
        pd.DataFrame({"t": t, "ay": 0.01 * np.sin(t), "roll_rate": 0.01 * np.cos(t)}).to_csv(
            path, index=False)
    else:
        path = tmp_path / "broken.parquet"
        path.write_bytes(b"PAR1 not really")
    with pytest.raises(InputError) as exc:
        read_records(path, **kw)
    text = str(exc.value)
    assert message in text
    assert path.name in text
    if channel is not None:
        assert f"channel '{channel}'" in text
    if case == "channel not found":
        assert "candidates: 'roll_rate'" in text   # the near miss is offered first


def test_input_file_is_never_modified(tmp_path, digest):
    path = _ok_csv(tmp_path)
    before = digest(path), path.stat().st_mtime_ns
    read_records(path)
    assert (digest(path), path.stat().st_mtime_ns) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ok.csv"]


def test_units_option_for_unknown_role_is_refused(tmp_path):
    with pytest.raises(InputError, match="not a role"):
        read_records(_ok_csv(tmp_path), units={"pitch_rate": "deg/s"})


def test_roll_angle_and_rate_disagreement_is_flagged(tmp_path):
    t = np.arange(1000) * 0.01
    ay, rr = _f(t)
    phi = np.cumsum(rr) * 0.01
    path = tmp_path / "mix.csv"
    pd.DataFrame({"t": t, "ay": ay, "roll_rate": rr, "roll_angle": np.degrees(phi)}).to_csv(
        path, index=False)
    rec = read_record(path)
    assert any("deg vs rad" in w for w in rec.meta["warnings"])
    assert math.isclose(np.degrees(read_record(path, units={"roll_angle": "deg"}).roll_angle)[-1],
                        np.degrees(phi)[-1], rel_tol=1e-12)
