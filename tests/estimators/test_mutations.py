"""Mutation check: a deliberately broken method fails the accuracy check of its tests.

Each mutant wraps the compiled kernel of one method (the production code path, reached
through the estimator's own ``run``) and breaks it the way real bugs do: a sign flipped,
a channel one sample late, a wrong constant. The accuracy check is the one the accuracy
tests use, with their bounds (``test_rls.PARAM_TOL``, ``test_observer.CLEAN_TOL``), on the
same independent truth. The test asserts that the check passes the real method and
rejects every mutant, so a check that could not fail would show here.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_observer import CLEAN_TOL
from test_rls import PARAM_TOL

from rollid import RollModel
from rollid.estimators._kernels import observer as OK
from rollid.estimators._kernels import rls as RK
from rollid.estimators.observer import SlidingModeObserver
from rollid.estimators.rls import RecursiveLeastSquares
from rollid.testing import truth_drive

LIGHT = RollModel(200.0, 12.0, 1.4)
DRIVE = truth_drive(LIGHT, 100.0)


def rel_errors(k1: float, k2: float, k: float | None = None) -> float:
    errs = [k1 / LIGHT.k1 - 1, k2 / LIGHT.k2 - 1] + ([] if k is None else [k / LIGHT.k - 1])
    return float(np.max(np.abs(errs))) if np.all(np.isfinite(errs)) else np.inf


def rls_accurate() -> bool:
    est = RecursiveLeastSquares(0.01)
    model, _ = est.model(est.run(DRIVE.ay, DRIVE.roll_rate)[1])
    return model is not None and rel_errors(model.k1, model.k2, model.k) < PARAM_TOL["light"]


def smo_accurate() -> bool:
    k1, k2, k = LIGHT.k1, LIGHT.k2, LIGHT.k
    out = SlidingModeObserver(0.01, k, 1.3 * k1, 1.3 * k2).run(DRIVE.ay, DRIVE.roll_rate)
    return rel_errors(out["k1"][-1], out["k2"][-1]) < CLEAN_TOL["light", 0.01]


def late(x: np.ndarray) -> np.ndarray:
    """The channel one sample late (an off-by-one in the sample index)."""
    return np.ascontiguousarray(np.r_[x[:1], x[:-1]])


RLS_MUTANTS = {
    "roll rate sign": lambda u, y, v, cfg: (u, -y, v, cfg),
    "a_y sign": lambda u, y, v, cfg: (-u, y, v, cfg),
    "a_y one sample late": lambda u, y, v, cfg: (late(u), y, v, cfg),
    "regression interval off by one sample": lambda u, y, v, cfg: (
        u, y, v, np.where(np.arange(cfg.size) == RK.C_T, 2 * cfg, cfg)),
}
SMO_MUTANTS = {
    "k sign": lambda u, z1, par: (u, z1, np.where(np.arange(par.size) == OK.P_K, -par, par)),
    "a_y one sample late": lambda u, z1, par: (late(u), z1, par),
    "roll rate one sample late": lambda u, z1, par: (u, late(z1), par),
    "step size off by one sample": lambda u, z1, par: (
        u, z1, np.where(np.arange(par.size) == OK.P_DT, 2 * par, par)),
}


def test_the_real_methods_pass_the_check():
    assert rls_accurate()
    assert smo_accurate()


@pytest.mark.parametrize("name", list(RLS_MUTANTS))
def test_rls_mutant_is_caught(name, monkeypatch):
    orig, mutate = RK.rls_identifier, RLS_MUTANTS[name]

    def broken(u, y, v, cfg, st, out):
        u, y, v, cfg = mutate(u, y, v, cfg)
        return orig(u, y, v, cfg, st, out)

    monkeypatch.setattr(RK, "rls_identifier", broken)
    assert not rls_accurate(), f"RLS mutant '{name}' passes the accuracy check"


@pytest.mark.parametrize("name", list(SMO_MUTANTS))
def test_observer_mutant_is_caught(name, monkeypatch):
    orig, mutate = OK.observer_process, SMO_MUTANTS[name]

    def broken(u, z1, vext, par, sos, st, out):
        u, z1, par = mutate(u, z1, par)
        return orig(u, z1, vext, par, sos, st, out)

    monkeypatch.setattr(OK, "observer_process", broken)
    assert not smo_accurate(), f"observer mutant '{name}' passes the accuracy check"


def test_rls_absorbs_one_sample_of_roll_rate_delay(monkeypatch):
    # Not a mutant the check can catch, and not a bug: with its third tap on v the RLS
    # model can represent a roll rate one sample late (the b-taps shift, the poles and
    # the DC gain do not), so ~10 ms of channel skew at 100 Hz leaves k1, k2, k as they
    # were (docs/method.md). Asserted so that the property stays known.
    orig = RK.rls_identifier

    def broken(u, y, v, cfg, st, out):
        return orig(u, late(y), v, cfg, st, out)

    monkeypatch.setattr(RK, "rls_identifier", broken)
    assert rls_accurate()
