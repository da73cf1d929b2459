"""The output-error fit's compressed least-squares problem equals the full one."""

import math

import numpy as np
import pytest

from rollid.estimators._kernels.oe import foh_derivatives, oe_simulate
from rollid.fits import _compress, fit_output_error
from rollid.lti import foh_moments, foh_simulate
from rollid.model import RollModel


def _full(k1, k2, k, u, du, y, w, dt):
    """Residuals and Jacobian by (k1, k2, k, skew) from the n-row recursions."""
    c, dc = foh_derivatives(k1, k2, k, dt)
    x0 = np.array([k / k1 * u[0], 0.0])
    s0 = np.zeros((3, 2))
    s0[0, 0] = -k * u[0] / k1 ** 2
    s0[2, 0] = u[0] / k1
    x, dy, _ = oe_simulate(c, dc, u, x0, s0, True)
    z = foh_simulate(c, du, np.array([k / k1 * du[0], 0.0]))[:, 1]
    jac = np.column_stack([dy, z])[w]
    return (x[:, 1] - y)[w], jac, (c, dc, x0, s0)


def test_moments_are_the_normal_equations_of_the_n_row_problem():
    rng = np.random.default_rng(3)
    n, dt = 3000, 0.01
    u = np.convolve(rng.standard_normal(n), np.ones(20) / 20, "same")
    du = np.gradient(u)
    y = rng.standard_normal(n) * 0.01
    w = np.zeros(n, bool)
    w[100:1200] = True
    w[1700:2900] = True
    k1, k2, k = 110.0, 8.0, 1.1
    r, jac, (c, dc, x0, s0) = _full(k1, k2, k, u, du, y, w, dt)
    xs0 = np.array([k / k1 * du[0], 0.0])
    g, h, rr, ry = foh_moments(c, dc, u, x0, s0, du, xs0, y, w, True, True)
    np.testing.assert_allclose(g, jac.T @ jac, rtol=1e-10)
    np.testing.assert_allclose(h, jac.T @ r, rtol=1e-10, atol=1e-14 * np.abs(h).max())
    assert rr == pytest.approx(float(r @ r), rel=1e-12)
    assert ry == pytest.approx(float(r @ y[w]), rel=1e-10)
    # parameters not asked for stay zero
    g2, h2, rr2, _ = foh_moments(c, dc, u, x0, s0, du, xs0, y, w, False, True)
    assert np.all(g2[:3] == 0) and np.all(h2[:3] == 0)
    assert g2[3, 3] == pytest.approx(g[3, 3], rel=1e-12) and rr2 == pytest.approx(rr)


@pytest.mark.parametrize("singular", [False, True])
def test_compressed_problem_has_the_same_cost_gradient_and_model(singular):
    rng = np.random.default_rng(5)
    jac = rng.standard_normal((500, 4)) * [1.0, 1e-3, 50.0, 2.0]
    if singular:
        jac[:, 3] = 2.0 * jac[:, 0]       # rank 3: the eigen branch
    r = rng.standard_normal(500)
    f, J = _compress(jac.T @ jac, jac.T @ r, float(r @ r))
    assert f.shape == (5,) and J.shape == (5, 4)
    assert float(f @ f) == pytest.approx(float(r @ r), rel=1e-10)
    np.testing.assert_allclose(J.T @ J, jac.T @ jac, rtol=1e-9, atol=1e-9 * 2500)
    np.testing.assert_allclose(J.T @ f, jac.T @ r, rtol=1e-8, atol=1e-8)
    s = rng.standard_normal(4) * 0.1
    assert float(np.sum((f + J @ s) ** 2)) == pytest.approx(
        float(np.sum((r + jac @ s) ** 2)), rel=1e-9)


