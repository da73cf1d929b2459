import math
import pickle

import numpy as np
import pytest

from rollid import InputError, RollModel
from rollid.identify import identify
from rollid.testing import linear_drive

LIGHT = RollModel(200.0, 12.0, 1.4)
REAL = RollModel(40.0, 20.0, 0.5)


@pytest.fixture(scope="module", params=[(LIGHT, 100.0), (LIGHT, 1000.0), (REAL, 100.0),
                                        (REAL, 1000.0)],
                ids=["light-100Hz", "light-1kHz", "real-100Hz", "real-1kHz"])
def case(request):
    truth, fs = request.param
    d = linear_drive(truth, fs=fs)
    return d, identify(d.t, d.ay, d.roll_rate, roll_angle=d.roll_angle)


@pytest.mark.parametrize("method", ["rls", "smo"])
def test_default_methods_recover_the_plant(case, method):
    d, res = case
    r = res[method]
    assert r.valid, r.reasons
    got = np.array([r.model.k1, r.model.k2, r.model.k])
    want = np.array([d.model.k1, d.model.k2, d.model.k])
    np.testing.assert_allclose(got, want, rtol=0.01)
    assert np.isfinite(r.settle_time) and r.settle_time < 60
    peak = np.abs(d.roll_angle).max()
    late = d.t > r.settle_time + 2.0
    assert np.abs(d.roll_angle - r.roll_angle)[late].max() < 0.01 * peak
    assert np.abs(d.roll_angle - r.roll_angle_final).max() < 0.01 * peak
    assert np.abs(d.roll_angle - r.roll_angle_fused)[late].max() < 0.01 * peak
    err = r.errors(d.roll_angle, d.roll_rate)
    assert err.max_phi_pct < 1.0


def test_histories_and_series_have_the_record_length(case):
    d, res = case
    for r in res:
        for arr in (r.k1, r.k2, r.k, r.roll_angle, r.roll_rate, r.roll_angle_final):
            assert arr.shape == d.t.shape


def test_result_pickles(case):
    _, res = case
    back = pickle.loads(pickle.dumps(res))
    assert back["rls"].model == res["rls"].model
    np.testing.assert_array_equal(back["smo"].k1, res["smo"].k1)


def test_observer_with_user_k():
    d = linear_drive(LIGHT, fs=100.0)
    res = identify(d.t, d.ay, d.roll_rate, methods=["smo"], k=LIGHT.k)
    assert list(res.methods) == ["smo"]
    r = res["smo"]
    assert r.diagnostics["k_source"] == "user"
    np.testing.assert_allclose([r.model.k1, r.model.k2], [LIGHT.k1, LIGHT.k2], rtol=0.01)


def test_paper_configuration_runs_and_is_reported():
    # SPEC §7: the literal recipes are not accurate at 100 Hz; the result must say "paper"
    # and show it. Measured: RLS k1 +40.9 %, k2 −38.6 %; both paper models are rejected by
    # the check with the reason named, the roll angle falls back to the gradient.
    d = linear_drive(LIGHT, fs=100.0)
    res = identify(d.t, d.ay, d.roll_rate, config="paper")
    assert list(res.methods)[:2] == ["rls", "smo"]
    assert all(r.config == "paper" for r in res)
    rls = res["rls"]
    m = rls.diagnostics["rejected_model"]
    assert m.k1 / LIGHT.k1 - 1 > 0.2 and m.k2 / LIGHT.k2 - 1 < -0.2
    for name in ("rls", "smo"):
        r = res[name]
        assert not r.valid and r.model_used != "dynamic"
        assert any("dynamic model not used" in x for x in r.reasons)

def test_constant_lateral_acceleration_is_refused():
    t = np.arange(2000) * 0.01
    with pytest.raises(InputError, match="no lateral excitation"):
        identify(t, np.full(t.size, 2.0), np.zeros(t.size), source="flat.csv")


def test_constant_roll_rate_is_refused():
    t = np.arange(2000) * 0.01
    with pytest.raises(InputError, match="roll rate is constant"):
        identify(t, np.sin(t), np.zeros(t.size))


@pytest.mark.parametrize("kwargs, message", [({"methods": ["kalman"]}, "unknown method"),
                                             ({"config": "fast"}, "unknown config"),
                                             ({"k": -1.0}, "positive")])
def test_bad_settings(kwargs, message):
    d = linear_drive(LIGHT, fs=100.0, duration=20.0)
    with pytest.raises(ValueError, match=message):
        identify(d.t, d.ay, d.roll_rate, **kwargs)


