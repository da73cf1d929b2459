"""What a record can identify: the full roll dynamics, only the roll gradient, or nothing.

The roll model G_φ(s) = k/(s² + k2·s + k1) from a_y,m to φ has, for ω ≪ ω_n = √k1,

    G_φ(jω) ≈ K0·(1 + (ω/ω_n)² − j·ω·k2/k1 + …),     K0 = k/k1

so a drive whose lateral acceleration stays well below the roll eigenfrequency
(a double lane change at 0.5 Hz, a ramp steer, a steady circle) shows the gain
K0 and at most one combination of the small lag k2/k1 and any channel skew —
never k1 and k2 separately.  An estimator run on such data returns numbers
(often unstable, negative damping); this module decides, from the data alone,
whether those numbers mean anything.  The decision rests on independent
evidence, never on an estimator's own covariance alone:

1. excitation: RMS of the band-passed a_y, and the share of a_y power that is
   *coherent* with the roll rate above half the roll eigenfrequency (coherence
   γ²(f) = |S_uy|²/(S_uu·S_yy), Welch; a_y sensor noise is incoherent and does
   not count);
2. the roll gradient's own fit: R², agreement between interleaved data folds;
3. an output-error fit of (f_n, ζ, K0) to the band-passed roll rate: it must be
   interior (not at a bound), stable, physically plausible, agree between
   interleaved folds, and — the decisive test — predict the roll rate on the
   fold it was *not* fitted on better than the static gradient model does.

References: Tafner, Reichhartinger, Horn (2012), §2 and §6; Ljung, *System
Identification* (2nd ed., 1999), ch. 13 (informative experiments, persistence of
excitation) and ch. 16 (cross-validation); Bendat & Piersol, *Random Data*
(4th ed., 2010), ch. 9 (coherence).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .fits import (
    GradientFit,
    OutputErrorFit,
    as_record,
    banded,
    fit_output_error,
    gradient_fit,
    gradient_fits,
    plausible,
    static_gradient_fit,
    static_rate,
)
from .frames import model_road_to_body
from .model import G, RollModel
from .policy import DEFAULT_POLICY, Policy
from .record import Record
from .signals import (
    Spectra,
    bandpass,
    coherent_shares,
    dominant_tone,
    integrate,
    interleaved_folds,
    tone_of,
    tone_signal,
    welch_spectra,
)

__all__ = [
    "GradientFit",
    "Identifiability",
    "OutputErrorFit",
    "WindowVerdict",
    "assess",
    "assess_windows",
    "best_gradient",
    "cross_validate",
    "damping_nonlinearity",
    "fit_output_error",
    "gradient_fit",
    "gradient_ok",
    "interleaved_folds",
    "plausible",
    "score_held_out",
    "static_gradient_fit",
    "trains_dynamics",
]


# -- held-out scoring ----------------------------------------------------------------

def _fold_energy(bu: np.ndarray, sel: np.ndarray) -> float:
    tot = float(bu @ bu)
    return float(bu[sel] @ bu[sel]) / tot if tot > 0 else 0.0


def cross_validate(
    record: Record | np.ndarray, ay: np.ndarray | None = None,
    roll_rate: np.ndarray | None = None, *, ay_frame: str = "body",
    f_n_hint: float | None = None, fit_dynamic: Any = None,
    start: RollModel | None = None, policy: Policy = DEFAULT_POLICY,
) -> dict[str, Any]:
    """Two-fold cross-validation of the dynamic structure against the static gradient model.

    The record is cut into interleaved blocks (``policy.block_s``); each model is fitted
    on one fold (the output-error fit only sees that fold's samples in its cost; the input
    is known everywhere) and predicts the band-passed roll rate on the other.  A training
    fold with less than ``policy.min_fold_share`` of the band-passed a_y energy carries no
    dynamics to fit (a step steer has its one transient in one fold) and a test fold with
    less has nothing to score: such pairs are left out and counted in ``n_scored``.
    Returns the pooled held-out error ratio ``cv_ratio`` = SSE_dynamic / SSE_static
    (< 1: the dynamic model generalises better; nan when no pair could be scored),
    the static model's held-out R², the per-fold models (body frame) and fold energies.
    ``start`` (in the frame of the a_y given): the whole record's output-error fit, from
    which each fold is refitted alone (it lies in the fold's basin; without it, from the
    cold starts of :func:`~rollid.fits.fit_output_error`).
    ``fit_dynamic(t, ay, roll_rate, train_mask, start) -> RollModel | None`` (in the frame
    of the a_y given) replaces the output-error fit.
    """
    rec = as_record(record if isinstance(record, Record) else None,
                    None if isinstance(record, Record) else record, ay, roll_rate,
                    ay_frame=ay_frame)
    t, ay, rr, fs = rec.t, rec.ay, rec.roll_rate, rec.fs
    band = policy.dynamic_band
    bu = banded(ay, fs, *band)
    by = banded(rr, fs, *band)
    du = static_rate(bu, fs)
    fold = interleaved_folds(t.size, fs, policy.block_s)
    ne = int(fs)
    inner = np.zeros(t.size, bool)
    inner[ne:t.size - ne] = True
    sse_d = sse_s = sst = 0.0
    n_scored = 0
    models: list[RollModel | None] = []
    energy = [_fold_energy(bu, (fold == f) & inner) for f in (0, 1)]
    for f in (0, 1):
        train = (fold != f) & inner
        test = (fold == f) & inner
        if energy[1 - f] < policy.min_fold_share:
            models.append(None)
            continue
        if fit_dynamic is None:
            m = fit_output_error(rec, mask=train, f_n_hint=f_n_hint, start=start,
                                 search=False, policy=policy).model_in_frame
        else:
            m = fit_dynamic(t, ay, rr, train, start)
        models.append(m)
        if energy[f] < policy.min_fold_share:
            continue
        n_scored += 1
        ks = float(du[train] @ by[train]) / max(float(du[train] @ du[train]), 1e-300)
        sse_s += float(np.sum((by - ks * du)[test] ** 2))
        sst += float(np.sum(by[test] ** 2))
        if m is not None and m.is_stable:
            yd = m.simulate(bu, 1.0 / fs, x0=(m.roll_gradient * bu[0], 0.0))[1]
            sse_d += float(np.sum((by - yd)[test] ** 2))
        else:
            sse_d = math.inf
    body = [(model_road_to_body(m) if (m is not None and rec.ay_frame == "road") else m)
            for m in models]
    if n_scored == 0:
        ratio, r2s = math.nan, math.nan
    else:
        ratio = sse_d / sse_s if sse_s > 0 else math.inf
        r2s = 1.0 - sse_s / sst if sst > 0 else math.nan
    return {"cv_ratio": ratio, "cv_r2_static": r2s, "fold_models": tuple(body),
            "fold_energy": tuple(energy), "n_scored": n_scored}


def _inner(n: int, fs: float) -> np.ndarray:
    """The samples scored: all but a second at each end (the band-pass's transients)."""
    ne = int(fs)
    inner = np.zeros(n, bool)
    inner[ne:n - ne] = True
    return inner


def trains_dynamics(record: Record, train: np.ndarray, policy: Policy = DEFAULT_POLICY
                    ) -> bool:
    """Whether the samples ``train`` hold at least ``policy.min_fold_share`` of the
    record's band-passed a_y energy: a model fitted on less is not scored by
    :func:`score_held_out` (nothing to fit it on)."""
    bu = banded(record.ay, record.fs, *policy.dynamic_band)
    return _fold_energy(bu, train & _inner(record.n, record.fs)) >= policy.min_fold_share


def score_held_out(
    record: Record, folds: list[tuple[np.ndarray, np.ndarray, RollModel | None]], *,
    policy: Policy = DEFAULT_POLICY,
) -> dict[str, Any]:
    """Held-out score of models fitted elsewhere on given training stretches.

    ``folds``: (train mask, test mask, model in the a_y frame of ``record`` or None) per
    fold, the model fitted on the training samples only (e.g. a streaming estimator run
    on a contiguous stretch).  Each model is simulated from a_y over the whole record
    (the input is known everywhere) and scored on its test samples against the static
    gradient model fitted on the same training samples.  Folds whose test or training
    samples hold less than ``policy.min_fold_share`` of the band-passed a_y energy are not
    scored.
    """
    fs = record.fs
    bu = banded(record.ay, fs, *policy.dynamic_band)
    by = banded(record.roll_rate, fs, *policy.dynamic_band)
    du = static_rate(bu, fs)
    inner = _inner(record.n, fs)
    sse_d = sse_s = sst = 0.0
    n_scored, n_missing = 0, 0
    for train, test, m in folds:
        test = test & inner
        # like cross_validate: a test block without excitation has nothing to score, and a
        # training stretch without it cannot give a model (a step steer's one transient
        # held out leaves a steady corner to fit on): such a fold is not a held-out test
        if _fold_energy(bu, test) < policy.min_fold_share or \
                _fold_energy(bu, train & inner) < policy.min_fold_share:
            continue
        if m is None or not m.is_stable:
            n_missing += 1
            continue
        n_scored += 1
        ks = float(du[train] @ by[train]) / max(float(du[train] @ du[train]), 1e-300)
        sse_s += float(np.sum((by - ks * du)[test] ** 2))
        sst += float(np.sum(by[test] ** 2))
        yd = m.simulate(bu, 1.0 / fs, x0=(m.roll_gradient * bu[0], 0.0))[1]
        sse_d += float(np.sum((by - yd)[test] ** 2))
    ratio = (sse_d / sse_s if sse_s > 0 else math.inf) if n_scored else math.nan
    r2 = (1.0 - sse_d / sst if sst > 0 else math.nan) if n_scored else math.nan
    return {"cv_ratio": ratio, "r2": r2, "n_scored": n_scored, "n_without_model": n_missing}


# -- is the roll linear? -------------------------------------------------------------

def damping_nonlinearity(record: Record, policy: Policy = DEFAULT_POLICY) -> float:
    """How much the roll damping changes over the roll rates of this record.

    Equation-error fit of φ̈ = −k1·φ − k2·φ̇ − c3·φ̇³ + k·a_y (every term band-passed on
    ``policy.dynamic_band`` alike, so the linear terms keep their relation; φ from the
    integrated roll rate, φ̈ from its derivative), returned as c3·r90²/k2 with r90 the
    90th percentile of |φ̇|: the relative change of the damping coefficient between small
    roll rates and the record's large ones.  A linear roll (viscous dampers) gives ≈ 0;
    digressive dampers driven past their knee give a negative value: the damping of a
    linear model is then an average that depends on how the fit weights large and small
    roll rates, not a property of the car.  nan when the record is too short.
    """
    fs, n = record.fs, record.n
    ne = int(2 * fs)
    if n < 3 * ne:
        return math.nan
    lo, hi = policy.dynamic_band
    rr = record.roll_rate - float(np.mean(record.roll_rate))
    rlp = bandpass(rr, fs, None, hi)          # the roll rate without sensor noise above hi

    def band(x: np.ndarray) -> np.ndarray:
        return bandpass(x, fs, lo, hi)

    br = band(rr)
    x = np.column_stack([-band(integrate(rr, 1.0 / fs)), -br, -band(rlp ** 3),
                         banded(record.ay, fs, lo, hi)])[ne:n - ne]
    y = np.gradient(br, 1.0 / fs)[ne:n - ne]
    try:
        th, *_ = np.linalg.lstsq(x, y, rcond=None)
    except np.linalg.LinAlgError:
        return math.nan
    r90 = float(np.percentile(np.abs(rlp[ne:n - ne]), 90))
    return float(th[2] * r90 ** 2 / th[1]) if th[1] > 0 else math.nan


# -- the verdict -------------------------------------------------------------------

@dataclass(frozen=True)
class Identifiability:
    """The verdict on one record (or window): "dynamic", "gradient" or "none".

    reasons : why (each failed or decisive test in words, with its figure);
    figures : the numbers behind it (JSON-ready floats and strings);
    gradient : the roll gradient fit used; model : the output-error dynamic model
        (body frame) — only meaningful when ``verdict == "dynamic"``.
    """

    verdict: str
    reasons: tuple[str, ...]
    figures: dict[str, Any] = field(default_factory=dict)
    gradient: GradientFit | None = None
    model: RollModel | None = None

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready: ``{"identifiable": ..., "reasons": [...], "figures": {...}}``."""
        return {"identifiable": self.verdict, "reasons": list(self.reasons),
                "figures": dict(self.figures)}


def _deg_g(v: float) -> float:
    return math.degrees(v) * G


def gradient_ok(gf: GradientFit, policy: Policy) -> list[str]:
    """Why this gradient fit may not be used (empty: it may)."""
    bad = []
    if not math.isfinite(gf.value):
        return ["no gradient fit (a_y does not vary)"]
    if math.isnan(gf.spread) and not gf.r2 >= policy.quasi_static_r2:
        # with one transition the folds cannot be compared: only an excellent fit counts
        bad.append(f"one transition only and the fit explains {gf.r2:.1%} of the roll "
                   f"(< {policy.quasi_static_r2:.0%})")
    if not gf.r2 >= policy.min_gradient_r2:
        bad.append(f"static gradient model explains only {gf.r2:.0%} of the roll "
                   f"(R² < {policy.min_gradient_r2})")
    if not (gf.spread <= policy.max_gradient_spread or math.isnan(gf.spread)):
        bad.append(f"gradient not reproducible: folds give {_deg_g(gf.folds[0]):.2f} and "
                   f"{_deg_g(gf.folds[1]):.2f} deg/g (spread {gf.spread:.0%} > "
                   f"{policy.max_gradient_spread:.0%})")
    lo_g, hi_g = policy.plausible_gradient_deg_per_g
    if not lo_g <= gf.deg_per_g <= hi_g:
        bad.append(f"gradient {gf.deg_per_g:.2f} deg/g outside the plausible {lo_g}-{hi_g}")
    rel = 0.5 * _rel_ci(gf)
    # only the quasi-static fit's interval carries the bias uncertainty that matters; the
    # band-passed fit's rests on a rough count of independent samples and its folds decide
    if gf.band[0] == 0.0 and not rel <= policy.max_gradient_ci:
        bad.append(f"gradient too uncertain: 95 % interval ±{rel:.0%} (> "
                   f"±{policy.max_gradient_ci:.0%}; from the {gf.source})")
    return bad


def best_gradient(record: Record, policy: Policy = DEFAULT_POLICY
                  ) -> tuple[GradientFit, GradientFit, GradientFit]:
    """(the gradient fit to use, the band-passed one, the quasi-static one).

    The quasi-static fit (:func:`~rollid.fits.static_gradient_fit`) is used when it
    passes on its own with R² ≥ ``policy.quasi_static_r2`` and either the band-passed fit
    fails or the quasi-static one has the narrower relative 95 % interval.  A band-passed
    fit whose a_y carries less than ``policy.min_ay_band_rms`` in its band fails: the
    excitation check refuses it anyway, so choosing it over a good quasi-static fit (a
    slow ramp steer: narrow interval, but almost no a_y in 0.05–1 Hz) made the verdict
    "none" where the quasi-static fit was within 2 %.
    """
    return _best_gradient(record, policy)[:3]


def _best_gradient(record: Record, policy: Policy, extra: np.ndarray | None = None
                   ) -> tuple[GradientFit, GradientFit, GradientFit, np.ndarray | None]:
    """:func:`best_gradient`, and the transform of ``extra`` made with its own
    (:func:`rollid.fits.gradient_fits`)."""
    band, qs, z = gradient_fits(record, policy, extra)
    band_bad = (gradient_ok(band, policy) or not band.f_eff <= policy.max_static_frequency
                or not band.ay_rms >= policy.min_ay_band_rms)
    qs_good = not gradient_ok(qs, policy) and qs.r2 >= policy.quasi_static_r2
    use = qs if qs_good and (band_bad or _rel_ci(qs) <= _rel_ci(band)) else band
    return use, band, qs, z


def _rel_ci(gf: GradientFit) -> float:
    return abs(gf.ci95[1] - gf.ci95[0]) / abs(gf.value) if gf.value else math.inf


def _gradient_figures(gf: GradientFit, band: GradientFit, qs: GradientFit,
                      record: Record) -> dict[str, Any]:
    return {
        "ay_frame": record.ay_frame, "duration_s": record.duration,
        "ay_rms_mps2": band.ay_rms, "gradient_deg_per_g": gf.deg_per_g,
        "gradient_source": gf.source,
        "gradient_in_frame_deg_per_g": _deg_g(gf.value_in_frame),
        "gradient_ci95_deg_per_g": [_deg_g(v) for v in gf.ci95],
        "gradient_r2": gf.r2, "gradient_fold_spread": gf.spread,
        "gradient_band_frequency_Hz": band.f_eff,
        "gradient_band_deg_per_g": band.deg_per_g, "gradient_band_r2": band.r2,
        "gradient_static_deg_per_g": qs.deg_per_g, "gradient_static_r2": qs.r2,
    }


def _excitation(record: Record, band: GradientFit, gf: GradientFit, fn_ref: float,
                figs: dict[str, Any], policy: Policy, spectra: Spectra | None = None
                ) -> list[str]:
    """Reasons for "none" before any model: too little a_y, roll not driven by a_y."""
    none: list[str] = []
    quasi = gf is not band
    if not gf.ay_rms >= policy.min_ay_band_rms:
        lo, hi = gf.band
        none.append(f"too little lateral excitation: a_y RMS {gf.ay_rms:.2f} m/s² in "
                    f"{lo}-{hi} Hz < {policy.min_ay_band_rms}")
    _, c_low, _ = coherent_shares(record.ay, record.roll_rate, record.fs, 0.5 * fn_ref,
                                  policy.dynamic_band, spectra)
    figs["coherence_low"] = c_low
    # A steady circle has almost no a_y power away from DC: its coherence is low although
    # the roll follows a_y statically (R² of the quasi-static fit), which then decides.
    if not c_low >= policy.min_coherence and not quasi:
        none.append(f"roll rate not coherent with a_y below {0.5 * fn_ref:.2f} Hz "
                    f"(coherence {c_low:.2f} < {policy.min_coherence})")
    return none


def _dynamic_checks(record: Record, gf: GradientFit, f_n_hint: float | None,
                    fit_dynamic: Any, figs: dict[str, Any], policy: Policy,
                    skew_uncertainty: float = 0.0, transient_fit: Any = None,
                    transient_skew: Any = None, spectra: Spectra | None = None,
                    keep: dict[str, Any] | None = None
                    ) -> tuple[list[str], RollModel | None]:
    """Reasons the dynamic model is not identified (empty: it is), and the model."""
    fn_ref = f_n_hint or policy.f_n_default
    oe = fit_output_error(record, f_n_hint=f_n_hint, policy=policy)
    dyn: list[str] = []
    m = oe.model
    if m is not None:
        figs.update({"oe_k1": m.k1, "oe_k2": m.k2, "oe_k": m.k,
                     "oe_f_n_Hz": m.natural_frequency_hz, "oe_zeta": m.damping_ratio,
                     "oe_gradient_deg_per_g": m.roll_gradient_deg_per_g,
                     "oe_rel_sd_f_n": oe.rel_sd.get("f_n", math.nan),
                     "oe_rel_sd_zeta": oe.rel_sd.get("zeta", math.nan), "oe_cond": oe.cond,
                     "oe_rss_ratio_in_sample": oe.rss / oe.rss_static if oe.rss_static else
                     math.nan})
    if m is None or oe.at_bound:
        what = ", ".join(oe.at_bound) if oe.at_bound else "no fit"
        dyn.append(f"dynamic fit ends on a bound ({what}): the data show no roll lag or "
                   "resonance the static model lacks"
                   + (" (f_n at the upper bound = static limit)" if "f_n" in oe.at_bound else "")
                   + (" (wants negative damping)" if "zeta" in oe.at_bound and m is not None
                      and m.damping_ratio < 0.05 else ""))
        return dyn, None
    m_band = m      # the band-passed fit: its k1/k2 scale the skew bound (as calibrated)
    ok, why = plausible(m, policy)
    if not ok:
        dyn.append("dynamic fit not plausible: " + "; ".join(why))
    fn_ref = m.natural_frequency_hz if ok else fn_ref
    sd_fn, sd_z = oe.rel_sd.get("f_n", math.inf), oe.rel_sd.get("zeta", math.inf)
    if sd_fn > policy.max_fn_sd or sd_z > policy.max_zeta_sd:
        dyn.append(f"regression ill-conditioned: CRB sd f_n {sd_fn:.0%}, zeta {sd_z:.0%} "
                   f"(cond {oe.cond:.0f})")
    share, _, c_up = coherent_shares(record.ay, record.roll_rate, record.fs, 0.5 * fn_ref,
                                     policy.dynamic_band, spectra)
    figs.update({"f_n_ref_Hz": fn_ref, "coherent_share_above_half_fn": share,
                 "coherence_above_half_fn": c_up})
    if share < policy.min_dynamic_share:
        dyn.append(f"excitation below the roll eigenfrequency only: {share:.1%} of the "
                   f"coherent a_y power above {0.5 * fn_ref:.2f} Hz (< "
                   f"{policy.min_dynamic_share:.0%}); such data carry k/k1 but not k1, k2 "
                   "separately")
    nl = damping_nonlinearity(record, policy)
    figs["damping_nonlinearity"] = nl
    if abs(nl) > policy.max_damping_nonlinearity:
        dyn.append(f"the roll damping is not linear: it changes by {nl:+.0%} between small "
                   f"roll rates and this record's large ones (> "
                   f"{policy.max_damping_nonlinearity:.0%}; digressive dampers past their "
                   "knee): a linear model's k2 is then an average that depends on the fit, "
                   "not the car's")
    cv = cross_validate(record, f_n_hint=f_n_hint, fit_dynamic=fit_dynamic,
                        start=oe.model_in_frame, policy=policy)
    if keep is not None:
        keep["cross_validation"] = cv
    dyn += _fold_checks(cv, m, figs, policy)
    if not cv["n_scored"]:
        more, m = _transient_checks(record, gf, m, figs, transient_fit, policy)
        dyn += more
    dyn += _skew_checks(m_band, bool(cv["n_scored"]), figs, skew_uncertainty,
                        transient_skew, policy)
    return dyn, m


def _fold_checks(cv: dict[str, Any], m: RollModel, figs: dict[str, Any], policy: Policy
                 ) -> list[str]:
    """Reasons from the two-fold cross-validation (:func:`cross_validate`) of the
    band-passed fit ``m``: unstable or disagreeing fold fits, a held-out error no better
    than the static model's."""
    dyn: list[str] = []
    figs.update({"cv_ratio": cv["cv_ratio"], "cv_r2_static": cv["cv_r2_static"],
                 "fold_energy": list(cv["fold_energy"]), "cv_n_scored": cv["n_scored"]})
    fms = [fm for fm in cv["fold_models"] if fm is not None]
    if len(fms) == 2:
        if not all(fm.is_stable for fm in fms):
            dyn.append("a fold's dynamic fit is unstable")
        else:
            fns = [fm.natural_frequency_hz for fm in fms]
            zs = [fm.damping_ratio for fm in fms]
            sp_fn = abs(fns[0] - fns[1]) / m.natural_frequency_hz
            sp_z = abs(zs[0] - zs[1]) / m.damping_ratio
            figs.update({"fold_f_n_Hz": fns, "fold_zeta": zs, "fold_spread_f_n": sp_fn,
                         "fold_spread_zeta": sp_z})
            if sp_fn > policy.max_fn_spread or sp_z > policy.max_zeta_spread:
                dyn.append(f"folds disagree: f_n {fns[0]:.2f}/{fns[1]:.2f} Hz, "
                           f"zeta {zs[0]:.2f}/{zs[1]:.2f}")
    if cv["n_scored"]:
        if not cv["cv_ratio"] <= policy.max_cv_ratio:
            dyn.append(f"dynamic model does not predict held-out roll rate better than the "
                       f"static gradient model (error ratio {cv['cv_ratio']:.2f} > "
                       f"{policy.max_cv_ratio})")
    return dyn


def _transient_checks(record: Record, gf: GradientFit, m: RollModel, figs: dict[str, Any],
                      transient_fit: Any, policy: Policy) -> tuple[list[str], RollModel]:
    """Reasons, and the model judged, when no fold pair could be scored (one transient)."""
    dyn: list[str] = []
    # One transient (a step steer): no fold split can hold it twice.  The fit is then
    # accepted only if it is consistent: it explains the roll rate far better than the
    # static model in-sample, and its k/k1 agrees with the record's static gradient.
    # The band-passed fit above loses a step's level (measured on the simulator's
    # steps: 12–25 % off where the full-band fit with bias and initial state,
    # ``transient_fit``, is within 0.4–2 %), so that one is judged when given.
    rss_ratio = figs["oe_rss_ratio_in_sample"]
    in_frame = transient_fit() if transient_fit is not None else None
    m_t = None
    if in_frame is not None:
        m_t = model_road_to_body(in_frame) if record.ay_frame == "road" else in_frame
    if m_t is not None and m_t.is_stable and plausible(m_t, policy)[0]:
        every = np.ones(record.n, bool)
        rss_ratio = score_held_out(record, [(every, every, in_frame)],
                                   policy=policy)["cv_ratio"]
        m = m_t
        figs.update({"transient_fit": "oe (full band, bias, initial state)",
                     "transient_k1": m.k1, "transient_k2": m.k2, "transient_k": m.k,
                     "transient_rss_ratio_in_sample": rss_ratio})
    if not rss_ratio <= policy.max_cv_ratio ** 2:
        dyn.append(f"the excitation is one event, so no held-out test is possible, and "
                   f"the dynamic fit explains the roll rate only {rss_ratio:.2f}x the "
                   f"static model's error (> {policy.max_cv_ratio ** 2:.2f})")
    rel = abs(m.roll_gradient - gf.value) / abs(gf.value) if gf.value else math.inf
    half = 0.5 * abs(gf.ci95[1] - gf.ci95[0]) / abs(gf.value) if gf.value else math.inf
    figs["oe_gradient_vs_static"] = rel
    if not rel <= max(policy.max_gradient_disagreement, half):
        dyn.append(f"the excitation is one event, so no held-out test is possible, and "
                   f"the dynamic fit's gradient {m.roll_gradient_deg_per_g:.2f} deg/g "
                   f"disagrees with the static fit's {gf.deg_per_g:.2f} by {rel:.0%}")
    return dyn, m


def _skew_checks(m_band: RollModel, scored: bool, figs: dict[str, Any],
                 skew_uncertainty: float, transient_skew: Any, policy: Policy) -> list[str]:
    """Reasons from the skew that may be left in the record (``skew_uncertainty`` [s]):
    the damping it could move (k1·τ/k2 of the band-passed fit ``m_band``); on one
    transient (not ``scored``) Method 3's full-band fit with the skew may pin it first."""
    dyn: list[str] = []
    if skew_uncertainty > 0 and not scored and transient_skew is not None and \
            m_band.k1 * skew_uncertainty / m_band.k2 > policy.max_skew_k2:
        # One transient: the band-passed skew estimate is weak there; Method 3's full-band
        # fit with the skew as a parameter may pin it (what is left: |τ̂| + 2 sd).
        tau, sd = transient_skew()
        figs.update({"transient_skew_s": tau, "transient_skew_sd_s": sd})
        # it bounds the skew only where it pins it: sd ≤ skew_max_sd, the same criterion as
        # for the band-passed estimate (on a noisy one-period sine it claimed +0.4 ± 3.4 ms
        # against a true −10 ms and let a model 8 % off through)
        if math.isfinite(tau) and sd <= policy.skew_max_sd and \
                abs(tau) + 2.0 * sd < skew_uncertainty:
            skew_uncertainty = abs(tau) + 2.0 * sd
        if math.isfinite(tau) and abs(tau) > 2.0 * sd and abs(tau) >= policy.skew_min:
            dyn.append(f"the full-band fit of the transient finds a_y {1e3 * tau:+.1f} ± "
                       f"{1e3 * sd:.1f} ms behind the roll rate, a skew that was not "
                       "compensated; give it as the skew to identify the dynamics")
    if skew_uncertainty > 0:
        # A skew τ left in moves the apparent damping by k1·τ (phase −ω·(k2/k1 + τ) at low
        # frequency): the damping is known no better than that.
        k2_bound = m_band.k1 * skew_uncertainty / m_band.k2
        figs["k2_skew_bound"] = k2_bound
        if k2_bound > policy.max_skew_k2:
            dyn.append(f"channel skew not pinned down (up to {1e3 * skew_uncertainty:.1f} ms "
                       f"left): it could move k2 by {k2_bound:.0%} (> "
                       f"{policy.max_skew_k2:.0%}), so the damping is not identified")
    return dyn


def _single_tone(record: Record, figs: dict[str, Any], policy: Policy,
                 z: np.ndarray | None = None) -> str:
    """What a single-frequency record can honestly say: the roll's gain and phase at that
    one frequency (two numbers, three unknowns).  Empty when a_y is not one tone.
    ``z``: the transform of :func:`rollid.signals.tone_signal` of the record, if made."""
    f0, share, h = dominant_tone(record.ay, record.roll_rate, record.fs, policy.dynamic_band) \
        if z is None else tone_of(z, record.fs, policy.dynamic_band)
    if not (math.isfinite(f0) and share >= policy.single_tone_share):
        return ""
    g = h / (2j * math.pi * f0)          # roll angle per a_y: φ = φ̇/(jω)
    gain, phase = _deg_g(abs(g)), math.degrees(math.atan2(g.imag, g.real))
    figs["single_tone"] = {"f_Hz": f0, "share": share, "gain_deg_per_g": gain,
                           "phase_deg": phase}
    return (f"a_y is one frequency ({f0:.2f} Hz, {share:.0%} of its power): the record "
            f"gives the roll's gain {gain:.2f} deg/g and phase {phase:.0f}° there, two "
            "numbers for the three unknowns k1, k2, k (and a skew would shift the phase)")


def assess(
    record: Record | np.ndarray, ay: np.ndarray | None = None,
    roll_rate: np.ndarray | None = None, *, ay_frame: str = "body",
    f_n_hint: float | None = None, fit_dynamic: Any = None,
    skew_uncertainty: float = 0.0, transient_fit: Any = None,
    transient_skew: Any = None, policy: Policy = DEFAULT_POLICY,
    keep: dict[str, Any] | None = None,
) -> Identifiability:
    """Decide what the record identifies.  Offsets, skew and saturation should be
    handled first (:mod:`rollid.preprocess`); a skew left in shifts the fitted damping.

    "none" when a_y is too weak, the roll rate is not coherent with it and the gradient
    is not reproducible (fit R², fold spread, plausibility); "dynamic" when, in addition,
    the output-error model is interior, stable, plausible, has small CRB deviations,
    agrees between folds that both carry excitation and predicts held-out roll rate
    better than the static model (or, for a single transient that no fold split can
    test, is consistent with the static gradient); "gradient" otherwise.  The thresholds
    are ``policy``'s.  Takes a :class:`Record` or (t, ay, roll_rate) arrays.

    ``skew_uncertainty`` [s]: how much a_y–roll-rate skew may be left in the record (the
    skew estimate's |delay| + 2 sd when it was not compensated, 2 sd when it was); the
    damping is then uncertain by k1·τ/k2 and the dynamics are refused when that exceeds
    ``policy.max_skew_k2``.

    ``transient_fit() -> RollModel | None`` (in the frame of the a_y given): the record's
    full-band dynamic fit (e.g. Method 3, :func:`rollid.offline.fit_record`), asked for
    only when no fold pair can be scored (one transient); its consistency then decides,
    and it is the verdict's model.  ``transient_skew() -> (τ̂, sd)`` [s]: that fit with
    the skew as a parameter, asked for on one transient when ``skew_uncertainty`` alone
    would refuse the dynamics; what is left is then at most |τ̂| + 2 sd.

    ``keep``: a dict that receives, as ``"cross_validation"``, the
    :func:`cross_validate` result the verdict used (when it got that far): a caller that
    asks the same question again (the model choice, on the same record, policy and
    ``fit_dynamic``) need not score the folds twice.
    """
    rec = as_record(record if isinstance(record, Record) else None,
                    None if isinstance(record, Record) else record, ay, roll_rate,
                    ay_frame=ay_frame)
    # the single-tone test's transform made with the gradient fits' (one plan for both)
    gf, band, qs, tone_z = _best_gradient(rec, policy, tone_signal(rec.ay, rec.roll_rate))
    figs = _gradient_figures(gf, band, qs, rec)
    fn_ref = f_n_hint or policy.f_n_default
    # the Welch spectra of (a_y, roll rate), once for both coherence questions
    spectra = welch_spectra(rec.ay, rec.roll_rate, rec.fs)
    none = _excitation(rec, band, gf, fn_ref, figs, policy, spectra)
    if none:
        return Identifiability("none", tuple(none), figs, gf, None)
    # First the dynamics (when they are identified, the gradient is the model's k/k1),
    # then the gradient alone.
    dyn, m = _dynamic_checks(rec, gf, f_n_hint, fit_dynamic, figs, policy, skew_uncertainty,
                             transient_fit, transient_skew, spectra, keep)
    tone = _single_tone(rec, figs, policy, tone_z)
    if tone:
        dyn.append(tone)
    if not dyn:
        return Identifiability("dynamic", (
            f"dynamic model identifiable: f_n {m.natural_frequency_hz:.2f} Hz, zeta "
            f"{m.damping_ratio:.2f}; held-out roll-rate error "
            + (f"{figs['cv_ratio']:.2g}x the static model's" if figs["cv_n_scored"] else
               "not testable (one transient); consistent with the static gradient"),),
            figs, gf, m)
    bad = gradient_ok(gf, policy)
    if gf is band and not gf.f_eff <= policy.max_static_frequency:
        bad.append(f"the lateral excitation sits near the roll eigenfrequency "
                   f"(power-weighted {gf.f_eff:.2f} Hz > {policy.max_static_frequency} Hz): "
                   "the roll there is not static, so neither k/k1 nor k1, k2 can be read off")
    if bad:
        return Identifiability("none", ("neither the dynamics nor the gradient is "
                                        "identifiable", *bad, *dyn), figs, gf, None)
    return Identifiability("gradient", (f"only the roll gradient k/k1 is identifiable "
                                        f"(from the {gf.source})", *dyn), figs, gf, None)


@dataclass(frozen=True)
class WindowVerdict:
    """The verdict on the window [t_start, t_end] (available at t_end: causal)."""

    t_start: float
    t_end: float
    result: Identifiability


def assess_windows(
    record: Record | np.ndarray, ay: np.ndarray | None = None,
    roll_rate: np.ndarray | None = None, *, window: float = 20.0, step: float = 10.0,
    ay_frame: str = "body", **kwargs: Any,
) -> tuple[WindowVerdict, ...]:
    """The online verdict: :func:`assess` on sliding windows of ``window`` s every
    ``step`` s.  Each verdict uses only its window, so it is known at the window's
    end — what an online estimator may rely on at that time."""
    rec = as_record(record if isinstance(record, Record) else None,
                    None if isinstance(record, Record) else record, ay, roll_rate,
                    ay_frame=ay_frame)
    fs = rec.fs
    nw, ns = int(round(window * fs)), max(1, int(round(step * fs)))
    out = []
    for a in range(0, max(1, rec.n - nw + 1), ns):
        b = min(rec.n, a + nw)
        res = assess(rec.slice(a, b), **kwargs)
        out.append(WindowVerdict(float(rec.t[a]), float(rec.t[b - 1]), res))
    return tuple(out)
