import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rollid import RollModel
from rollid.estimators.rls import RecursiveLeastSquares, discretize, to_continuous
from rollid.testing import linear_drive

LIGHT = RollModel(200.0, 12.0, 1.4)
REAL = RollModel(40.0, 20.0, 0.5)
_SHORT = linear_drive(LIGHT, fs=100.0, duration=6.0)
_LIGHT_100 = linear_drive(LIGHT, fs=100.0)


def rel_err(model, truth):
    return np.array([model.k1 / truth.k1, model.k2 / truth.k2, model.k / truth.k]) - 1


@pytest.mark.parametrize("truth", [LIGHT, REAL, RollModel(100.0, 20.0, 1.0)])
@pytest.mark.parametrize("T", [0.001, 0.01, 0.05])
def test_z_to_s_round_trip(truth, T):
    back, why = to_continuous(discretize(truth, T), T)
    assert why == "ok"
    np.testing.assert_allclose([back.k1, back.k2, back.k], [truth.k1, truth.k2, truth.k],
                               rtol=1e-9)


@pytest.mark.parametrize(
    "theta, reason",
    [
        ([-1.5, -0.2, 1e-3, 1e-3], "no continuous equivalent"),     # a0 < 0
        ([1.2, 0.3, 1e-3, 1e-3], "negative real axis"),             # poles -0.6 ± ...: real < 0
        ([-2.1, 1.1, 1e-3, 1e-3], "unstable"),                      # a pole outside
        ([-1.9, 1.02, 1e-3, 1e-3], "unstable"),                     # complex pair, |z| > 1
    ],
)
def test_invalid_estimates_are_reported_not_converted(theta, reason):
    model, why = to_continuous(np.array(theta), 0.01)
    assert model is None
    assert reason in why


@pytest.fixture(scope="module", params=[100.0, 1000.0], ids=["100Hz", "1kHz"])
def drives(request):
    fs = request.param
    return {name: linear_drive(m, fs=fs) for name, m in (("light", LIGHT), ("real", REAL))}


@pytest.mark.parametrize("name", ["light", "real"])
def test_recovers_linear_plant_noise_free(drives, name):
    d = drives[name]
    est = RecursiveLeastSquares(1 / d.fs)
    out, state = est.run(d.ay, d.roll_rate)
    model, why = est.model(state)
    assert why == "ok"
    assert np.all(np.abs(rel_err(model, d.model)) < 0.01), rel_err(model, d.model)
    # online roll angle after the estimate has settled (first 30 s: ramp and steps)
    late = d.t > 30
    err = np.abs(d.roll_angle[late] - out.roll_angle[late]).max()
    assert err < 0.01 * np.abs(d.roll_angle).max()


def test_paper_taps_are_biased_at_100hz_and_the_extra_tap_is_not():
    d = _LIGHT_100
    two = RecursiveLeastSquares(0.01, input_taps=2)
    three = RecursiveLeastSquares(0.01, input_taps=3)
    e2 = rel_err(two.model(two.run(d.ay, d.roll_rate)[1])[0], LIGHT)
    e3 = rel_err(three.model(three.run(d.ay, d.roll_rate)[1])[0], LIGHT)
    assert np.abs(e3).max() < 0.3 * np.abs(e2).max()


def _noisy(d, seed):
    rng = np.random.default_rng(seed)
    return (d.ay + 0.05 * rng.standard_normal(d.ay.size),
            d.roll_rate + math.radians(0.1) * rng.standard_normal(d.ay.size))


def test_with_noise_stays_within_two_percent(drives):
    d = drives["light"]
    est = RecursiveLeastSquares(1 / d.fs)
    for seed in range(2):
        ay, p = _noisy(d, seed)
        model, why = est.model(est.run(ay, p)[1])
        assert np.all(np.abs(rel_err(model, LIGHT)) < 0.02), rel_err(model, LIGHT)


@pytest.fixture(scope="module")
def straight():
    d = linear_drive(LIGHT, fs=100.0, straight=100.0)
    ay, p = _noisy(d, 3)
    n1 = int(100 * d.fs) + 1
    return d, ay, p, n1


def test_straight_driving_neither_drifts_nor_blows_up(straight):
    d, ay, p, n1 = straight
    est = RecursiveLeastSquares(0.01)
    st = est.initial_state()
    _, st = est.process(ay[:n1], p[:n1], st)
    before = est.model(st)[0]
    trace_before = np.trace(est.covariance(st))
    _, st = est.process(ay[n1:], p[n1:], st)
    after = est.model(st)[0]
    assert after is not None
    assert np.all(np.abs(rel_err(after, before)) < 0.02)
    assert np.trace(est.covariance(st)) < 2 * trace_before


