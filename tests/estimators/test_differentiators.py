"""Differentiators: checked against analytic derivatives, exactness on polynomials,
the implicit step's defining equations, and the chunking convention."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rollid.estimators.differentiators import (
    DEFAULT_L,
    FiniteDifference,
    LevantDifferentiator,
    SavitzkyGolayDifferentiator,
    make_differentiator,
    suggest_L,
)
from rollid.record import InputError

DT = 0.01


def all_kinds(dt: float = DT):
    return [
        LevantDifferentiator(dt, L=500.0),
        LevantDifferentiator(dt, L=500.0, output="r1"),
        LevantDifferentiator(dt, L=500.0, discretization="explicit"),
        FiniteDifference(dt, "backward"),
        FiniteDifference(dt, "forward"),
        FiniteDifference(dt, "central"),
        FiniteDifference(dt, "backward2"),
        SavitzkyGolayDifferentiator(dt, 7, 2),
        SavitzkyGolayDifferentiator(dt, 4, 3),
    ]


KINDS = all_kinds()
IDS = [repr(d) for d in KINDS]


# ---------------------------------------------------------------- the convention


@settings(max_examples=40, deadline=None)
@given(
    which=st.integers(0, len(KINDS) - 1),
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 120),
    cuts=st.lists(st.integers(0, 120), max_size=8),
    u0=st.one_of(st.none(), st.floats(-5, 5)),
)
def test_chunking_gives_identical_results(which, seed, n, cuts, u0):
    d = KINDS[which]
    rng = np.random.default_rng(seed)
    u = np.cumsum(rng.standard_normal(n)) * 0.3 + rng.uniform(-10, 10)
    s0 = d.initial_state(u0)
    whole, s_whole = d.process(u, s0)

    bounds = [0, *sorted(c for c in cuts if c <= n), n]
    parts, s = [], s0
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        before = s.copy()
        du, s_new = d.process(u[a:b], s)
        np.testing.assert_array_equal(s, before)  # caller's state untouched
        assert s_new is not s
        parts.append(du)
        s = s_new
    np.testing.assert_array_equal(np.concatenate(parts), whole)
    np.testing.assert_array_equal(s, s_whole)

    one, s = [], s0
    for x in u:
        du, s = d.process(np.array([x]), s)
        one.append(du[0])
    np.testing.assert_array_equal(np.array(one), whole)


@pytest.mark.parametrize("d", KINDS, ids=IDS)
def test_differentiate_is_process_from_fresh_state(d):
    u = np.sin(np.arange(50) * 0.3)
    du, _ = d.process(u, d.initial_state())
    np.testing.assert_array_equal(d.differentiate(u), du)
    assert d.differentiate(u).dtype == np.float64


@pytest.mark.parametrize("d", KINDS, ids=IDS)
def test_empty_chunk_and_constant_start(d):
    s0 = d.initial_state()
    du, s1 = d.process(np.array([]), s0)
    assert du.shape == (0,)
    np.testing.assert_array_equal(s1, s0)
    # Without u0 the first sample is taken as the past: derivative zero at the start.
    assert d.differentiate(np.array([3.7, 3.7, 3.7]))[0] == 0.0
    # With u0 the past is u0.
    du = d.process(np.array([3.7, 3.7]), d.initial_state(3.7))[0]
    assert du[0] == 0.0


@pytest.mark.parametrize("d", KINDS, ids=IDS)
def test_bad_input_and_state_are_refused(d):
    with pytest.raises(InputError, match="non-finite"):
        d.differentiate(np.array([0.0, np.nan, 1.0]))
    with pytest.raises(InputError, match="1-D"):
        d.differentiate(np.zeros((3, 2)))
    with pytest.raises(InputError, match="state"):
        d.process(np.zeros(3), np.zeros(d.initial_state().size + 1))
    bad = d.initial_state()
    bad[-1] = np.inf
    with pytest.raises(InputError, match="state"):
        d.process(np.zeros(3), bad)
    with pytest.raises(InputError, match="u0"):
        d.initial_state(float("nan"))


# ---------------------------------------------------------------- Levant, implicit


def test_implicit_constant_input_gives_exactly_zero_without_chattering():
    d = LevantDifferentiator(DT, L=200.0)
    u = np.full(3000, 2.5)
    s = d.initial_state(0.0)  # start 2.5 m/s² off: a real transient first
    s[1] = 7.0  # and a wrong derivative
    du, s_end = d.process(u, s)
    assert np.any(du[:50] != 0.0)
    k0 = int(np.flatnonzero(du != 0.0)[-1]) + 1  # converged after finitely many steps
    assert k0 < 1500
    assert np.all(du[k0:] == 0.0)
    assert s_end[0] == 2.5 and s_end[1] == 0.0


@pytest.mark.parametrize("output", ["r_hat", "r1"])
def test_implicit_ramp_gives_its_slope_exactly(output):
    h = 2.0**-7  # every sample and slope is a binary fraction: exact arithmetic
    slope = 3.0
    u = slope * np.arange(4000) * h - 1.0
    d = LevantDifferentiator(h, L=100.0, output=output)
    du = d.differentiate(u)  # starts at zero derivative, must find 3 m/s³
    assert du[0] == 0.0
    assert np.all(du[2000:] == slope)


def test_implicit_ramp_at_100hz_to_rounding():
    u = 0.37 + 1.9 * np.arange(2000) * DT
    du = LevantDifferentiator(DT, L=50.0).differentiate(u)
    np.testing.assert_allclose(du[1000:], 1.9, rtol=0, atol=1e-11)


def test_implicit_step_solves_the_backward_euler_equations():
    # Check every step against the set-valued equations it claims to solve.
    rng = np.random.default_rng(1)
    L, h = 300.0, DT
    d = LevantDifferentiator(h, L=L)
    a, b = 1.5 * math.sqrt(L), 1.1 * L
    u = np.cumsum(rng.standard_normal(400)) * 0.05
    s = d.initial_state(0.3)
    n_slide = n_free = 0
    for x in u:
        du, s_new = d.process(np.array([x]), s)
        uh0, r10 = s[0], s[1]
        uh1, r11 = s_new[0], s_new[1]
        eps = x - uh1
        sgn = (r11 - r10) / (h * b)
        if eps == 0.0:
            n_slide += 1
            assert -1.0 - 1e-12 <= sgn <= 1.0 + 1e-12
        else:
            n_free += 1
            assert sgn == pytest.approx(math.copysign(1.0, eps), abs=1e-9)
        rhat = a * math.sqrt(abs(eps)) * sgn + r11
        assert uh1 == pytest.approx(uh0 + h * rhat, abs=1e-12)
        assert du[0] == pytest.approx(rhat, abs=1e-9)
        s = s_new
    assert n_slide > 20 and n_free > 20  # both branches exercised


def test_implicit_in_sliding_is_the_two_point_difference_and_tracks_a_sine():
    t = np.arange(3000) * DT
    A, w = 2.0, 2 * np.pi * 1.5  # |ü| = A w² ≈ 178 < L
    u = A * np.sin(w * t)
    du = LevantDifferentiator(DT, L=400.0).differentiate(u)
    fd = FiniteDifference(DT, "backward").differentiate(u)
    np.testing.assert_allclose(du[500:], fd[500:], rtol=0, atol=1e-9)
    # The two-point difference is exact at the midpoint to O(h² u''') ...
    exact_mid = A * w * np.cos(w * (t - DT / 2))
    assert np.max(np.abs(du[500:] - exact_mid[500:])) <= DT**2 * A * w**3 / 24 + 1e-9
    # ... and within h/2·max|ü| of the derivative at t_k itself.
    exact = A * w * np.cos(w * t)
    assert np.max(np.abs(du[500:] - exact[500:])) <= DT / 2 * A * w**2 + 1e-9


def test_implicit_filters_noise_where_the_difference_does_not():
    # At 1 kHz with white noise, β·L·h² is far below the noise's second difference:
    # the differentiator leaves sliding and averages, while the difference quotient
    # amplifies the noise by √2/h.
    rng = np.random.default_rng(7)
    h = 1e-3
    t = np.arange(20000) * h
    u = 2 * np.sin(2 * np.pi * t)
    noise = 0.05 * rng.standard_normal(t.size)
    exact = 2 * 2 * np.pi * np.cos(2 * np.pi * t)
    lev = LevantDifferentiator(h, L=500.0).differentiate(u + noise)
    fd = FiniteDifference(h).differentiate(u + noise)
    rms = lambda x: float(np.sqrt(np.mean((x[2000:] - exact[2000:]) ** 2)))  # noqa: E731
    assert rms(fd) == pytest.approx(0.05 * math.sqrt(2) / h, rel=0.05)
    assert rms(lev) < rms(fd) / 4


# ---------------------------------------------------------------- Levant, explicit


def _explicit_chatter(L: float, h: float, n: int = 4000) -> np.ndarray:
    d = LevantDifferentiator(h, L=L, discretization="explicit")
    s = d.initial_state(0.0)
    s[0] = -0.37 * L * h * h  # the same dimensionless initial error for every (L, h)
    return d.process(np.zeros(n), s)[0]


def test_explicit_chatters_on_a_constant_input_with_amplitude_L_times_h():
    # On a constant input the forward-Euler loop is, in ε/(L h²) and r1/(L h), a
    # recursion free of L and h: it never settles, and r̂ scales exactly with L·h.
    base = _explicit_chatter(200.0, 0.01)
    tail = base[2000:]
    assert float(np.sqrt(np.mean(tail**2))) > 0.3 * 200.0 * 0.01
    assert np.count_nonzero(tail == 0.0) < tail.size // 10  # not sliding
    for L, h in [(800.0, 0.01), (200.0, 0.001), (3200.0, 0.0025)]:
        other = _explicit_chatter(L, h)
        np.testing.assert_allclose(other, base * (L * h) / (200.0 * 0.01), rtol=1e-9,
                                   atol=1e-12 * L * h)
    # The implicit form on the same input and initial error: exactly zero eventually.
    d = LevantDifferentiator(0.01, L=200.0)
    s = d.initial_state(-0.37 * 200.0 * 0.01**2)
    assert np.all(d.process(np.zeros(4000), s)[0][2000:] == 0.0)


def test_explicit_still_tracks_a_sine_on_average():
    t = np.arange(20000) * 1e-3
    u = np.sin(2 * np.pi * t)
    du = LevantDifferentiator(1e-3, L=100.0, discretization="explicit").differentiate(u)
    exact = 2 * np.pi * np.cos(2 * np.pi * t)
    err = du[5000:] - exact[5000:]
    assert abs(float(np.mean(err))) < 0.05
    assert float(np.sqrt(np.mean(err**2))) < 1.0


# ---------------------------------------------------------------- finite differences


@settings(max_examples=30, deadline=None)
@given(coef=st.lists(st.floats(-3, 3), min_size=3, max_size=3),
       kind=st.sampled_from(["backward", "forward", "central", "backward2"]))
def test_finite_differences_are_exact_on_quadratics_at_their_delay(coef, kind):
    c0, c1, c2 = coef
    t = np.arange(40) * DT + 0.5
    u = c0 + c1 * t + c2 * t * t
    d = FiniteDifference(DT, kind)
    du = d.differentiate(u)
    m = d.initial_state().size - 1
    tau = t - d.delay_samples * DT
    np.testing.assert_allclose(du[m:], c1 + 2 * c2 * tau[m:], rtol=0, atol=1e-8)


def test_finite_difference_delays_and_attribution():
    assert FiniteDifference(DT, "backward").delay_samples == 0.5
    assert FiniteDifference(DT, "forward").delay_samples == 0.5
    assert FiniteDifference(DT, "central").delay_samples == 1.0
    assert FiniteDifference(DT, "backward2").delay_samples == 0.0
    assert FiniteDifference(DT, "forward").attributed_to == -1
    assert FiniteDifference(DT, "backward").attributed_to == 0
    u = np.array([1.0, 1.5, 1.25, 4.0])
    fwd = FiniteDifference(DT, "forward").process(u, FiniteDifference(DT).initial_state(0.5))[0]
    np.testing.assert_allclose(fwd, np.diff(np.r_[0.5, u]) / DT, rtol=1e-15)
    assert FiniteDifference(DT).delay == pytest.approx(0.005)


# ---------------------------------------------------------------- Savitzky-Golay


@settings(max_examples=40, deadline=None)
@given(window=st.integers(2, 15), data=st.data())
def test_savgol_is_exact_on_polynomials_up_to_polyorder(window, data):
    p = data.draw(st.integers(1, min(window - 1, 5)))
    coef = data.draw(st.lists(st.floats(-2, 2), min_size=p + 1, max_size=p + 1))
    t = np.arange(window + 30) * DT - 0.1
    poly = np.polynomial.Polynomial(coef)
    d = SavitzkyGolayDifferentiator(DT, window, p)
    du = d.differentiate(poly(t))
    exact = poly.deriv()(t - d.delay_samples * DT)
    np.testing.assert_allclose(du[window - 1:], exact[window - 1:], rtol=0, atol=1e-7)


def test_savgol_matches_a_least_squares_fit_at_the_newest_sample():
    rng = np.random.default_rng(3)
    u = rng.standard_normal(60)
    w, p = 9, 3
    du = SavitzkyGolayDifferentiator(DT, w, p).differentiate(u)
    tw = np.arange(w) * DT
    for k in range(w - 1, u.size):
        fit = np.polynomial.Polynomial.fit(tw, u[k - w + 1:k + 1], p)
        assert du[k] == pytest.approx(fit.deriv()(tw[-1]), rel=1e-8, abs=1e-8)


def test_savgol_delay_and_inexactness_beyond_polyorder():
    assert SavitzkyGolayDifferentiator(DT, 11, 1).delay_samples == pytest.approx(5.0)
    assert SavitzkyGolayDifferentiator(DT, 11, 2).delay_samples == 0.0
    # One degree too many is not reproduced: the exactness test could fail.
    t = np.arange(40) * DT
    du = SavitzkyGolayDifferentiator(DT, 7, 2).differentiate(t**3)
    assert np.max(np.abs(du[6:] - 3 * t[6:] ** 2)) > 1e-5


# ---------------------------------------------------------------- settings, factory, L


@pytest.mark.parametrize("ctor, match", [
    (lambda: LevantDifferentiator(0.0), "dt"),
    (lambda: LevantDifferentiator(DT, L=-1.0), "L"),
    (lambda: LevantDifferentiator(DT, L=float("inf")), "L"),
    (lambda: LevantDifferentiator(DT, beta=1.0), "beta"),
    (lambda: LevantDifferentiator(DT, alpha="x"), "alpha"),
    (lambda: LevantDifferentiator(DT, discretization="trapezoidal"), "discretization"),
    (lambda: LevantDifferentiator(DT, output="u_hat"), "output"),
    (lambda: FiniteDifference(DT, "sideways"), "kind"),
    (lambda: FiniteDifference(float("nan")), "dt"),
    (lambda: SavitzkyGolayDifferentiator(DT, 1, 1), "window"),
    (lambda: SavitzkyGolayDifferentiator(DT, 5.0, 2), "window"),
    (lambda: SavitzkyGolayDifferentiator(DT, 5, 5), "polyorder"),
    (lambda: SavitzkyGolayDifferentiator(DT, 5, 0), "polyorder"),
    (lambda: make_differentiator("spline", DT), "unknown"),
])
def test_bad_settings_are_refused(ctor, match):
    with pytest.raises(InputError, match=match):
        ctor()


def test_factory_builds_each_kind():
    lev = make_differentiator("levant", DT, L=300.0)
    assert isinstance(lev, LevantDifferentiator) and lev.discretization == "implicit"
    assert lev.L == 300.0
    exp = make_differentiator("levant-explicit", DT)
    assert exp.discretization == "explicit" and exp.L == DEFAULT_L
    fd = make_differentiator("finite-difference", DT, kind="central")
    assert isinstance(fd, FiniteDifference) and fd.kind == "central"
    sg = make_differentiator("savitzky-golay", DT, window=9, polyorder=2)
    assert isinstance(sg, SavitzkyGolayDifferentiator) and sg.window == 9
    assert LevantDifferentiator(DT).L == DEFAULT_L


@pytest.mark.parametrize("fs", [100.0, 1000.0])
def test_suggest_L_recovers_the_curvature_bound_of_a_noisy_sine(fs):
    rng = np.random.default_rng(11)
    dt = 1.0 / fs
    t = np.arange(int(20 * fs)) * dt
    A, w = 3.0, 2 * np.pi * 2.0
    u = A * np.sin(w * t) + 0.02 * rng.standard_normal(t.size)
    est = suggest_L(u, dt, margin=1.0)
    assert est == pytest.approx(A * w * w, rel=0.1)
    with pytest.raises(InputError, match="curvature"):
        suggest_L(np.linspace(0, 1, 500), dt)
