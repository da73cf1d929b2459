"""Bounded memory of the in-memory path: estimators run in chunks (rollid.stream), series
that are functions of the record and the model are computed when read (result.Lazy)."""

import pickle

import numpy as np
import pytest

from rollid import RollModel
from rollid.estimators.observer import SlidingModeObserver
from rollid.estimators.rls import RecursiveLeastSquares
from rollid.identify import identify, roll_angle_offline
from rollid.result import Lazy, MethodResult, constant_series
from rollid.stream import run_chunked
from rollid.testing import linear_drive

TRUTH = RollModel(150.0, 10.0, 1.2)


@pytest.fixture(scope="module")
def drive():
    return linear_drive(TRUTH, fs=200.0, duration=60.0)


@pytest.fixture(scope="module")
def ident(drive):
    d = drive
    return identify(d.t, d.ay, d.roll_rate, roll_angle=d.roll_angle)


@pytest.mark.parametrize("chunk", [1, 7, 1000, 10**6])
def test_chunked_rls_equals_one_call(drive, chunk):
    est = RecursiveLeastSquares(1.0 / 200.0)
    whole, st_whole = est.run(drive.ay, drive.roll_rate)
    n = 600 if chunk == 1 else drive.ay.size   # one sample at a time: a short stretch
    if n < drive.ay.size:
        whole, st_whole = est.run(drive.ay[:n], drive.roll_rate[:n])
    kept, st = run_chunked(est, drive.ay[:n], drive.roll_rate[:n], ("k1", "roll_angle"),
                           chunk=chunk)
    np.testing.assert_array_equal(kept["k1"], whole.k1)
    np.testing.assert_array_equal(kept["roll_angle"], whole.roll_angle)
    np.testing.assert_array_equal(st, st_whole)
    last, _ = run_chunked(est, drive.ay[:n], drive.roll_rate[:n], ("k2",), last=True,
                          chunk=chunk)
    assert last["k2"] == whole.k2[-1] or (np.isnan(last["k2"]) and np.isnan(whole.k2[-1]))


def test_chunked_observer_equals_one_call(drive):
    obs = SlidingModeObserver(1.0 / 200.0, TRUTH.k)
    whole = obs.run(drive.ay, drive.roll_rate)
    kept, _ = run_chunked(obs, drive.ay, drive.roll_rate, ("k1", "k2"), chunk=999)
    np.testing.assert_array_equal(kept["k1"], whole["k1"])
    np.testing.assert_array_equal(kept["k2"], whole["k2"])
    with pytest.raises(ValueError, match="chunk"):
        run_chunked(obs, drive.ay, drive.roll_rate, chunk=0)


def test_visit_sees_every_chunk_once_in_order(drive):
    # what a caller gathers beside the kept outputs (the covariance's sums in identify)
    est = RecursiveLeastSquares(1.0 / 200.0)
    whole, _ = est.run(drive.ay, drive.roll_rate)
    seen = []
    last, _ = run_chunked(est, drive.ay, drive.roll_rate, ("k1",), last=True, chunk=777,
                          visit=lambda i, out: seen.append((i, np.array(out.forgetting))))
    assert [i for i, _ in seen] == list(range(0, drive.ay.size, 777))
    np.testing.assert_array_equal(np.concatenate([f for _, f in seen]), whole.forgetting)
    assert last["k1"] == whole.k1[-1] or (np.isnan(last["k1"]) and np.isnan(whole.k1[-1]))


def test_final_roll_angle_is_computed_when_read_not_kept(ident):
    r = ident["rls"]
    assert r.valid
    # stored as a recipe, not as 2 × n floats
    assert isinstance(r.__dict__["roll_angle_final"], Lazy)
    assert isinstance(r.__dict__["roll_angle_fused"], Lazy)
    phi = r.roll_angle_final
    want, _ = roll_angle_offline(r.diagnostics["candidate_in_record_frame"], ident.record)
    np.testing.assert_array_equal(phi, want)
    assert not phi.flags.writeable              # shared while held: nobody may change it
    # held: the same memory (a row of one computation), not computed again
    assert np.shares_memory(r.roll_angle_final, phi)
    assert r.roll_rate_final.base is phi.base            # its sibling row of that run
    del phi
    # the online histories are recomputed too (a chunked run): the same numbers
    for name in ("k1", "k2", "k", "roll_angle", "roll_rate"):
        assert isinstance(r.__dict__[name], Lazy)
    k1 = r.k1
    assert r.roll_angle.base is k1.base
    assert np.isfinite(k1[-1]) and k1[-1] == r.diagnostics["candidate_in_record_frame"].k1
    del k1
    oe = ident["oe"]
    for name in ("k1", "k2", "k"):              # a fixed model's "history": 0 bytes
        h = getattr(oe, name)
        assert h.strides == (0,) and h.shape == ident.record.t.shape
    assert oe.k1[0] == oe.model.k1


