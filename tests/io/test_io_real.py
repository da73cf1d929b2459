"""The real measured drives in ../shared/data/real, read in place with the options they need."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rollid.io import read_record, read_records

#: The real measured drives, read in place (never copied into the repo); the tests/conftest.py
#: rule says where they are and skips every test here where they are absent.
REAL = Path(os.environ.get("ROLLID_SHARED_DATA")
            or Path(__file__).resolve().parents[3] / "shared" / "data") / "real"
pytestmark = pytest.mark.usefixtures("shared_data")

BMW = REAL / "roadview_bmw_m8_adma"
COMMA = REAL / "comma2k19_example1" / "csv"
DEG314 = {"roll_rate": "deg*3.14/180/s", "roll_angle": "deg*3.14/180"}


def test_bmw_double_lane_change(digest):
    path = BMW / "DBLane_car.csv"
    before = digest(path)
    rec = read_record(path, units=DEG314)
    raw = pd.read_csv(path)
    assert rec.channels == {"t": "car_time", "ay": "Acceleration_Y", "roll_rate": "Roll_Velocity",
                            "roll_angle": "Roll", "speed": "Velocity_X",
                            "yaw_rate": "Yaw_Velocity"}
    assert rec.fs == 100.0 and rec.duration == pytest.approx(raw.car_time.iloc[-1], abs=0.01)
    # SOURCE.md: roll -2.20 ... +1.14 deg exactly on the ADMA 0.01 deg grid once 3.14 is undone
    assert math.degrees(rec.roll_angle.min()) == pytest.approx(-2.20, abs=1e-9)
    assert math.degrees(rec.roll_angle.max()) == pytest.approx(1.14, abs=1e-9)
    assert 7.5 < math.degrees(np.abs(rec.roll_rate).max()) < 8.5
    notes = " ".join(rec.meta["notes"])
    assert "7 duplicate time stamp(s) merged" in notes and "bridged" in notes
    assert "resampled onto a uniform 100 Hz" in notes
    assert any("gravity-compensated" in w for w in rec.meta["warnings"])
    assert digest(path) == before


def test_bmw_units_as_stored_are_off_by_the_3_14_factor():
    a = read_record(BMW / "DBLane_car.csv", units=DEG314)
    b = read_record(BMW / "DBLane_car.csv")          # stored value taken as rad
    assert np.max(np.abs(a.roll_angle)) / np.max(np.abs(b.roll_angle)) == \
        pytest.approx(math.pi / 3.14, rel=1e-12)


def test_bmw_braking_loads_with_its_negative_start_time():
    recs = read_records(BMW / "Braking_car.csv", units=DEG314)
    assert len(recs) == 1
    assert recs[0].t[0] == pytest.approx(-6.029, abs=1e-3)
    assert "speed" not in recs[0].channels            # no Velocity_X in the car file


def test_comma_phone_imu_in_forward_right_down_frame():
    path = COMMA / "imu.csv"
    rec = read_record(path, ay="-acc_y_right_mps2", roll_rate="gyro_x_fwd_radps")
    raw = pd.read_csv(path)
    assert rec.units == {"t": "s", "ay": "m/s^2", "roll_rate": "rad/s"}
    assert rec.fs == pytest.approx(1 / np.median(np.diff(raw.t_boot_s)), rel=1e-6)
    # values on the new grid are interpolations of the file's samples, sign flipped for ay
    np.testing.assert_allclose(rec.ay, -np.interp(rec.t, raw.t_boot_s, raw.acc_y_right_mps2),
                               rtol=1e-12, atol=1e-12)
    assert any("resampled" in n for n in rec.meta["notes"])


def test_comma_without_options_names_the_missing_channel():
    from rollid.record import InputError

    with pytest.raises(InputError) as exc:
        read_records(COMMA / "imu.csv")
    text = str(exc.value)
    assert "imu.csv" in text and "no lateral acceleration channel" in text
    assert "acc_y_right_mps2" in text          # offered as a candidate
