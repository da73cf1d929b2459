"""Shortcuts of the online methods' stages give the numbers of the long way, bit for bit:
a prefix of the record is read off the main pass (no run of its own), and a stretch
of a validated record is not validated again (tests/test_record.py)."""

import numpy as np
import pytest

from rollid import RollModel
from rollid import identify as ident_mod
from rollid.estimators.observer import SlidingModeObserver
from rollid.estimators.rls import RecursiveLeastSquares
from rollid.identify import identify
from rollid.policy import DEFAULT_POLICY
from rollid.record import Record
from rollid.stream import run_chunked
from rollid.testing import linear_drive

TRUTH = RollModel(200.0, 12.0, 1.4)


@pytest.fixture(scope="module")
def drive():
    return linear_drive(TRUTH, fs=100.0, duration=40.0)


@pytest.mark.parametrize("make", [lambda dt: RecursiveLeastSquares(dt),
                                  lambda dt: RecursiveLeastSquares.paper(dt),
                                  lambda dt: SlidingModeObserver(dt, TRUTH.k)])
def test_snapshot_is_the_state_of_a_run_over_the_prefix(drive, make):
    est = make(0.01)
    n = drive.ay.size
    cuts = [1, 777, 1000, 2001, n]          # inside a chunk, on a boundary, the end
    snaps = {m: None for m in cuts}
    kept, st = run_chunked(est, drive.ay, drive.roll_rate, ("k1",), chunk=1000,
                           snapshots=snaps)
    plain, st_plain = run_chunked(est, drive.ay, drive.roll_rate, ("k1",), chunk=1000)
    np.testing.assert_array_equal(kept["k1"], plain["k1"])     # the run is unchanged
    np.testing.assert_array_equal(st, st_plain)
    for m in cuts:
        _, want = run_chunked(est, drive.ay[:m], drive.roll_rate[:m])
        np.testing.assert_array_equal(snaps[m], want)


def test_prefix_fold_from_the_main_pass_equals_its_own_run(drive, monkeypatch):
    rec = Record(t=drive.t, ay=drive.ay, roll_rate=drive.roll_rate)
    prefix = ident_mod._prefix_folds(rec, DEFAULT_POLICY)
    assert len(prefix) == 1                 # the first of two folds trains on [t0, mid]
    fast = identify(drive.t, drive.ay, drive.roll_rate, methods=["rls", "smo"])
    runs = []
    real = ident_mod._rls_model

    def counted(r, *a, **k):
        runs.append(r.n)
        return real(r, *a, **k)

    monkeypatch.setattr(ident_mod, "_prefix_folds", lambda record, policy: [])
    monkeypatch.setattr(ident_mod, "_rls_model", counted)
    slow = identify(drive.t, drive.ay, drive.roll_rate, methods=["rls", "smo"])
    assert prefix[0] in runs                # the long way did run the prefix fold
    for name in ("rls", "smo"):
        a, b = fast[name].diagnostics["held_out"], slow[name].diagnostics["held_out"]
        assert a["fold_models"] == b["fold_models"] and a["fold_models"][0] is not None
        assert a == b
        assert fast[name].model == slow[name].model


@pytest.mark.parametrize("paper", [False, True])
def test_model_only_rls_gives_the_same_model_without_the_roll_angle(drive, paper):
    est = RecursiveLeastSquares.paper(0.01) if paper else RecursiveLeastSquares(0.01)
    fast = est.model_only()
    names = ("k1", "k2", "k", "status", "updated", "forgetting")
    full, st_full = run_chunked(est, drive.ay, drive.roll_rate, names + ("roll_angle",),
                                chunk=999)
    part, st = run_chunked(fast, drive.ay, drive.roll_rate, names + ("roll_angle",),
                           chunk=999)
    for name in names:
        np.testing.assert_array_equal(part[name], full[name])
    assert np.isnan(part["roll_angle"]).all() and np.isfinite(full["roll_angle"]).all()
    assert est.model(st)[0] == est.model(st_full)[0] and est.model(st)[0] is not None
    np.testing.assert_array_equal(est.theta(st), est.theta(st_full))
    np.testing.assert_array_equal(est.covariance(st), est.covariance(st_full))
    assert est.n_updates(st) == est.n_updates(st_full)
    # the states differ only where the roll angle lives, and there they are nan: a run
    # continued from one with the roll angle on cannot give a wrong one
    differ = ~((st == st_full) | (np.isnan(st) & np.isnan(st_full)))
    assert differ.any() and np.isnan(st[differ]).any()
    more, _ = est.process(drive.ay[:50], drive.roll_rate[:50], st)
    assert np.isnan(more.roll_angle).all()
    assert not np.isnan(est.run(drive.ay, drive.roll_rate)[0].roll_angle).any()  # unchanged


