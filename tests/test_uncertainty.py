"""Intervals of every method on known truth: the coloured-noise covariance, the online
methods' regressions rebuilt exactly, and a short coverage run (the full one is
``benchmarks/interval_coverage.py``)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
import scipy.signal
import scipy.stats

from rollid.estimators.observer import SlidingModeObserver
from rollid.estimators.oe import OutputError
from rollid.estimators.rls import RecursiveLeastSquares
from rollid.identify import identify_record
from rollid.model import RollModel
from rollid.record import Record
from rollid.testing import linear_drive
from rollid.uncertainty import (
    intervals,
    spectral_meat,
    spectral_meat_blocks,
    spectral_meat_cross_blocks,
)

TRUE = RollModel(k1=120.0, k2=7.5, k=0.95)


def _noisy(d, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    rr = d.roll_rate + math.radians(0.1) * rng.standard_normal(d.t.size)
    ay = d.ay + 0.02 * rng.standard_normal(d.t.size)
    return ay, rr


@pytest.fixture(scope="module")
def drive():
    # simulated 10× finer than sampled: the samples are the continuous solution
    return linear_drive(TRUE, fs=100.0, duration=40.0)


def test_spectral_meat_is_the_toeplitz_covariance_on_average():
    rng = np.random.default_rng(11)
    n, dt = 1500, 0.01
    t = np.arange(n) * dt
    x = np.column_stack([np.sin(2 * np.pi * 1.3 * t) * np.exp(-((t - 7) / 3) ** 2),
                         np.cos(2 * np.pi * 0.7 * t)])
    # white: σ²·XᵀX
    white = np.mean([spectral_meat(x, 2.0 * rng.standard_normal(n), dt) for _ in range(300)],
                    axis=0)
    np.testing.assert_allclose(np.diag(white), 4.0 * np.diag(x.T @ x), rtol=0.06)
    # AR(1), ρ = 0.9: Xᵀ·Σ·X with the exact Toeplitz Σ (the white bound is 19× smaller)
    a = 0.9
    sig = scipy.linalg.toeplitz(a ** np.arange(n) / (1 - a * a))
    ar = np.mean([spectral_meat(x, scipy.signal.lfilter(
        [1.0], [1.0, -a], rng.standard_normal(n + 200))[200:], dt) for _ in range(300)], axis=0)
    np.testing.assert_allclose(np.diag(ar), np.diag(x.T @ sig @ x), rtol=0.08)


def test_spectral_cross_meat_is_the_cross_covariance_on_average():
    rng = np.random.default_rng(12)
    n, dt, q, a = 1500, 0.01, 5, 0.9
    t = np.arange(n) * dt
    x = np.column_stack([np.sin(2 * np.pi * 1.3 * t) * np.exp(-((t - 7) / 3) ** 2),
                         np.cos(2 * np.pi * 0.7 * t)])
    # a second fit at 1/q of the rate: its regressor and residual in place, zeros between
    slow = np.arange(n) % q == 0
    xb = np.where(slow, np.sin(2 * np.pi * 1.2 * t + 0.3) * np.exp(-((t - 7) / 3) ** 2)
                  + np.cos(2 * np.pi * 0.6 * t), 0.0)[:, None]
    # ε = e/2 + white: cov(ε_j, e_i) = γ_e(i − j)/2, γ_e the AR(1)'s
    exact = 0.5 * x.T @ scipy.linalg.toeplitz(a ** np.arange(n) / (1 - a * a)) @ xb
    est = []
    for _ in range(200):
        e = scipy.signal.lfilter([1.0], [1.0, -a], rng.standard_normal(n + 200))[200:]
        eps = 0.5 * e + rng.standard_normal(n)
        eb = np.where(slow, e, 0.0)
        est.append(spectral_meat_cross_blocks(lambda i, j, r=eps: (x[i:j], r[i:j]),
                                              lambda i, j, r=eb: (xb[i:j], r[i:j]),
                                              n, 2, 1, dt, n, int(slow.sum()))[1])
    np.testing.assert_allclose(np.mean(est, axis=0), exact, rtol=0.1)
    # its first part is the fit's own meat, to the last bit; of a fit with itself the
    # cross term is that meat too (one segment and several)
    for seg in (64.0, 4.0):
        def blk(i, j, e=eps):
            return x[i:j], e[i:j]
        own, cross = spectral_meat_cross_blocks(blk, blk, n, 2, 2, dt, n, n, segment_s=seg)
        assert np.array_equal(own, spectral_meat_blocks(blk, n, 2, dt, segment_s=seg))
        np.testing.assert_allclose(cross, own, rtol=1e-9)


@pytest.mark.parametrize("paper", [False, True])
def test_rls_regression_rebuilt_reproduces_the_kernels_theta_and_p(drive, paper):
    ay, rr = _noisy(drive, 1)
    est = RecursiveLeastSquares.paper(0.01) if paper else RecursiveLeastSquares(0.01)
    out, st = est.run(ay, rr)
    idx, psi, y = est.regression(ay, rr)
    upd = out.updated[idx] & np.all(np.isfinite(psi), axis=1)
    assert upd.sum() > 0.5 * idx.size
    lam = np.where(upd, out.forgetting[idx], 1.0)
    w = np.where(upd, np.exp(np.concatenate([np.cumsum(np.log(lam)[::-1])[::-1][1:], [0]])),
                 0.0)
    ps = np.where(upd[:, None], psi, 0.0)
    h = (ps * w[:, None]).T @ ps
    theta = np.linalg.solve(h, (ps * w[:, None]).T @ np.where(upd, y, 0.0))
    # the prior P0 = 1e6·I is all that separates them
    np.testing.assert_allclose(theta, est.theta(st) * np.r_[1, 1, [est.V_SCALE / est.Y_SCALE]
                                                            * (est.n_parameters - 2)],
                               rtol=1e-4, atol=1e-7)
    np.testing.assert_allclose(np.linalg.inv(h), est.covariance(st), rtol=1e-3,
                               atol=1e-4 * np.abs(est.covariance(st)).max())


@pytest.mark.parametrize("forgetting", [1.0, 0.999])
def test_observer_regression_rebuilt_reproduces_its_estimate(drive, forgetting):
    ay, rr = _noisy(drive, 2)
    obs = SlidingModeObserver(0.01, TRUE.k, forgetting=forgetting)
    out = obs.run(ay, rr)
    om = math.sqrt(obs.k1_nominal)
    ok = out["excited"] > 0.5
    phi = np.column_stack([out["z1_reg"], out["z2_reg"] / om])[ok]
    n_after = np.concatenate([np.cumsum(ok[::-1])[::-1][1:], [0]])[ok]
    w = forgetting ** n_after
    theta = np.linalg.solve((phi * w[:, None]).T @ phi,
                            (phi * w[:, None]).T @ -out["injection"][ok])
    assert theta[0] + obs.k1_nominal == pytest.approx(out["k1"][-1], rel=1e-7)
    assert theta[1] / om + obs.k2_nominal == pytest.approx(out["k2"][-1], rel=1e-7)
    cov, diag = obs.estimate_covariance(ay, rr, out, k_var=1e-6)
    # k's variance reaches k2 almost one to one in relative terms (the regression explains
    # k·v with it), and k's own row is k's
    assert cov[2, 2] == 1e-6 and diag["dk1k2_dk"][1] > 0
    assert np.all(np.linalg.eigvalsh(cov) > 0)
    none, _ = SlidingModeObserver(0.01, TRUE.k, solver="delayed").estimate_covariance(
        ay, rr, SlidingModeObserver(0.01, TRUE.k, solver="delayed").run(ay, rr))
    assert np.all(np.isnan(none))


def test_intervals_of_every_method_cover_the_truth(drive):
    # 20 noise seeds (not those of the benchmark), roll-rate and a_y noise: each nominal
    # 95 % interval of k1, k2, k must cover the truth in ≥ 16 of 20 (binomial at 95 %:
    # P(≤ 15) = 0.3 %; at 80 %, P(≥ 16) = 63 %: a weak test, the benchmark is the strong
    # one) and the reported sd must be within [0.6, 1.6] of the spread over the 20 runs
    runs = range(500, 520)
    names = ("k1", "k2", "k")
    hits = {m: dict.fromkeys(names, 0) for m in ("oe", "rls", "smo")}
    vals = {m: {n: [] for n in names} for m in hits}
    sds = {m: {n: [] for n in names} for m in hits}
    for seed in runs:
        ay, rr = _noisy(drive, seed)
        res = identify_record(Record(t=drive.t, ay=ay, roll_rate=rr, source="linear"),
                              check=False, skew=None)
        for m in hits:
            r = res[m]
            assert r.valid, (m, seed, r.reasons)
            u = r.uncertainty
            for n in names:
                lo, hi = u[f"{n}_ci95"]
                hits[m][n] += lo <= getattr(TRUE, n) <= hi
                vals[m][n].append(getattr(r.model, n))
                sds[m][n].append(u["sd"][n])
    assert scipy.stats.binom.cdf(15, 20, 0.95) < 0.003
    for m in hits:
        for n in names:
            ratio = np.mean(sds[m][n]) / np.std(vals[m][n], ddof=1)
            assert hits[m][n] >= 16 and 0.6 <= ratio <= 1.6, (m, n, hits[m][n], ratio)


def test_online_intervals_use_the_one_definition(drive):
    ay, rr = _noisy(drive, 3)
    res = identify_record(Record(t=drive.t, ay=ay, roll_rate=rr, source="linear"),
                          check=False, skew=None)
    for m in ("rls", "smo"):
        r = res[m]
        assert r.uncertainty["basis"]
        # the figures' intervals are the delta method of the (k1, k2, k) covariance
        cov = np.diag([r.uncertainty["sd"][n] ** 2 for n in ("k1", "k2", "k")])
        # ... widened by the bootstrap bias the method reports
        bias = r.diagnostics["covariance"]["bias"]
        assert bias is not None and r.uncertainty["bias"]["k1"] == pytest.approx(bias[0])
        again = intervals(r.model, cov, bias=np.array(bias))
        for n in ("k1", "k2", "k"):
            assert again[f"{n}_ci95"] == pytest.approx(r.uncertainty[f"{n}_ci95"])
    # smo's k is Method 1's: the same interval
    assert res["smo"].uncertainty["k_ci95"] == pytest.approx(res["rls"].uncertainty["k_ci95"])


def test_oe_smoothing_must_be_positive():
    with pytest.raises(ValueError, match="smooth_hz"):
        OutputError(smooth_hz=0.0)


def test_model_error_is_named_where_the_car_is_not_linear(drive):
    # the simulated car at 4 m/s² is not its small-signal model: with the fit's low-pass
    # at the roll band (5 Hz) the oe residual is correlated with a_y and the result says
    # the intervals do not cover that; the linear plant with noise is not flagged.  (With
    # the default low-pass "auto", 16 Hz on this drive, the test has far less power: see
    # docs/oe.md.)
    from rollid.sim import simulate

    run = simulate(vehicle="midsize_sedan", manoeuvre="paper", speed_kmh=80.0, fs=100.0,
                   sensor="mems", seed=3, ay_target=4.0)
    r = identify_record(run.record, methods=("oe",), check=False,
                        oe={"lowpass_hz": 5.0})["oe"]
    assert r.valid and r.diagnostics["input_correlation"]["p"] < 1e-6
    assert any("correlated with a_y" in x for x in r.reasons)
    ay, rr = _noisy(drive, 4)
    r = identify_record(Record(t=drive.t, ay=ay, roll_rate=rr, source="linear"),
                        methods=("oe",), check=False)["oe"]
    assert r.diagnostics["input_correlation"]["p"] > 0.01 and r.reasons == ("ok",)


def test_interval_with_a_bias_holds_the_estimate_and_its_correction():
    m = RollModel(120.0, 7.5, 0.95)
    cov = np.diag([1.0, 0.01, 1e-4])
    plain = intervals(m, cov)
    wide = intervals(m, cov, bias=np.array([2.0, -0.1, 0.0]))
    lo, hi = plain["k1_ci95"]
    # k1 biased high by 2: the interval reaches 2 lower, its upper end stays
    assert wide["k1_ci95"] == pytest.approx([lo - 2.0, hi])
    assert wide["k2_ci95"] == pytest.approx([plain["k2_ci95"][0], plain["k2_ci95"][1] + 0.1])
    assert wide["k_ci95"] == pytest.approx(plain["k_ci95"])
    assert wide["bias"]["k1"] == pytest.approx(2.0) and wide["sd"] == plain["sd"]


def test_bootstrap_bias_predicts_the_errors_in_variables_bias_of_oe(drive):
    # a_y noise 0.3 m/s² (15× the benchmark's) biases the output-error fit's k low
    # (errors in variables); the bootstrap bias, from one record each, predicts the
    # mean error over the runs
    errs, preds = [], []
    for seed in range(600, 616):
        rng = np.random.default_rng(seed)
        rr = drive.roll_rate + math.radians(0.1) * rng.standard_normal(drive.t.size)
        ay = drive.ay + 0.3 * rng.standard_normal(drive.t.size)
        r = identify_record(Record(t=drive.t, ay=ay, roll_rate=rr, source="linear"),
                            methods=("oe",), check=False)["oe"]
        errs.append(r.model.k - TRUE.k)
        preds.append(r.diagnostics["bias"][2])
    se = np.std(errs, ddof=1) / math.sqrt(len(errs))
    assert np.mean(preds) < -2 * se                               # a real bias, low, …
    assert abs(np.mean(errs) - np.mean(preds)) < 2.5 * se          # … and predicted


def test_coloured_residual_widens_the_rls_interval_by_its_bias(drive):
    # a roll-rate disturbance low-passed at 1 Hz (in the roll band) biases the equation
    # error of Method 1 (k1 low); the bootstrap, whose roll-rate noise has the record's
    # own residual spectrum, predicts that bias from each record and widens the interval
    # by it.  With the white sensor noise alone the same bootstrap widens little.  (A
    # bootstrap with white roll-rate noise at the floor predicts ~0 here and fails.)
    b, a = scipy.signal.butter(2, 1.0, fs=100.0)
    out = {}
    for coloured in (False, True):
        errs, preds, widen = [], [], []
        for seed in range(700, 712):
            ay, rr = _noisy(drive, seed)
            if coloured:
                rng = np.random.default_rng(seed + 1)
                c = scipy.signal.lfilter(b, a, rng.standard_normal(drive.t.size + 500))[500:]
                rr = rr + math.radians(0.3) * c / np.std(c)
            r = identify_record(Record(t=drive.t, ay=ay, roll_rate=rr, source="linear"),
                                methods=("rls",), check=False)["rls"]
            u = r.uncertainty
            errs.append(r.model.k1 - TRUE.k1)
            preds.append(r.diagnostics["covariance"]["bias"][0])
            widen.append(abs(u["bias"]["k1"]) / u["sd"]["k1"])
            lo, hi = u["k1_ci95"]
            # the interval reaches the estimate less its bias, plus 1.96 sd
            assert lo == pytest.approx(min(r.model.k1, r.model.k1 - preds[-1])
                                       - 1.959964 * u["sd"]["k1"], rel=1e-9)
        out[coloured] = errs, preds, widen
    errs, preds, widen = out[True]
    se = np.std(errs, ddof=1) / math.sqrt(len(errs))
    assert np.mean(errs) < -4 * se                                 # a real bias, low, …
    assert abs(np.mean(errs) - np.mean(preds)) < 2.5 * se          # … predicted, …
    assert np.mean(widen) > 1.5 > 3 * np.mean(out[False][2])       # … widening by > 1.5 sd


def test_bootstrap_draws_shared_between_methods_give_the_same_bias(drive):
    # Method 2's bootstrap reuses Method 1's input and noise draws on the same record
    # (identify._run_rls -> _run_smo): the same numbers as its own draws
    from rollid.identify import _bootstrap_bias, _rls_fit

    ay, rr = _noisy(drive, 5)
    rec = Record(drive.t, ay, rr)

    def fit(a, r):
        return _rls_fit(rec.dt, "default", {}, a, r)

    alone = _bootstrap_bias(rec, TRUE, fit)
    shared: dict = {}
    other = _bootstrap_bias(rec, RollModel(k1=110.0, k2=7.0, k=0.9), fit, shared=shared)
    assert shared["record"] is rec and other is not None
    again = _bootstrap_bias(rec, TRUE, fit, shared=shared)
    assert alone is not None and again == alone
