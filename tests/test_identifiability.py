"""Tests of rollid.identifiability: each verdict isolated on a synthetic case with a
known answer, then the measured drives read in place from ../shared/data/real/."""

import math
import pickle

import numpy as np
import pytest
import scipy.signal

from rollid.identifiability import (
    assess,
    assess_windows,
    gradient_fit,
    interleaved_folds,
    plausible,
)
from rollid.identify import preprocess_record
from rollid.io import read_record
from rollid.model import G, RollModel
from rollid.preprocess import (
    ay_road_to_body,
    model_body_to_road,
)

FS = 100.0
MODEL = RollModel(200.0, 12.0, 1.4)   # f_n 2.25 Hz, zeta 0.42, 3.93 deg/g
K0_DEG_G = math.degrees(MODEL.roll_gradient) * G


def noisy(ay_true, seed):
    """Measured a_y and roll rate: the plant sees the true a_y, sensors add noise."""
    rng = np.random.default_rng(seed)
    _, rr = MODEL.simulate(ay_true, 1 / FS)
    return (ay_true + 0.05 * rng.standard_normal(ay_true.size),
            rr + math.radians(0.1) * rng.standard_normal(ay_true.size))


def well_excited(duration=60.0, seed=1):
    """Band-limited random steering up to ~4 Hz (ISO 7401 random input)."""
    t = np.arange(0, duration, 1 / FS)
    rng = np.random.default_rng(seed)
    sos = scipy.signal.butter(2, 3.0, fs=FS, output="sos")
    ay = scipy.signal.sosfilt(sos, rng.standard_normal(t.size))
    return (t, *noisy(2.0 * ay / ay.std(), seed + 1))


def slow_sine(duration=40.0):
    t = np.arange(0, duration, 1 / FS)
    return (t, *noisy(3.0 * np.sin(2 * np.pi * 0.3 * t), 4))


def straight(duration=40.0):
    t = np.arange(0, duration, 1 / FS)
    return (t, *noisy(0.02 * np.sin(2 * np.pi * 0.05 * t), 5))


def test_well_excited_drive_is_dynamic():
    t, ay, rr = well_excited()
    r = assess(t, ay, rr)
    assert r.verdict == "dynamic", r.reasons
    assert abs(r.model.k1 / MODEL.k1 - 1) < 0.03
    assert abs(r.model.k2 / MODEL.k2 - 1) < 0.05
    assert r.figures["cv_ratio"] < 0.5
    pickle.loads(pickle.dumps(r))
    d = r.as_dict()
    assert d["identifiable"] == "dynamic" and d["reasons"]


def test_slow_sine_is_gradient_only():
    t, ay, rr = slow_sine()
    r = assess(t, ay, rr)
    assert r.verdict == "gradient", r.reasons
    assert any("below the roll eigenfrequency" in x for x in r.reasons)
    # The gradient itself is right (0.3 Hz is static for a 2.25 Hz roll mode).
    assert abs(r.gradient.deg_per_g / K0_DEG_G - 1) < 0.03
    assert r.model is None


def test_straight_driving_is_none():
    t, ay, rr = straight()
    r = assess(t, ay, rr)
    assert r.verdict == "none"
    assert any("too little lateral excitation" in x for x in r.reasons)


def test_gradient_fit_road_frame_converts_to_body():
    t = np.arange(0, 40, 1 / FS)
    ay_road = 3.0 * np.sin(2 * np.pi * 0.25 * t)
    phi, rr = model_body_to_road(MODEL).simulate(ay_road, 1 / FS)
    ay_body = ay_road_to_body(ay_road, phi)
    gb = gradient_fit(t, ay_body, rr)
    gr = gradient_fit(t, ay_road, rr, ay_frame="road")
    assert abs(gb.value / MODEL.roll_gradient - 1) < 0.02
    assert abs(gr.value / gb.value - 1) < 0.005
    # Against road-frame a_y the gradient is larger: k/(k1 − g·k).
    assert gr.value_in_frame > gr.value * 1.05
    assert gr.ci95[0] < gr.value < gr.ci95[1]


