"""The one-sample adapters give the core estimators' own numbers, sample by sample."""

from __future__ import annotations

import numpy as np
import pytest

from rollid.estimators.observer import SlidingModeObserver
from rollid.estimators.rls import DEFAULT_PRIOR, RecursiveLeastSquares
from rollid.identify import roll_angle_online
from rollid.live.streams import FusionStream, RLSStream, RollAngleStream, SMOStream
from rollid.record import Record
from rollid.roll_angle import fuse_reference


@pytest.fixture(scope="module")
def rec(run_mems):
    r = run_mems.record
    return r.slice(0, 1500)


def test_rls_stream_equals_process(rec):
    est = RecursiveLeastSquares(rec.dt)
    out, state = est.run(rec.ay, rec.roll_rate)
    s = RLSStream(est)
    k1 = np.array([s.step(a, p)[0] for a, p in zip(rec.ay, rec.roll_rate, strict=True)])
    np.testing.assert_array_equal(k1, out.k1)
    np.testing.assert_array_equal(s.state, state)
    assert s.model()[0] == est.model(state)[0]


def test_smo_stream_equals_process_and_set_k(rec):
    obs = SlidingModeObserver(rec.dt, 0.9)
    ref = obs.run(rec.ay, rec.roll_rate)
    s = SMOStream(obs)
    got = np.array([s.step(a, p) for a, p in zip(rec.ay, rec.roll_rate, strict=True)])
    np.testing.assert_array_equal(got[:, 0], ref["k1"])
    np.testing.assert_array_equal(got[:, 1], ref["k2"])
    # changing k mid-stream = an observer built with the new k, continued from the state
    n = 700
    s2 = SMOStream(obs)
    for a, p in zip(rec.ay[:n], rec.roll_rate[:n], strict=True):
        s2.step(a, p)
    s2.set_k(1.1)
    tail = np.array([s2.step(a, p) for a, p in zip(rec.ay[n:], rec.roll_rate[n:],
                                                   strict=True)])
    obs11 = SlidingModeObserver(rec.dt, 1.1)
    _, st = obs.process(rec.ay[:n], rec.roll_rate[:n], obs.initial_state())
    ref2, _ = obs11.process(rec.ay[n:], rec.roll_rate[n:], st)
    np.testing.assert_array_equal(tail[:, 0], ref2["k1"])


def test_roll_angle_and_fusion_streams(rec):
    rng = np.random.default_rng(0)
    n = rec.n
    k1 = np.where(np.arange(n) < 300, np.nan, 110 + rng.normal(0, 1, n))
    k2 = np.where(np.arange(n) < 300, np.nan, 7 + rng.normal(0, 0.1, n))
    k = np.full(n, 0.9)
    phi_ref, _ = roll_angle_online(rec, k1, k2, k)
    s = RollAngleStream(rec.dt, DEFAULT_PRIOR)
    phi = np.array([s.step(a, p1, p2, pk) for a, p1, p2, pk in zip(rec.ay, k1, k2, k,
                                                                     strict=True)])
    np.testing.assert_allclose(phi, phi_ref, rtol=0, atol=1e-12)
    fused_ref = fuse_reference(phi_ref, rec.roll_rate, rec.dt)
    f = FusionStream(rec.dt, 0.3)
    fused = np.array([f.step(r, p) for r, p in zip(phi, rec.roll_rate, strict=True)])
    np.testing.assert_allclose(fused, fused_ref, rtol=0, atol=1e-12)
    # a state taken mid-stream resumes identically
    s2 = RollAngleStream(rec.dt, DEFAULT_PRIOR)
    for i in range(500):
        s2.step(rec.ay[i], k1[i], k2[i], k[i])
    s3 = RollAngleStream(rec.dt, DEFAULT_PRIOR, s2.get_state())
    assert [s3.step(rec.ay[i], k1[i], k2[i], k[i]) for i in range(500, 600)] == \
        pytest.approx(phi[500:600], abs=1e-12)
    assert isinstance(rec, Record)


def test_horizon_stream_equals_the_filter(run_mems):
    """The online roll to the horizontal is HorizonFilter.process, sample by sample; the
    bank low-pass starts in steady state and is causal."""
    from rollid.live.streams import HorizonStream
    from rollid.road import HorizonFilter, kinematic_roll

    tab = run_mems.table.iloc[:1500]
    ay, rr = tab["ay"].to_numpy(), tab["roll_rate"].to_numpy()
    v, r = tab["speed"].to_numpy(), tab["yaw_rate"].to_numpy()
    dt = run_mems.record.dt
    hf = HorizonFilter(dt)
    ref, _ = hf.process(kinematic_roll(ay, v, r), rr, hf.initial_state())
    hs = HorizonStream(dt)
    got = np.array([hs.step(a, p, s, y, 0.0) for a, p, s, y in zip(ay, rr, v, r,
                                                                      strict=True)])
    np.testing.assert_allclose(got[:, 0], ref.roll_angle, rtol=0, atol=1e-12)
    # bank = low-passed φ_h − body roll (0 here): the first value is φ_h itself
    assert got[0, 1] == pytest.approx(got[0, 0], abs=1e-12)
    hs2 = HorizonStream(dt)
    assert all(np.isnan(hs2.step(0.1, 0.0, float("nan"), 0.0, 0.0)))   # no speed yet
    assert not hs2.started and np.isfinite(hs2.step(0.1, 0.0, 20.0, 0.0, 0.0)[0])
