"""Verdicts on known truth: skew, steps, quasi-static tests, clipping, settle time, the
policy object, unchecked results and held-out scores (issue 8).

Every plant here is simulated on a grid ten times finer than it is sampled (100 Hz), so
the sampled signals are the continuous solution, not the discretisation under test.
"""

import dataclasses
import functools
import math

import numpy as np
import pytest

from rollid import InputError, RollModel
from rollid.identify import PAPER_WARNING, _disagreements, identify
from rollid.policy import DEFAULT_POLICY, Policy
from rollid.preprocess import detect_saturation, shift
from rollid.record import Record
from rollid.result import MethodResult
from rollid.testing import linear_drive

TRUTH = RollModel(200.0, 12.0, 1.4)   # f_n 2.25 Hz, zeta 0.42, 4.0 deg/g
FS = 100.0


def _fine(ay_fn, duration: float, model: RollModel = TRUTH, oversample: int = 10):
    """t, a_y, φ, φ̇ at FS of ``model`` driven by ``ay_fn(t)``, simulated finer."""
    n = int(round(duration * FS)) + 1
    tf = np.linspace(0.0, duration, (n - 1) * oversample + 1)
    ayf = ay_fn(tf)
    phi, phid = model.simulate(ayf, tf[1] - tf[0])
    s = slice(None, None, oversample)
    return tf[s].copy(), ayf[s].copy(), phi[s].copy(), phid[s].copy()


@pytest.fixture(scope="module")
def drive():
    return linear_drive(TRUTH, fs=FS, duration=40.0)


# -- the policy ---------------------------------------------------------------------

def test_policy_is_one_frozen_validated_object():
    p = Policy()
    assert p == DEFAULT_POLICY
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.max_cv_ratio = 2.0  # type: ignore[misc]
    assert p.replace(max_cv_ratio=0.9).max_cv_ratio == 0.9
    with pytest.raises(ValueError):
        Policy(skew_min=-1.0)
    with pytest.raises(ValueError):
        Policy(gradient_band=(1.0, 0.5))
    d = p.as_dict()
    assert d["skew_min"] == p.skew_min and d["dynamic_band"] == list(p.dynamic_band)


def test_policy_reaches_the_verdict(drive):
    base = identify(drive.t, drive.ay, drive.roll_rate, methods=["rls"])
    assert base.identifiability["identifiable"] == "dynamic"
    assert base.identifiability["policy"] == DEFAULT_POLICY.as_dict()
    # a policy that demands more a_y than the drive has: the same record identifies nothing
    strict = identify(drive.t, drive.ay, drive.roll_rate, methods=["rls"],
                      policy=Policy(min_ay_band_rms=100.0))
    assert strict.identifiability["identifiable"] == "none"
    assert any("100.0" in r for r in strict.identifiability["reasons"])


# -- nothing claimed that was not checked ----------------------------------------------

def test_unchecked_says_unchecked(drive):
    res = identify(drive.t, drive.ay, drive.roll_rate, check=False)
    assert res.identifiability["identifiable"] == "unchecked"
    for r in res:
        assert r.identifiable == "unchecked"


def test_paper_recipe_goes_through_the_check_and_names_its_failure(drive):
    res = identify(drive.t, drive.ay, drive.roll_rate, config="paper", methods=["rls"])
    assert any(n.startswith(PAPER_WARNING) for n in res.notes)
    assert res.identifiability["identifiable"] in ("dynamic", "gradient", "none")
    r = res["rls"]
    assert r.identifiable == res.identifiability["identifiable"]
    # the paper recipe's k is off by tens of percent at 100 Hz: a model accepted as
    # dynamic must still be near the truth, else the check has to refuse it
    if r.valid and r.model_used == "dynamic":
        assert abs(r.model.roll_gradient / TRUTH.roll_gradient - 1) < 0.05


def test_bad_arguments_are_input_errors(drive):
    for kw in ({"methods": ["x"]}, {"config": "fast"}, {"k": -1.0}, {"skew": "soon"},
               {"time_base": "gps"}, {"windows": -2.0}):
        with pytest.raises(InputError):
            identify(drive.t, drive.ay, drive.roll_rate, **kw)


# -- held out means held out -----------------------------------------------------------

