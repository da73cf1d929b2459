"""Tests of rollid.preprocess: skew, standstill, offsets, frames (synthetic truths)."""

import math
import pickle

import numpy as np
import pytest

from rollid.identifiability import fit_output_error
from rollid.model import G, RollModel
from rollid.preprocess import (
    ay_body_to_road,
    ay_road_to_body,
    detect_standstill,
    estimate_offsets,
    estimate_skew,
    gradient_body_to_road,
    gradient_road_to_body,
    imu_to_iso8855,
    model_body_to_road,
    model_road_to_body,
    remove_offsets,
    roll_rate_bias,
    shift,
    to_iso8855,
)

FS = 100.0
MODEL = RollModel(200.0, 12.0, 1.4)


def sweep(duration=60.0, amp=3.0, f0=0.1, f1=4.0):
    t = np.arange(0, duration, 1 / FS)
    f = f0 * (f1 / f0) ** (t / duration)
    return t, amp * np.sin(2 * np.pi * np.cumsum(f) / FS)


def test_shift_matches_analytic_delay():
    t = np.arange(0, 10, 1 / FS)
    x = np.sin(2 * np.pi * 1.3 * t)
    y = shift(x, 1 / FS, 0.0123)
    inner = slice(50, -50)
    assert np.max(np.abs(y - np.sin(2 * np.pi * 1.3 * (t - 0.0123)))[inner]) < 1e-4
    # Advancing undoes delaying.
    assert np.max(np.abs(shift(y, 1 / FS, -0.0123) - x)[inner]) < 1e-4


@pytest.fixture(scope="module")
def skewed_sweep():
    t, ay = sweep()
    _, rr = MODEL.simulate(ay, 1 / FS)
    rng = np.random.default_rng(7)
    ay_logged = shift(ay, 1 / FS, 0.0234) + 0.05 * rng.standard_normal(t.size)
    return t, ay_logged, rr + math.radians(0.1) * rng.standard_normal(t.size)


def test_skew_recovered_to_1ms_jointly_with_dynamics(skewed_sweep):
    t, ay, rr = skewed_sweep
    s = estimate_skew(t, ay, rr)
    assert s.identifiable
    assert abs(s.delay - 0.0234) < 1e-3
    assert abs(s.figures["k1"] / MODEL.k1 - 1) < 0.03


def test_skew_against_known_model_fit_and_xcorr(skewed_sweep):
    t, ay, rr = skewed_sweep
    assert abs(estimate_skew(t, ay, rr, model=MODEL).delay - 0.0234) < 1e-3
    assert abs(estimate_skew(t, ay, rr, model=MODEL, method="xcorr").delay - 0.0234) < 1e-3
    with pytest.raises(ValueError):
        estimate_skew(t, ay, rr, method="xcorr")


def test_skew_not_separable_on_slow_sine():
    t = np.arange(0, 40, 1 / FS)
    ay = 3 * np.sin(2 * np.pi * 0.3 * t)
    _, rr = MODEL.simulate(ay, 1 / FS)
    rng = np.random.default_rng(3)
    s = estimate_skew(t, ay + 0.05 * rng.standard_normal(t.size),
                      rr + math.radians(0.1) * rng.standard_normal(t.size))
    assert not s.identifiable
    assert s.reasons


def drive_with_standstill():
    t = np.arange(0, 30, 1 / FS)
    rng = np.random.default_rng(5)
    moving = t >= 5
    speed = np.where(moving, 15.0, 0.0)
    ay_true = np.where(moving, 3 * np.sin(2 * np.pi * 0.4 * (t - 5)), 0.0)
    _, rr_true = MODEL.simulate(ay_true, 1 / FS)
    ay = ay_true + 0.12 + 0.02 * rng.standard_normal(t.size)
    rr = rr_true + math.radians(0.25) + math.radians(0.05) * rng.standard_normal(t.size)
    return t, speed, ay, rr, moving


def test_standstill_from_speed_and_from_signals():
    t, speed, ay, rr, moving = drive_with_standstill()
    by_speed = detect_standstill(t, speed=speed)
    assert np.array_equal(by_speed, ~moving)
    by_signal = detect_standstill(t, ay=ay, roll_rate=rr)
    # The quiet first 5 s are found (minus the half window at the transition),
    # and no driving sample is taken for standstill.
    assert not np.any(by_signal & moving)
    assert by_signal[: int(4.5 * FS)].all()