def test_lazy_series_pickle_and_replace(ident):
    r = ident["smo"]
    back = pickle.loads(pickle.dumps(r))
    np.testing.assert_array_equal(back.roll_angle, r.roll_angle)
    np.testing.assert_array_equal(back.roll_angle_final, r.roll_angle_final)
    r2 = r.replace(reasons=("x",))
    assert isinstance(r2.__dict__["roll_angle"], Lazy) and r2.reasons == ("x",)


def test_lazy_parts_share_one_computation():
    calls = []

    def two(n):
        calls.append(n)
        return np.stack([np.arange(float(n)), np.ones(n)])

    g = Lazy(two, 4)
    z = constant_series(np.nan, 4)
    r = MethodResult("rls", "default", None, False, ("x",), np.arange(4.0), z, z, z, {},
                     g.part(0), g.part(1), z, z)
    a = r.roll_angle
    b = r.roll_rate                              # a holds the computation: not again
    assert len(calls) == 1 and a[3] == 3.0 and b[0] == 1.0 and a.base is b.base
    assert r.roll_angle_fused is None           # the field's default
    with pytest.raises(ValueError):
        a[0] = 1.0                               # shared: read-only
    del a, b
    assert r.roll_angle[1] == 1.0                # nobody held it: computed again
    assert len(calls) == 2


def _counted_lazy(n, calls):
    """A 2-row Lazy with a streaming twin that counts its runs."""
    from rollid.result import streams

    def twin(n, chunk):
        calls.append(n)
        x = np.arange(float(n))
        for i in range(0, n, chunk):
            yield (x[i:i + chunk], -x[i:i + chunk])

    @streams(twin)
    def rows(n):
        x = np.arange(float(n))
        return np.stack([x, -x])

    return Lazy(rows, n)


def _doubled_blocks(src, n, chunk):
    from rollid.result import series_blocks

    for _, (b,) in series_blocks([src], n, chunk):
        yield 2.0 * b


def test_readers_in_lock_step_share_one_stream():
    """A series streamed beside another series computed from it (as the online roll
    angle from the observer's k1) runs the estimator once, with the same numbers."""
    from rollid.result import series_blocks, streams

    calls = []
    g = _counted_lazy(1000, calls)

    @streams(_doubled_blocks)
    def doubled(src, n):
        return 2.0 * np.asarray(src())

    d = Lazy(doubled, g.part(0), 1000)
    got = [np.concatenate(x) for x in zip(*(b for _, b in series_blocks(
        [g.part(0), d, g.part(1)], 1000, 64)), strict=True)]
    assert len(calls) == 1
    x = np.arange(1000.0)
    for a, b in zip(got, (x, 2.0 * x, -x), strict=True):
        np.testing.assert_array_equal(a, b)
    assert not g._shared                      # the stream is gone when its readers are
    list(g.iter_blocks(64))
    assert len(calls) == 2                    # a later pass runs it again (nothing held)


def test_a_lagging_or_abandoned_reader_gets_the_same_numbers():
    from rollid.result import SHARED_MAX

    calls = []
    g = _counted_lazy(1000, calls)
    whole = np.arange(1000.0)
    lag = g.part(0).iter_blocks(10)
    first = next(lag)
    ahead = np.concatenate(list(g.part(0).iter_blocks(10)))   # runs far ahead
    rest = np.concatenate([first, *lag])
    np.testing.assert_array_equal(ahead, whole)
    np.testing.assert_array_equal(rest, whole)
    assert len(calls) == 2 and len(g._shared) == 0
    # at most SHARED_MAX blocks were buffered for the lagging reader
    gone = g.part(1).iter_blocks(10)
    next(gone)
    del gone                                  # abandoned: unregistered
    assert not g._shared
    np.testing.assert_array_equal(np.concatenate(list(g.part(1).iter_blocks(10))), -whole)
    assert SHARED_MAX >= 2


