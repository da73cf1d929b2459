"""Method 3 (output-error fit) on known truth: exact Jacobian, parameters, nuisances,
intervals, and the hook into identify_record / the CLI."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import scipy.signal

from rollid.estimators.oe import OutputError, decimated_view, foh_derivatives, hac_covariance
from rollid.identify import identify, identify_record
from rollid.lti import foh_coefficients
from rollid.model import RollModel
from rollid.offline import fit_record
from rollid.record import Record
from rollid.testing import linear_drive
from rollid.uncertainty import CI_KEYS, intervals

TRUE = RollModel(k1=120.0, k2=7.5, k=0.95)


@pytest.fixture(scope="module")
def drive():
    # simulated 10× finer than sampled: the samples are the continuous solution
    return linear_drive(TRUE, fs=100.0, duration=40.0)


def test_foh_derivatives_match_the_closed_form_and_its_differences():
    for k1, k2, k, h in ((120.0, 7.5, 0.95, 0.01), (30.0, 40.0, 0.5, 0.005)):
        c, dc = foh_derivatives(k1, k2, k, h)
        ref = np.empty(8)
        foh_coefficients(k1, k2, k, h, ref)
        np.testing.assert_allclose(c, ref, rtol=1e-10, atol=1e-14)
        # Γ0, Γ1 are linear in k, Φ does not depend on it
        np.testing.assert_allclose(dc[2], np.r_[np.zeros(4), c[4:] / k], rtol=1e-12)
        for j in (0, 1):
            th = np.array([k1, k2, k])
            e = 1e-5 * th[j]
            tp, tm = th.copy(), th.copy()
            tp[j] += e
            tm[j] -= e
            num = (foh_derivatives(*tp, h)[0] - foh_derivatives(*tm, h)[0]) / (2 * e)
            np.testing.assert_allclose(dc[j], num, rtol=1e-6,
                                       atol=1e-9 * np.max(np.abs(dc[j])))


@pytest.mark.parametrize("skew", [False, True])
def test_jacobian_is_the_derivative_of_the_residuals(drive, skew):
    prob = OutputError(skew=skew).problem([(drive.ay, drive.roll_rate + 0.003, 0.01, None)])
    p = np.array([math.log(100.0), math.log(6.0), 0.8, 0.001, 0.01, -0.02]
                 + ([0.004] if skew else []))
    jac = prob.jacobian(p)
    num = np.empty_like(jac)
    for i in range(p.size):
        e = 1e-6 * max(1.0, abs(p[i]))
        pp, pm = p.copy(), p.copy()
        pp[i] += e
        pm[i] -= e
        num[:, i] = (prob.residuals(pp) - prob.residuals(pm)) / (2 * e)
    scale = np.max(np.abs(num), axis=0)
    assert np.all(np.max(np.abs(jac - num), axis=0) <= 1e-5 * scale)


@pytest.mark.parametrize("skew, initial_state", [(False, True), (True, True), (False, False)])
def test_normal_equations_are_the_derivative_of_the_cost(drive, skew, initial_state):
    # the compressed form the fit runs on: its gradient Jᵀr against finite differences of
    # its own cost ½|r|², its JᵀJ and projected rows against the n-row Jacobian; two
    # segments with their own weights (a mask, a scale) and nuisances
    n = drive.ay.size
    mask = np.ones(n, bool)
    mask[n // 3: n // 2] = False
    est = OutputError(skew=skew, initial_state=initial_state)
    prob = est.problem([(drive.ay[:n // 2 + 50], drive.roll_rate[:n // 2 + 50] + 0.003, 0.01,
                         mask[:n // 2 + 50]),
                        (drive.ay[n // 2:], drive.roll_rate[n // 2:], 0.01, None)])
    prob.scale = np.array([1.0, 2.5])
    q = [0.001] + ([0.01, -0.02] if initial_state else []) + ([0.004] if skew else [])
    p = np.array([math.log(100.0), math.log(6.0), 0.8] + q + [-0.002, *q[1:]])
    gram, grad, rr, per = prob.normal_equations(p)
    for i in range(p.size):
        e = 1e-6 * max(1.0, abs(p[i]))
        pp, pm = p.copy(), p.copy()
        pp[i] += e
        pm[i] -= e
        num = (prob.normal_equations(pp)[2] - prob.normal_equations(pm)[2]) / (4 * e)
        assert grad[i] == pytest.approx(num, rel=1e-5, abs=1e-9 * np.max(np.abs(grad)))
    r, jac = prob.residuals(p), prob.jacobian(p)
    np.testing.assert_allclose(gram, jac.T @ jac, rtol=1e-10, atol=1e-12 * np.max(gram))
    assert rr == pytest.approx(float(r @ r), rel=1e-12)
    proj = np.random.default_rng(0).standard_normal((p.size, 2))
    rows = [prob.rows(p, s, proj) for s in range(2)]
    np.testing.assert_allclose(np.concatenate([a for a, _ in rows]), r, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(np.vstack([b for _, b in rows]), jac @ proj, rtol=1e-9,
                               atol=1e-12 * np.max(np.abs(jac @ proj)))
    # the compressed (p + 1)-row problem: same cost, gradient and Gauss-Newton matrix
    f, jc = prob.compressed(p)
    assert float(f @ f) == pytest.approx(rr, rel=1e-10)
    np.testing.assert_allclose(jc.T @ f, grad, rtol=1e-8, atol=1e-10 * np.max(np.abs(grad)))
    np.testing.assert_allclose(jc.T @ jc, gram, rtol=1e-8, atol=1e-10 * np.max(gram))


def test_start_profile_matches_the_linear_least_squares(drive):
    # the start's variable projection (normal equations in one pass) against lstsq on the
    # explicit regressors: forced response, bias, free responses
    from rollid.estimators._kernels.oe import free_forced
    from rollid.lti import foh_prefilter

    prob = OutputError().problem([(drive.ay, drive.roll_rate + 0.002, 0.01, None)])
    seg = prob.segments[0]
    k1, k2 = 90.0, 9.0
    cost, p = prob.profile(k1, k2)
    c = np.empty(8)
    foh_coefficients(k1, k2, 1.0, 0.01, c)
    ff = free_forced(c, foh_prefilter(seg.u), np.zeros(2))
    a = np.column_stack([ff[:, 0], np.ones(seg.u.size), ff[:, 1], ff[:, 2]]) * seg.w[:, None]
    coef, res, *_ = np.linalg.lstsq(a, seg.y * seg.w, rcond=None)
    np.testing.assert_allclose(p[2:], coef, rtol=1e-7)
    assert cost == pytest.approx(0.5 * float(res[0]), rel=1e-6)


@pytest.mark.parametrize("initial_state", [True, False])
def test_grid_profiles_in_one_pass_are_each_models_own(drive, initial_state):
    # the start grid's models side by side in one pass: each gets the numbers of a pass
    # of its own (bit for bit), whatever the other models (fast-decaying free responses
    # that reach exact zeros early next to slow ones that never do, a weighted mask)
    est = OutputError(initial_state=initial_state)
    mask = np.ones(drive.ay.size, bool)
    mask[800:1500] = False
    prob = est.problem([(drive.ay, drive.roll_rate + 0.002, 0.01, mask)])
    pairs = [((2 * math.pi * f) ** 2, 2 * z * 2 * math.pi * f)
             for f in (0.4, 1.7, 5.0) for z in (0.1, 0.45, 1.1)]
    together = prob.profiles(pairs)
    for (k1, k2), (cost, p) in zip(pairs, together, strict=True):
        alone, p1 = prob.profile(k1, k2)
        assert cost == alone
        np.testing.assert_array_equal(p, p1)
    assert len({c for c, _ in together}) == len(pairs)


@pytest.mark.parametrize("skew, initial_state", [(False, True), (True, True), (False, False)])
def test_residual_alone_is_the_rows_residual(drive, skew, initial_state):
    # a fit whose covariance is not wanted takes its residual from one simulation: the
    # same numbers as the pass with the sensitivities gives
    est = OutputError(skew=skew, initial_state=initial_state)
    mask = np.ones(drive.ay.size, bool)
    mask[500:900] = False
    prob = est.problem([(drive.ay, drive.roll_rate + 0.001, 0.01, mask),
                        (drive.ay[::-1].copy(), drive.roll_rate[::-1].copy(), 0.01, None)])
    prob.scale = np.array([2.0, 0.5])
    p = est._start(prob, TRUE, search=False)
    p[3] += 0.01
    for s in (0, 1):
        np.testing.assert_array_equal(prob.residual(p, s),
                                      prob.rows(p, s, np.zeros((p.size, 0)))[0])


def test_noise_free_fit_recovers_the_plant(drive):
    fit = OutputError().fit(drive.ay, drive.roll_rate, 0.01)
    assert fit.success
    for name in ("k1", "k2", "k"):
        assert getattr(fit.model, name) == pytest.approx(getattr(TRUE, name), rel=2e-4)


def test_input_correction_removes_the_interpolation_error(drive):
    # Without the pre-filter the FOH step low-passes a_y by sinc²: k comes out ~0.1 % low.
    err = {}
    for corr in (False, True):
        m = OutputError(input_correction=corr).fit(drive.ay, drive.roll_rate, 0.01).model
        err[corr] = abs(m.k / TRUE.k - 1)
    assert err[True] < 0.2 * err[False]


def test_bias_and_initial_state_are_recovered(drive):
    # start in the middle of the manoeuvre (the body is rolling) with a gyro bias
    a = int(18.3 * drive.fs)
    bias = math.radians(0.5)
    # (without the default low-pass, whose zero-phase ends would blur the first samples)
    fit = OutputError(lowpass_hz=None).fit(drive.ay[a:], drive.roll_rate[a:] + bias, 0.01)
    seg = fit.segments[0]
    assert seg.rate_bias == pytest.approx(bias, rel=1e-3)
    assert seg.x0[0] == pytest.approx(drive.roll_angle[a], abs=1e-5)
    assert seg.x0[1] == pytest.approx(drive.roll_rate[a], abs=1e-5)
    assert fit.model.k1 == pytest.approx(TRUE.k1, rel=1e-3)


def test_skew_is_recovered(drive):
    # a_y logged 15 ms late: a_y,logged(t) = a_y(t − τ)
    tau = 0.015
    late = np.interp(drive.t - tau, drive.t, drive.ay)
    fit = OutputError(skew=True).fit(late, drive.roll_rate, 0.01)
    assert fit.segments[0].skew == pytest.approx(tau, abs=5e-4)
    assert fit.model.k2 == pytest.approx(TRUE.k2, rel=0.01)


def test_decimated_view_filters_both_signals_alike():
    d = linear_drive(TRUE, fs=1000.0, duration=20.0, oversample=2)
    u, y, h, q = decimated_view(d.ay, d.roll_rate, 0.001)
    assert q == 5 and h == pytest.approx(0.005) and u.size == y.size == math.ceil(d.t.size / 5)
    fit = OutputError().fit(d.ay, d.roll_rate, 0.001)
    assert fit.fs_view == pytest.approx(200.0)
    assert fit.model.k1 == pytest.approx(TRUE.k1, rel=5e-4)


def test_hac_covariance_is_the_bartlett_sum():
    rng = np.random.default_rng(3)
    g = rng.standard_normal((400, 3))
    g[1:] += 0.7 * g[:-1]
    lag = 9
    ref = g.T @ g
    for l in range(1, lag + 1):
        c = g[l:].T @ g[:-l]
        ref += (1 - l / (lag + 1)) * (c + c.T)
    np.testing.assert_allclose(hac_covariance(g, lag), ref, rtol=1e-10, atol=1e-10)


def test_intervals_cover_the_truth_with_white_noise(drive):
    # 20 noise realisations: a nominal 95 % interval must cover the truth in most
    # (binomial: P(≤ 15 of 20) < 0.3 % at 95 %); the fuller run is benchmarks/interval_coverage.py
    est = OutputError()
    covered = {name: 0 for name in ("k1", "k2", "k")}
    for seed in range(20):
        rng = np.random.default_rng(seed)
        rr = drive.roll_rate + math.radians(0.3) * rng.standard_normal(drive.t.size)
        fit = est.fit(drive.ay, rr, 0.01)
        ci = intervals(fit.model, fit.cov)
        for name in covered:
            lo, hi = ci[f"{name}_ci95"]
            covered[name] += lo <= getattr(TRUE, name) <= hi
    assert all(v >= 16 for v in covered.values()), covered


def test_coloured_noise_widens_the_sandwich_beyond_the_white_bound(drive):
    rng = np.random.default_rng(0)
    b, a = scipy.signal.butter(2, 2.0, fs=100.0)
    noise = scipy.signal.lfilter(b, a, rng.standard_normal(drive.t.size))
    rr = drive.roll_rate + math.radians(0.5) * noise / np.std(noise)
    fit = OutputError().fit(drive.ay, rr, 0.01)
    sd_robust = np.sqrt(np.diag(fit.cov))
    sd_white = np.sqrt(np.diag(fit.cov_white))
    assert np.all(sd_robust > 1.5 * sd_white)


def test_identify_record_oe_result(drive):
    res = identify(drive.t, drive.ay, drive.roll_rate, roll_angle=drive.roll_angle,
                   methods=("oe",))
    assert list(res.methods) == ["oe"]
    r = res["oe"]
    assert r.valid and r.model_used == "dynamic" and r.identifiable == "dynamic"
    assert r.model.k1 == pytest.approx(TRUE.k1, rel=1e-3)
    for key in CI_KEYS:
        lo, hi = r.uncertainty[f"{key}_ci95"]
        assert lo <= r.uncertainty["sd"][key] * 0 + getattr_value(r.model, key) <= hi
    # the roll angle of the final model, over the whole record
    assert r.errors(drive.roll_angle, final=True, t_from=1.0).max_phi_deg < 0.01
    assert np.all(r.k1 == r.model.k1)
    assert "folds" in r.diagnostics and r.diagnostics["folds"]["values"] is not None


def getattr_value(model: RollModel, key: str) -> float:
    from rollid.uncertainty import figure_values

    return figure_values((model.k1, model.k2, model.k))[key]


def test_oe_follows_the_record_frame(drive):
    # road-frame a_y (gravity-compensated): the fit is k1' = k1 − g·k, reported in body frame
    from rollid.model import G

    ay_road = drive.ay - G * drive.roll_angle
    rec = Record(t=drive.t, ay=ay_road, roll_rate=drive.roll_rate, ay_frame="road")
    r = identify_record(rec, methods=("oe",), check=False)["oe"]
    assert r.model.k1 == pytest.approx(TRUE.k1, rel=1e-3)
    lo, hi = r.uncertainty["k1_ci95"]
    assert lo < r.model.k1 < hi


def test_fit_record_fold_check_is_consistent(drive):
    rng = np.random.default_rng(5)
    rr = drive.roll_rate + math.radians(0.2) * rng.standard_normal(drive.t.size)
    res = fit_record(drive.ay, rr, 0.01)
    folds = res.diagnostics["folds"]
    for name in ("k1", "k2", "k"):
        a, b = folds["values"][name]
        assert a == pytest.approx(getattr(TRUE, name), rel=0.02)
        assert folds["z"][name] < 4.0


def test_cli_method_oe_json(tmp_path):
    from rollid.cli import run
    from rollid.io import write_table

    d = linear_drive(TRUE, fs=100.0, duration=30.0, oversample=4)
    path = tmp_path / "d.csv"
    import pandas as pd

    write_table(path, pd.DataFrame({"t": d.t, "ay": d.ay, "roll_rate": d.roll_rate}),
                {"t": "s", "ay": "m/s^2", "roll_rate": "rad/s"}, {})
    j = tmp_path / "r.json"
    assert run(["identify", str(path), "--method", "oe", "--json", str(j)]) == 0
    m = json.loads(j.read_text())["results"][0]["methods"]["oe"]
    assert m["valid"] is True
    for key in CI_KEYS:
        lo, hi = m[f"{key}_ci95"]
        assert lo <= m[key] <= hi


def test_held_out_refits_start_from_the_whole_fit_only_where_they_can_be_scored(
        monkeypatch):
    # a step steer: its one transient lies in one of the two training stretches; that
    # refit starts from the whole record's fit (no grid), the other one (a steady corner,
    # nothing to fit: not scored) keeps the start grid, so it cannot just return the start
    import rollid.identify as ident
    from rollid.identifiability import trains_dynamics
    from rollid.sim import simulate

    rec = simulate("suv", "step", sensor="mems", seed=1).record
    calls = []
    real = ident._oe_model

    def spy(r, config, options, start, view_q=1, search=True):
        calls.append((float(r.t[0]), float(r.t[-1]), search, options.get("lowpass_hz")))
        return real(r, config, options, start, view_q, search)

    monkeypatch.setattr(ident, "_oe_model", spy)
    res = identify_record(rec, methods=("oe",))
    assert res.identifiability["identifiable"] == "dynamic"
    assert len(calls) == 2
    view = ident.analysis_view(rec)
    for t0, t1, search, lowpass in calls:
        excited = trains_dynamics(view, (view.t >= t0) & (view.t <= t1))
        assert search is not excited
        # a warm refit keeps the whole fit's low-pass (a number); the grid refit finds its
        # own ("auto", the default)
        assert isinstance(lowpass, float) if excited else lowpass is None
    assert {c[2] for c in calls} == {True, False}