def test_held_out_score_is_the_printed_one(drive):
    res = identify(drive.t, drive.ay, drive.roll_rate)
    for r in res:
        assert r.model_used == "dynamic", r.reasons
        held = r.diagnostics["held_out"]
        assert held["n_scored"] >= 1 and held["folds"] == "contiguous blocks"
        # the fold models were fitted without the block they are scored on: they differ
        # from the whole-record model, yet each is near the truth on this clean plant
        fold_k1 = [m["k1_1/s2"] for m in held["fold_models"] if m]
        assert fold_k1 and all(abs(k / TRUTH.k1 - 1) < 0.05 for k in fold_k1)
        assert all(k != r.model.k1 for k in fold_k1)
        assert r.diagnostics["model_choice"]["figures"]["cv_ratio_candidate"] == \
            held["cv_ratio"]
        assert held["cv_ratio"] < DEFAULT_POLICY.max_cv_ratio


# -- skew is looked for by default ------------------------------------------------------

@pytest.mark.parametrize("skew_s", [0.03])
def test_skew_found_and_compensated_on_the_roll_rate(drive, skew_s):
    # roll rate logged skew_s after a_y (CAN latency)
    rr_late = shift(drive.roll_rate, 1 / FS, skew_s)
    res = identify(drive.t, drive.ay, rr_late, roll_angle=drive.roll_angle)
    sk = res.identifiability["preprocessing"]["skew"]
    assert sk["compensated"] and abs(sk["delay_s"] + skew_s) < 0.002
    assert any("skew" in n and "compensated" in n for n in res.notes)
    # outputs stay on a_y's (and the reference's) time stamps
    np.testing.assert_array_equal(res.record.ay, drive.ay)
    np.testing.assert_array_equal(res.record.roll_angle, drive.roll_angle)
    for r in res:
        assert r.valid, r.reasons
        assert abs(r.model.k1 / TRUTH.k1 - 1) < 0.02
        err = np.abs(r.roll_angle_final - drive.roll_angle).max()
        assert err < 0.02 * np.abs(drive.roll_angle).max()
    # --skew 0: nothing compensated, and the damping then carries the skew (k2 + k1·τ)
    off = identify(drive.t, drive.ay, rr_late, methods=["rls"], skew=0)
    assert off.identifiability["preprocessing"]["skew"]["method"] == "off"
    other = identify(drive.t, drive.ay, rr_late, methods=["rls"], time_base="roll_rate")
    np.testing.assert_array_equal(other.record.roll_rate, rr_late)
    moved = other.record.ay - shift(drive.ay, 1 / FS, skew_s)
    assert np.std(moved) < 0.01 * np.std(drive.ay)


def test_small_skew_is_left_alone(drive):
    res = identify(drive.t, drive.ay, drive.roll_rate, methods=["rls"])
    sk = res.identifiability["preprocessing"]["skew"]
    assert not sk["compensated"] and abs(sk["delay_s"]) < DEFAULT_POLICY.skew_min


# -- ISO tests: step steer, steady-state circle, ramp steer -----------------------------

def _smooth_step(t, t0, rise, level):
    x = np.clip((t - t0) / rise, 0.0, 1.0)
    return level * x * x * (3 - 2 * x)


def test_step_steer_with_a_consistent_fit_is_dynamic():
    t, ay, phi, rr = _fine(lambda t: _smooth_step(t, 1.0, 0.3, 4.0), 8.0)
    rng = np.random.default_rng(1)
    res = identify(t, ay + 0.02 * rng.standard_normal(t.size),
                   rr + math.radians(0.05) * rng.standard_normal(t.size), roll_angle=phi)
    v = res.identifiability
    assert v["identifiable"] == "dynamic", v["reasons"]
    f = v["figures"]
    assert abs(f["oe_k1"] / TRUTH.k1 - 1) < 0.03 and abs(f["oe_k2"] / TRUTH.k2 - 1) < 0.05
    for r in res:
        if r.model_used == "dynamic":
            assert abs(r.model.k1 / TRUTH.k1 - 1) < 0.05, r.model