def test_fit_with_skew_recovers_a_simulated_model():
    rng = np.random.default_rng(11)
    fs, n = 100.0, 12000
    t = np.arange(n) / fs
    ay = np.convolve(rng.standard_normal(n), np.ones(15) / 15, "same") * 3.0
    m = RollModel(120.0, 9.0, 1.2)
    rr = m.simulate(ay, 1.0 / fs, x0=(m.roll_gradient * ay[0], 0.0))[1]
    rr = rr + 1e-4 * rng.standard_normal(n)
    fit = fit_output_error(t, ay, rr, skew=True)
    assert not fit.at_bound
    assert fit.model.k1 == pytest.approx(120.0, rel=0.01)
    assert fit.model.k2 == pytest.approx(9.0, rel=0.02)
    assert fit.model.k == pytest.approx(1.2, rel=0.01)
    assert abs(fit.skew) < 2e-3
    assert math.isfinite(fit.cond) and fit.rel_sd["skew_s"] < 1e-3


def _frozen_copy(x):
    x = np.array(x, dtype=float)
    x.setflags(write=False)
    return x


def test_banded_band_passes_a_read_only_signal_once_and_nothing_else():
    from rollid import fits
    from rollid.signals import bandpass

    rng = np.random.default_rng(5)
    x = _frozen_copy(rng.standard_normal(4000))
    a = fits.banded(x, 100.0, 0.1, 5.0)
    np.testing.assert_array_equal(a, bandpass(x, 100.0, 0.1, 5.0))
    assert fits.banded(x, 100.0, 0.1, 5.0) is a                  # kept: computed once
    assert fits.banded(x, 100.0, 0.2, 5.0) is not a              # another band
    w = rng.standard_normal(4000)                                # writable: anyone may
    assert fits.banded(w, 100.0, 0.1, 5.0) is not fits.banded(w, 100.0, 0.1, 5.0)
    # an entry left by an array that died, under an id a new array now has, is not served
    y = _frozen_copy(rng.standard_normal(4000))
    dead = _frozen_copy(np.zeros(1))
    key = (id(y), 100.0, 0.1, 5.0, 2)
    fits._BANDED[key] = (__import__("weakref").ref(dead), np.zeros(4000))
    np.testing.assert_array_equal(fits.banded(y, 100.0, 0.1, 5.0),
                                  bandpass(y, 100.0, 0.1, 5.0))
    for _ in range(fits.BANDED_KEEP + 2):
        fits.banded(_frozen_copy(rng.standard_normal(500)), 100.0, 0.1, 5.0)
    assert len(fits._BANDED) <= fits.BANDED_KEEP


def test_fold_refit_from_the_whole_fit_finds_the_cold_starts_optimum(monkeypatch):
    # a noisy plant, simulated 10x finer than sampled: the fold refit from the whole
    # record's fit alone (search=False) ends where the cold starts end, near the truth
    from rollid.signals import interleaved_folds
    from rollid.testing import linear_drive

    true = RollModel(150.0, 10.0, 1.3)
    d = linear_drive(true, fs=100.0, duration=120.0)
    rng = np.random.default_rng(8)
    ay = d.ay + 0.05 * rng.standard_normal(d.ay.size)
    rr = d.roll_rate + 2e-3 * rng.standard_normal(d.ay.size)
    whole = fit_output_error(d.t, ay, rr)
    fold = interleaved_folds(d.t.size, 100.0, 5.0)
    from rollid import fits

    calls = []
    real = fits._foh_moments
    monkeypatch.setattr(fits, "_foh_moments", lambda *a: calls.append(1) or real(*a))
    for f in (0, 1):
        calls.clear()
        cold = fit_output_error(d.t, ay, rr, mask=fold != f).model
        n_cold = len(calls)
        calls.clear()
        warm = fit_output_error(d.t, ay, rr, mask=fold != f, start=whole.model_in_frame,
                                search=False).model
        # one start, already at the optimum's doorstep: far fewer passes than two cold ones
        assert 0 < len(calls) <= n_cold // 2
        for a in ("k1", "k2", "k"):
            assert getattr(warm, a) == pytest.approx(getattr(cold, a), rel=1e-5)
            assert getattr(warm, a) == pytest.approx(getattr(true, a), rel=0.03)
    # without a stable start, search=False still takes the cold starts
    bad = RollModel(-1.0, 1.0, 1.0)
    a = fit_output_error(d.t, ay, rr, mask=fold == 0, start=bad, search=False).model
    b = fit_output_error(d.t, ay, rr, mask=fold == 0).model
    assert (a.k1, a.k2, a.k) == (b.k1, b.k2, b.k)


