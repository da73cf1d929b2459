"""The online alignment rule: linear interpolation onto the grid, gaps not bridged."""

from __future__ import annotations

import numpy as np

from rollid.live.align import Held, OnlineAligner


def _run(al, samples):
    out = []
    for role, t, x in samples:
        out.extend(al.push(role, t, x))
    return np.array(out)


def test_same_message_passes_through():
    t = np.arange(200) * 0.01
    s = []
    for i, ti in enumerate(t):
        s += [("ay", ti, float(i)), ("roll_rate", ti, float(-i))]
    g = _run(OnlineAligner(0.01), s)
    np.testing.assert_allclose(g[:, 0], t, atol=1e-12)
    np.testing.assert_array_equal(g[:, 1], np.arange(200.0))
    np.testing.assert_array_equal(g[:, 2], -np.arange(200.0))


def test_jitter_and_rates_are_linearly_interpolated():
    rng = np.random.default_rng(1)
    ta = np.arange(400) * 0.01 + rng.uniform(-0.003, 0.003, 400)
    tr = np.arange(200) * 0.02 + 0.004 + rng.uniform(-0.003, 0.003, 200)
    fa, fr = np.sin(3 * ta), np.cos(2 * tr)
    s = sorted([("ay", t, x) for t, x in zip(ta, fa, strict=True)]
               + [("roll_rate", t, x) for t, x in zip(tr, fr, strict=True)],
               key=lambda z: z[1])
    al = OnlineAligner(0.01)
    g = _run(al, s)
    t0 = max(ta[0], tr[0])
    np.testing.assert_allclose(g[:, 0], t0 + 0.01 * np.arange(len(g)), atol=1e-9)
    # the readers' rule: np.interp of each signal at the grid
    np.testing.assert_allclose(g[:, 1], np.interp(g[:, 0], ta, fa), atol=1e-12)
    np.testing.assert_allclose(g[:, 2], np.interp(g[:, 0], tr, fr), atol=1e-12)
    # causal: no grid sample beyond what both signals have reached
    assert g[-1, 0] <= min(ta[-1], tr[-1]) + 1e-9
    assert al.gaps == 0 and al.dropped == 0


def test_gap_restarts_grid_and_back_in_time_is_dropped():
    al = OnlineAligner(0.01, max_gap=0.1)
    s = []
    for i in range(50):
        s += [("ay", i * 0.01, 1.0), ("roll_rate", i * 0.01, 2.0)]
    s += [("ay", 0.45, 9.0)]           # a little back in time: dropped
    for i in range(80, 100):             # 0.31 s without frames: not bridged
        s += [("ay", i * 0.01 + 0.005, 1.0), ("roll_rate", i * 0.01 + 0.005, 2.0)]
    g = _run(al, s)
    assert al.dropped == 1
    assert al.gaps == 1
    assert not np.any((g[:, 0] > 0.495) & (g[:, 0] < 0.80))
    np.testing.assert_allclose(g[50:, 0], 0.805 + 0.01 * np.arange(len(g) - 50), atol=1e-9)


def test_held_signal():
    h = Held()
    assert np.isnan(h.at(0.0))
    h.push(0.0, 1.0)
    assert h.at(5.0) == 1.0
    h.push(1.0, 3.0)
    assert h.at(0.5) == 2.0 and h.at(2.0) == 3.0


def test_far_back_in_time_is_a_new_time_base():
    al = OnlineAligner(0.01, max_gap=0.1)
    s = []
    for i in range(50):
        s += [("ay", 100 + i * 0.01, 1.0), ("roll_rate", 100 + i * 0.01, 2.0)]
    for i in range(50):
        s += [("ay", i * 0.01, 3.0), ("roll_rate", i * 0.01, 4.0)]
    g = _run(al, s)
    assert len(g) == 100 and al.gaps == 1 and al.dropped == 0
    np.testing.assert_allclose(g[50:, 0], 0.01 * np.arange(50), atol=1e-9)
    assert np.all(g[50:, 1] == 3.0)


def test_push_pair_equals_two_pushes():
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.choice([0.01, 0.0099, 0.0101, 0.013, 0.25, 0.01], 600,
                             p=[0.5, 0.15, 0.15, 0.1, 0.02, 0.08]))
    t[300:] -= 5.0                                          # a new time base too
    x = rng.normal(size=(600, 2))
    a1, a2 = OnlineAligner(0.01), OnlineAligner(0.01)
    g1, g2 = [], []
    for ti, (u, y) in zip(t, x, strict=True):
        g1 += list(a1.push("ay", ti, u)) + list(a1.push("roll_rate", ti, y))
        g2 += a2.push_pair(ti, u, y)
    assert len(g1) == len(g2) > 400
    np.testing.assert_array_equal(np.array(g1), np.array(g2))
    assert (a1.gaps, a1.dropped) == (a2.gaps, a2.dropped)
