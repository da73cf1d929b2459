"""Method 2: super-twisting observer with uncertainty reconstruction.

Truth is a linear plant with known (k1, k2, k), simulated 16× finer than the observer's
step by rollid.testing.truth_drive (the continuous plant between samples, not the
discretisation the observer assumes), excited as in the paper (ramp, steps, sweep 0.1-4 Hz).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rollid.estimators.observer import SlidingModeObserver, auto_psi
from rollid.model import RollModel
from rollid.testing import linear_drive, ramp_steps_sweep, truth_drive

LIGHT = (200.0, 12.0, 1.4)  # f_n 2.25 Hz, ζ 0.42
REAL_POLES = (40.0, 20.0, 0.5)  # poles −2.25 and −17.75 1/s
SIGMA_AY = 0.05  # m/s²
SIGMA_RR = math.radians(0.1)  # rad/s


def paper_excitation(t: np.ndarray, duration: float = 100.0, amp: float = 3.0) -> np.ndarray:
    return ramp_steps_sweep(t, duration, amp)


def make_plant(params, dt, *, duration=100.0, noise=False, seed=0):
    """(a_y,m measured, roll rate measured, true roll acceleration) of the linear plant,
    simulated 16× finer than sampled (rollid.testing.truth_drive)."""
    d = truth_drive(RollModel(*params), 1.0 / dt, duration - dt,
                    ay=lambda t: paper_excitation(t, duration), oversample=16,
                    noise_ay=SIGMA_AY if noise else 0.0, noise_rate=SIGMA_RR if noise else 0.0,
                    seed=seed)
    return d.ay, d.roll_rate, d.roll_accel


def rel_err(est: float, true: float) -> float:
    return abs(est / true - 1.0)


# -- accuracy ---------------------------------------------------------------------------
# Bounds are 3× what the code measured on this truth (2026-12-15, align="smooth", worst
# of the ±30 % nominal values, k1 or k2; at 1 kHz at least 1e-6): end of record / last
# 20 s, noise-free; end, noisy seeds 1-2.
#   light 100 Hz: 0.00105 % / 0.00105 %, noisy 0.048 %;  1 kHz: 1.1e-5 % / 1.1e-5 %, 0.029 %
#   real  100 Hz: 0.00081 % / 0.00081 %, noisy 0.294 %;  1 kHz: 1.4e-5 % / 1.4e-5 %, 0.065 %
# (align="central", the default before: light 0.087 % / 0.139 % / 0.089 %, 1 kHz 0.0009 %;
# real poles 0.279 % / 0.279 % / 0.571 %, 1 kHz 0.0028 %: its O(T²) error)
CLEAN_TOL = {("light", 0.01): 3.2e-5, ("light", 0.001): 1e-6,
             ("real-poles", 0.01): 2.5e-5, ("real-poles", 0.001): 1e-6}
TAIL_TOL = CLEAN_TOL
NOISY_TOL = {("light", 0.01): 0.0015, ("light", 0.001): 8.8e-4,
             ("real-poles", 0.01): 0.0089, ("real-poles", 0.001): 0.002}
PLANTS = {"light": LIGHT, "real-poles": REAL_POLES}


@pytest.mark.parametrize("plant", ["light", "real-poles"])
@pytest.mark.parametrize("dt", [0.01, 0.001], ids=["100Hz", "1kHz"])
@pytest.mark.parametrize("offset", [0.7, 1.3], ids=["nominal-30%", "nominal+30%"])
def test_default_recovers_k1_k2_noise_free(plant, dt, offset):
    params = PLANTS[plant]
    k1, k2, k = params
    ay, rr, _ = make_plant(params, dt)
    obs = SlidingModeObserver(dt, k, offset * k1, offset * k2)
    out = obs.run(ay, rr)
    tol = CLEAN_TOL[plant, dt]
    assert rel_err(out["k1"][-1], k1) < tol
    assert rel_err(out["k2"][-1], k2) < tol
    # The estimate has settled long before the end: the last 20 s agree too.
    tail = slice(-int(20 / dt), None)
    assert np.all(np.abs(out["k1"][tail] / k1 - 1) < TAIL_TOL[plant, dt])
    assert np.all(np.abs(out["k2"][tail] / k2 - 1) < TAIL_TOL[plant, dt])


def test_default_nominal_values_far_off():
    # The passenger-car default (k̄1 ≈ 88.8, −56 %) still identifies the light plant
    # (measured: k1 0.00016 %, k2 0.00092 %; with align="central" k1 0.099 %).
    k1, k2, k = LIGHT
    ay, rr, _ = make_plant(LIGHT, 0.01)
    out = SlidingModeObserver(0.01, k).run(ay, rr)
    assert rel_err(out["k1"][-1], k1) < 2.8e-5
    assert rel_err(out["k2"][-1], k2) < 2.8e-5


@pytest.mark.parametrize("plant", ["light", "real-poles"])
@pytest.mark.parametrize("dt", [0.01, 0.001], ids=["100Hz", "1kHz"])
def test_default_under_noise(plant, dt):
    # Over 20 seeds the worst is 0.68 % (real poles, 100 Hz,
    # docs/benchmarks-observer-ablation.md); here seeds 1-2, bound 3× their worst.
    params = PLANTS[plant]
    k1, k2, k = params
    for seed in (1, 2):
        ay, rr, _ = make_plant(params, dt, noise=True, seed=seed)
        out = SlidingModeObserver(dt, k, 1.3 * k1, 1.3 * k2).run(ay, rr)
        assert rel_err(out["k1"][-1], k1) < NOISY_TOL[plant, dt]
        assert rel_err(out["k2"][-1], k2) < NOISY_TOL[plant, dt]


def test_observer_state_tracks_roll_acceleration():
    # On the sliding set ẑ2_i is the backward difference of φ̇, i.e. φ̈ at t_{i−½}.
    k1, k2, k = LIGHT
    dt = 0.001
    ay, rr, phidd = make_plant(LIGHT, dt, duration=20.0)
    out = SlidingModeObserver(dt, k, 1.3 * k1, 1.3 * k2).run(ay, rr)
    mid = 0.5 * (phidd[1:] + phidd[:-1])
    err = np.abs(out["z2_hat"][1:] - mid)[int(0.5 / dt):]
    assert err.max() < 1.4e-4 * np.abs(phidd).max()  # measured 4.7e-5
    assert out["sliding"][1:].all()
    np.testing.assert_allclose(out["z1_hat"], rr, atol=1e-12)


def test_ingredients_matter_at_100hz():
    # Each change from the recipe earns its place: without it the error is far above
    # the default's. Measured (worst of k1, k2): default 0.00105 %, explicit 28 %, no
    # alignment 22 %, unfiltered regressors 31 %, quartic alignment 0.27 %, central
    # alignment 0.074 %.
    k1, k2, k = LIGHT
    dt = 0.01
    ay, rr, _ = make_plant(LIGHT, dt)

    def worst(**kw):
        out = SlidingModeObserver(dt, k, 1.3 * k1, 1.3 * k2, **kw).run(ay, rr)
        return max(rel_err(out["k1"][-1], k1), rel_err(out["k2"][-1], k2))

    best = worst()
    assert best < 3.2e-5
    assert worst(discretization="explicit") > 0.09
    assert worst(align=False) > 0.07
    assert worst(filter_regressors=False) > 0.1
    # on a plant simulated finer than sampled the quartic rule is the worse one: its
    # input term is exact only for an input linear between samples
    assert 0.0009 < worst(align="quartic") < 0.0082
    # the central rule's terms carry different O(T²) errors; the smooth rule's all the
    # same operator (1 + T²D²/12), so its error is O(T⁴)
    assert 0.0005 < worst(align="central") < 0.0022


def test_no_discretisation_bias_on_the_coverage_plant():
    # issue 11: on benchmarks/interval_coverage.py's linear plant (60 s at 100 Hz, simulated
    # 10x finer) the observer's k1 with align="central" was −0.024 % off with no noise at
    # all, 0.7 of its noise sd there (k1's 95 % half-width 0.065 %), and its interval covered
    # k1 and f_n in 89 % of runs. The smooth rule: +0.0001 % (measured 9.7e-7; k2 2.7e-5
    # for both rules). Bounds: 3x the measured.
    plant = RollModel(120.0, 7.5, 0.95)
    d = linear_drive(plant, fs=100.0, duration=60.0)
    out = SlidingModeObserver(0.01, plant.k).run(d.ay, d.roll_rate)
    assert rel_err(out["k1"][-1], plant.k1) < 2.9e-6
    assert rel_err(out["k2"][-1], plant.k2) < 8.1e-5
    central = SlidingModeObserver(0.01, plant.k, align="central").run(d.ay, d.roll_rate)
    assert rel_err(central["k1"][-1], plant.k1) > 1.2e-4


def test_paper_configuration_runs_and_is_reported():
    # Not asserted accurate (SPEC §7: the literal recipe fails at 100 Hz); it must run,
    # be explicit Euler with the delayed solve, and produce finite estimates.
    k1, k2, k = LIGHT
    ay, rr, _ = make_plant(LIGHT, 0.01)
    obs = SlidingModeObserver.paper(0.01, k, 1.3 * k1, 1.3 * k2)
    assert (obs.discretization, obs.drive, obs.solver, obs.align) == (
        "explicit", "dudt", "delayed", "none")
    out = obs.run(ay, rr)
    assert np.isfinite(out["k1"][-1]) and np.isfinite(out["k2"][-1])
    # Explicit Euler chatters: the observer almost never sits exactly on e1 = 0.
    assert out["sliding"].mean() < 0.5


def test_delayed_solver_noise_free():
    k1, k2, k = LIGHT
    ay, rr, _ = make_plant(LIGHT, 0.01)
    out = SlidingModeObserver(0.01, k, 1.3 * k1, 1.3 * k2, solver="delayed").run(ay, rr)
    # measured 0.0068 % (0.58 % with align="central": the delayed solve is exact on an
    # exact injection, so it shows the alignment's error)
    assert rel_err(out["k1"][-1], k1) < 2.1e-4
    assert rel_err(out["k2"][-1], k2) < 2.1e-4


def test_prior_k_error_goes_into_k2():
    # SPEC §7 / item (f): Method 2 is only as good as its prior k.
    k1, k2, k = LIGHT
    ay, rr, _ = make_plant(LIGHT, 0.01)
    for eps in (-0.05, 0.05):
        out = SlidingModeObserver(0.01, k * (1 + eps), 1.3 * k1, 1.3 * k2).run(ay, rr)
        assert abs((out["k2"][-1] / k2 - 1) - eps) < 2.3e-4  # measured 1.0e-4


def test_gate_stops_drift_in_straight_driving():
    # 60 s of manoeuvre, then 100 s straight with sensor noise only, forgetting 0.999.
    k1, k2, k = LIGHT
    dt = 0.01
    d = truth_drive(RollModel(*LIGHT), 1 / dt, 60.0, straight=100.0 - dt,
                    ay=lambda t: paper_excitation(t, 60.0), oversample=16,
                    noise_ay=SIGMA_AY, noise_rate=SIGMA_RR, seed=7)
    aym, rr = d.ay, d.roll_rate
    n0 = int(60 / dt)
    gated = SlidingModeObserver(dt, k, 1.3 * k1, 1.3 * k2, forgetting=0.999).run(aym, rr)
    open_ = SlidingModeObserver(dt, k, 1.3 * k1, 1.3 * k2, forgetting=0.999,
                                gate=0.0).run(aym, rr)
    assert not gated["excited"][n0 + int(3 / dt):].any()
    assert abs(gated["k1"][-1] - gated["k1"][n0]) < 0.005 * k1
    assert rel_err(gated["k1"][-1], k1) < 0.01
    # Without the gate the same data drift the estimate far away.
    assert rel_err(open_["k1"][-1], k1) > 0.1


def test_nan_until_defined():
    k1, k2, k = LIGHT
    ay, rr, _ = make_plant(LIGHT, 0.01, duration=30.0)
    out = SlidingModeObserver(0.01, k, 1.3 * k1, 1.3 * k2).run(ay, rr)
    assert np.isnan(out["k1"][0]) and np.isnan(out["k2"][0])
    first = int(np.flatnonzero(np.isfinite(out["k1"]))[0])
    assert np.all(np.isfinite(out["k1"][first:]))
    # Defined only after the warm-up and 0.5 s of excited data.
    assert first >= int(0.7 / 0.01)


# -- streaming invariance ---------------------------------------------------------------
_SHORT_DT = 0.01
_SHORT_AY = (paper_excitation(_SHORT_DT * np.arange(400), 4.0, amp=3.0)
             + np.sin(np.arange(400) * 0.3))
_SHORT_RR = RollModel(*LIGHT).simulate(_SHORT_AY, _SHORT_DT)[1]
_CONFIGS = {
    "default": SlidingModeObserver(_SHORT_DT, LIGHT[2], 150.0, 10.0, warmup=0.05,
                                   min_excited=0.1, T_u=0.05),
    "paper": SlidingModeObserver.paper(_SHORT_DT, LIGHT[2], 150.0, 10.0, warmup=0.05,
                                       T_u=0.05),
}


@pytest.mark.parametrize("name", sorted(_CONFIGS))
@settings(max_examples=25, deadline=None)
@given(cuts=st.lists(st.integers(min_value=1, max_value=399), max_size=12, unique=True))
def test_streaming_invariance(name, cuts):
    obs = _CONFIGS[name]
    whole = obs.run(_SHORT_AY, _SHORT_RR)
    assert np.isfinite(whole["k1"][-1])
    edges = [0, *sorted(cuts), _SHORT_AY.size]
    state = obs.initial_state()
    parts = []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        before = state.copy()
        out, new = obs.process(_SHORT_AY[a:b], _SHORT_RR[a:b], state)
        np.testing.assert_array_equal(state, before)  # state in is not modified
        state = new
        parts.append(out)
    for key, arr in whole.items():
        np.testing.assert_array_equal(np.concatenate([p[key] for p in parts]), arr)


def test_one_sample_at_a_time():
    obs = _CONFIGS["default"]
    whole = obs.run(_SHORT_AY, _SHORT_RR)
    state = obs.initial_state()
    k1 = []
    for i in range(_SHORT_AY.size):
        out, state = obs.process(_SHORT_AY[i:i + 1], _SHORT_RR[i:i + 1], state)
        k1.append(out["k1"][0])
    np.testing.assert_array_equal(np.array(k1), whole["k1"])


def test_external_dudt_matches_backward_difference_for_implicit():
    # drive="dudt" with the backward difference is the same discrete observer as drive="u".
    k1, k2, k = LIGHT
    ay, rr = _SHORT_AY, _SHORT_RR
    v = np.concatenate([[0.0], np.diff(ay) / _SHORT_DT])
    a = SlidingModeObserver(_SHORT_DT, k, 150.0, 10.0).run(ay, rr)
    b = SlidingModeObserver(_SHORT_DT, k, 150.0, 10.0, drive="dudt").run(ay, rr, dudt=v)
    np.testing.assert_allclose(b["z2_hat"], a["z2_hat"], rtol=1e-9, atol=1e-9)


# -- settings ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        (dict(dt=0.0), "dt"), (dict(dt=-0.01), "dt"), (dict(dt=math.nan), "dt"),
        (dict(k=0.0), "k"), (dict(k=-1.0), "k"), (dict(k=math.inf), "k"),
        (dict(k=math.nan), "k"), (dict(psi=0.0), "psi"), (dict(psi=-5.0), "psi"),
        (dict(k1_nominal=0.0), "k1_nominal"), (dict(k2_nominal=-1.0), "k2_nominal"),
        (dict(lowpass_hz=60.0), "lowpass_hz"), (dict(forgetting=1.5), "forgetting"),
        (dict(forgetting=0.0), "forgetting"), (dict(T_u=0.001), "T_u"),
        (dict(discretization="rk4"), "discretization"), (dict(solver="lu"), "solver"),
        (dict(align="yes"), "align"), (dict(drive="v"), "drive"),
        (dict(lowpass_order=0), "lowpass_order"),
    ],
)
def test_bad_settings_raise(kwargs, name):
    args = dict(dt=0.01, k=1.4)
    args.update(kwargs)
    with pytest.raises(ValueError, match=name):
        SlidingModeObserver(**args)


def test_bad_input_and_state():
    obs = SlidingModeObserver(0.01, 1.4)
    with pytest.raises(ValueError, match="roll_rate"):
        obs.run(np.zeros(10), np.zeros(9))
    with pytest.raises(ValueError, match="ay"):
        obs.run(np.array([0.0, np.nan]), np.zeros(2))
    with pytest.raises(ValueError, match="state"):
        obs.process(np.zeros(3), np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="dudt"):
        obs.process(np.zeros(3), np.zeros(3), obs.initial_state(), dudt=np.zeros(3))


def test_state_checked_by_shape_and_layout_tag():
    from rollid.estimators._kernels import observer as OK
    from rollid.live.streams import SMOStream
    from rollid.record import InputError

    obs = SlidingModeObserver(0.01, 1.4)
    st = obs.initial_state()
    assert st[OK.S_TAG] == OK.STATE_TAG
    # a state continued through process keeps its tag, so chunks chain
    _, st2 = obs.process(np.zeros(5), np.zeros(5), st)
    assert st2[OK.S_TAG] == OK.STATE_TAG
    obs.process(np.zeros(5), np.zeros(5), st2)
    untagged = st.copy()
    untagged[OK.S_TAG] = 0.0   # e.g. np.zeros of the right length, or an older layout
    other = SlidingModeObserver(0.01, 1.4, lowpass_order=6).initial_state()
    for bad in (untagged, np.r_[st, 0.0], other, np.zeros(3)):
        with pytest.raises(InputError, match="does not come from initial_state"):
            obs.process(np.zeros(3), np.zeros(3), bad)
        with pytest.raises(InputError, match="SMOStream"):
            SMOStream(obs, bad)


def test_psi_choice():
    # The model part grows with the nominal values; the noise part makes the implicit
    # step slide on roll-rate noise (∝ σ/T²) and is left out for explicit Euler.
    assert auto_psi(200.0, 12.0) > auto_psi(100.0, 6.0) > 0
    dt, sigma = 0.001, math.radians(0.2)
    imp = SlidingModeObserver(dt, 1.4, 200.0, 12.0, roll_rate_noise=sigma)
    exp = SlidingModeObserver(dt, 1.4, 200.0, 12.0, discretization="explicit")
    assert imp.psi >= 4 * math.sqrt(6) * sigma / (1.1 * dt * dt)
    assert exp.psi == pytest.approx(auto_psi(200.0, 12.0))
    assert SlidingModeObserver(dt, 1.4, psi=7.0).kappa2 == pytest.approx(7.7)
    rr = RollModel(*LIGHT).simulate(paper_excitation(0.01 * np.arange(2000), 20.0), 0.01)[1]
    assert SlidingModeObserver.suggest_psi(rr, 0.01, 200.0, 12.0) > 0


@pytest.mark.parametrize("order", range(1, 9))
def test_lowpass_cascade_matches_scipy(order):
    # The kernel runs the Butterworth cascade (1-4 sections) on scalars; with align="none"
    # the filtered regressor is the roll rate from the second sample on.
    import scipy.signal

    obs = SlidingModeObserver(_SHORT_DT, LIGHT[2], align="none", lowpass_order=order)
    out = obs.run(_SHORT_AY, _SHORT_RR)
    ref = scipy.signal.sosfilt(obs._sos, _SHORT_RR[1:])
    np.testing.assert_allclose(out["z1_reg"][1:], ref, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("kwargs", [
    dict(solver="delayed", align="central", lowpass_order=5),
    dict(discretization="explicit", lowpass_order=8, forgetting=0.99),
    dict(drive="dudt", align="none", filter_regressors=False, lowpass_order=3),
])
def test_streaming_invariance_other_settings(kwargs):
    # The generic copy of the loop, and filter states of several sections, survive the
    # unpack/pack of the state between chunks exactly.
    obs = SlidingModeObserver(_SHORT_DT, LIGHT[2], 150.0, 10.0, warmup=0.05,
                              min_excited=0.1, T_u=0.05, **kwargs)
    whole = obs.run(_SHORT_AY, _SHORT_RR)
    state = obs.initial_state()
    parts = []
    for a, b in ((0, 1), (1, 2), (2, 57), (57, 58), (58, 400)):
        out, state = obs.process(_SHORT_AY[a:b], _SHORT_RR[a:b], state)
        parts.append(out)
    for key, arr in whole.items():
        np.testing.assert_array_equal(np.concatenate([p[key] for p in parts]), arr)


def test_settings_are_frozen():
    # obs.k = ... used to be accepted and ignored (the packed settings were built once)
    obs = SlidingModeObserver(0.01, 1.4)
    with pytest.raises(AttributeError, match="fixed at construction"):
        obs.k = 2.0
    assert obs.k == 1.4