def _rows_long_way(obs, outs, q):
    """CovarianceRows' sums, flags and counts by numpy over the whole run (what its add()
    computed per chunk before the compiled pass)."""
    from rollid.estimators.observer import REGRESSION_OUTPUTS

    ex, z1, z2, inj = (np.concatenate([np.asarray(o[k], float) for o in outs])
                       for k in REGRESSION_OUTPUTS)
    k = (ex > 0.5) & np.isfinite(z1) & np.isfinite(z2) & np.isfinite(inj)
    p0, p1, b = np.where(k, z1, 0.0), np.where(k, z2 / obs._omega, 0.0), np.where(k, inj, 0.0)
    cnt = np.cumsum(k)
    w = np.where(k, obs.forgetting ** (cnt[-1] - cnt), 0.0)
    h = np.array([[w * p0 @ p0, w * p0 @ p1], [w * p0 @ p1, w * p1 @ p1]])
    g = np.array([[p0 @ p0, p0 @ p1], [p0 @ p1, p1 @ p1]])
    return k[::q], cnt[::q], h, g, np.array([b @ p0, b @ p1]), float(b @ b), int(cnt[-1])


@pytest.mark.parametrize("forgetting", [1.0, 0.999])
def test_compiled_covariance_rows_equal_the_numpy_sums(forgetting):
    d = linear_drive(TRUTH, fs=1000.0, duration=20.0)
    rng = np.random.default_rng(5)
    rr = d.roll_rate + 1e-3 * rng.standard_normal(d.t.size)
    obs = SlidingModeObserver(1e-3, TRUTH.k, forgetting=forgetting)
    rows = obs.covariance_rows(d.t.size)
    assert rows.q == 10
    outs = []
    st = obs.initial_state()
    for a in range(0, d.t.size, 3333):      # chunks not a multiple of q: the grid moves
        out, st = obs.process(d.ay[a:a + 3333], rr[a:a + 3333], st)
        if a == 0:
            out = dict(out, injection=out["injection"].copy())
            out["injection"][100:200] = np.nan     # left out like a gate closed
        outs.append(out)
        rows.add(out)
    ok, count, h, g, gb, bb, n_ok = _rows_long_way(obs, outs, 10)
    np.testing.assert_array_equal(rows.ok, ok)
    np.testing.assert_array_equal(rows.count, count)
    assert rows.n_ok == n_ok and 0 < n_ok < d.t.size - 100
    np.testing.assert_allclose(rows.h, h, rtol=1e-11)
    np.testing.assert_allclose(rows._g, g, rtol=1e-11)
    np.testing.assert_allclose(rows._gb, gb, rtol=1e-11)
    assert rows._bb == pytest.approx(bb, rel=1e-11)