def test_online_verdict_per_window_follows_the_excitation():
    d = linear_drive(LIGHT, fs=100.0, duration=60.0, straight=40.0)
    res = identify(d.t, d.ay, d.roll_rate, methods=["rls"], windows=20.0)
    wins = res.identifiability["windows"]
    assert [w["t_start_s"] for w in wins][:3] == [0.0, 10.0, 20.0]
    assert any(w["identifiable"] == "dynamic" for w in wins if w["t_end_s"] <= 60.0)
    assert wins[-1]["t_start_s"] >= 70.0 and wins[-1]["identifiable"] == "none"


def test_a_single_frequency_gives_no_dynamic_model_even_if_one_fits():
    # A 0.8 Hz sine: gain and phase at one frequency, two numbers for three unknowns.
    t = np.arange(0, 40, 0.01)
    ay = 3.0 * np.sin(2 * np.pi * 0.8 * t) * np.clip(t / 2, 0, 1)
    phi, p = LIGHT.simulate(ay, 0.01)
    res = identify(t, ay, p, roll_angle=phi)
    assert res.identifiability["identifiable"] != "dynamic"
    for r in res:
        assert r.model is None and r.model_used != "dynamic"
        assert any("not used" in x for x in r.reasons)
    # and at 0.8 Hz the roll of this 2.25 Hz plant is not static either: no gradient
    assert res.identifiability["identifiable"] == "none"
    assert any("near the roll eigenfrequency" in x for x in res.identifiability["reasons"])


def test_short_record_roll_rate_is_not_debiased_by_its_mean():
    # 8 s that end rolled: the mean roll rate is the roll change, not a sensor bias
    d = linear_drive(LIGHT, fs=100.0, duration=8.0)
    res = identify(d.t, d.ay, d.roll_rate + math.radians(0.2), methods=["rls"], check=False)
    assert any("too short to take a roll-rate bias" in n for n in res.notes)
    np.testing.assert_allclose(res.record.roll_rate, d.roll_rate + math.radians(0.2))


def test_estimators_and_their_states_pickle_mid_stream():
    # what a Dask worker or a car's process restart needs: settings and state as values
    from rollid.estimators.observer import SlidingModeObserver
    from rollid.estimators.rls import RecursiveLeastSquares

    d = linear_drive(LIGHT, fs=100.0, duration=30.0)
    for est in (RecursiveLeastSquares(0.01), SlidingModeObserver(0.01, LIGHT.k)):
        whole, _ = est.process(d.ay, d.roll_rate, est.initial_state())
        first, state = est.process(d.ay[:1000], d.roll_rate[:1000], est.initial_state())
        est2, state2 = pickle.loads(pickle.dumps((est, state)))
        rest, _ = est2.process(d.ay[1000:], d.roll_rate[1000:], state2)
        k1 = lambda o: o["k1"] if isinstance(o, dict) else o.k1  # noqa: E731
        np.testing.assert_array_equal(np.concatenate([k1(first), k1(rest)]), k1(whole))


def test_a_method_without_a_model_never_reports_a_dynamic_one():
    # well excited, but Method 1 is forced to fail (no update: the gate never opens)
    d = linear_drive(LIGHT, fs=100.0)
    # (Method 3 does not depend on Method 1: it is left out here)
    res = identify(d.t, d.ay, d.roll_rate, methods=("rls", "smo"), rls={"gate_roll_rate": 10.0})
    assert res.identifiability["identifiable"] == "dynamic"
    for r in res:
        assert r.model is None and r.model_used != "dynamic"


def test_the_model_choice_scores_the_verdicts_cross_validation_and_nothing_else():
    # _Check keeps assess's cross-validation for the model choice: it must be what the
    # choice would compute itself on the check's view and fold fits
    from rollid import identifiability as idf
    from rollid.identify import _Check
    from rollid.record import Record

    d = linear_drive(LIGHT, fs=100.0)
    chk = _Check(Record(t=d.t, ay=d.ay, roll_rate=d.roll_rate))
    assert chk.verdict.verdict == "dynamic"
    assert chk._cv is not None and chk._cv["n_scored"] == 2
    fresh = idf.cross_validate(chk.view, fit_dynamic=chk._fit_fold, policy=chk.policy)
    assert fresh["cv_ratio"] == chk._cv["cv_ratio"] == chk.verdict.figures["cv_ratio"]
    assert fresh["fold_models"] == chk._cv["fold_models"]
    assert fresh["fold_energy"] == chk._cv["fold_energy"]
    assert fresh["cv_r2_static"] == chk._cv["cv_r2_static"]
