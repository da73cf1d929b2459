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
