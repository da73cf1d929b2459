"""Several records of one car, one model: the joint output-error fit.

:func:`identify_records` identifies one roll model from several records — a test
day's short manoeuvres, each too short or too narrow-band alone — without gluing them
together: every record keeps its own initial state, roll-rate bias (and skew, when
fitted), preprocessing and residual level, only (k1, k2, k) are shared
(:meth:`rollid.estimators.oe.OutputError.fit_segments`).  Concatenation would invent a
jump in a_y and φ̇ at every seam and force one bias on all.

What it says:

* the joint model with the 95 % intervals of every figure (robust covariance, the
  records independent of each other);
* a verdict for the combination: "dynamic" when the joint model is plausible, its f_n
  and ζ are well determined (robust relative sd within the identifiability module's
  limits) and, in two-fold interleaved cross-validation over all records, it predicts
  the held-out band-passed roll rate better than the static gradient model
  (``MAX_CV_RATIO``); otherwise the best of the records' own verdicts, never better;
* the verdict of each record alone (:func:`rollid.identify.identify_record`);
* which record disagrees: each record's own fit against the joint fit of the others,
  χ² = dᵀ(C_own + C_others)⁻¹d on (k1, k2, k) with robust covariances; p < ``P_DISAGREE``
  names it.  A record too poor to say much has a large C_own and cannot disagree.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.stats

from . import identifiability as idf
from .estimators.oe import OEFit, OutputError
from .identify import identify_record
from .model import RollModel
from .offline import uncertainty_of
from .policy import DEFAULT_POLICY
from .preprocess import bandpass, model_road_to_body
from .record import InputError, Record
from .result import Identification

__all__ = ["JointIdentification", "identify_records"]

#: A record whose own fit differs from the others' with p below this is named.
P_DISAGREE = 0.01


@dataclass(frozen=True, eq=False)
class JointIdentification:
    """One model from several records.

    model : the joint body-frame :class:`RollModel` (``None`` if the fit failed);
    uncertainty : its intervals (:func:`rollid.uncertainty.intervals` form);
    verdict, reasons : what the combination identifies and why;
    records : per record (same order): source, verdict alone, nuisances, own fit,
        χ² and p against the others, ``disagrees``;
    disagreeing : sources of the records that disagree;
    identifications : each record's own :class:`Identification` (Method 3 alone);
    fit : the joint :class:`OEFit`; figures : numbers behind the verdict.
    """

    model: RollModel | None
    uncertainty: dict[str, Any]
    verdict: str
    reasons: tuple[str, ...]
    records: tuple[dict[str, Any], ...]
    disagreeing: tuple[str, ...]
    identifications: tuple[Identification, ...] = field(repr=False)
    fit: OEFit | None = field(default=None, repr=False)
    figures: dict[str, Any] = field(default_factory=dict)


def _body(fit: OEFit, frame: str) -> RollModel:
    return model_road_to_body(fit.model) if frame == "road" else fit.model


def _cv_ratio(est: OutputError, data: list[tuple], start: RollModel, block: float
              ) -> float:
    """Held-out roll-rate SSE of the joint dynamic model / that of the static model.

    Two folds of interleaved blocks over all records.  The dynamic model's (k1, k2, k)
    come from the training fold; each record's own nuisances (initial state, bias) are
    solved on its held-out samples, since they are the record's and not the model's.
    The static model φ̇ = K·dā_y/dt + b_r (ā_y low-passed) is fitted on the training
    fold.  Both residuals are low-passed at the dynamic band's upper edge (where the
    roll lives; above it both models only see sensor noise) and scored on the held-out
    samples away from the block edges.
    """
    hi = DEFAULT_POLICY.dynamic_band[1]
    sse_d = sse_s = 0.0
    for f in (0, 1):
        train, parts = [], []
        for ay, rr, dt in data:
            fs = 1.0 / dt
            fold = idf.interleaved_folds(ay.size, fs, block)
            tr = fold != f
            train.append((ay, rr, dt, tr))
            yl = bandpass(rr, fs, None, hi)
            dul = np.gradient(bandpass(ay, fs, None, hi), dt)
            # held-out samples at least 0.2 s from a block edge or the record's ends
            gap = max(1, int(0.2 * fs))
            test = ~tr
            edge = np.convolve((~test).astype(float), np.ones(2 * gap + 1), "same") > 0
            edge[:gap] = edge[-gap:] = True
            parts.append((ay, rr, dt, tr, test, test & ~edge, yl, dul))
        m = est.fit_segments(train, start=start, search=False).model
        if not m.is_stable:
            return math.inf
        # static: one gradient K for all records, a bias each (least squares on training)
        cols, ys = [], []
        n_rec = len(parts)
        for i, (_, _, _, tr, _, _, yl, dul) in enumerate(parts):
            a = np.zeros((int(tr.sum()), 1 + n_rec))
            a[:, 0] = dul[tr]
            a[:, 1 + i] = 1.0
            cols.append(a)
            ys.append(yl[tr])
        coef = np.linalg.lstsq(np.vstack(cols), np.concatenate(ys), rcond=None)[0]
        for i, (ay, rr, dt, _, test, score, yl, dul) in enumerate(parts):
            prob = est.problem([(ay, rr, dt, test, 0)])
            _, yhat = prob.simulate(prob.fit_nuisance(m), 0)
            # outside the held-out samples the record's nuisances are not known: zero there
            rd = bandpass(np.where(test, rr - yhat, 0.0), 1.0 / dt, None, hi)
            rs = yl - coef[0] * dul - coef[1 + i]
            sse_d += float(np.sum(rd[score] ** 2))
            sse_s += float(np.sum(rs[score] ** 2))
    return sse_d / sse_s if sse_s > 0 else math.inf


def identify_records(
    records: Sequence[Record], *, oe: dict[str, Any] | None = None,
    offsets: str = "standstill", skew: None | str | float = None,
) -> JointIdentification:
    """Identify one roll model from several records of one vehicle (see the module doc).

    Each record is preprocessed and judged alone by :func:`identify_record` (Method 3
    only); the joint fit runs on the preprocessed records.  All records must have the
    same a_y frame.  ``oe`` are :class:`OutputError` settings.
    """
    records = list(records)
    if not records:
        raise InputError("identify_records needs at least one record")
    frames = {r.ay_frame for r in records}
    if len(frames) > 1:
        raise InputError("identify_records: the records mix a_y frames "
                         f"({', '.join(sorted(frames))}); give them all in one frame")
    frame = frames.pop()
    idents = tuple(identify_record(r, methods=("oe",), oe=oe, offsets=offsets, skew=skew)
                   for r in records)
    prepared = [i.record for i in idents]
    est = OutputError(**(oe or {}))
    data = [(r.ay, r.roll_rate, r.dt) for r in prepared]
    # start from the best-determined record's own model, and the grid
    fit = est.fit_segments([(a, y, h, None) for a, y, h in data])
    body, cov, unc = uncertainty_of(fit, frame)
    n_rec = len(records)
    per: list[dict[str, Any]] = []
    own_fits: list[OEFit | None] = []
    for i, (ident, seg) in enumerate(zip(idents, fit.segments, strict=True)):
        per.append({"source": ident.record.source,
                    "identifiable_alone": ident.identifiability.get("identifiable"),
                    "duration_s": ident.record.duration, "rate_bias_rad_s": seg.rate_bias,
                    "x0": list(seg.x0) if seg.x0 is not None else None, "skew_s": seg.skew,
                    "residual_rms_rad_s": seg.sigma})
        try:
            own = est.fit_segments([data[i] + (None,)], start=fit.model, search=False)
            own_fits.append(own if own.success and not own.at_bound else None)
        except (ValueError, ArithmeticError, np.linalg.LinAlgError):
            own_fits.append(None)
    disagreeing = []
    for i in range(n_rec):
        rec = per[i]
        own = own_fits[i]
        rec["own_model"] = None if own is None else {
            "k1": _body(own, frame).k1, "k2": _body(own, frame).k2, "k": own.model.k}
        rec["chi2"] = rec["p_value"] = None
        rec["disagrees"] = False
        if own is None or n_rec < 2:
            continue
        others = [data[j] + (None,) for j in range(n_rec) if j != i]
        try:
            rest = est.fit_segments(others, start=fit.model, search=False)
        except (ValueError, ArithmeticError, np.linalg.LinAlgError):
            continue
        d = np.array([own.model.k1 - rest.model.k1, own.model.k2 - rest.model.k2,
                      own.model.k - rest.model.k])
        c = own.cov + rest.cov
        try:
            chi2 = float(d @ np.linalg.solve(c, d))
        except np.linalg.LinAlgError:
            continue
        if not math.isfinite(chi2):
            continue
        p = float(scipy.stats.chi2.sf(chi2, 3))
        rec["chi2"], rec["p_value"] = chi2, p
        if p < P_DISAGREE:
            rec["disagrees"] = True
            disagreeing.append(rec["source"])
    # -- the verdict for the combination --------------------------------------------------
    reasons: list[str] = []
    figs: dict[str, Any] = {"n_records": n_rec, "spectrum_smooth_hz": fit.smooth_hz}
    ok_fit = fit.success and not fit.at_bound
    if not ok_fit:
        reasons.append("joint fit did not converge or ends on a bound")
    good, why = idf.plausible(body) if ok_fit else (False, ())
    if ok_fit and not good:
        reasons.append("joint model not plausible: " + "; ".join(why))
    sd = unc["sd"]
    rel_fn = sd["f_n_Hz"] / body.natural_frequency_hz if body.k1 > 0 else math.inf
    rel_z = sd["damping_ratio"] / body.damping_ratio if body.k2 > 0 and body.k1 > 0 else \
        math.inf
    figs.update({"rel_sd_f_n": rel_fn, "rel_sd_zeta": rel_z})
    if not (rel_fn <= DEFAULT_POLICY.max_fn_sd and rel_z <= DEFAULT_POLICY.max_zeta_sd):
        reasons.append(f"f_n and zeta not determined: relative sd {rel_fn:.0%} and {rel_z:.0%}")
    if ok_fit and good:
        block = min(DEFAULT_POLICY.block_s, min(r.duration for r in prepared) / 3.0)
        cv = _cv_ratio(est, data, fit.model, block)
        figs["cv_ratio"] = cv
        figs["cv_block_s"] = block
        if not cv <= DEFAULT_POLICY.max_cv_ratio:
            reasons.append(f"joint model does not predict held-out roll rate better than the "
                           f"static gradient model (error ratio {cv:.2f} > "
                           f"{DEFAULT_POLICY.max_cv_ratio})")
    if disagreeing:
        reasons.append("records that disagree with the others: " + ", ".join(disagreeing))
    if not reasons:
        verdict = "dynamic"
        reasons.append(f"dynamic model identifiable from the {n_rec} records together: "
                       f"f_n {body.natural_frequency_hz:.2f} Hz, zeta "
                       f"{body.damping_ratio:.2f}; held-out roll-rate error "
                       f"{figs['cv_ratio']:.2g}x the static model's")
    else:
        alone = [p["identifiable_alone"] for p in per]
        verdict = "gradient" if any(v in ("dynamic", "gradient") for v in alone) else "none"
    model = body if verdict == "dynamic" else None
    return JointIdentification(
        model=model, uncertainty=unc if model is not None else {}, verdict=verdict,
        reasons=tuple(reasons), records=tuple(per), disagreeing=tuple(disagreeing),
        identifications=idents, fit=fit, figures=figs)
