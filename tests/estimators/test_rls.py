import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rollid import RollModel
from rollid.estimators._kernels import rls as K
from rollid.estimators.rls import RecursiveLeastSquares, discretize, to_continuous
from rollid.live.streams import RLSStream
from rollid.record import InputError
from rollid.testing import linear_drive, truth_drive

LIGHT = RollModel(200.0, 12.0, 1.4)
REAL = RollModel(40.0, 20.0, 0.5)
_SHORT = linear_drive(LIGHT, fs=100.0, duration=6.0)
_LIGHT_100 = truth_drive(LIGHT, 100.0)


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
    # the plant simulated 16× finer than sampled: the truth between samples
    return {name: truth_drive(m, fs) for name, m in (("light", LIGHT), ("real", REAL))}


# 3× what the code measured on this truth (2026-12-15): worst |error| of k1, k2, k
# (light 0.017 %, real poles 0.079 %, both rates) and max online |e_φ| after 30 s in
# parts of max |φ| (100 Hz: 1.7e-3 light, 2.9e-4 real; 1 kHz: 1.2e-4, 8.9e-5).
PARAM_TOL = {"light": 5e-4, "real": 2.3e-3}
PHI_TOL = {("light", 100.0): 5e-3, ("real", 100.0): 8.7e-4,
           ("light", 1000.0): 3.6e-4, ("real", 1000.0): 2.6e-4}


@pytest.mark.parametrize("name", ["light", "real"])
def test_recovers_linear_plant_noise_free(drives, name):
    d = drives[name]
    est = RecursiveLeastSquares(1 / d.fs)
    out, state = est.run(d.ay, d.roll_rate)
    model, why = est.model(state)
    assert why == "ok"
    assert np.all(np.abs(rel_err(model, d.model)) < PARAM_TOL[name]), rel_err(model, d.model)
    # online roll angle after the estimate has settled (first 30 s: ramp and steps)
    late = d.t > 30
    err = np.abs(d.roll_angle[late] - out.roll_angle[late]).max()
    assert err < PHI_TOL[name, d.fs] * np.abs(d.roll_angle).max()


def test_paper_taps_are_biased_at_100hz_and_the_extra_tap_is_not():
    d = _LIGHT_100
    two = RecursiveLeastSquares(0.01, input_taps=2)
    three = RecursiveLeastSquares(0.01, input_taps=3)
    e2 = rel_err(two.model(two.run(d.ay, d.roll_rate)[1])[0], LIGHT)
    e3 = rel_err(three.model(three.run(d.ay, d.roll_rate)[1])[0], LIGHT)
    # measured: worst 0.69 % with the paper's 2 taps, 0.017 % with 3
    assert np.abs(e2).max() > 0.0023
    assert np.abs(e3).max() < 5e-4


def _noisy(d, seed):
    rng = np.random.default_rng(seed)
    return (d.ay + 0.05 * rng.standard_normal(d.ay.size),
            d.roll_rate + math.radians(0.1) * rng.standard_normal(d.ay.size))


def test_with_noise_within_three_times_measured(drives):
    # measured worst of seeds 0-1: 0.57 % at 100 Hz, 0.097 % at 1 kHz
    d = drives["light"]
    est = RecursiveLeastSquares(1 / d.fs)
    tol = {100.0: 0.017, 1000.0: 0.0029}[d.fs]
    for seed in range(2):
        n = truth_drive(LIGHT, d.fs, noise_ay=0.05, noise_rate=math.radians(0.1), seed=seed)
        model, why = est.model(est.run(n.ay, n.roll_rate)[1])
        assert np.all(np.abs(rel_err(model, LIGHT)) < tol), rel_err(model, LIGHT)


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