@pytest.mark.parametrize("n", [6001, 6000, 1237])
def test_mean_frequencies_of_a_pair_are_each_signals_own(n):
    # one complex transform for two real signals: each mean frequency as from its own
    from rollid.signals import mean_frequencies, mean_frequency

    rng = np.random.default_rng(n)
    a = np.convolve(rng.standard_normal(n), np.ones(7) / 7, "same")
    b = np.cumsum(rng.standard_normal(n)) - 3.0
    fa, fb = mean_frequencies(a, b, 100.0)
    assert fa == pytest.approx(mean_frequency(a, 100.0), rel=1e-12)
    assert fb == pytest.approx(mean_frequency(b, 100.0), rel=1e-12)
    assert abs(fa - fb) > 1.0          # distinct signals, distinct answers (not swapped)
    assert mean_frequencies(b, a, 100.0) == pytest.approx((fb, fa), rel=1e-12)


@pytest.mark.parametrize("reference", [False, True])
def test_gradient_fits_are_the_two_gradient_fits(reference):
    # best_gradient's pair: the same two fits as alone, f_eff equal to rounding
    import dataclasses

    from rollid.fits import gradient_fit, gradient_fits, static_gradient_fit
    from rollid.record import Record

    rng = np.random.default_rng(5)
    fs, n = 100.0, 24001
    t = np.arange(n) / fs
    # slow enough for the quasi-static fit, with some a_y in the gradient band
    ay = 3.0 * np.sin(2 * np.pi * 0.02 * t) + 0.5 * np.sin(2 * np.pi * 0.3 * t)
    m = RollModel(120.0, 9.0, 1.2)
    phi, rr = m.simulate(ay, 1.0 / fs)
    rec = Record(t=t, ay=ay + 0.01 * rng.standard_normal(n),
                 roll_rate=rr + 1e-4 * rng.standard_normal(n),
                 roll_angle=phi if reference else None)
    band, qs, none = gradient_fits(rec)
    assert none is None
    for pair, alone in ((band, gradient_fit(rec)), (qs, static_gradient_fit(rec))):
        assert math.isfinite(pair.value) and pair.f_eff > 0.01
        assert pair.f_eff == pytest.approx(alone.f_eff, rel=1e-12)
        same = dataclasses.astuple(dataclasses.replace(pair, f_eff=alone.f_eff))
        for x, y in zip(same, dataclasses.astuple(alone), strict=True):
            assert x == y or (x != x and y != y)
    assert band.f_eff != qs.f_eff
    # a second signal transformed in the same call: the single-tone test's, as alone
    from rollid.signals import dominant_tone, tone_of, tone_signal

    band2, qs2, z = gradient_fits(rec, extra=tone_signal(rec.ay, rec.roll_rate))
    assert (band2.f_eff, qs2.f_eff) == (band.f_eff, qs.f_eff)
    np.testing.assert_allclose(z, np.fft.fft(tone_signal(rec.ay, rec.roll_rate)),
                               rtol=0, atol=1e-9 * np.abs(z).max())
    f0, share, h = tone_of(z, fs, (0.1, 5.0))
    g0, gshare, gh = dominant_tone(rec.ay, rec.roll_rate, fs, (0.1, 5.0))
    assert f0 == g0 == pytest.approx(0.3, abs=0.01)
    assert share == pytest.approx(gshare, rel=1e-12)
    assert h == pytest.approx(gh, rel=1e-12)