def test_offsets_recovered_and_removed():
    t, speed, ay, rr, moving = drive_with_standstill()
    o = estimate_offsets(ay, rr, detect_standstill(t, speed=speed))
    assert o.source == "standstill"
    assert abs(o.ay - 0.12) < 0.005
    assert abs(o.roll_rate - math.radians(0.25)) < math.radians(0.01)
    a, r, _ = remove_offsets(ay, rr, o)
    # the estimated offsets, no more and no less, come off every sample (driving too)
    np.testing.assert_allclose(a, ay - o.ay, rtol=0, atol=1e-15)
    np.testing.assert_allclose(r, rr - o.roll_rate, rtol=0, atol=1e-15)
    assert any("(k/k1)" in n for n in o.notes)
    pickle.loads(pickle.dumps(o))


def test_no_standstill_says_so():
    t, speed, ay, rr, moving = drive_with_standstill()
    o = estimate_offsets(ay, rr, np.zeros(t.size, bool))
    assert o.source == "none" and o.ay == 0.0
    assert "no identification method can see" in o.notes[0]


def test_roll_rate_bias_from_record_mean_within_bound():
    t, speed, ay, rr, moving = drive_with_standstill()
    b, bound, src = roll_rate_bias(t[moving], rr[moving])
    assert src == "record mean"
    assert abs(b - math.radians(0.25)) <= bound
    b2, _, src2 = roll_rate_bias(t, rr, ~moving)
    assert src2 == "standstill" and abs(b2 - math.radians(0.25)) < math.radians(0.01)


def test_ay_frame_conversion_round_trip_and_small_angle():
    phi = np.radians(np.linspace(-5, 5, 11))
    a = np.linspace(-8, 8, 11)
    assert np.allclose(ay_body_to_road(ay_road_to_body(a, phi), phi), a)
    # At zero lateral acceleration a rolled sensor reads g·sin φ.
    assert np.allclose(ay_road_to_body(0.0, phi), G * np.sin(phi))


def test_model_and_gradient_conversion_consistent():
    m = MODEL
    r = model_body_to_road(m)
    assert math.isclose(r.k1, m.k1 - G * m.k)
    assert math.isclose(model_road_to_body(r).k1, m.k1)
    assert math.isclose(gradient_body_to_road(m.roll_gradient), r.roll_gradient)
    assert math.isclose(gradient_road_to_body(r.roll_gradient), m.roll_gradient)


def test_road_and_body_frame_give_same_k1_after_conversion():
    # Generate in the road frame (what an INS gives), derive the body-frame
    # reading exactly, fit both, convert the road fit.
    t, ay_road = sweep(duration=40.0)
    road_model = model_body_to_road(MODEL)
    phi, rr = road_model.simulate(ay_road, 1 / FS)
    ay_body = ay_road_to_body(ay_road, phi)
    fb = fit_output_error(t, ay_body, rr)
    fr = fit_output_error(t, ay_road, rr, ay_frame="road")
    assert abs(fb.model.k1 / MODEL.k1 - 1) < 0.01
    assert abs(fr.model.k1 / fb.model.k1 - 1) < 0.005
    assert abs(fr.model_in_frame.k1 / road_model.k1 - 1) < 0.01


def test_to_iso8855_frames():
    v = np.array([[1.0, 2.0, 3.0]])
    assert np.allclose(to_iso8855(v, "FLU"), v)
    assert np.allclose(to_iso8855(v, "FRD"), [[1.0, -2.0, -3.0]])
    assert np.allclose(to_iso8855(v, "RFU"), [[2.0, -1.0, 3.0]])
    with pytest.raises(ValueError):
        to_iso8855(v, "FLD")  # left-handed
    acc = np.array([[0.0, -1.5, -9.8]])   # phone FRD: 1.5 m/s² to the left
    gyro = np.array([[0.1, 0.0, 0.0]])
    ay, rr, frame, stmt = imu_to_iso8855(acc, gyro, "FRD")
    assert ay[0] == 1.5 and rr[0] == 0.1 and frame == "body"
    assert "FRD" in stmt and "-acc[1]" in stmt
