"""Bounded memory of the covariances (issue 13): the pieces that are no longer held whole
give the numbers the whole-record forms give."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rollid.estimators import observer as observer_module
from rollid.estimators.observer import SlidingModeObserver
from rollid.estimators.rls import RecursiveLeastSquares
from rollid.identify import _rls_flags
from rollid.model import RollModel
from rollid.record import Record
from rollid.testing import linear_drive
from rollid.uncertainty import (
    WIDE_COLUMNS,
    Columns,
    _lagged_meat,
    input_correlation,
    spectral_meat,
    spectral_meat_blocks,
)

TRUE = RollModel(k1=120.0, k2=7.5, k=0.95)


def _noisy(d, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return (d.ay + 0.02 * rng.standard_normal(d.t.size),
            d.roll_rate + math.radians(0.1) * rng.standard_normal(d.t.size))


@pytest.fixture(scope="module")
def drive_1k():
    # 1 kHz, longer than one chunk (65 536) and not a multiple of the RLS decimation
    # (10) per chunk: the regression samples fall at shifting offsets in the chunks
    return linear_drive(TRUE, fs=1000.0, duration=140.0)


def test_wide_meat_equals_the_narrow_form_column_pair_by_pair():
    # the many-column path (transforms by column group, products by frequency rows) on
    # a record of several windowed segments, with left-out samples, against the
    # few-column path (one transform of all columns) on every pair of columns
    rng = np.random.default_rng(7)
    n, p, dt = 9000, 2 * WIDE_COLUMNS + 3, 0.01
    x = np.cumsum(rng.standard_normal((n, p)), axis=0) * 0.01 + rng.standard_normal((n, p))
    r = np.convolve(rng.standard_normal(n), np.ones(9) / 9, "same")
    w = (rng.random(n) > 0.1).astype(float)
    wide = spectral_meat(x, r, dt, weights=w, segment_s=20.0)
    assert wide.shape == (p, p)
    for i in range(p):
        for j in range(i + 1, p):
            pair = spectral_meat(x[:, [i, j]], r, dt, weights=w, segment_s=20.0)
            np.testing.assert_allclose(wide[np.ix_([i, j], [i, j])], pair, rtol=1e-12,
                                       atol=1e-12 * abs(pair).max())


def test_input_correlation_matches_its_direct_covariance():
    # the lagged-input covariance through the wide path against the lag matrix built
    # whole and handed to the narrow form lag pair by lag pair (a short record: one
    # segment); chi2 from both must agree
    rng = np.random.default_rng(3)
    n, dt = 3000, 0.01
    u = np.convolve(rng.standard_normal(n), np.ones(15) / 15, "same")
    r = 0.1 * rng.standard_normal(n) + 0.05 * np.roll(u, 20)
    res = input_correlation(u, r, dt, lag_s=0.5, step_s=0.05)
    uc = u - u.mean()
    lags = np.arange(0, 50, 5)
    x = np.zeros((n, lags.size))
    for j, lg in enumerate(lags):
        x[lg:, j] = uc[:n - lg]
    cov = np.empty((lags.size, lags.size))
    for i in range(lags.size):
        for j in range(lags.size):
            cov[i, j] = spectral_meat(x[:, [i, j]], r, dt)[0, 1]
    c = x.T @ r
    ev, vec = np.linalg.eigh(cov)
    ok = ev > ev.max() * 1e-10
    chi2 = float(((vec.T @ c)[ok] ** 2 / ev[ok]).sum())
    assert res["df"] == int(ok.sum())
    assert res["chi2"] == pytest.approx(chi2, rel=1e-9)
    assert res["p"] < 1e-6          # the residual holds u lagged by 0.2 s: found


@pytest.mark.parametrize("gaps", [0, 3, 40])
def test_lagged_meat_equals_the_meat_of_the_lag_columns(gaps):
    # the few-transform form of input_correlation's covariance (uncertainty._lagged_meat:
    # two series and the columns' ends) against the lag columns formed and transformed one
    # by one, on windowed segments with left-out stretches (40 of them: more column ends
    # than the form takes, the column-by-column path per segment)
    rng = np.random.default_rng(20 + gaps)
    n, dt, seg = 26000, 0.01, 60.0
    u = np.convolve(rng.standard_normal(n), np.ones(15) / 15, "same")
    r = 0.1 * rng.standard_normal(n) + 0.05 * np.roll(u, 20)
    keep = np.ones(n, bool)
    keep[:10] = keep[-7:] = False
    for g in rng.integers(0, n - 400, gaps):
        keep[g:g + rng.integers(1, 400)] = False
    uc = np.where(keep, u - u[keep].mean(), 0.0)
    rr = np.where(keep, r, 0.0)
    lags = np.arange(0, 200, 5)

    def block(a, b):
        x = np.zeros((b - a, lags.size))
        for j, lg in enumerate(lags):
            lo = max(a - lg, 0)
            x[lo + lg - a:, j] = uc[lo:b - lg]
        x[~keep[a:b]] = 0.0
        return x, rr[a:b]

    n_eff = int(keep.sum())
    direct = spectral_meat_blocks(block, n, lags.size, dt, n_eff=n_eff, segment_s=seg)
    fast = _lagged_meat(uc, keep, rr, lags, dt, n_eff, seg,
                        lambda a, b: (Columns.of(block(a, b)[0]), rr[a:b]))
    np.testing.assert_allclose(fast, direct, rtol=1e-9, atol=1e-11 * abs(direct).max())


def test_observer_rows_gathered_by_the_run_equal_a_second_run(drive_1k):
    # the rows the estimate's own run gathers (identify._run_smo) give the covariance of
    # the observer re-run for it, to the last bit
    ay, rr = _noisy(drive_1k, 1)
    obs = SlidingModeObserver(1e-3, TRUE.k)
    rows = obs.covariance_rows(ay.size)
    state = obs.initial_state()
    for a in range(0, ay.size, 1 << 16):
        out, state = obs.process(ay[a:a + (1 << 16)], rr[a:a + (1 << 16)], state)
        rows.add(out)
    final = {"k1": out["k1"][-1:], "k2": out["k2"][-1:]}
    assert rows.q == 10
    gathered, dg = obs.estimate_covariance(ay, rr, final, k_var=1e-6, rows=rows)
    rerun, dr = obs.estimate_covariance(ay, rr, final, k_var=1e-6)
    assert np.all(np.isfinite(gathered))
    np.testing.assert_array_equal(gathered, rerun)
    assert dg == dr


@pytest.mark.parametrize("forgetting", [1.0, 0.9999])
def test_observer_meat_on_the_decimated_grid_equals_the_full_rate_one(drive_1k, forgetting,
                                                                      monkeypatch):
    # at 1 kHz the meat's spectral sums run on a 100 Hz grid of the decimated regression
    # (its filter's response divided out, q² per pair of grid points, q per point of the
    # cross term with Method 1's k); the same sums over every sample agree to 1e-5 (the
    # regression's residual is broadband: a grid without the filter, or without q², is
    # off by a factor 2 or 100)
    ay, rr = _noisy(drive_1k, 4)
    rec = Record(drive_1k.t, ay, rr)
    est = RecursiveLeastSquares(rec.dt)
    out, state = est.run(ay, rr)
    cov_k, dk = est.estimate_covariance(ay, rr, out, state, k_influence=True)
    obs = SlidingModeObserver(1e-3, TRUE.k, forgetting=forgetting)
    o = obs.run(ay, rr)
    final = {"k1": o["k1"][-1:], "k2": o["k2"][-1:]}
    assert obs._cov_step() == 10
    grid, dg = obs.estimate_covariance(ay, rr, final, k_var=float(cov_k[2, 2]),
                                       k_influence=dk["k_influence"])
    monkeypatch.setattr(observer_module, "COV_FS", 1e9)
    assert obs._cov_step() == 1
    full, df = obs.estimate_covariance(ay, rr, final, k_var=float(cov_k[2, 2]),
                                       k_influence=dk["k_influence"])
    np.testing.assert_allclose(grid, full, rtol=1e-5, atol=1e-5 * math.sqrt(
        full[0, 0] * full[1, 1]))
    np.testing.assert_allclose(dg["k_cross"], df["k_cross"], rtol=1e-2)
    assert dg["residual_rms"] == pytest.approx(df["residual_rms"], rel=1e-12)
    assert dg["n_updates"] == df["n_updates"]


@pytest.mark.parametrize("forgetting", [1.0, 0.9999])
def test_observer_covariance_replayed_equals_the_held_outputs(drive_1k, forgetting):
    ay, rr = _noisy(drive_1k, 2)
    obs = SlidingModeObserver(1e-3, TRUE.k, forgetting=forgetting)
    out = obs.run(ay, rr)
    held, dh = obs.estimate_covariance(ay, rr, out, k_var=1e-6)
    final = {"k1": out["k1"][-1:], "k2": out["k2"][-1:]}
    replayed, dr = obs.estimate_covariance(ay, rr, final, k_var=1e-6)
    assert np.all(np.isfinite(held))
    np.testing.assert_array_equal(replayed, held)
    assert dr == dh


def test_rls_flags_at_the_regression_samples(drive_1k):
    ay, rr = _noisy(drive_1k, 3)
    rec = Record(drive_1k.t, ay, rr)
    est = RecursiveLeastSquares(rec.dt)
    assert est.decimation == 10 and (1 << 16) % est.decimation
    out, state = est.run(ay, rr)
    flags = _rls_flags(est, rec)
    idx = np.arange(0, rec.n, est.decimation)
    np.testing.assert_array_equal(flags.updated, out.updated[idx] > 0.5)
    np.testing.assert_array_equal(flags.forgetting, out.forgetting[idx])
    whole, dw = est.estimate_covariance(ay, rr, out, state)
    thin, dt_ = est.estimate_covariance(ay, rr, flags, state)
    assert np.all(np.isfinite(whole))
    np.testing.assert_array_equal(thin, whole)
    assert dt_ == dw


@pytest.mark.parametrize("p", [3, 2 * WIDE_COLUMNS + 1])
def test_meat_of_columns_formed_by_groups_equals_the_array(p):
    # a block's x handed over as Columns (formed a group at a time) gives the meat of
    # the same x handed over whole, on both paths (few and many columns)
    rng = np.random.default_rng(11)
    n, dt = 7000, 0.01
    x = rng.standard_normal((n, p))
    r = np.convolve(rng.standard_normal(n), np.ones(5) / 5, "same")
    asked = []

    def as_array(a, b):
        return x[a:b], r[a:b]

    def as_columns(a, b):
        def cols(j0, j1):
            asked.append((j0, j1))
            return x[a:b, j0:j1].copy()
        return Columns((b - a, p), cols), r[a:b]

    whole = spectral_meat_blocks(as_array, n, p, dt, segment_s=15.0)
    grouped = spectral_meat_blocks(as_columns, n, p, dt, segment_s=15.0)
    np.testing.assert_array_equal(grouped, whole)
    assert max(j1 - j0 for j0, j1 in asked) <= (p if p <= WIDE_COLUMNS else WIDE_COLUMNS)