def test_settle_times_with_known_last_values_equal_those_found(ident):
    from rollid.result import settle_times

    for r in ident.methods.values():
        hist = {k: np.array(getattr(r, k)) for k in ("k1", "k2", "k")}
        last = {k: float(v[-1]) for k, v in hist.items()}
        a = settle_times(r.t, hist, r.roll_angle, r.roll_angle_final)
        b = settle_times(r.t, hist, r.roll_angle, r.roll_angle_final, last=last)
        c = settle_times(r.t, hist, None, None, last=last)
        assert list(a) == list(b) == list(c)
        for k in a:
            assert (np.isnan(a[k]) and np.isnan(b[k])) or a[k] == b[k]
            if k != "roll_angle":
                assert (np.isnan(a[k]) and np.isnan(c[k])) or a[k] == c[k]


# -- whole-record figures by blocks: the same numbers as the one-array formulas -----------

def _ref_last_outside(t, outside):
    if not outside.any():
        return float(t[0])
    last = int(np.flatnonzero(outside)[-1])
    return float(t[last + 1]) if last + 1 < t.size else float("nan")


def _ref_figures(t, ref, est, dref, dest, t_from):
    sel = t >= t_from
    if not sel.any():
        return (np.nan,) * 4
    e = ref[sel] - est[sel]
    peak = float(np.max(np.abs(ref)))
    max_e = float(np.max(np.abs(e)))
    max_ed = np.degrees(float(np.max(np.abs(dref[sel] - dest[sel]))))
    return (np.degrees(max_e), 100 * max_e / peak, np.degrees(np.sqrt(np.mean(e * e))), max_ed)


@pytest.mark.parametrize("block", [1, 7, 1000, 10**6])
def test_block_reductions_equal_whole_array_formulas(monkeypatch, block):
    import rollid.result as res
    import rollid.scores as sc

    monkeypatch.setattr(res, "BLOCK", block)
    rng = np.random.default_rng(3)
    n = 5003
    t = np.arange(n) * 0.01
    final = np.sin(0.01 * np.arange(n)) + 0.1 * rng.standard_normal(n)
    online = final + np.exp(-np.arange(n) / 900.0) * rng.standard_normal(n)
    online[:40] = np.nan                       # not yet defined: not settled
    hist = 2.0 + np.exp(-np.arange(n) / 700.0) * rng.standard_normal(n)
    # settle times
    want = _ref_last_outside(t, ~(np.abs(hist - hist[-1]) <= 0.05 * abs(hist[-1])))
    assert res.settle_time(t, hist, 0.05) == want
    peak = float(np.max(np.abs(final)))
    want = _ref_last_outside(t, ~(np.abs(online - final) <= 0.05 * peak))
    assert res.roll_settle_time(t, online, final, 0.05) == want
    bad = final.copy()
    bad[17] = np.nan
    assert np.isnan(res.roll_settle_time(t, online, bad, 0.05))
    # error figures (rounding of the sum of squares aside: summed by blocks)
    d_ref, d_est = np.gradient(final), np.gradient(online)
    for t_from in (0.0, 12.345, t[-1], t[-1] + 1, np.nan):
        got = res.error_figures(t, final, online, d_ref, d_est, t_from)
        exp = _ref_figures(t, final, online, d_ref, d_est, t_from)
        np.testing.assert_allclose(
            [got.max_phi_deg, got.max_phi_pct, got.rms_phi_deg, got.max_phidot_dps], exp,
            rtol=1e-12)
    # the roll-rate residual of method_scores: nan ignored, nan when nothing is finite
    with np.errstate(invalid="ignore"):
        e = np.abs(d_ref - d_est)
    for t0 in (0.0, 30.0):
        sel = t >= t0
        assert sc._max_abs_difference(d_ref, d_est, t, t0) == \
            np.degrees(np.nanmax(e[sel]))
    assert np.isnan(sc._max_abs_difference(d_ref, np.full(n, np.nan), t, 0.0))


@pytest.mark.parametrize("chunk", [1, 7, 1000, 10**6])
def test_final_roll_angle_in_chunks_equals_one_simulation(drive, chunk):
    from rollid.identify import _offline_rows
    from rollid.record import Record

    d = drive
    n = 700 if chunk == 1 else d.t.size
    rec = Record(t=d.t[:n], ay=d.ay[:n], roll_rate=d.roll_rate[:n])
    phi, phid = roll_angle_offline(TRUTH, rec)
    rows = _offline_rows(TRUTH, rec, chunk=chunk)
    np.testing.assert_array_equal(rows[0], phi)
    np.testing.assert_array_equal(rows[1], phid)


