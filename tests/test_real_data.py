"""Issue 5 end to end: the measured drives in ../shared/data/real, read in place."""

import math

import numpy as np
import pytest

from rollid import G, RollModel
from rollid.identify import identify, identify_record
from rollid.io import read_record
from rollid.testing import linear_drive

BMW = ("real", "roadview_bmw_m8_adma")
INS_UNITS = {"roll_rate": "deg314/s", "roll_angle": "deg314"}


@pytest.fixture(scope="module")
def lane_change(shared_data):
    rec = read_record(shared_data.joinpath(*BMW, "DBLane_car.csv"), units=INS_UNITS,
                      ay_frame="road")
    return rec, identify_record(rec)


def test_lane_change_dynamic_model_not_identifiable_with_reason(lane_change):
    _, res = lane_change
    assert res.identifiability["identifiable"] == "gradient"
    assert res.identifiability["reasons"]
    for r in res:
        assert not r.valid and r.model is None
        assert r.identifiable == "gradient" and r.model_used == "gradient"


def test_lane_change_gradient_and_roll_angle(lane_change):
    _, res = lane_change
    rec = res.record  # offsets at standstill removed, reference alike
    for r in res:
        assert r.gradient_deg_per_g == pytest.approx(2.83, rel=0.10)
        e = rec.roll_angle - r.roll_angle_final
        assert math.degrees(np.sqrt(np.mean(e * e))) < 0.15
        assert math.degrees(np.abs(e).max()) < 0.5


def test_braking_identifies_nothing(shared_data):
    rec = read_record(shared_data.joinpath(*BMW, "Braking_car.csv"), units=INS_UNITS,
                      ay_frame="road")
    res = identify_record(rec)
    assert res.identifiability["identifiable"] == "none"
    for r in res:
        assert not r.valid and r.model_used == "none" and math.isnan(r.gradient)


def test_phone_drive_loads_with_frame_and_identifies_nothing(shared_data):
    path = shared_data / "real" / "comma2k19_example1" / "csv" / "imu.csv"
    # forward/right/down axes: ISO 8855 a_y is minus the right-pointing y axis
    rec = read_record(path, time="t_boot_s", ay="-acc_y_right_mps2",
                      roll_rate="gyro_x_fwd_radps")
    assert rec.ay_frame == "body"
    res = identify_record(rec)
    assert res.identifiability["identifiable"] == "none"
    assert not any(r.valid for r in res)


LIGHT = RollModel(200.0, 12.0, 1.4)


def _errors(model):
    return np.abs(np.array([model.k1 / LIGHT.k1, model.k2 / LIGHT.k2, model.k / LIGHT.k]) - 1)


def test_skew_is_estimated_and_compensated():
    d = linear_drive(LIGHT, fs=100.0)
    delay = 0.040  # a_y stamped 40 ms late (the third v-tap absorbs about one sample)
    ay_late = np.interp(d.t - delay, d.t, d.ay)
    plain = identify(d.t, ay_late, d.roll_rate, methods=["rls"], check=False, skew=0)["rls"]
    fixed = identify(d.t, ay_late, d.roll_rate, methods=["rls"], skew="auto", check=False)
    est = fixed.identifiability["preprocessing"]["skew"]
    assert est["identifiable"]
    assert est["delay_s"] == pytest.approx(delay, abs=0.001)
    assert _errors(plain.model or plain.diagnostics["rejected_model"]).max() > 0.02
    assert _errors(fixed["rls"].model).max() < 0.01


def test_road_frame_gives_the_body_frame_model():
    d = linear_drive(LIGHT, fs=100.0)
    phi = d.roll_angle
    ay_road = (d.ay - G * np.sin(phi)) / np.cos(phi)   # what a gravity-free INS outputs
    body = identify(d.t, d.ay, d.roll_rate, methods=["rls"])["rls"].model
    road = identify(d.t, ay_road, d.roll_rate, ay_frame="road", methods=["rls"])["rls"].model
    assert road.k1 == pytest.approx(body.k1, rel=0.005)
    assert road.k2 == pytest.approx(body.k2, rel=0.005)
    assert road.k == pytest.approx(body.k, rel=0.005)