def test_simulated_step_steer_with_aligned_channels_is_dynamic_from_the_full_band_fit():
    # ISO 7401 step on the nonlinear simulator, channels known to be aligned (skew=0):
    # the verdict's band-passed fit loses the step's level (its k/k1 ~10 % off the static
    # gradient, so the record was judged "gradient"); Method 3's full-band fit with rate
    # bias and initial state now judges the one transient.
    from rollid.identify import identify_record
    from rollid.sim import simulate

    run = simulate("compact_car", "step", speed_kmh=80.0, fs=FS, sensor="ideal", seed=500,
                   ay_target=2.0)
    gt = run.meta["ground_truth_fit"]
    truth = RollModel(gt["k1"], gt["k2"], gt["k"])
    # "auto": the band-passed skew estimate (sd ~4 ms) cannot exclude a 10 ms skew, so
    # without the transient fit the dynamics are refused; with it (default) the full-band
    # fit of the transient pins it near 0 and the bound lets it through
    off = identify_record(run.record, methods=("oe",),
                          policy=DEFAULT_POLICY.replace(transient_skew=0))
    assert off.identifiability["identifiable"] == "gradient"
    assert any("skew not pinned down" in r for r in off.identifiability["reasons"])
    for skew in (0, "auto"):
        res = identify_record(run.record, skew=skew, methods=("oe",))
        v = res.identifiability
        assert v["identifiable"] == "dynamic", (skew, v["reasons"])
    assert abs(v["figures"]["transient_skew_s"]) < 0.001
    assert v["figures"]["transient_skew_sd_s"] <= DEFAULT_POLICY.skew_max_sd
    assert v["figures"]["transient_fit"].startswith("oe")
    oe = res["oe"]
    assert oe.model_used == "dynamic"
    for a in ("k1", "k2", "k"):
        assert abs(getattr(oe.model, a) / getattr(truth, a) - 1) < 0.02, (a, oe.model)


def test_step_steer_skew_is_pinned_by_the_full_band_fit_or_the_dynamics_refused():
    # An 8 ms skew on a single step: the band-passed skew estimate (sd ~3 ms) cannot
    # exclude it, so k2 is uncertain by k1·τ/k2 ≈ 20 %.  With the old bound (0.25) the
    # record was judged dynamic with Method 3's k1 9 % off.
    from rollid.identifiability import assess

    t, ay, phi, rr = _fine(lambda t: _smooth_step(t, 1.0, 0.3, 4.0), 8.0)
    rng = np.random.default_rng(1)
    ay = ay + 0.02 * rng.standard_normal(t.size)
    rr = shift(rr, 1.0 / FS, 0.008) + math.radians(0.05) * rng.standard_normal(t.size)
    loose = identify(t, ay, rr, roll_angle=phi, methods=("oe",),
                     policy=DEFAULT_POLICY.replace(max_skew_k2=0.25))
    cand = loose["oe"].diagnostics["candidate_in_record_frame"]
    assert loose["oe"].model_used == "dynamic" and abs(cand.k1 / TRUTH.k1 - 1) > 0.05
    # the calibrated bound refuses the dynamics when nothing pins the skew down ...
    v = assess(Record(t=t, ay=ay, roll_rate=rr, roll_angle=phi), skew_uncertainty=0.015)
    assert v.verdict == "gradient", v.reasons
    assert any("skew not pinned down" in r for r in v.reasons)
    assert abs(v.gradient.value / TRUTH.roll_gradient - 1) < 0.03
    # ... by default the full-band fit of the one transient pins it (a_y 8 ms ahead, i.e.
    # −8 ms behind) and the reasons name it for the user to give; the dynamics stay refused
    dflt = identify(t, ay, rr, roll_angle=phi, methods=("oe",)).identifiability
    assert dflt["identifiable"] == "gradient"
    assert abs(dflt["figures"]["transient_skew_s"] + 0.008) < 0.001
    assert any("give it as the skew" in r for r in dflt["reasons"])
    # ... and with policy.transient_skew_compensate it is compensated and the dynamics
    # identified
    res = identify(t, ay, rr, roll_angle=phi, methods=("oe",),
                   policy=DEFAULT_POLICY.replace(transient_skew_compensate=1))
    sk = res.identifiability["preprocessing"]["skew"]
    assert sk["method"] == "transient fit" and not sk["band_estimate"]["identifiable"]
    assert abs(sk["delay_s"] + 0.008) < 0.001 and sk["std_s"] < 0.001
    assert any("full-band fit of the one transient" in n for n in res.notes)
    assert res.identifiability["identifiable"] == "dynamic"
    assert res["oe"].model_used == "dynamic"
    for a in ("k1", "k2", "k"):
        assert abs(getattr(res["oe"].model, a) / getattr(TRUTH, a) - 1) < 0.02


