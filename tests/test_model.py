import math

import numpy as np
import pytest
import scipy.signal

from rollid import G, RollModel

LIGHT = RollModel(200.0, 12.0, 1.4)
REAL = RollModel(40.0, 20.0, 0.5)


def test_characteristic_values_analytic():
    m = LIGHT
    assert m.natural_frequency == pytest.approx(math.sqrt(200))
    assert m.natural_frequency_hz == pytest.approx(math.sqrt(200) / (2 * math.pi))
    assert m.damping_ratio == pytest.approx(12 / (2 * math.sqrt(200)))
    assert m.roll_gradient == pytest.approx(1.4 / 200)
    assert m.roll_gradient_deg_per_g == pytest.approx(math.degrees(1.4 / 200) * G)


def test_frequency_response_matches_scipy():
    f = np.array([0.1, 1.0, 3.0])
    w, h = scipy.signal.freqs([LIGHT.k], [1, LIGHT.k2, LIGHT.k1], worN=2 * np.pi * f)
    np.testing.assert_allclose(LIGHT.frequency_response(f), h, rtol=1e-12)
    gain, phase = LIGHT.gain_phase(1.0)
    assert gain == pytest.approx(abs(h[1]))
    assert phase == pytest.approx(math.degrees(np.angle(h[1])))
    assert phase < 0  # a lag


@pytest.mark.parametrize("m", [LIGHT, REAL])
def test_step_info_against_simulation(m):
    dt = 1e-4
    t = np.arange(0, 5, dt)
    phi, _ = m.simulate(np.ones_like(t), dt)
    np.testing.assert_allclose(phi, m.step_response(t), atol=1e-9 * m.roll_gradient + 1e-12)
    si = m.step_info()
    final = m.roll_gradient
    t90 = t[np.argmax(phi >= 0.9 * final)]
    assert si.response_time == pytest.approx(t90, abs=2 * dt)
    if m.damping_ratio < 1:
        assert si.peak_time == pytest.approx(t[np.argmax(phi)], abs=2 * dt)
        assert si.overshoot == pytest.approx(phi.max() / final - 1, rel=1e-4)
    else:
        assert math.isnan(si.peak_time) and si.overshoot == 0


def test_physical_round_trip():
    p = LIGHT.physical(J_xs=600.0, m_s=1400.0)
    assert p.c_e == pytest.approx(200 * 600)
    assert p.d_e == pytest.approx(12 * 600)
    assert p.ms_hr == pytest.approx(1.4 * 600)
    assert p.h_r == pytest.approx(1.4 * 600 / 1400)
    back = RollModel.from_physical(600.0, p.c_e, p.d_e, p.ms_hr)
    assert back == LIGHT
    with pytest.raises(ValueError, match="J_xs"):
        LIGHT.physical(J_xs=-1)


def test_simulate_steady_state_and_pickle():
    import pickle

    phi, phid = LIGHT.simulate(np.full(3000, 2.0), 0.01)
    assert phi[-1] == pytest.approx(LIGHT.steady_state(2.0), rel=1e-6)
    assert abs(phid[-1]) < 1e-9
    assert pickle.loads(pickle.dumps(LIGHT)) == LIGHT


def test_rejects_non_finite():
    with pytest.raises(ValueError, match="k1"):
        RollModel(float("nan"), 1.0, 1.0)


@pytest.mark.parametrize("m", [LIGHT, REAL, RollModel(100.0, 20.0, 1.0), RollModel(-5.0, 2.0, 1.0)])
def test_closed_form_discretisation_equals_the_matrix_exponential(m):
    import scipy.linalg

    dt = 0.01
    a, b = m.state_space()
    aug = np.zeros((4, 4))
    aug[:2, :2] = a * dt
    aug[:2, 2] = b * dt
    aug[2, 3] = 1.0
    e = scipy.linalg.expm(aug)
    phi, g0, g1 = m.discretize_foh(dt)
    np.testing.assert_allclose(phi, e[:2, :2], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(g0, e[:2, 2], rtol=1e-10, atol=1e-15)
    np.testing.assert_allclose(g1, e[:2, 3], rtol=1e-10, atol=1e-15)
