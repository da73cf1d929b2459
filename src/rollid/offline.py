"""Method 3 on one record: the output-error fit, its cross-check and its intervals.

:func:`fit_record` runs :class:`~rollid.estimators.oe.OutputError` on a record's
signals (or on a decimated view of them that the caller already has), converts the
result to the body frame, and gives the 95 % intervals of every figure from the
fit's robust covariance (:mod:`rollid.uncertainty`).  It also refits the two
interleaved folds of the record (blocks of ``Policy.block_s`` s, as the identifiability
check uses) from the full fit: their spread is an estimate of the parameter scatter
that owes nothing to the covariance formula, and is reported beside it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .estimators.oe import OEFit, OutputError
from .frames import model_road_to_body
from .model import RollModel
from .policy import DEFAULT_POLICY
from .signals import interleaved_folds
from .uncertainty import MODEL_ERROR_P, input_correlation, intervals, road_to_body_covariance

__all__ = ["OERecordFit", "fit_record", "uncertainty_of"]


@dataclass(frozen=True, eq=False)
class OERecordFit:
    """The output-error answer on one record.

    fit : the raw :class:`OEFit` (record frame); model_in_frame : its model;
    body : the body-frame model; cov_body : covariance of the body-frame (k1, k2, k);
    reasons : why the fit is not to be used (empty when it converged);
    uncertainty : intervals (:func:`rollid.uncertainty.intervals`);
    diagnostics : JSON-ready figures (nuisances, residual, fold check).
    """

    fit: OEFit
    model_in_frame: RollModel
    body: RollModel
    cov_body: np.ndarray
    reasons: tuple[str, ...]
    uncertainty: dict[str, Any] = field(default_factory=dict)
    diagnostics: dict[str, Any] = field(default_factory=dict)


def uncertainty_of(fit: OEFit, ay_frame: str = "body") -> tuple[RollModel, np.ndarray, dict]:
    """(body model, its covariance, intervals) of an output-error fit."""
    road = ay_frame == "road"
    body = model_road_to_body(fit.model) if road else fit.model
    cov = road_to_body_covariance(fit.cov) if road else fit.cov
    basis = (f"output-error fit: sandwich covariance with the residual's spectrum "
             f"(periodogram smoothed over +-{fit.smooth_hz:g} Hz); delta method for derived "
             "figures")
    return body, cov, intervals(body, cov, basis=basis)


def _sd(cov: np.ndarray) -> dict[str, float]:
    d = np.sqrt(np.maximum(np.diag(cov), 0.0))
    return {"k1": float(d[0]), "k2": float(d[1]), "k": float(d[2])}


def fit_record(
    ay: np.ndarray, roll_rate: np.ndarray, dt: float, *, ay_frame: str = "body",
    start: RollModel | None = None, options: dict[str, Any] | None = None,
    edge: int | None = None, folds: bool = True, residual_test: bool = True,
    covariance: bool = True, search: bool = True,
) -> OERecordFit:
    """Output-error fit of one record (signals in SI; a_y in ``ay_frame``).

    ``start`` (record frame, e.g. Method 1's candidate) joins the start grid;
    ``options`` are :class:`OutputError` settings; ``edge`` as for
    :meth:`OutputError.problem` when the signals are a view decimated by the caller;
    ``folds`` adds the interleaved-fold refits to the diagnostics; ``residual_test``
    the residual-vs-a_y test and its warning (a held-out refit, whose model alone is
    used, needs neither); ``covariance=False`` leaves the covariance and the intervals
    nan (the same model, for a caller that uses only it); ``search=False`` starts from
    ``start`` alone instead of the start grid (a refit on part of a record from the whole
    record's fit).
    """
    est = OutputError(**(options or {}))
    # one view (decimation, low-pass) for the fit, its residual test and its fold refits
    prob = est.problem([(ay, roll_rate, dt, None, edge)])
    fit = est.fit_problem(prob.with_masks([None]), start=start, covariance=covariance,
                          search=search)
    reasons: list[str] = []
    if not fit.success:
        reasons.append(f"output-error fit did not converge: {fit.message}")
    if fit.at_bound:
        reasons.append(f"output-error fit ends on a bound ({', '.join(fit.at_bound)}): the "
                       "record shows no roll dynamics to fit")
    body, cov, unc = uncertainty_of(fit, ay_frame)
    seg = fit.segments[0]
    diag: dict[str, Any] = {
        "fs_view_Hz": fit.fs_view, "nfev": fit.nfev, "njev": fit.njev,
        "rate_bias_rad_s": seg.rate_bias, "skew_s": seg.skew,
        "x0": list(seg.x0) if seg.x0 is not None else None,
        "residual_rms_rad_s": seg.sigma, "spectrum_smooth_hz": fit.smooth_hz,
        "sd_sandwich": _sd(cov),
        "sd_white": _sd(road_to_body_covariance(fit.cov_white) if ay_frame == "road"
                        else fit.cov_white),
        "start": None if start is None else [start.k1, start.k2, start.k],
    }
    if residual_test and not reasons:
        # residual analysis: a residual correlated with a_y is response the linear model
        # misses (a nonlinear car at this level, a_y noise at a low one); the intervals,
        # which see it as noise, then cover the best linear fit of this record only
        view = prob.segments[0]
        xc = input_correlation(view.u, seg.residual, view.dt, weights=view.w)
        diag["input_correlation"] = xc
        if xc["p"] < MODEL_ERROR_P:
            diag["model_error"] = (
                f"the residual is correlated with a_y (chi2 = {xc['chi2']:.0f} on {xc['df']} "
                f"lags, p = {xc['p']:.1g}): the linear model misses part of the response "
                "(e.g. a car that is not linear at this level); the 95 % intervals count "
                "that as noise and cover the best linear fit of this record, not model error")
    if folds and not reasons:
        n = np.asarray(ay).size
        fold = interleaved_folds(n, 1.0 / dt, DEFAULT_POLICY.block_s)
        models = []
        for f in (0, 1):
            try:
                ff = est.fit_problem(prob.with_masks([fold == f]), start=fit.model,
                                     search=False, covariance=False)
                ok = ff.success and ff.model.is_stable
            except (ValueError, np.linalg.LinAlgError):
                ok = False
            m = None
            if ok:
                m = model_road_to_body(ff.model) if ay_frame == "road" else ff.model
            models.append(m)
        if all(m is not None for m in models):
            sd = diag["sd_sandwich"]
            fold_vals = {name: [getattr(m, name) for m in models] for name in ("k1", "k2", "k")}
            # each fold holds about half the information: var(a − b) ≈ 4·var(full)
            diag["folds"] = {
                "values": fold_vals,
                "sd_from_folds": {nm: abs(v[0] - v[1]) / 2.0 for nm, v in fold_vals.items()},
                "z": {nm: (abs(v[0] - v[1]) / (2.0 * sd[nm]) if sd[nm] > 0 else math.inf)
                      for nm, v in fold_vals.items()},
            }
        else:
            diag["folds"] = {"values": None, "note": "a fold's refit failed or is unstable"}
    return OERecordFit(fit=fit, model_in_frame=fit.model, body=body, cov_body=cov,
                       reasons=tuple(reasons), uncertainty=unc, diagnostics=diag)