def test_a_fold_whose_training_stretch_holds_no_transient_is_not_a_held_out_test():
    # A step steer cut in two contiguous halves: the half without the step is a steady
    # corner, a method fitted there has nothing to learn from; scoring it on the step
    # called good models bad (a simulated step with Method 3 0.6 % off was refused).
    from rollid.identifiability import score_held_out

    t, ay, phi, rr = _fine(lambda t: _smooth_step(t, 5.0, 0.3, 4.0), 10.0)
    rec = Record(t=t, ay=ay, roll_rate=rr)
    first, second = t < 4.0, t >= 4.0
    out = score_held_out(rec, [(first, second, TRUTH.with_(k2=3.0 * TRUTH.k2))])
    assert out["n_scored"] == 0 and math.isnan(out["cv_ratio"])
    both = score_held_out(rec, [(np.ones(t.size, bool), second, TRUTH)])
    assert both["n_scored"] == 1 and both["cv_ratio"] < 0.1


def test_one_transient_model_must_agree_with_the_full_band_fit_in_k2_too():
    from rollid.roll_angle import choose_model

    t, ay, phi, rr = _fine(lambda t: _smooth_step(t, 1.0, 0.3, 4.0), 8.0)
    rec = Record(t=t, ay=ay, roll_rate=rr)
    none_scored = {"cv_ratio": math.nan, "r2": math.nan, "n_scored": 0}
    lim = DEFAULT_POLICY.max_transient_disagreement
    near = TRUTH.with_(k2=(1 + 0.5 * lim) * TRUTH.k2)
    off = TRUTH.with_(k2=(1 + 2 * lim) * TRUTH.k2)       # k1 and k/k1 exact: k2 only
    assert choose_model(rec, dynamic=near, reference=TRUTH, held_out=none_scored
                        ).kind == "dynamic"
    c = choose_model(rec, dynamic=off, reference=TRUTH, held_out=none_scored)
    assert c.kind == "gradient" and any("k2" in r for r in c.reasons)


@pytest.mark.parametrize("reference", [True, False])
def test_steady_circle_gives_the_gradient(reference):
    t, ay, phi, rr = _fine(lambda t: _smooth_step(t, 1.0, 2.0, 4.0), 20.0)
    res = identify(t, ay, rr, roll_angle=phi if reference else None)
    v = res.identifiability
    assert v["identifiable"] == "gradient", v["reasons"]
    for r in res:
        assert r.model_used == "gradient"
        assert abs(r.gradient / TRUTH.roll_gradient - 1) < 0.015
        assert np.all(np.isfinite(r.roll_angle_final))


def test_ramp_steer_gives_the_gradient_from_the_integrated_roll_rate():
    bias = math.radians(0.2)
    # ISO 4138 ramp steer: straight for 2 s, then a slow ramp (the gyro bias is taken there)
    t, ay, phi, rr = _fine(lambda t: _smooth_step(t, 2.0, 27.0, 4.0), 30.0)
    res = identify(t, ay, rr + bias)
    v = res.identifiability
    assert v["identifiable"] == "gradient", v["reasons"]
    assert v["figures"]["gradient_source"].startswith("integrated roll rate")
    for r in res:
        assert abs(r.gradient / TRUTH.roll_gradient - 1) < 0.02


@pytest.mark.parametrize("seed", [1, 4])
def test_slow_ramp_steer_takes_the_quasi_static_fit_over_an_unexcited_band_fit(seed):
    # ISO 4138 slow ramp steer on the nonlinear simulator, INS sensors, no reference: the
    # band-passed fit has the narrower interval but almost no a_y in 0.05–1 Hz, so the
    # excitation check refuses it; the verdict used to take it anyway and say "none".
    from rollid.identifiability import _rel_ci, assess, best_gradient
    from rollid.sim import simulate

    run = simulate("midsize_sedan", "ramp_steer", speed_kmh=110.0, fs=FS, sensor="ins",
                   seed=seed, ay_target=4.0)
    rec = run.record.replace(roll_angle=None)
    gt = run.meta["ground_truth_fit"]
    truth = gt["k"] / gt["k1"]
    use, band, qs = best_gradient(rec)
    assert band.ay_rms < DEFAULT_POLICY.min_ay_band_rms and _rel_ci(band) < _rel_ci(qs)
    assert use is qs
    v = assess(rec)
    assert v.verdict == "gradient", v.reasons
    assert abs(v.gradient.value / truth - 1) < 0.02


# -- saturation -----------------------------------------------------------------------

def test_clipped_ay_is_never_valid(drive):
    ay = np.clip(drive.ay, -1.0, 1.0)
    res = identify(drive.t, ay, drive.roll_rate)
    assert res.identifiability["identifiable"] == "none"
    assert any("clipped" in r for r in res.identifiability["reasons"])
    for r in res:
        assert not r.valid and r.model_used == "none" and math.isnan(r.gradient)
        assert any("clipped" in x for x in r.reasons)