def test_constant_forgetting_without_gate_does_blow_up(straight):
    # The failure the gate and bounded-gain forgetting exist for (SPEC §7).
    d, ay, p, n1 = straight
    est = RecursiveLeastSquares(0.01, forgetting="constant", lam=0.999, gate=False)
    st = est.initial_state()
    _, st = est.process(ay[:n1], p[:n1], st)
    trace_before = np.trace(est.covariance(st))
    _, st = est.process(ay[n1:], p[n1:], st)
    assert np.trace(est.covariance(st)) > 10 * trace_before


@pytest.mark.parametrize("forgetting", ["bounded-gain", "variable"])
def test_bounded_forgetting_keeps_p_bounded_without_gate(straight, forgetting):
    d, ay, p, n1 = straight
    est = RecursiveLeastSquares(0.01, forgetting=forgetting, lam=0.99, gate=False)
    st = est.initial_state()
    _, st = est.process(ay[:n1], p[:n1], st)
    trace_before = np.trace(est.covariance(st))
    out, st = est.process(ay[n1:], p[n1:], st)
    assert np.trace(est.covariance(st)) < 2 * max(trace_before, est.trace_bound)
    assert out.updated.all()




@settings(max_examples=25, deadline=None)
@given(st.lists(st.integers(min_value=1, max_value=97), min_size=1, max_size=40))
def test_streaming_chunks_equal_whole_record(cuts):
    est = RecursiveLeastSquares(0.01, gate_roll_rate=1e-4)
    ay, p = _SHORT.ay, _SHORT.roll_rate
    whole, st_whole = est.run(ay, p)
    bounds = np.unique(np.clip(np.cumsum(cuts), 0, ay.size))
    st = est.initial_state()
    parts = []
    start = 0
    for stop in [*bounds.tolist(), ay.size]:
        if stop <= start:
            continue
        o, st = est.process(ay[start:stop], p[start:stop], st)
        parts.append(o)
        start = stop
    for field in ("k1", "k2", "k", "roll_angle", "roll_rate"):
        np.testing.assert_array_equal(np.concatenate([getattr(o, field) for o in parts]),
                                      getattr(whole, field))
    np.testing.assert_array_equal(st, st_whole)


def test_one_sample_at_a_time_equals_whole_record():
    est = RecursiveLeastSquares(0.01)
    ay, p = _SHORT.ay[:300], _SHORT.roll_rate[:300]
    whole, _ = est.run(ay, p)
    st = est.initial_state()
    k1 = []
    for i in range(ay.size):
        o, st = est.process(ay[i:i + 1], p[i:i + 1], st)
        k1.append(o.k1[0])
    np.testing.assert_array_equal(np.array(k1), whole.k1)


def test_state_in_is_not_modified():
    est = RecursiveLeastSquares(0.01)
    st0 = est.initial_state()
    copy = st0.copy()
    est.process(_SHORT.ay, _SHORT.roll_rate, st0)
    np.testing.assert_array_equal(st0, copy)


@pytest.mark.parametrize(
    "kwargs, name",
    [({"forgetting": "sometimes"}, "forgetting"), ({"lam": 1.5}, "lam"),
     ({"prefilter_hz": 80.0}, "prefilter_hz"), ({"input_taps": 4}, "input_taps"),
     ({"p0": -1.0}, "p0")],
)
def test_bad_settings(kwargs, name):
    with pytest.raises(ValueError, match=name):
        RecursiveLeastSquares(0.01, **kwargs)


def test_bad_input_chunk():
    est = RecursiveLeastSquares(0.01)
    ay = _SHORT.ay.copy()
    ay[3] = np.nan
    with pytest.raises(ValueError, match="ay.*NaN"):
        est.run(ay, _SHORT.roll_rate)
    with pytest.raises(ValueError, match="mismatched"):
        est.run(_SHORT.ay, _SHORT.roll_rate[:-1])


def test_bare_kernel_equals_textbook_rls():
    from rollid.estimators._kernels.rls import rls_update_bare

    rng = np.random.default_rng(0)
    psi = rng.standard_normal((500, 4))
    y = psi @ np.array([0.5, -1.0, 2.0, 0.1]) + 0.01 * rng.standard_normal(500)
    theta, P = np.zeros(4), 100.0 * np.eye(4)
    for i in range(y.size):  # eq. 18 written out with numpy
        x = psi[i]
        gamma = P @ x / (0.99 + x @ P @ x)
        theta = theta + gamma * (y[i] - x @ theta)
        P = (np.eye(4) - np.outer(gamma, x)) @ P / 0.99
    th_k, P_k = rls_update_bare(psi, y, np.zeros(4), 100.0 * np.eye(4), 0.99)
    np.testing.assert_allclose(th_k, theta, rtol=1e-10)
    np.testing.assert_allclose(P_k, P, rtol=1e-8, atol=1e-12)
