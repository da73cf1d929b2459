"""The one LTI core (rollid.lti) against scipy, over every kind of pole and k1 → 0."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal
from hypothesis import given, settings
from hypothesis import strategies as st

from rollid import RollModel, lti


def lsim_states(k1: float, k2: float, k: float, u: np.ndarray, dt: float,
                x0=(0.0, 0.0)) -> np.ndarray:
    a = np.array([[0.0, 1.0], [-k1, -k2]])
    b = np.array([[0.0], [k]])
    t = dt * np.arange(u.size)
    # lsim interpolates the input linearly between samples: the same hold as the core
    _, _, x = scipy.signal.lsim((a, b, np.eye(2), np.zeros((2, 1))), u, t, X0=x0)
    return x


def rel_err(x: np.ndarray, ref: np.ndarray) -> float:
    return float(np.max(np.abs(x - ref)) / max(np.max(np.abs(ref)), 1e-300))


# k1 from exactly 0 through tiny (the old closed form's blind spot) to stiff; k2 from 0
# (undamped) to heavily overdamped: real, repeated and complex poles all occur.
k1s = st.one_of(st.just(0.0), st.floats(1e-9, 1e-3), st.floats(1e-3, 4e4))
k2s = st.one_of(st.just(0.0), st.floats(1e-9, 200.0))


@settings(max_examples=80, deadline=None)
@given(k1=k1s, k2=k2s, k=st.floats(-5.0, 5.0).filter(lambda v: abs(v) > 1e-3),
       dt=st.sampled_from([1e-3, 0.01, 0.05]), seed=st.integers(0, 2**31),
       x0=st.tuples(st.floats(-1, 1), st.floats(-1, 1)))
def test_foh_simulation_matches_lsim(k1, k2, k, dt, seed, x0):
    u = np.cumsum(np.random.default_rng(seed).standard_normal(300))
    x = lti.simulate_foh(k1, k2, k, u, dt, x0)
    assert rel_err(x, lsim_states(k1, k2, k, u, dt, x0)) < 1e-8


def test_repeated_poles_exactly():
    # k2² = 4·k1: the double pole where a closed form divides by the pole difference
    k1, k2 = 100.0, 20.0
    u = np.sin(np.linspace(0, 20, 2000))
    assert rel_err(lti.simulate_foh(k1, k2, 1.0, u, 0.01),
                   lsim_states(k1, k2, 1.0, u, 0.01)) < 1e-10


@pytest.mark.parametrize("duration", [10.0, 300.0])
def test_near_integrator_model_simulates_right(duration):
    # issue 10: RollModel(1e-6, 5, 0.5).simulate was 2.5 % (10 s) to > 1000 % (long) off
    m = RollModel(1e-6, 5.0, 0.5)
    dt = 0.01
    t = np.arange(0.0, duration, dt)
    u = np.where(t > 1.0, 2.0, 0.0) + np.sin(0.7 * t)
    phi, phid = m.simulate(u, dt)
    ref = lsim_states(m.k1, m.k2, m.k, u, dt)
    assert rel_err(phi, ref[:, 0]) < 1e-9
    assert rel_err(phid, ref[:, 1]) < 1e-9


@settings(max_examples=40, deadline=None)
@given(k1=st.floats(1e-3, 4e4), k2=k2s, k=st.floats(0.01, 5.0),
       dt=st.sampled_from([1e-3, 0.01, 0.05]), seed=st.integers(0, 2**31))
def test_zoh_transfer_reproduces_zero_order_hold(k1, k2, k, dt, seed):
    # the discrete transfer function, run by lfilter on a held input, hits the continuous
    # response at the samples (scipy's tf-based cont2discrete loses digits here, so the
    # reference is lsim with the input held, not interpolated)
    a1, a0, b1, b0 = lti.zoh_transfer(k1, k2, k, dt)
    u = np.random.default_rng(seed).standard_normal(300)
    y = scipy.signal.lfilter([0.0, b1, b0], [1.0, a1, a0], u)
    a = np.array([[0.0, 1.0], [-k1, -k2]])
    t = dt * np.arange(u.size)
    _, ref, _ = scipy.signal.lsim((a, np.array([[0.0], [k]]), np.array([[1.0, 0.0]]),
                                   np.zeros((1, 1))), u, t, interp=False)
    assert rel_err(y, ref) < 1e-7


def test_varying_simulation_with_constant_parameters_is_the_fixed_one():
    u = np.cumsum(np.random.default_rng(3).standard_normal(500)) * 0.1
    n = u.size
    x = lti.varying_simulate(u, np.full(n, 200.0), np.full(n, 12.0), np.full(n, 1.4), 0.01,
                             np.array([0.2, 0.0]), np.array([50.0, 5.0, 0.3]))
    ref = lti.simulate_foh(200.0, 12.0, 1.4, u, 0.01, (0.2, 0.0))
    assert np.array_equal(x, ref)


def test_bad_step_refused():
    with pytest.raises(ValueError, match="dt must be positive"):
        lti.discretize_foh(200.0, 12.0, 1.4, 0.0)