def test_clipped_roll_rate_is_found_and_steady_corner_is_not():
    t, ay, phi, rr = _fine(lambda t: _smooth_step(t, 1.0, 2.0, 4.0), 20.0)
    rec = Record(t=t, ay=ay, roll_rate=rr)
    assert not detect_saturation(rec).any           # a_y held by a steady corner
    lim = 0.5 * np.abs(rr).max()
    sat = detect_saturation(rec.replace(roll_rate=np.clip(rr, -lim, lim)))
    assert sat.mask["roll_rate"].any() and not sat.mask["ay"].any()
    assert sat.limits["roll_rate"][1] == pytest.approx(lim)


# -- settle time -----------------------------------------------------------------------

def test_settle_time_means_the_roll_angle_is_right_afterwards(drive):
    rng = np.random.default_rng(3)
    rr = drive.roll_rate + math.radians(0.1) * rng.standard_normal(drive.t.size)
    ay = drive.ay + 0.02 * rng.standard_normal(drive.t.size)
    res = identify(drive.t, ay, rr, roll_angle=drive.roll_angle)
    peak = np.abs(drive.roll_angle).max()
    for r in res:
        assert set(r.settle) == {"k1", "k2", "k", "roll_angle"}
        ts = r.settle_time
        assert math.isfinite(ts) and ts < drive.t[-1]
        late = drive.t >= ts
        # the stated error (5 % of peak, against the final model) plus the final
        # model's own error against the truth
        final_err = np.abs(r.roll_angle_final - drive.roll_angle).max()
        assert np.abs(r.roll_angle - drive.roll_angle)[late].max() <= \
            DEFAULT_POLICY.settle_roll_error * peak + final_err + 1e-12
        for p in ("k1", "k2", "k"):
            h = getattr(r, p)[late]
            fin = getattr(r, p)[-1]
            assert np.all(np.abs(h - fin) <= DEFAULT_POLICY.settle_band * abs(fin))


# -- disagreement is a finding --------------------------------------------------------

def _fake(method: str, model: RollModel) -> MethodResult:
    z = np.zeros(3)
    return MethodResult(method, "default", model, True, ("ok",), z, z, z, z, {}, z, z, z, z,
                        identifiable="dynamic", model_used="dynamic",
                        gradient=model.roll_gradient)


def test_disagreement_between_methods_and_with_the_static_gradient_is_named():
    agree = {"rls": _fake("rls", TRUTH), "smo": _fake("smo", TRUTH.with_(k1=1.01 * TRUTH.k1))}
    assert _disagreements(agree, None, DEFAULT_POLICY) == []
    apart = {"rls": _fake("rls", TRUTH), "smo": _fake("smo", TRUTH.with_(k1=1.2 * TRUTH.k1))}
    w = _disagreements(apart, None, DEFAULT_POLICY)
    assert len(w) == 1 and "rls and smo disagree" in w[0] and "skew" in w[0]

    class Grad:
        value = 1.3 * TRUTH.roll_gradient
        ci95 = (value * 0.99, value * 1.01)
        deg_per_g = 5.0
    w = _disagreements(agree, Grad(), DEFAULT_POLICY)
    assert len(w) == 2 and all("static gradient" in x for x in w)


def test_single_frequency_sine_gives_gain_and_phase_there_not_a_model():
    f0 = 1.0
    t, ay, phi, rr = _fine(lambda t: 3.0 * np.sin(2 * np.pi * f0 * t) * np.clip(t / 2, 0, 1),
                           20.0)
    res = identify(t, ay, rr, roll_angle=phi)
    v = res.identifiability
    assert v["identifiable"] != "dynamic"
    tone = v["figures"]["single_tone"]
    w = 2 * np.pi * f0
    g = TRUTH.k / (TRUTH.k1 - w * w + 1j * w * TRUTH.k2)
    assert tone["f_Hz"] == pytest.approx(f0, rel=0.02)
    assert tone["gain_deg_per_g"] == pytest.approx(np.degrees(abs(g)) * 9.81, rel=0.02)
    assert tone["phase_deg"] == pytest.approx(np.degrees(np.angle(g)), abs=2.0)
    assert any("one frequency" in r for r in v["reasons"])


# -- is the roll linear? ------------------------------------------------------------