def test_final_only_observer_gives_the_same_final_estimate_and_states(drive):
    obs = SlidingModeObserver(0.01, TRUTH.k)
    fast = obs.final_only()
    for chunk in (1, 999, 10**6):
        full, st = run_chunked(obs, drive.ay, drive.roll_rate, ("k1", "k2"), chunk=chunk)
        last, st_fast = run_chunked(fast, drive.ay, drive.roll_rate, ("k1", "k2"),
                                    last=True, chunk=chunk)
        np.testing.assert_array_equal(st_fast, st)
        assert last["k1"] == full["k1"][-1] and last["k2"] == full["k2"][-1]
        assert np.isfinite(last["k1"])
    out, _ = fast.process(drive.ay[:100], drive.roll_rate[:100], fast.initial_state())
    assert all(v.size == 1 for v in out.values())
    # kept per sample it cannot be: refused, not filled with one sample per chunk
    with pytest.raises(ValueError, match="last=True"):
        run_chunked(fast, drive.ay, drive.roll_rate, ("k1",))


def test_observer_histories_kept_for_the_settle_pass_equal_a_second_run(drive, monkeypatch):
    from rollid.scores import scores

    d = drive
    kept = identify(d.t, d.ay, d.roll_rate, roll_angle=d.roll_angle, methods=["rls", "smo"])
    runs = []
    real = ident_mod._smo_rows.blocks

    def counted(*a, **k):
        runs.append(1)
        yield from real(*a, **k)

    monkeypatch.setattr(ident_mod._smo_rows, "blocks", counted)
    kept2 = identify(d.t, d.ay, d.roll_rate, roll_angle=d.roll_angle, methods=["rls", "smo"])
    assert not runs                          # the settle pass read the kept histories
    monkeypatch.setattr(ident_mod, "SMO_KEEP_MAX", 0)
    streamed = identify(d.t, d.ay, d.roll_rate, roll_angle=d.roll_angle,
                        methods=["rls", "smo"])
    assert runs                              # ... and here ran the observer again
    a, b = kept["smo"], streamed["smo"]
    assert a.settle == b.settle and np.isfinite(a.settle_time)
    assert a.model == b.model and a.diagnostics["held_out"] == b.diagnostics["held_out"]
    assert scores(kept)["smo"] == scores(streamed)["smo"] == scores(kept2)["smo"]
    np.testing.assert_array_equal(a.k1, b.k1)
    np.testing.assert_array_equal(a.roll_angle, b.roll_angle)


def test_compiled_weighted_gram_equals_the_einsums():
    from rollid.uncertainty import _weighted_gram

    rng = np.random.default_rng(7)
    a = rng.standard_normal((513, 5)) + 1j * rng.standard_normal((513, 5))
    b = rng.standard_normal((513, 1)) + 1j * rng.standard_normal((513, 1))
    w = rng.random(513)
    wc = w * np.exp(1j * rng.uniform(-1, 1, 513))
    xw = a * w[:, None]
    want = np.einsum("fi,fj->ij", xw.real, a.real) + np.einsum("fi,fj->ij", xw.imag, a.imag)
    got = _weighted_gram(a, a, w.astype(complex), True)
    np.testing.assert_allclose(got, want, rtol=1e-12)
    assert np.array_equal(got, got.T)
    xc = a * wc[:, None]
    want = np.einsum("fi,fj->ij", xc.real, b.real) + np.einsum("fi,fj->ij", xc.imag, b.imag)
    np.testing.assert_allclose(_weighted_gram(a, b, wc, False), want, rtol=1e-12)


@pytest.mark.parametrize("paper", [False, True])
def test_final_only_rls_ends_in_the_same_state(drive, paper):
    est = RecursiveLeastSquares.paper(0.01) if paper else RecursiveLeastSquares(0.01)
    for chunk in (1, 999, 10**6):
        full, st = run_chunked(est.model_only(), drive.ay, drive.roll_rate, ("k1", "k"),
                               chunk=chunk)
        last, st_fast = run_chunked(est.final_only(), drive.ay, drive.roll_rate,
                                    ("k1", "k"), last=True, chunk=chunk)
        np.testing.assert_array_equal(st_fast, st)
        assert last["k1"] == full["k1"][-1] and last["k"] == full["k"][-1]
    out, _ = est.final_only().process(drive.ay[:10], drive.roll_rate[:10],
                                      est.initial_state())
    assert out.k1.size == 1 and out.updated.size == 1