@pytest.mark.parametrize("lam", [1.0, 0.995])
def test_production_kernel_is_weighted_least_squares(lam):
    # The production kernel (K.rls_identifier through RecursiveLeastSquares.process) with
    # constant forgetting, no gate, filter or decimation is exponentially weighted least
    # squares with the prior as a regulariser, in closed form:
    #   θ_n = (λⁿ·P0⁻¹ + Σ λ^(n−j)·ψ_j ψ_jᵀ)⁻¹ (λⁿ·P0⁻¹·θ0 + Σ λ^(n−j)·ψ_j y_j)
    # with ψ_j = [−y_{j−1}, −y_{j−2}, v_{j−1}, v_{j−2}] (scaled) and v the forward
    # difference of u — an independent statement of eq. 18, not a copy of the loop.
    dt, p0 = 0.01, 1e2
    est = RecursiveLeastSquares(dt, forgetting="constant", lam=lam, gate=False,
                                prefilter_hz=None, identify_fs=None, input_taps=2, p0=p0)
    d = _SHORT
    u, y = d.ay, d.roll_rate
    st0 = est.initial_state()
    _, st = est.process(u, y, st0)
    ys, vs = est.Y_SCALE, est.V_SCALE
    v = np.diff(u) / dt                                   # v[j-1] = (u_j − u_{j−1})/T
    rows = [[-y[j - 1] / ys, -y[j - 2] / ys, v[j - 1] / vs, v[j - 2] / vs]
            for j in range(2, u.size)]
    psi = np.array(rows)
    tgt = y[2:] / ys
    n = tgt.size
    w = lam ** (n - 1 - np.arange(n))
    th0 = st0[K.S_TH:K.S_TH + 4]
    info = lam ** n * np.eye(4) / p0 + (psi * w[:, None]).T @ psi
    rhs = lam ** n * th0 / p0 + (psi * w[:, None]).T @ tgt
    theta = np.linalg.solve(info, rhs)
    np.testing.assert_allclose(st[K.S_TH:K.S_TH + 4], theta, rtol=1e-7)
    assert est.n_updates(st) == n
    P = est.covariance(st)[:4, :4]
    np.testing.assert_allclose(P, np.linalg.inv(info), rtol=1e-6, atol=1e-12)


# -- numerics and the estimator contract -------------------------------------------------
def test_joseph_form_agrees_and_keeps_p_positive_definite(straight):
    d = _LIGHT_100
    std = RecursiveLeastSquares(0.01)
    jos = RecursiveLeastSquares(0.01, covariance_update="joseph")
    s1, s2 = std.run(d.ay, d.roll_rate)[1], jos.run(d.ay, d.roll_rate)[1]
    np.testing.assert_allclose(jos.theta(s2), std.theta(s1), rtol=1e-6)
    # constant forgetting without the gate on 100 s of straight driving: P grows by
    # orders of magnitude (the blow-up the default forgetting avoids); Joseph keeps it PD
    _, ay, p, _ = straight
    est = RecursiveLeastSquares(0.01, forgetting="constant", lam=0.995, gate=False,
                                covariance_update="joseph")
    st = est.initial_state()
    for chunk in np.array_split(np.arange(ay.size), 20):
        _, st = est.process(ay[chunk], p[chunk], st)
        P = est.covariance(st)
        assert np.array_equal(P, P.T)
        assert np.linalg.eigvalsh(P).min() > 0


def test_filter_designed_once(monkeypatch):
    import scipy.signal

    est = RecursiveLeastSquares(0.01)

    def no_design(*a, **k):
        raise AssertionError("the pre-filter was designed again in process()")

    monkeypatch.setattr(scipy.signal, "butter", no_design)
    st = est.initial_state()
    for i in range(5):
        _, st = est.process(_SHORT.ay[i:i + 1], _SHORT.roll_rate[i:i + 1], st)


def test_settings_are_frozen():
    est = RecursiveLeastSquares(0.01)
    with pytest.raises(AttributeError, match="fixed at construction"):
        est.prefilter_hz = 1.0
    assert est.prefilter_hz == 2.0


def test_state_checked_by_shape_and_tag():
    est = RecursiveLeastSquares(0.01)
    st = est.initial_state()
    with pytest.raises(InputError, match="does not come from initial_state"):
        est.process(_SHORT.ay, _SHORT.roll_rate, np.r_[st, 0.0])
    bad = st.copy()
    bad[K.S_TAG] = 1.0
    with pytest.raises(InputError, match="layout tag"):
        est.process(_SHORT.ay, _SHORT.roll_rate, bad)
    with pytest.raises(InputError, match="RLSStream"):
        RLSStream(est, bad)


def test_decimation_without_prefilter_warns():
    with pytest.warns(RuntimeWarning, match="aliases"):
        RecursiveLeastSquares(0.001, prefilter_hz=None)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        RecursiveLeastSquares(0.001, prefilter_hz=None, identify_fs=None)
        RecursiveLeastSquares(0.01, prefilter_hz=None)  # 100 Hz: nothing decimated