@functools.lru_cache(maxsize=4)
def _digressive_drive(knee: float, slope: float, amplitude: float = 3.0, seed: int = 3,
                      duration: float = 40.0, oversample: int = 10):
    """The TRUTH car with dampers whose force rises with slope ``slope`` (of k2) beyond the
    roll rate ``knee`` [rad/s] (a digressive valve), driven by band-limited random a_y,
    RK4 on a grid ten times finer than the 100 Hz samples."""
    rng = np.random.default_rng(seed)
    n = int(round(duration * FS)) + 1
    h = 1.0 / (FS * oversample)
    tf = np.arange((n - 1) * oversample + 1) * h
    import scipy.signal as ss
    sos = ss.butter(2, 2.0, fs=1.0 / h, output="sos")
    w = ss.sosfiltfilt(sos, rng.standard_normal(tf.size))
    ayf = amplitude * w / np.std(w) * np.clip(tf / 2.0, 0, 1)

    k1_, k2_, k_ = TRUTH.k1, TRUTH.k2, TRUTH.k

    def acc(p: float, v: float, u: float) -> float:
        a = abs(v)
        d = a if a < knee else knee + slope * (a - knee)
        return -k1_ * p - k2_ * math.copysign(d, v) + k_ * u

    p = v = 0.0
    phi, rr = np.empty(tf.size), np.empty(tf.size)
    u = ayf.tolist()
    for i in range(tf.size):
        phi[i], rr[i] = p, v
        if i + 1 < tf.size:
            u0, u1 = u[i], u[i + 1]
            um = 0.5 * (u0 + u1)
            a1 = acc(p, v, u0)
            a2 = acc(p + 0.5 * h * v, v + 0.5 * h * a1, um)
            v2 = v + 0.5 * h * a1
            a3 = acc(p + 0.5 * h * v2, v + 0.5 * h * a2, um)
            v3 = v + 0.5 * h * a2
            a4 = acc(p + h * v3, v + h * a3, u1)
            v4 = v + h * a3
            p += h / 6.0 * (v + 2 * v2 + 2 * v3 + v4)
            v += h / 6.0 * (a1 + 2 * a2 + 2 * a3 + a4)
    s = slice(None, None, oversample)
    return Record(t=tf[s].copy(), ay=ayf[s].copy(), roll_rate=rr[s].copy(),
                  roll_angle=phi[s].copy())


def test_damping_nonlinearity_is_zero_on_a_linear_roll_and_large_with_digressive_dampers():
    from rollid.identifiability import damping_nonlinearity

    linear = _digressive_drive(knee=1.0, slope=1.0)          # slope 1: viscous
    assert abs(damping_nonlinearity(linear)) < 0.01
    dig = _digressive_drive(knee=0.15, slope=0.3)
    assert damping_nonlinearity(dig) < -0.1


def test_digressive_dampers_refuse_the_dynamics_and_say_why():
    from rollid.identifiability import assess

    pol = DEFAULT_POLICY
    assert assess(_digressive_drive(knee=1.0, slope=1.0)).verdict == "dynamic"
    v = assess(_digressive_drive(knee=0.15, slope=0.3))
    assert v.figures["damping_nonlinearity"] < -pol.max_damping_nonlinearity
    assert v.verdict != "dynamic"
    assert any("damping is not linear" in r for r in v.reasons)
    # the same drive with the rule off: the check is what refuses it
    off = assess(_digressive_drive(knee=0.15, slope=0.3),
                 policy=pol.replace(max_damping_nonlinearity=1.0))
    assert off.verdict == "dynamic"


def test_the_transient_skew_fit_bounds_the_skew_only_where_it_pins_it():
    # a step with aligned channels; the band-passed estimate leaves 15 ms possible (the
    # bound refuses the dynamics). The full-band fit's answer is used only with sd ≤
    # policy.skew_max_sd: a claimed 0 ± 3 ms is not a bound (a noisy one-period sine
    # claimed +0.4 ± 3.4 ms against a true −10 ms).
    from rollid.identifiability import assess

    t, ay, phi, rr = _fine(lambda t: _smooth_step(t, 1.0, 0.3, 4.0), 8.0)
    rec = Record(t=t, ay=ay, roll_rate=rr, roll_angle=phi)
    pinned = assess(rec, skew_uncertainty=0.015, transient_skew=lambda: (0.0, 0.0005))
    assert pinned.verdict == "dynamic", pinned.reasons
    loose = assess(rec, skew_uncertainty=0.015, transient_skew=lambda: (0.0, 0.003))
    assert loose.verdict == "gradient"
    assert any("skew not pinned down" in r for r in loose.reasons)