@pytest.mark.parametrize("chunk", [1, 7, 1000, 10**6])
def test_streamed_series_equal_the_whole_ones(ident, chunk):
    """Every series with a streaming twin gives, block by block, the array it computes."""
    n = ident.record.n
    for r in ident.methods.values():
        for name in ("k1", "k2", "k", "roll_angle", "roll_rate", "roll_angle_final",
                     "roll_rate_final", "roll_angle_fused"):
            src = r.source(name)
            if not isinstance(src, Lazy):
                continue
            if chunk == 1 and name not in ("roll_angle_final", "roll_angle_fused"):
                continue        # one sample at a time through an estimator: slow, above
            whole = np.asarray(getattr(r, name))
            got = np.concatenate(list(src.iter_blocks(chunk)))
            assert got.shape == (n,)
            np.testing.assert_array_equal(got, whole, err_msg=f"{r.method} {name}")


def test_figures_from_streams_equal_figures_from_arrays(ident):
    """Settle times and error figures read the Lazy series by blocks: the same numbers as
    from the series computed whole."""
    from rollid.result import error_figures, settle_times
    from rollid.scores import method_scores

    rec = ident.record
    for r in ident.methods.values():
        arrays = {k: np.array(getattr(r, k)) for k in ("k1", "k2", "k", "roll_angle",
                                                        "roll_rate", "roll_angle_final",
                                                        "roll_rate_final")}
        want = settle_times(r.t, {k: arrays[k] for k in ("k1", "k2", "k")},
                            arrays["roll_angle"], arrays["roll_angle_final"])
        assert want == r.settle or all(
            (np.isnan(a) and np.isnan(b)) or a == b
            for a, b in zip(want.values(), r.settle.values(), strict=True))
        sc = method_scores(r, ident)
        if sc.final is not None:
            ref = error_figures(r.t, rec.roll_angle, arrays["roll_angle_final"], rec.roll_rate,
                                arrays["roll_rate_final"], r.error_start(final=True))
            assert sc.final == ref
        if sc.online is not None:
            ref = error_figures(r.t, rec.roll_angle, arrays["roll_angle"], rec.roll_rate,
                                arrays["roll_rate"], r.error_start())
            assert sc.online == ref


@pytest.mark.parametrize("chunk", [1, 7, 1000, 10**6])
def test_online_roll_angle_in_chunks_equals_one_simulation(drive, chunk):
    """The observer's online roll angle (parameters as they evolve, step rebuilt when they
    move) simulated in chunks: the same numbers as one call."""
    from rollid.identify import _online_blocks, _online_rows
    from rollid.record import Record

    d = drive
    n = 900 if chunk == 1 else d.t.size
    rec = Record(t=d.t[:n], ay=d.ay[:n], roll_rate=d.roll_rate[:n])
    obs = SlidingModeObserver(1.0 / 200.0, TRUTH.k)
    kept, _ = run_chunked(obs, rec.ay, rec.roll_rate, ("k1", "k2"))
    kh = constant_series(TRUTH.k, n)
    whole = _online_rows(rec, kept["k1"], kept["k2"], kh)
    got = np.concatenate(list(_online_blocks(rec, kept["k1"], kept["k2"], kh, chunk=chunk)),
                         axis=1)
    np.testing.assert_array_equal(got, whole)


@pytest.mark.parametrize("chunk", [7, 1000, 10**9])
def test_analysis_view_in_chunks_is_the_whole_view(chunk, monkeypatch):
    """The analysis view decimated chunk by chunk (a long, mapped record) is bit-identical
    to one call per channel: no sample dropped or repeated at a chunk boundary."""
    from rollid import identify
    from rollid.record import Record

    d = linear_drive(RollModel(150.0, 10.0, 1.2), fs=1000.0, duration=3.0, oversample=2)
    rec = Record(t=d.t, ay=d.ay, roll_rate=d.roll_rate, roll_angle=d.roll_angle)
    whole = identify.analysis_view(rec)
    monkeypatch.setattr(identify, "VIEW_CHUNK", chunk)
    view = identify.analysis_view(rec)
    for role in ("t", "ay", "roll_rate", "roll_angle"):
        np.testing.assert_array_equal(getattr(view, role), getattr(whole, role))
    assert view.n == -(-rec.n // 10)
