"""Tests of rollid.roll_angle: the complementary filter against known truths, the
honest model choice on synthetic cases, and the roll angle on the BMW lane change."""

import math
import pickle

import numpy as np
import pytest
from test_identifiability import FS, MODEL, load_bmw, slow_sine, straight, well_excited

from rollid.model import RollModel
from rollid.roll_angle import RollAngleFusion, choose_model, static_roll_angle


def test_static_roll_angle_is_gradient_times_ay():
    ay = np.linspace(-5, 5, 11)
    assert np.allclose(static_roll_angle(ay, 0.007), 0.007 * ay)


def test_fusion_bias_gives_tau_times_bias_and_beats_static_model():
    t, ay, rr = well_excited(40.0)
    phi, rr_true = MODEL.simulate(ay, 1 / FS)
    bias = math.radians(0.2)
    f = RollAngleFusion(1 / FS, gradient=MODEL.roll_gradient, tau=1.0)
    e = f.run(ay, rr_true + bias) - phi
    # Steady error of a complementary filter under a rate bias: τ·b.
    assert abs(np.mean(e[int(10 * FS):]) - 1.0 * bias) < 0.1 * bias
    # Without bias it is far better than the static model at 3 Hz excitation.
    e0 = f.run(ay, rr_true) - phi
    es = static_roll_angle(ay, MODEL.roll_gradient) - phi
    assert np.sqrt(np.mean(e0**2)) < 0.3 * np.sqrt(np.mean(es**2))


def test_fusion_with_true_dynamic_model_is_exact_and_streams():
    t, ay, _ = well_excited(20.0)
    phi, rr_true = MODEL.simulate(ay, 1 / FS, x0=(MODEL.roll_gradient * ay[0], 0.0))
    f = RollAngleFusion(1 / FS, model=MODEL, tau=0.5)
    whole = f.run(ay, rr_true)
    assert np.max(np.abs(whole - phi)) < math.radians(0.01)
    state, parts = f.initial_state(), []
    for i in range(0, ay.size, 37):
        y, state = f.process(ay[i:i + 37], rr_true[i:i + 37], state)
        parts.append(y)
    assert np.array_equal(np.concatenate(parts), whole)
    pickle.loads(pickle.dumps(f))


def test_fusion_rejects_bad_settings():
    with pytest.raises(ValueError):
        RollAngleFusion(0.01)
    with pytest.raises(ValueError):
        RollAngleFusion(0.01, gradient=0.007, model=MODEL)
    with pytest.raises(ValueError):
        RollAngleFusion(0.01, model=RollModel(200.0, -1.0, 1.4))


def test_choice_dynamic_on_well_excited_drive():
    t, ay, rr = well_excited()
    c = choose_model(t, ay, rr)
    assert c.kind == "dynamic", c.reasons
    assert abs(c.model.k1 / MODEL.k1 - 1) < 0.05
    # A good candidate from elsewhere passes too; a wrong one is refused.
    assert choose_model(t, ay, rr, dynamic=MODEL).kind == "dynamic"
    bad = choose_model(t, ay, rr, dynamic=MODEL.with_(k1=3 * MODEL.k1))
    assert bad.kind == "gradient" and any("candidate" in r for r in bad.reasons)
    pickle.loads(pickle.dumps(c))


def test_choice_gradient_on_slow_sine_and_none_when_straight():
    t, ay, rr = slow_sine()
    c = choose_model(t, ay, rr, dynamic=RollModel(200.0, -2.0, 1.4))
    assert c.kind == "gradient"
    assert any("unstable" in r or "rejected" in r for r in c.reasons)
    f = c.fusion(1 / FS)
    assert f is not None and f.gradient == pytest.approx(c.gradient.value)
    t, ay, rr = straight()
    assert choose_model(t, ay, rr).kind == "none"


def test_bmw_lane_change_roll_angle_from_rate_and_ay(shared_data):
    t, c = load_bmw(shared_data, "DBLane")
    choice = choose_model(t, c["ay"], c["rr"], ay_frame="road")
    assert choice.kind == "gradient", choice.reasons
    phi = choice.fusion(1 / FS, ay_frame="road").run(c["ay"], c["rr"])
    e = np.degrees(phi - c["roll"])
    assert np.sqrt(np.mean(e**2)) < 0.15
    assert np.max(np.abs(e)) < 0.5


def test_fuse_reference_is_the_complementary_filter():
    # A reference that is right at low and the roll rate right at high frequencies: the
    # fusion of a biased-at-high-frequency reference with the true rate recovers the truth.
    t = np.arange(0, 30, 0.01)
    truth = 0.02 * np.sin(2 * np.pi * 0.2 * t) + 0.005 * np.sin(2 * np.pi * 3.0 * t)
    rate = np.gradient(truth, t)
    ref = 0.02 * np.sin(2 * np.pi * 0.2 * t)        # misses the 3 Hz part entirely
    from rollid.roll_angle import fuse_reference

    fused = fuse_reference(ref, rate, 0.01, tau=1.0)
    late = t > 5
    assert np.abs(fused - truth)[late].max() < 0.25 * np.abs(ref - truth)[late].max()
    # and it is exactly the static-gradient fusion with K0 = 1
    np.testing.assert_array_equal(fused, RollAngleFusion(0.01, gradient=1.0, tau=1.0).run(ref,
                                                                                       rate))
