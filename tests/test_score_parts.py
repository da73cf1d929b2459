"""The error figures gathered in the settle pass (scores.ScoreParts, identify._finish) are
the figures of a pass of their own over the same window, or are not used."""

import math

import numpy as np
import pytest

import rollid.result as res
import rollid.scores as sc
from rollid import RollModel
from rollid.identify import identify
from rollid.result import constant_series
from rollid.testing import linear_drive

TRUTH = RollModel(150.0, 10.0, 1.2)


def _same(a, b) -> bool:
    """Equal figures, nan equal to nan."""
    if a is None or b is None:
        return a is b
    da, db = a.as_dict(), b.as_dict()
    return da.keys() == db.keys() and all(
        (isinstance(x, float) and math.isnan(x) and math.isnan(y)) or x == y
        for x, y in zip(da.values(), db.values(), strict=True))


def _equal_scores(got, want) -> None:
    assert got.used == want.used
    assert got.notes == want.notes
    assert got.online_valid == want.online_valid
    for name in ("online", "fused", "final"):
        assert _same(getattr(got, name), getattr(want, name)), name
    assert got.residual_from == want.residual_from
    assert got.roll_rate_residual_dps == want.roll_rate_residual_dps or (
        math.isnan(got.roll_rate_residual_dps) and math.isnan(want.roll_rate_residual_dps))


@pytest.fixture(scope="module", params=[97, 4096])
def case(request):
    """An identification whose series are read in blocks of 97 or 4096 samples (many
    blocks: the window's start moves with the settle times while the pass reads)."""
    mp = pytest.MonkeyPatch()
    mp.setattr(res, "BLOCK", request.param)
    d = linear_drive(TRUTH, fs=200.0, duration=40.0)
    rng = np.random.default_rng(5)
    ident = identify(d.t, d.ay, d.roll_rate + 2e-3 * rng.standard_normal(d.t.size),
                     roll_angle=d.roll_angle)
    yield ident
    mp.undo()


def test_figures_from_the_settle_pass_equal_a_pass_of_their_own(case, monkeypatch):
    monkeypatch.setattr(res, "BLOCK", 97 if case["rls"].score_parts.blocks[0][1] == 97
                        else 4096)
    for r in case.methods.values():
        assert isinstance(r.score_parts, sc.ScoreParts)
        alone = sc.method_scores(r.replace(score_parts=None), case)
        # the gathered sums are used: no pass over the series at all
        with monkeypatch.context() as m:
            m.setattr(sc, "series_blocks", lambda *a, **k: pytest.fail("a pass was run"))
            got = sc.method_scores(r, case)
        _equal_scores(got, alone)
        assert got.online is not None and got.final is not None


def test_another_window_or_other_series_take_a_pass_of_their_own(case, monkeypatch):
    monkeypatch.setattr(res, "BLOCK", 97 if case["rls"].score_parts.blocks[0][1] == 97
                        else 4096)
    r = case["rls"]
    t_from = float(r.t[0]) + 0.37 * float(r.t[-1] - r.t[0])
    _equal_scores(sc.method_scores(r, case, t_from),
                  sc.method_scores(r.replace(score_parts=None), case, t_from))
    # a result whose final roll angle was replaced: the parts are not its figures
    other = r.replace(roll_angle_final=np.asarray(r.roll_angle_final) + 1e-3)
    assert not other.score_parts.fits(other, sc.score_series(other, case.record, True, True))
    got = sc.method_scores(other, case)
    _equal_scores(got, sc.method_scores(other.replace(score_parts=None), case))
    assert not _same(got.final, sc.method_scores(r, case).final)
    # as identify._invalidate leaves one (no model used): the figures still read are of
    # the same series, the parts serve them
    nan = constant_series(np.nan, r.t.size)
    none = r.replace(roll_angle_final=nan, roll_rate_final=nan, roll_angle_fused=nan,
                     valid=False, model_used="none", model=None)
    _equal_scores(sc.method_scores(none, case),
                  sc.method_scores(none.replace(score_parts=None), case))


def test_parts_read_with_another_window_start_are_refused():
    n, block = 1000, 97
    rng = np.random.default_rng(1)
    t = np.arange(n) * 0.01
    ref, est = rng.standard_normal(n), rng.standard_normal(n)
    series = (np.ones(n), est, est, None, est, est, ref, ref)
    parts = sc.ScoreParts(t, series)
    for i in range(0, n, block):
        parts.add(i, tuple(None if x is None else x[i:i + block] for x in series),
                  min(i + 50, 400), 0)      # the window's start moves until 400
    want_from = float(t[400])
    resid = sc._Residual(t, want_from)
    sums = [res.ErrorSums(t, want_from), None, res.ErrorSums(t, 0.0)]
    assert parts.take(resid, sums)
    direct = res.ErrorSums(t, want_from)
    for i in range(0, n, block):
        direct.add(i, ref[i:i + block], est[i:i + block], ref[i:i + block], est[i:i + block])
    assert (sums[0].n, sums[0].emax, sums[0].ss, sums[0].edmax) == \
        (direct.n, direct.emax, direct.ss, direct.edmax)
    # a window from sample 300: the blocks holding samples 300-399 were read otherwise
    resid = sc._Residual(t, float(t[300]))
    sums = [res.ErrorSums(t, float(t[300])), None, res.ErrorSums(t, 0.0)]
    assert not parts.take(resid, sums)
    assert sums[0].n == 0 and resid.peak == 0.0     # nothing was added