def test_online_windows_follow_the_excitation():
    t1, ay1, rr1 = straight(20.0)
    t2, ay2, rr2 = well_excited(40.0, seed=9)
    t = np.arange(0, 60, 1 / FS)
    ay, rr = np.r_[ay1, ay2], np.r_[rr1, rr2]
    w = assess_windows(t, ay, rr, window=20.0, step=20.0)
    assert [v.result.verdict for v in w] == ["none", "dynamic", "dynamic"]
    assert w[0].t_end < w[1].t_end


def test_folds_interleave_and_plausibility():
    f = interleaved_folds(1000, 100.0, block=2.0)
    assert f[:200].sum() == 0 and f[200:400].all() and f[400:600].sum() == 0
    assert plausible(MODEL)[0]
    assert not plausible(RollModel(200.0, -3.0, 1.4))[0]
    assert not plausible(RollModel(4000.0, 40.0, 28.0))[0]   # f_n 10 Hz


# -- measured drives, read in place --------------------------------------------
INS_UNITS = {"roll_rate": "deg314/s", "roll_angle": "deg314"}  # degrees·3.14/180


def _channels(rec):
    # what the methods see: offsets at standstill (or a roll-rate bias) removed
    rec, _, _ = preprocess_record(rec)
    c = {"ay": np.asarray(rec.ay), "rr": np.asarray(rec.roll_rate)}
    if rec.roll_angle is not None:
        c["roll"] = np.asarray(rec.roll_angle)
    return np.asarray(rec.t), c


def load_bmw(root, name):
    return _channels(read_record(root / "real" / "roadview_bmw_m8_adma" / f"{name}_car.csv",
                                 units=INS_UNITS, ay_frame="road"))


def load_phone(root):
    # Frame forward/right/down, gravity included: ISO a_y = −acc_y (body frame).
    return _channels(read_record(root / "real" / "comma2k19_example1" / "csv" / "imu.csv",
                                 time="t_boot_s", ay="-acc_y_right_mps2",
                                 roll_rate="gyro_x_fwd_radps"))


def test_bmw_lane_change_gradient_only(shared_data):
    t, c = load_bmw(shared_data, "DBLane")
    r = assess(t, c["ay"], c["rr"], ay_frame="road")
    assert r.verdict == "gradient", r.reasons
    assert any("bound" in x or "held-out" in x for x in r.reasons)
    # Reference: least-squares gradient of the INS roll against body-frame a_y.
    ay_body = ay_road_to_body(c["ay"], c["roll"])
    k_ref = float(ay_body @ c["roll"] / (ay_body @ ay_body))
    assert abs(k_ref * G * 180 / math.pi - 2.83) < 0.02        # the figure
    assert abs(r.gradient.value / k_ref - 1) < 0.10


def test_bmw_braking_nothing_identifiable(shared_data):
    t, c = load_bmw(shared_data, "Braking")
    r = assess(t, c["ay"], c["rr"], ay_frame="road")
    assert r.verdict == "none", r.reasons
    assert r.model is None


def test_phone_highway_not_dynamic(shared_data):
    t, c = load_phone(shared_data)
    r = assess(t, c["ay"], c["rr"], ay_frame="body")
    assert r.verdict in ("none", "gradient")
    assert r.verdict != "dynamic" and r.reasons


def test_dominant_tone_and_mean_frequency_of_a_sine_through_the_model():
    # one a_y tone through the roll model: the tone's bin, all its power near it, and the
    # roll rate's transfer there s·G(s) = s·k/(s² + k2·s + k1); the mean frequency of a
    # sine is its frequency (both transforms now from scipy, one complex one for the tone)
    from rollid.signals import dominant_tone, mean_frequency

    f0 = 0.8
    t = np.arange(0, 300, 1 / FS)
    ay = 3.0 * np.sin(2 * np.pi * f0 * t)
    _, rr = MODEL.simulate(ay, 1 / FS, x0=(0.0, 0.0))
    f, share, h = dominant_tone(ay, rr, FS, (0.1, 5.0))
    assert f == pytest.approx(f0, abs=1.0 / 300)
    assert share > 0.99
    s = 2j * np.pi * f
    want = s * MODEL.k / (s * s + MODEL.k2 * s + MODEL.k1)
    assert abs(h - want) / abs(want) < 0.01
    assert mean_frequency(ay, FS) == pytest.approx(f0, rel=0.01)
