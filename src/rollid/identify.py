"""Batch entry point: a record in, one result per method out.

``identify(t, ay, roll_rate)`` (or :func:`identify_record` with a
:class:`~rollid.record.Record`) validates the input once, runs Method 1
(RLS), Method 2 (sliding-mode observer) and/or Method 3 (offline output-error fit,
:mod:`rollid.offline`), converts and checks the final estimates, and returns the
parameter histories and the roll angle online
(causal, with the parameters as they evolved) and offline (re-simulated over
the whole record with the final model).

Configurations: ``config="default"`` is the most accurate set-up measured in
``docs/method.md``; ``config="paper"`` reproduces the recipe of Tafner et al.
(2012) as printed (explicit-Euler differentiator feeding v, constant
forgetting, explicit super-twisting, delayed 2×2 solve).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import numpy as np

from . import identifiability as idf
from . import lti
from . import preprocess as pre
from . import road as rd
from .conventions import convention_notes
from .estimators.rls import DEFAULT_PRIOR, RecursiveLeastSquares
from .frames import model_road_to_body
from .lti import varying_simulate
from .model import RollModel
from .policy import DEFAULT_POLICY, Policy
from .record import InputError, Record, check_excitation
from .result import (
    Identification,
    Lazy,
    MethodResult,
    constant_series,
    series_blocks,
    settle_times,
    streams,
)
from .roll_angle import TAU_DYNAMIC, ModelChoice, RollAngleFusion, choose_model, fuse_reference
from .scores import ScoreParts, score_series
from .signals import decimate, decimation_factor
from .stream import CHUNK, iter_chunks, output, run_chunked

__all__ = ["METHODS", "identify", "identify_record", "preprocess_record", "roll_angle_offline",
           "roll_angle_online"]

METHODS = ("rls", "smo", "oe")
CONFIGS = ("default", "paper")
TIME_BASES = ("ay", "roll_rate")

#: What the paper recipe is known to do at logger rates (docs/method.md, measured at
#: 100 Hz noise-free); named in its output so that nobody mistakes it for a default.
PAPER_WARNING = ("paper recipe: its explicit-Euler differentiator's v enters the regression "
                 "late, which at 100 Hz was measured to give k1 +41 %, k2 −39 %, k −43 % "
                 "noise-free (docs/method.md); its estimates pass the same model check as "
                 "any other configuration")


#: Length [s] of the start of a record averaged for the offline initial state.
INITIAL_WINDOW = 0.1


def roll_angle_offline(model: RollModel, record: Record) -> tuple[np.ndarray, np.ndarray]:
    """φ̂, φ̂̇ over the whole record with a fixed model, started in steady state.

    The initial state is taken from the first INITIAL_WINDOW seconds averaged, not the
    first sample alone: one noisy a_y sample would put K0·noise into φ̂ at the start.
    """
    return model.simulate(record.ay, record.dt, _offline_x0(model, record))


def roll_angle_online(
    record: Record, k1: np.ndarray, k2: np.ndarray, k: np.ndarray,
    prior: RollModel = DEFAULT_PRIOR,
) -> tuple[np.ndarray, np.ndarray]:
    """Causal φ̂, φ̂̇ driven by a_y,m with parameter histories (last valid value held)."""
    x = _online_states(record, k1, k2, k, prior)
    return x[:, 0].copy(), x[:, 1].copy()


def _online_states(record: Record, k1: np.ndarray, k2: np.ndarray, k: np.ndarray,
                   prior: RollModel = DEFAULT_PRIOR) -> np.ndarray:
    u = np.ascontiguousarray(record.ay)
    x0 = np.array([prior.roll_gradient * u[0], 0.0])
    return varying_simulate(u, np.ascontiguousarray(k1, dtype=float),
                            np.ascontiguousarray(k2, dtype=float),
                            np.ascontiguousarray(k, dtype=float), record.dt, x0,
                            np.array([prior.k1, prior.k2, prior.k]))


def _plausibility(model: RollModel) -> list[str]:
    """Reasons why an otherwise convertible estimate is not a passenger-car roll model."""
    reasons = []
    if model.k <= 0:
        reasons.append(f"k = {model.k:.3g} rad/m <= 0: the body would roll into the turn")
    if not model.is_stable:
        reasons.append(f"unstable continuous model (k1 = {model.k1:.3g}, k2 = {model.k2:.3g})")
    return reasons


def _finish(
    method: str, config: str, record: Record, model: RollModel | None, reasons: list[str],
    k1: np.ndarray, k2: np.ndarray, k: np.ndarray, phi: np.ndarray, phid: np.ndarray,
    diagnostics: dict[str, Any], check: _Check | None = None,
    held_out: dict[str, Any] | None = None, policy: Policy = DEFAULT_POLICY,
    last: dict[str, float] | None = None,
) -> MethodResult:
    """Validity, the honest model choice, and the final roll angle of one method.

    ``model`` is the candidate in the record's a_y frame; it is reported in the body
    frame (k1 = k1' + g·k for road-frame a_y).  ``last``: the last samples of k1, k2, k
    when the caller has them (:func:`rollid.result.settle_times`).
    """
    road = record.ay_frame == "road"
    if model is not None:
        reasons = reasons + _plausibility(model)
    body = None
    if model is not None and not reasons:
        body = pre.model_road_to_body(model) if road else model
    # Nothing is claimed that was not checked: without the model check the verdict is
    # "unchecked", whatever the estimator says.
    identifiable, used, gradient = "unchecked", "dynamic" if body is not None else "none", \
        math.nan
    if body is not None:
        gradient = body.roll_gradient
    choice: ModelChoice | None = None
    if held_out is not None:
        diagnostics = {**diagnostics, "held_out": held_out}
    if check is not None:
        identifiable = check.verdict.verdict
        choice = check.choose(body, held_out)
        used = choice.kind
        diagnostics = {**diagnostics, "model_choice": {
            "kind": choice.kind, "reasons": list(choice.reasons),
            "figures": dict(choice.figures)}}
        if used != "dynamic" and body is not None:
            reasons = reasons + [f"dynamic model not used: {r}" for r in choice.reasons]
        if used == "dynamic" and body is None:
            # choose_model proposed its own fit; this method has no model to stand behind
            used = "none"
        if used == "gradient" and choice.gradient is not None:
            gradient = choice.gradient.value
        elif used == "none":
            gradient = math.nan
    valid = body is not None and not reasons and used == "dynamic"
    # The final, fused (and a fixed model's online) roll angles are functions of the
    # record and the model: computed when an output reads them, not kept (rollid.result.Lazy)
    nan = constant_series(np.nan, record.n)
    phi_f: Any
    phid_f: Any
    if valid:
        in_frame = model if road else body
        final = Lazy(_offline_rows, in_frame, record)
        phi_f, phid_f = final.part(0), final.part(1)
    elif used == "gradient" and choice is not None:
        fusion = choice.fusion(record.dt, record.ay_frame)
        # The roll-rate bias fitted with the gradient is not subtracted here: on a short
        # manoeuvre it also takes up part of a real roll change (measured: worse on the
        # simulated step and circle with ideal sensors, and on the lane change).
        # The fusion estimates φ only; there is no model roll rate to offer.
        phi_f, phid_f = Lazy(_fusion_run, fusion, record), nan
    else:
        phi_f, phid_f = nan, nan
    if used == "dynamic" and valid:
        fused: Any = Lazy(_fuse, phi, record)
    elif used == "gradient":
        fused = phi_f
    else:
        fused = nan
    res = MethodResult(
        method=method, config=config, model=body if valid else None, valid=valid,
        reasons=tuple(reasons) if reasons else ("ok",), t=record.t, k1=k1, k2=k2, k=k,
        settle={}, roll_angle=phi, roll_rate=phid,
        roll_angle_final=phi_f, roll_rate_final=phid_f, roll_angle_fused=fused,
        identifiable=identifiable,
        model_used=used, gradient=gradient,
        diagnostics={**diagnostics, "rejected_model": body if not valid else None,
                     "candidate_in_record_frame": model},
    )
    # streamed by blocks where the series are (rollid.result.Lazy.iter_blocks); the error
    # figures' sums are gathered in the same pass (scores.ScoreParts: the series are
    # computed once for both; the fused series only for a valid dynamic model, the final
    # ones for any model used, as scores.used_roll_angle reads them)
    parts = ScoreParts(record.t, score_series(res, record, used == "dynamic" and valid,
                                              used != "none"))
    settle = settle_times(record.t, {"k1": k1, "k2": k2, "k": k}, phi, phi_f,
                          band=policy.settle_band, error=policy.settle_roll_error,
                          last=last, also=parts.series, visit=parts.visit)
    return res.replace(settle=settle, score_parts=parts)


# The per-sample series a result gives are recomputed when read (rollid.result.Lazy): a
# chunked estimator run costs 0.1-0.5 s CPU per hour at 1 kHz, a simulation less, while
# keeping them costs 29 MB per series per hour.
RLS_SERIES = ("k1", "k2", "k", "roll_angle", "roll_rate")


def _rls_blocks(est: RecursiveLeastSquares, record: Record, chunk: int = CHUNK
                ) -> Iterator[tuple[np.ndarray, ...]]:
    yield from _estimator_blocks(est, record, RLS_SERIES, chunk)


def _estimator_blocks(est: Any, record: Record, keep: tuple[str, ...], chunk: int
                      ) -> Iterator[tuple[np.ndarray, ...]]:
    # a block is the tuple of the estimator's own output arrays (rows of it are read by
    # index, as of a 2-D block): no stacked copy, whose 1-2.6 MB per block would be mapped
    # afresh each time under the CLI's 1 MiB mmap threshold
    for _, out, _ in iter_chunks(est, record.ay, record.roll_rate, chunk=chunk):
        yield tuple(output(out, name) for name in keep)


@streams(_rls_blocks)
def _rls_rows(est: RecursiveLeastSquares, record: Record) -> np.ndarray:
    return run_chunked(est, record.ay, record.roll_rate, RLS_SERIES)[0]["k1"].base


def _smo_blocks(obs: Any, record: Record, chunk: int = CHUNK
                ) -> Iterator[tuple[np.ndarray, ...]]:
    yield from _estimator_blocks(obs, record, ("k1", "k2"), chunk)


@streams(_smo_blocks)
def _smo_rows(obs: Any, record: Record) -> np.ndarray:
    return run_chunked(obs, record.ay, record.roll_rate, ("k1", "k2"))[0]["k1"].base


def _offline_x0(model: RollModel, record: Record) -> tuple[float, float]:
    n0 = max(1, min(record.n, int(round(INITIAL_WINDOW / record.dt))))
    return (model.roll_gradient * float(np.mean(record.ay[:n0])),
            float(np.mean(record.roll_rate[:n0])))


def _offline_blocks(model: RollModel, record: Record, chunk: int = CHUNK
                    ) -> Iterator[np.ndarray]:
    """:func:`_offline_rows` by blocks of ``chunk`` samples (the same recursion)."""
    u = record.ay
    buf = lti.step_buffer(model.k1, model.k2, model.k, record.dt)
    x = np.array(_offline_x0(model, record), dtype=np.float64)
    for i in range(0, u.size, chunk):
        j = min(u.size, i + chunk)
        if i == 0:
            xs = lti.foh_simulate(buf, np.ascontiguousarray(u[:j]), x)
            block = xs.T
        else:
            xs = lti.foh_simulate(buf, np.ascontiguousarray(u[i - 1:j]), x)
            block = xs[1:].T
        x = xs[-1].copy()
        yield block


@streams(_offline_blocks)
def _offline_rows(model: RollModel, record: Record, chunk: int = CHUNK) -> np.ndarray:
    """:func:`roll_angle_offline` as two rows, filled block by block from
    :func:`_offline_blocks`: no (n, 2) state array and column copies beside the rows
    (116 MB per hour at 1 kHz)."""
    out = np.empty((2, record.n))
    i = 0
    for block in _offline_blocks(model, record, chunk):
        out[:, i:i + block.shape[1]] = block
        i += block.shape[1]
    return out


def _online_blocks(record: Record, k1: Any, k2: Any, k: Any, chunk: int = CHUNK
                   ) -> Iterator[np.ndarray]:
    """:func:`_online_rows` by blocks (each block simulated from the previous block's
    last sample, state and step: :func:`rollid.lti.varying_simulate_from`)."""
    prior = DEFAULT_PRIOR
    u = record.ay
    x = np.array([prior.roll_gradient * u[0], 0.0])
    step = np.array([prior.k1, prior.k2, prior.k])
    prev: tuple[np.ndarray, ...] | None = None
    for i, hist in series_blocks([k1, k2, k], record.n, chunk):
        j = i + hist[0].size
        if prev is None:
            xs, step = lti.varying_simulate_from(
                np.ascontiguousarray(u[:j]), *(np.ascontiguousarray(h, dtype=float)
                                               for h in hist), record.dt, x, step)
            block = xs.T
        else:
            xs, step = lti.varying_simulate_from(
                np.ascontiguousarray(u[i - 1:j]),
                *(np.concatenate(([p[-1]], h)).astype(float) for p, h in
                  zip(prev, hist, strict=True)), record.dt, x, step)
            block = xs[1:].T
        x = xs[-1].copy()
        prev = hist
        yield block


@streams(_online_blocks)
def _online_rows(record: Record, k1: np.ndarray, k2: np.ndarray, k: np.ndarray
                 ) -> np.ndarray:
    x = _online_states(record, k1, k2, k)
    out = np.empty((2, x.shape[0]))
    out[0], out[1] = x[:, 0], x[:, 1]      # no column copies beside the rows
    return out


def _fusion_blocks(fusion: Any, record: Record, chunk: int = CHUNK) -> Iterator[np.ndarray]:
    for _, out, _ in iter_chunks(fusion, record.ay, record.roll_rate, chunk=chunk):
        yield out


@streams(_fusion_blocks)
def _fusion_run(fusion: Any, record: Record) -> np.ndarray:
    return fusion.run(record.ay, record.roll_rate)


def _fuse_blocks(phi: Any, record: Record, chunk: int = CHUNK) -> Iterator[np.ndarray]:
    fusion = RollAngleFusion(record.dt, gradient=1.0, tau=TAU_DYNAMIC)   # fuse_reference's
    st = fusion.initial_state()
    for _, (p, rr) in series_blocks([phi, record.roll_rate], record.n, chunk):
        out, st = fusion.process(p, rr, st)
        yield out


@streams(_fuse_blocks)
def _fuse(phi: np.ndarray, record: Record) -> np.ndarray:
    return fuse_reference(phi, record.roll_rate, record.dt)


#: The signals of the analysis view: the same decimation on each, so that the LTI relation
#: between them holds on the view as it does in the record.
VIEW_ROLES = ("ay", "roll_rate", "roll_angle", "speed", "yaw_rate", "ax")


def analysis_view(record: Record, policy: Policy = DEFAULT_POLICY, *,
                  like: tuple[Record, Record] | None = None) -> Record:
    """The record at no more than ``policy.analysis_fs`` (:func:`rollid.signals.decimate`:
    one zero-phase anti-alias FIR on every signal alike).  Everything of the analysis that
    is not a streaming estimator — the skew estimate, the model check, the held-out
    scores, the oe fit, the conventions — runs on this view; roll dynamics lie below
    ~5 Hz, and ``analysis_fs`` = 100 Hz keeps 20 Hz flat (docs/architecture.md).

    ``like=(other, other_view)``: a view made earlier of a record that shares some signal
    arrays (the same objects) with this one; those are taken from it, not decimated again.
    """
    q = decimation_factor(record.fs, policy.analysis_fs)
    if q == 1:
        return record
    dec: dict[str, np.ndarray | None] = {}
    for r in VIEW_ROLES:
        x = getattr(record, r)
        if x is None:
            dec[r] = None
        elif like is not None and getattr(like[0], r) is x and getattr(like[1], r) is not None:
            dec[r] = getattr(like[1], r)
        else:
            dec[r] = _decimated(x, q)
    t = record.t[0] + np.arange(dec["ay"].size) * (record.dt * q)
    return Record(t=t, **dec, ay_frame=record.ay_frame, source=record.source,
                  channels=record.channels, units=record.units,
                  meta={"decimation": q, "fs_record": record.fs})


#: Samples decimated per call by :func:`analysis_view`.
VIEW_CHUNK = 1 << 20


def _decimated(x: np.ndarray, q: int, chunk: int | None = None) -> np.ndarray:
    """``decimate(x, q)[0]`` fed in chunks (bit-identical: the filter streams): a long
    record's channel may be a mapped file (rollid.io.ondisk), whose pages are given back
    between chunks but not during one compiled call over the whole channel."""
    chunk = chunk or VIEW_CHUNK
    if x.size <= chunk:
        return decimate(x, q)[0]
    parts, zi = [], None
    for i in range(0, x.size, chunk):
        y, zi = decimate(x[i:i + chunk], q, zi, final=i + chunk >= x.size)
        parts.append(y)
    return np.concatenate(parts)


class _Check:
    """The per-record identifiability verdict and the model choice, on the analysis view
    of the record (:func:`analysis_view`)."""

    def __init__(self, record: Record, windows: float | None = None,
                 policy: Policy = DEFAULT_POLICY, forced_none: tuple[str, ...] = (),
                 skew_uncertainty: float = 0.0, view: Record | None = None) -> None:
        self.view = view = analysis_view(record, policy) if view is None else view
        self.decimation = decimation_factor(record.fs, policy.analysis_fs)
        self.policy = policy
        self._edge = 10 if record.fs // policy.analysis_fs > 1 else 0
        self._fold_fits: dict[bytes, RollModel | None] = {}
        # Method 1 on each held-out stretch: its own score and Method 2's k there
        self.rls_folds: dict[Any, RollModel | None] = {}
        kept: dict[str, Any] = {}
        verdict = idf.assess(view, fit_dynamic=self._fit_fold, policy=policy,
                             skew_uncertainty=skew_uncertainty,
                             transient_fit=self._transient_fit,
                             transient_skew=self._transient_skew if policy.transient_skew
                             else None, keep=kept)
        # the model choice's cross-validation is the verdict's (the same view, policy and
        # fold fits, cached by fold in _fit_fold): scored once
        self._cv = kept.get("cross_validation")
        if forced_none:
            verdict = idf.Identifiability("none", (*forced_none, *verdict.reasons),
                                          verdict.figures, verdict.gradient, None)
        self.verdict = verdict
        self.windows: list[dict[str, Any]] = []
        if windows is not None:
            for w in idf.assess_windows(view, window=windows, step=windows / 2, policy=policy):
                self.windows.append({"t_start_s": w.t_start, "t_end_s": w.t_end,
                                     "identifiable": w.result.verdict,
                                     "reasons": list(w.result.reasons)})

    def _fit_fold(self, t: np.ndarray, ay: np.ndarray, rr: np.ndarray,
                  train: np.ndarray, start: RollModel | None = None) -> RollModel | None:
        # The verdict and each method's model choice cross-validate on the same folds:
        # fit each fold's output-error model once per record, not once per question (the
        # verdict asks first, from the whole record's fit: the model choice, which asks
        # only on a "dynamic" verdict, gets those fits)
        key = np.packbits(train).tobytes()
        if key not in self._fold_fits:
            self._fold_fits[key] = idf.fit_output_error(
                self.view, mask=train, start=start, search=False,
                policy=self.policy).model_in_frame
        return self._fold_fits[key]

    def _transient_fit(self) -> RollModel | None:
        # One transient: Method 3's full-band fit (rate bias, initial state) on the view
        # judges the record's dynamics; the band-passed fit loses a step's level.
        from .offline import fit_record

        v = self.view
        try:
            # its model alone is used: no covariance, no residual test
            res = fit_record(v.ay, v.roll_rate, v.dt, ay_frame=v.ay_frame, edge=self._edge,
                             folds=False, residual_test=False, covariance=False)
        except (ValueError, ArithmeticError, np.linalg.LinAlgError):
            return None
        return None if res.reasons else res.model_in_frame

    def _transient_skew(self) -> tuple[float, float]:
        """(skew τ̂, its sd) [s] from Method 3's full-band fit with the skew as a parameter
        (a_y late by τ̂; rate bias and initial state fitted): on one transient it pins the
        skew where the band-passed estimate cannot (simulated steps: within ~1 ms against
        a band-passed sd of 4–5 ms).  The sd is formed like Method 3's intervals (the
        skew's sensitivity against the residual's smoothed spectrum,
        :func:`rollid.uncertainty.spectral_meat`); (nan, inf) when the fit fails."""
        from .estimators.oe import OutputError
        from .uncertainty import spectral_meat

        v = self.view
        est = OutputError(skew=True, max_skew=self.policy.skew_search)
        data = [(v.ay, v.roll_rate, v.dt, None, self._edge)]
        try:
            fit = est.fit_segments(data)
            prob = est.problem(data)
            hinv = np.linalg.inv(prob.normal_equations(fit.p)[0])
            i = fit.names.index("skew[0]")
            # the residual and the skew's row of (JᵀJ)⁻¹·Jᵀ, without the n × p Jacobian
            r, xs = prob.rows(fit.p, 0, hinv[:, [i]])
        except (ValueError, ArithmeticError, np.linalg.LinAlgError):
            return math.nan, math.inf
        seg = prob.segments[0]
        var = float(spectral_meat(xs, r, seg.dt, weights=seg.w,
                                  smooth_hz=est.smooth_hz)[0, 0])
        sd = math.sqrt(var) if var >= 0 and math.isfinite(var) else math.inf
        return float(fit.segments[0].skew), sd

    def choose(self, body: RollModel | None, held_out: dict[str, Any] | None) -> ModelChoice:
        if self.verdict.verdict == "none":
            return ModelChoice("none", None, self.verdict.gradient,
                               tuple(f"not identifiable: {r}" for r in self.verdict.reasons))
        if self.verdict.verdict == "gradient":
            # The record cannot separate k1 and k2 (e.g. a single frequency, or all of it
            # below f_n): a dynamic candidate that happens to beat the static model on
            # held-out data still carries numbers the data do not hold. Only the gradient.
            gf = self.verdict.gradient
            return ModelChoice("gradient", None, gf, (
                "the record identifies only the roll gradient: "
                + "; ".join(self.verdict.reasons),
                f"static gradient model used for the roll angle: {gf.deg_per_g:.2f} deg/g "
                "(body frame)"))
        if self._cv is None:
            # the same cross-validation for every method's choice: made once
            self._cv = idf.cross_validate(self.view, fit_dynamic=self._fit_fold,
                                          policy=self.policy)
        return choose_model(self.view, dynamic=body, gradient=self.verdict.gradient,
                            fit_dynamic=self._fit_fold, held_out=held_out,
                            reference=self.verdict.model, policy=self.policy, cv=self._cv)


# -- held out: each method fitted on stretches that exclude the block it is scored on ------

def _fold_stretches(record: Record, policy: Policy) -> list[tuple[float, float, float, float]]:
    """(test start, test end, train start, train end) [s] per contiguous block: the
    training stretch is the longest contiguous part of the record outside the test block
    (a streaming estimator cannot skip samples inside its run)."""
    t0, t1 = float(record.t[0]), float(record.t[-1])
    edges = np.linspace(t0, t1, policy.n_folds + 1)
    out = []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        before, after = a - t0, t1 - b
        tr = (t0, a) if before >= after else (b, t1)
        out.append((float(a), float(b), *tr))
    return out


def _held_out(record: Record, check: _Check, fit: Callable[[Record], RollModel | None],
              policy: Policy, on_view: bool = False,
              fit_unscored: Callable[[Record], RollModel | None] | None = None
              ) -> dict[str, Any]:
    """Score a method on blocks it never saw: ``fit`` runs the method on a sub-record and
    returns its model in the record's a_y frame (or None).  The streaming methods get
    stretches of the record at its own rate; an offline fit (``on_view``) stretches of
    the analysis view.  ``fit_unscored`` (default ``fit``) runs instead on a stretch
    without the dynamic excitation a scored fold needs
    (:func:`rollid.identifiability.trains_dynamics`)."""
    view = check.view
    src = view if on_view else record
    folds = []
    models = []
    for a, b, ta, tb in _fold_stretches(record, policy):
        i0, i1 = np.searchsorted(src.t, [ta, tb])
        train = (view.t >= ta) & (view.t <= tb)
        test = (view.t >= a) & (view.t <= b)
        run = fit if fit_unscored is None or idf.trains_dynamics(view, train, policy) \
            else fit_unscored
        m = None
        if i1 - i0 >= 50:
            try:
                m = run(src.slice(int(i0), int(i1) + 1))
            except InputError:
                m = None
        models.append(m)
        folds.append((train, test, m))
    out = idf.score_held_out(view, folds, policy=policy)
    body = [None if m is None else (model_road_to_body(m) if record.ay_frame == "road" else m)
            for m in models]
    out["fold_models"] = [None if m is None else m.summary() for m in body]
    out["folds"] = "contiguous blocks"
    return out


def _rls_estimator(record: Record, config: str, options: dict[str, Any]
                   ) -> RecursiveLeastSquares:
    if config == "paper":
        return RecursiveLeastSquares.paper(record.dt, **options)
    return RecursiveLeastSquares(record.dt, **options)


def _rls_model(record: Record, config: str, options: dict[str, Any],
               cache: dict[Any, RollModel | None] | None = None) -> RollModel | None:
    """Method 1's final model on a stretch; ``cache`` (the record's check keeps one) runs
    it once per stretch when Method 2's held-out score needs Method 1's k there too."""
    key = _rls_key(record, config, options)
    if cache is not None and key in cache:
        return cache[key]
    est = _rls_estimator(record, config, options).final_only()
    _, state = run_chunked(est, record.ay, record.roll_rate)   # the final state only
    out = _rls_model_from(est, state)
    if cache is not None:
        cache[key] = out
    return out


def _rls_key(record: Record, config: str, options: dict[str, Any], n: int | None = None
             ) -> tuple[Any, ...]:
    """:func:`_rls_model`'s cache key of ``record`` (of its first ``n`` samples)."""
    return (float(record.t[0]), record.n if n is None else int(n), config,
            repr(sorted(options.items())))


def _rls_model_from(est: RecursiveLeastSquares, state: np.ndarray) -> RollModel | None:
    """:func:`_rls_model` from the final state of ``est``'s run over the stretch."""
    model, _ = est.model(state)
    return model if model is not None and not _plausibility(model) else None


def _prefix_folds(record: Record, policy: Policy) -> list[int]:
    """The lengths m of the held-out training stretches that are the record's first m
    samples (:func:`_held_out` runs a streaming method on ``record.slice(i0, i1 + 1)``)
    and whose sample interval (``Record.dt``, from the end points) is the record's to
    the last bit: the method's settings on them are the record's, so the record's run
    passes through the state a run over them ends in."""
    out = []
    t = record.t
    for *_, ta, tb in _fold_stretches(record, policy):
        i0, i1 = (int(i) for i in np.searchsorted(t, [ta, tb]))
        m = i1 + 1
        if i0 == 0 and i1 - i0 >= 50 and m < record.n and \
                float((t[m - 1] - t[0]) / (m - 1)) == record.dt:
            out.append(m)
    return out


def _smo_model(record: Record, config: str, options: dict[str, Any], k: float | None,
               rls_options: dict[str, Any],
               cache: dict[Any, RollModel | None] | None = None) -> RollModel | None:
    from .estimators.observer import SlidingModeObserver

    if k is None:
        m = _rls_model(record, config, rls_options, cache)
        if m is None or not m.k > 0:
            return None
        k = m.k
    cls = SlidingModeObserver.paper if config == "paper" else SlidingModeObserver
    out, _ = run_chunked(cls(record.dt, k, **options).final_only(), record.ay,
                         record.roll_rate, ("k1", "k2"), last=True)
    k1, k2 = out["k1"], out["k2"]
    if not (math.isfinite(k1) and math.isfinite(k2)):
        return None
    m = RollModel(k1, k2, float(k))
    return m if not _plausibility(m) else None


def _run_rls(record: Record, config: str, options: dict[str, Any],
             check: _Check | None = None, policy: Policy = DEFAULT_POLICY,
             bias: bool = True, keep: dict[str, Any] | None = None) -> MethodResult:
    """Method 1; ``keep`` (when given) receives its k's first-order influence
    (``"k_influence"``) for the covariance of an estimate that takes this k as given."""
    est = _rls_estimator(record, config, options)
    # the final state only: the result's series are streamed when a figure needs them
    # (settle times, error figures) and computed whole only for an output that reads them
    # (the final k1, k2, k are the histories' last samples: settle_times needs no pass
    # over the histories to find them)
    # ... and the same run gathers what the covariance reads of it (no second run)
    flags = _RLSFlags(est, record.n)
    # ... and the state at the end of each held-out fold that is a prefix of the record
    # (the fold's own run from the same initial state: the same numbers, bit for bit)
    snaps = {} if check is None or check.verdict.verdict != "dynamic" else \
        {m: None for m in _prefix_folds(record, policy)}
    last, state = run_chunked(est.model_only(), record.ay, record.roll_rate,
                              ("k1", "k2", "k"), last=True, visit=flags.add, snapshots=snaps)
    series = Lazy(_rls_rows, est, record)
    model, why = est.model(state)
    reasons = [] if model is not None else [why]
    diag = {"updates": est.n_updates(state), "regression_dt": est.regression_dt,
            "theta": est.theta(state).tolist(),
            "trace_P": float(np.trace(est.covariance(state)))}
    held = None
    if check is not None and check.verdict.verdict == "dynamic" and model is not None:
        for m, st in snaps.items():
            check.rls_folds[_rls_key(record, config, options, m)] = \
                _rls_model_from(est, st)
        held = _held_out(record, check, lambda r: _rls_model(r, config, options,
                                                             check.rls_folds), policy)
    res = _finish("rls", config, record, model, reasons,
                  *(series.part(i) for i in range(len(RLS_SERIES))), diag, check, held,
                  policy, last)
    if model is None:
        return res
    cov, cdiag = est.estimate_covariance(record.ay, record.roll_rate, flags, state,
                                         k_influence=keep is not None)
    del flags
    if keep is not None and "k_influence" in cdiag:
        keep["k_influence"] = cdiag.pop("k_influence")
    b = None
    if bias and np.all(np.isfinite(cov)):
        # (not when Method 1 only gives another method its k or start)
        b = _bootstrap_bias(record, model, lambda a, r: _rls_fit(record.dt, config,
                                                                 options, a, r),
                            shared=None if keep is None else keep.setdefault("boot", {}))
        cdiag["bias"] = b
    res = res.replace(diagnostics={**res.diagnostics, "covariance": cdiag,
                                   "k_covariance": float(cov[2, 2])})
    return _with_uncertainty(res, record, cov, RLS_BASIS, b)


class _RLSFlags:
    """What the RLS covariance reads of a run, gathered chunk by chunk as the run goes
    (``add(start, outputs)``): ``updated`` and ``forgetting`` at the regression samples
    only (every ``decimation``-th input sample), not held beside the series (at 100 Hz of
    a 1 kHz record: 3 MB instead of 33)."""

    def __init__(self, est: RecursiveLeastSquares, n: int) -> None:
        self.q = est.decimation
        m = -(-int(n) // self.q)
        self.updated = np.zeros(m, bool)
        self.forgetting = np.ones(m)

    def add(self, i: int, out: Any) -> None:
        j0 = -(-i // self.q)                 # the first regression sample in this chunk
        sel = slice(j0 * self.q - i, None, self.q)
        vals = out.updated[sel]
        self.updated[j0:j0 + vals.size] = vals > 0.5
        self.forgetting[j0:j0 + vals.size] = out.forgetting[sel]


def _rls_flags(est: RecursiveLeastSquares, record: Record) -> _RLSFlags:
    """:class:`_RLSFlags` of a whole-record run, from a run of its own in chunks (the same
    numbers as the flags gathered by the run that made the estimate)."""
    flags = _RLSFlags(est, record.n)
    run_chunked(est.model_only(), record.ay, record.roll_rate, visit=flags.add)
    return flags


#: How the online methods' intervals are formed (``uncertainty["basis"]``).
RLS_BASIS = ("recursive least squares: final P (the weighted least squares of its "
             "forgetting) scaled by the equation-error residual's smoothed spectrum; delta "
             "method through the pole mapping; widened to hold the estimate corrected for "
             "its bootstrap bias (a_y noise at its noise floor, roll-rate noise with the "
             "residual's spectrum)")
SMO_BASIS = ("observer: its injection regression's covariance scaled by the residual's "
             "smoothed spectrum, plus the prior k's variance through d(k1, k2)/dk and its "
             "covariance with the regression (two-step estimate); widened "
             "to hold the estimate corrected for its bootstrap bias (a_y noise at its "
             "noise floor, roll-rate noise with the residual's spectrum)")


def _with_uncertainty(res: MethodResult, record: Record, cov: np.ndarray | None,
                      basis: str, bias: Any = None) -> MethodResult:
    """The method's intervals (body frame) from the covariance of its record-frame
    (k1, k2, k) and, when known, its estimated bias (record frame), when its model is
    the valid answer."""
    if cov is None or not res.valid or res.model is None or not np.all(np.isfinite(cov)):
        return res      # no covariance (e.g. the paper's delayed solve): null intervals
    from .model import G
    from .uncertainty import intervals, road_to_body_covariance

    road = record.ay_frame == "road"
    body_cov = road_to_body_covariance(cov) if road else cov
    b = None
    if bias is not None:
        b = np.asarray(bias, float)
        if road:
            b = np.array([b[0] + G * b[2], b[1], b[2]])    # k1 = k1' + g·k, linear
    return res.replace(uncertainty=intervals(res.model, body_cov, basis=basis, bias=b))


#: The bootstrap bias (:func:`_bootstrap_bias`) simulates its synthetic truth at no
#: less than ``BOOT_FINE_FS`` [Hz] and on at most ``BOOT_FINE_MAX`` fine samples (the
#: first 8.7 min of a record; ~4 MB per synthetic signal): an errors-in-variables bias
#: does not shrink with the record's length.
BOOT_FINE_FS = 1000.0
BOOT_FINE_MAX = 1 << 19
#: Its noise seed: the same synthetic noise for every method and every run.
BOOT_SEED = 2012
#: Its number of antithetic pairs.  One pair's even part is itself a random quantity: on
#: the simulator's 0.5 m/s² drive (a linear plant, white noise, calibration seeds
#: 1000-1009) Method 1's predicted phase bias ranged +0.39 to +1.81 sd over six noise
#: seeds of one pair (its true bias +1.06 sd), k1's −0.58 to +0.78 (true +0.09); four
#: pairs halve that spread (√4), for three more refit pairs per method.
BOOT_PAIRS = 4
#: Cut-off [Hz] and order of the (Butterworth, zero-phase) low-pass that makes its
#: noise-free input from a_y.
BOOT_INPUT_HZ = 10.0
BOOT_INPUT_ORDER = 4
#: Pre-roll [s] of its synthetic truth (a car's roll transient lasts ~1/(ζ·ω_n) < 1 s).
BOOT_PRE_S = 5.0


def _synthetic_rate(model: RollModel, ay: np.ndarray, dt: float) -> np.ndarray:
    """The roll rate of ``model`` for a_y at the samples, simulated ``up``× finer than
    sampled (a_y interpolated by a polyphase FIR) after a pre-roll: a car's
    a_y is smooth, not linear between samples, and a method's discretisation error
    depends on which (at 100 Hz the observer's k1 moved by 4 sd between the two)."""
    import scipy.signal

    up = max(1, math.ceil(BOOT_FINE_FS * dt - 1e-9))
    # a pre-roll (the first BOOT_PRE_S mirrored in time, continuous at the join) lets the
    # start from steady state die out before the record: no transient the model's own
    # trajectory would not have (the record's own start state is unknown)
    pre = min(ay.size - 1, int(round(BOOT_PRE_S / dt)))
    ay = np.concatenate([ay[pre:0:-1], ay])
    ayu = scipy.signal.resample_poly(ay, up, 1) if up > 1 else ay
    x = (model.roll_gradient * float(ay[0]), 0.0)
    out = np.empty(ay.size)
    step = up * (1 << 14)
    for i in range(0, ay.size * up, step):
        phi, rate = model.simulate(ayu[i:i + step + 1], dt / up, x)
        out[i // up:(i + step) // up] = rate[:step:up][:out.size - i // up]
        x = (float(phi[-1]), float(rate[-1]))
    out.setflags(write=False)       # (read-only: see _bootstrap_bias's refit)
    return out[pre:]


def _bootstrap_bias(record: Record, model: RollModel,
                    fit: Callable[[np.ndarray, np.ndarray], np.ndarray | None],
                    var: tuple[float, float] | None = None,
                    shared: dict[str, Any] | None = None) -> list[float] | None:
    """A method's bias E[θ̂] − θ in record-frame (k1, k2, k), by a parametric bootstrap
    with ``BOOT_PAIRS`` antithetic pairs (Efron & Tibshirani 1993, §10.6; Hammersley &
    Morton 1956).

    The method's own model is taken as the truth: its roll rate for the measured a_y
    (low-passed at ``BOOT_INPUT_HZ``, zero phase, as the noise-free input), simulated
    finer than sampled (:func:`_synthetic_rate`).  The a_y channel then gets white
    noise at its measured noise floor (:func:`rollid.uncertainty.noise_floor`); the roll
    rate gets noise with the spectrum of the record's own output residual, measured
    roll rate less that synthetic one (:func:`rollid.uncertainty.like_residual`: the
    smoothed periodogram, a frequency-domain parametric bootstrap) — white sensor noise
    and any disturbance correlated over the roll time scale alike, which in an
    equation error's regressors biases the fit (Ljung 1999, ch. 8: least squares on an
    ARX structure is inconsistent when the equation error is coloured) and which a
    floor measured far above the roll band does not see (measured on the coverage
    benchmark's coloured case, calibration seeds 1000-1199: rls k1 error −0.93 sd,
    white-floor bootstrap +0.19, this one −0.83).  Each noise is added once +n and
    once −n, and ``fit`` (the method, rerun) estimates from each and from the
    noise-free synthetic record.  The mean over the pairs of each pair's mean less the
    noise-free refit is the bias the noise causes; a pair cancels the part linear in the
    noise (the estimate's scatter, which the covariance already holds), leaving the part
    even in it — the errors-in-variables bias of noisy regressors (the roll rate in an
    equation error, a_y in any fit), the gate's choice of samples, the curvature of the
    map to (k1, k2, k).  Not in it: the method's discretisation error, offsets, model
    error.  The residual also holds the response to the a_y noise, which the a_y noise
    added here makes anew: that part of its spectrum (through the model, σ_a²·|G|²) is
    taken out first, else it would count twice (near the roll resonance it is as large
    as the roll-rate sensor's own noise on the benchmark's records; calibration seeds
    1000-1199 at 0.5 m/s² on the simulator: predicted rls k2 bias −1.55 sd with it
    twice, −1.25 without, measured −1.23).  ``var``: the noise variances per
    sample (a_y, roll rate) of ``record`` when known better than from its own floor (a
    decimated view, whose anti-alias filter hides the floor); only the a_y one is used.
    ``shared``: a dict that keeps the input and the noise draws for the next method's
    bootstrap on the same record (Method 2 after Method 1: 0.1 s less at 1 kHz).
    None when the a_y floor or a refit is missing."""
    import scipy.signal

    from .uncertainty import like_residual, noise_floor, white_spectra

    up = max(1, math.ceil(BOOT_FINE_FS * record.dt - 1e-9))
    n = min(record.n, BOOT_FINE_MAX // up)
    f_c = min(BOOT_INPUT_HZ, 0.4 / record.dt)
    if shared is not None and shared.get("record") is record and var is None:
        # another method's bootstrap on this record: its input and noise draws (the same
        # seed: the same numbers)
        ay, var_ay, white = (shared[key] for key in ("ay", "var_ay", "white"))
        rng = np.random.default_rng(BOOT_SEED)
        rng.bit_generator.state = shared["rng"]
    else:
        ay = np.ascontiguousarray(record.ay[:n], dtype=float)
        var_ay = noise_floor(ay, record.dt) if var is None else float(var[0])
        if not math.isfinite(var_ay):
            return None
        sos = scipy.signal.butter(BOOT_INPUT_ORDER, f_c, fs=1.0 / record.dt, output="sos")
        ay = scipy.signal.sosfiltfilt(sos, ay)
        rng = np.random.default_rng(BOOT_SEED)
        # the draws in the order they always had: the residual-like noises' white series,
        # then one a_y noise per pair (shared: the first, and the generator's state after
        # them for the second; 17 MB at 1 kHz each)
        white = white_spectra(rng, n, BOOT_PAIRS)
        if shared is not None and var is None:
            shared.clear()
            shared.update(record=record, ay=ay, var_ay=var_ay, white=white,
                          rng=rng.bit_generator.state)
    rr0 = _synthetic_rate(model, ay, record.dt)

    def ay_response(f: np.ndarray) -> np.ndarray:
        # the a_y noise's share of the residual: σ²·|G(j2πf)|² through the model and the
        # input's zero-phase low-pass, |H|² each way (a digital Butterworth's |H|² in
        # closed form: 1 / (1 + (tan(πf·dt) / tan(πf_c·dt))^2N))
        s = 2j * np.pi * f
        g = model.k * s / (s * s + model.k2 * s + model.k1)
        h2 = 1.0 / (1.0 + (np.tan(np.pi * f * record.dt) / math.tan(np.pi * f_c * record.dt))
                    ** (2 * BOOT_INPUT_ORDER))
        return var_ay * np.abs(g) ** 2 * h2 * h2

    nr = like_residual(np.asarray(record.roll_rate[:n], float) - rr0, record.dt, None,
                       known=ay_response, count=BOOT_PAIRS, white=white)

    def refit(a: np.ndarray, r: np.ndarray) -> np.ndarray | None:
        # read-only: the estimators' per-chunk check shares a frozen array's chunks
        # instead of copying each (rollid.record.check_signal)
        a.setflags(write=False)
        r.setflags(write=False)
        try:
            th = fit(a, r)
        except (InputError, ValueError, ArithmeticError, np.linalg.LinAlgError):
            return None
        return None if th is None or not np.all(np.isfinite(th)) else np.asarray(th, float)

    # less the noise-free refit: the noise's bias only (the method's error on the
    # synthetic truth itself depends on how that truth is interpolated between samples
    # and did not reproduce the real one: observer k1 on the linear plant, oe on a 1 kHz
    # record with a broadband a_y)
    th0 = refit(ay, rr0)
    if th0 is None:
        return None
    pairs = []
    # the noisy records in five buffers reused by every pair (the same numbers as
    # ay ± na, rr0 ± nr): at 1 kHz each is 4 MiB, which glibc maps afresh (and the
    # kernel zeroes) at every allocation above the CLI's mmap threshold
    na, *bufs = (np.empty(n) for _ in range(5))
    for nr_j in nr:
        rng.standard_normal(out=na)
        na *= math.sqrt(var_ay)
        for b in bufs:
            b.setflags(write=True)      # (frozen by the previous pair's refits)
        ap, am, rp, rm = bufs
        np.add(ay, na, out=ap)
        np.subtract(ay, na, out=am)
        np.add(rr0, nr_j, out=rp)
        np.subtract(rr0, nr_j, out=rm)
        tp, tm = refit(ap, rp), refit(am, rm)
        if tp is None or tm is None:
            return None
        pairs.append(0.5 * (tp + tm) - th0)
    return np.mean(pairs, axis=0).tolist()


def _k_bias(rls_result: MethodResult | None) -> float | None:
    """Method 1's bootstrap bias of k (record frame), None when it has none."""
    if rls_result is None:
        return None
    b = (rls_result.diagnostics.get("covariance") or {}).get("bias")
    return float(b[2]) if b is not None else None


def _k_variance(rls_result: MethodResult | None, record: Record) -> float:
    """Variance of Method 1's k (the observer's prior), nan when it has none."""
    if rls_result is None:
        return math.nan
    cov = rls_result.diagnostics.get("k_covariance")
    return float(cov) if cov is not None else math.nan


#: Most samples of Method 2's histories (k1 and k2 together) that its own run keeps for
#: the settle-time pass (1 h at 1 kHz: 7.2 M, 58 MB, for one observer run of 0.09 s CPU;
#: above it they are streamed by a second run, as every series of a longer record is).
SMO_KEEP_MAX = 8_000_000


def _run_smo(record: Record, config: str, k: float, options: dict[str, Any],
             k_source: str, check: _Check | None = None, policy: Policy = DEFAULT_POLICY,
             rls_options: dict[str, Any] | None = None, k_var: float = 0.0,
             k_bias: float | None = None, k_influence: Any = None,
             boot: dict[str, Any] | None = None) -> MethodResult:
    """Method 2 with a fixed prior k; ``k_var`` its variance, ``k_bias`` its bootstrap
    bias and ``k_influence`` its first-order influence (Method 1's, for the covariance
    of k with the observer's own error; a k the user gives is taken as exact) for the
    intervals; ``boot`` Method 1's bootstrap draws on this record (:func:`_bootstrap_bias`'s
    ``shared``)."""
    from .estimators.observer import SlidingModeObserver

    if config == "paper":
        obs = SlidingModeObserver.paper(record.dt, k, **options)
    else:
        obs = SlidingModeObserver(record.dt, k, **options)
    # the final k1, k2 only: the result's series are streamed when a figure needs them
    # (settle times, error figures) and computed whole only for an output that reads them;
    # the same run gathers what the covariance reads of it (no second run)
    rows = obs.covariance_rows(record.n)
    # ... and, on a record short enough (SMO_KEEP_MAX), the k1, k2 histories themselves,
    # which the settle-time pass of _finish then reads instead of running the observer
    # again (held only until it is done: the result recomputes them when read)
    keep = 2 * record.n <= SMO_KEEP_MAX
    kept, _ = run_chunked(obs, record.ay, record.roll_rate, ("k1", "k2"), last=not keep,
                          visit=lambda _start, out, add=rows.add: add(out))
    k1f, k2f = (float(kept[name][-1]) if keep else kept[name] for name in ("k1", "k2"))
    series = Lazy(_smo_rows, obs, record)
    held_rows = series.known(kept["k1"].base) if keep else None
    del kept
    kh = constant_series(float(k), record.n)
    online = Lazy(_online_rows, record, series.part(0), series.part(1), kh)
    phi, phid = online.part(0), online.part(1)
    model = None
    reasons: list[str] = []
    if math.isfinite(k1f) and math.isfinite(k2f):
        model = RollModel(float(k1f), float(k2f), float(k))
    else:
        reasons.append("the observer produced no estimate (injection never solvable)")
    diag = {"k_source": k_source, "k": float(k), "k1_nominal": float(obs.k1_nominal),
            "k2_nominal": float(obs.k2_nominal), "psi": float(obs.psi)}
    held = None
    if check is not None and check.verdict.verdict == "dynamic" and model is not None:
        # with k from Method 1, each fold takes k from Method 1 run on that fold alone
        k_fold = None if k_source == "rls" else float(k)
        held = _held_out(record, check, lambda r: _smo_model(r, config, options, k_fold,
                                                             dict(rls_options or {}),
                                                             check.rls_folds), policy)
    res = _finish("smo", config, record, model, reasons, series.part(0), series.part(1),
                  kh, phi, phid, diag, check, held, policy,
                  {"k1": k1f, "k2": k2f, "k": float(k)})
    del held_rows
    if not res.valid:
        if boot is not None:
            boot.clear()
        return res
    # of k1, k2 the covariance reads the final values only; its regression the rows the
    # run gathered
    cov, cdiag = obs.estimate_covariance(record.ay, record.roll_rate,
                                         {"k1": np.array([k1f]), "k2": np.array([k2f])},
                                         k_var=k_var, k_influence=k_influence, rows=rows)
    del rows
    res = res.replace(diagnostics={**res.diagnostics, "covariance": cdiag})
    basis = SMO_BASIS + (" (k given: taken as exact)" if k_source == "user" else
                         " (k and its variance from Method 1)")
    bias = None
    if np.all(np.isfinite(cov)):
        bias = _bootstrap_bias(record, model, lambda a, r: _smo_fit(
            record.dt, config, options, None if k_source == "rls" else float(k),
            dict(rls_options or {}), a, r), shared=boot)
        if bias is not None and k_source == "rls":
            # k is Method 1's number: its bias (and so its interval) is Method 1's too
            bias = None if k_bias is None else [bias[0], bias[1], k_bias]
        cdiag["bias"] = bias
    if boot is not None:
        boot.clear()            # (the last method on the full-rate record)
    return _with_uncertainty(res, record, cov, basis, bias)


def _rls_fit(dt: float, config: str, options: dict[str, Any], ay: np.ndarray,
             rr: np.ndarray) -> np.ndarray | None:
    """Method 1's final (k1, k2, k) on signals (for the bootstrap bias)."""
    est = (RecursiveLeastSquares.paper(dt, **options) if config == "paper"
           else RecursiveLeastSquares(dt, **options)).final_only()
    _, state = run_chunked(est, ay, rr)
    m, _ = est.model(state)
    return None if m is None else np.array([m.k1, m.k2, m.k])


def _smo_fit(dt: float, config: str, options: dict[str, Any], k: float | None,
             rls_options: dict[str, Any], ay: np.ndarray, rr: np.ndarray
             ) -> np.ndarray | None:
    """Method 2's final (k1, k2, k) on signals, k from Method 1 on them when None."""
    from .estimators.observer import SlidingModeObserver

    if k is None:
        th = _rls_fit(dt, config, rls_options, ay, rr)
        if th is None or not th[2] > 0:
            return None
        k = float(th[2])
    cls = SlidingModeObserver.paper if config == "paper" else SlidingModeObserver
    out, _ = run_chunked(cls(dt, k, **options).final_only(), ay, rr, ("k1", "k2"),
                         last=True)
    return np.array([out["k1"], out["k2"], k], float)


# -- preprocessing ------------------------------------------------------------------------

def _offsets(record: Record, notes: list[str], figs: dict[str, Any], policy: Policy
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    # (the preprocess functions' checks of the record's signals cost no pass over them:
    # check_signal knows the arrays it returned, rollid.record.checked_signal)
    ay, rr, ref = record.ay, record.roll_rate, record.roll_angle
    if record.speed is not None:
        still = pre.detect_standstill(record.t, speed=record.speed)
    else:
        still = np.zeros(record.n, dtype=bool)
    off = pre.estimate_offsets(ay, rr, still, ref)
    if off.source == "standstill":
        ay, rr, ref = pre.remove_offsets(ay, rr, off, ref)
        notes.append(f"offsets from {off.n_samples} standstill samples removed: a_y "
                     f"{off.ay:+.4f} m/s², roll rate {math.degrees(off.roll_rate):+.4f} "
                     "deg/s" + ("" if ref is None else
                                f", reference roll {math.degrees(off.roll_angle):+.3f} deg"))
    else:
        bias, bound, _ = pre.roll_rate_bias(record.t, rr)
        if bound <= policy.max_bias_bound:
            rr = pre.readonly(rr - bias)
            notes.append(f"no standstill: roll-rate bias taken as the record mean, "
                         f"{math.degrees(bias):+.4f} deg/s (error ≤ "
                         f"{math.degrees(bound):.3f} deg/s)")
        else:
            # a short manoeuvre rarely ends at the roll angle it started from: its mean
            # roll rate is roll change over time, not a sensor bias
            notes.append(f"no standstill and the record is too short to take a roll-rate "
                         f"bias from its mean (error bound {math.degrees(bound):.2f} deg/s "
                         f"> {math.degrees(policy.max_bias_bound):.2f}); roll rate left as read")
    notes.extend(off.notes)
    figs["offsets"] = {"ay_mps2": off.ay, "roll_rate_rad_s": off.roll_rate,
                       "roll_angle_rad": off.roll_angle, "standstill_samples": off.n_samples,
                       "source": off.source}
    return ay, rr, ref


def _skew(record: Record, skew: None | str | float, notes: list[str], figs: dict[str, Any],
          policy: Policy, view: Record | None = None) -> float:
    """The delay [s] of a_y behind the roll rate to compensate (0: none); ``view``: the
    record's analysis view if it was made already."""
    if skew is None or (not isinstance(skew, str) and skew == 0):
        figs["skew"] = {"delay_s": 0.0, "method": "off"}
        return 0.0
    if skew == "auto":
        est = pre.estimate_skew(analysis_view(record, policy) if view is None else view,
                                policy=policy)
        figs["skew"] = {"delay_s": est.delay, "std_s": est.std,
                        "identifiable": est.identifiable, "method": est.method,
                        "reasons": list(est.reasons), "threshold_s": policy.skew_min}
        if not est.identifiable:
            figs["skew"]["compensated"] = False
            notes.append("channel skew not separable from the roll lag on this record ("
                         + "; ".join(est.reasons) + "); not compensated: a skew τ left in "
                         "moves the damping by k1·τ (k2 uncertain by that much)")
            return 0.0
        if abs(est.delay) < policy.skew_min:
            figs["skew"]["compensated"] = False
            notes.append(f"channel skew estimated at {1e3 * est.delay:+.1f} ms (below the "
                         f"{1e3 * policy.skew_min:.0f} ms threshold); not compensated")
            return 0.0
        figs["skew"]["compensated"] = True
        return est.delay
    try:
        delay = float(skew)
    except (TypeError, ValueError):
        raise InputError(f"skew must be None, 'auto' or a delay in s, got {skew!r}") from None
    if not math.isfinite(delay):
        raise InputError(f"skew must be finite, got {skew!r}")
    figs["skew"] = {"delay_s": delay, "method": "given", "compensated": True}
    return delay


def preprocess_record(
    record: Record, *, offsets: str = "standstill", skew: None | str | float = "auto",
    time_base: str = "ay", policy: Policy = DEFAULT_POLICY,
) -> tuple[Record, list[str], dict[str, Any]]:
    """Offsets and channel skew, applied to a copy of the record.

    offsets : "standstill" — take a_y, roll-rate (and reference roll) offsets from
        standstill (speed below 0.3 m/s for ≥ 1 s; quiet signals alone are not trusted,
        a slow ramp steer looks just as quiet); without standstill, remove the record
        mean of the roll rate as its bias (the body cannot keep rolling one way);
        "none" — leave the signals as they are.
    skew : "auto" (default) — estimate the delay of a_y behind the roll rate and
        compensate it when the data separate it from the roll lag and it is at least
        ``policy.skew_min``; 0 or None — leave timing alone; a number — compensate that
        delay [s] (a_y stamped late by it, i.e. the roll rate early).
    time_base : which channel keeps its time stamps: "ay" (default: the roll-rate channel
        is moved, so every output stays on the time stamps of a_y and of the reference
        roll angle) or "roll_rate" (a_y is moved, as is the reference).
    Returns the record the methods will see, notes in words, and the figures.
    """
    out, notes, figs, _ = _preprocess(record, offsets=offsets, skew=skew,
                                      time_base=time_base, policy=policy)
    return out, notes, figs


def _preprocess(
    record: Record, *, offsets: str, skew: None | str | float, time_base: str, policy: Policy,
) -> tuple[Record, list[str], dict[str, Any], Record]:
    """:func:`preprocess_record`, and the analysis view of the record it returns (made
    from the view the skew estimate used: only the channel that was moved is decimated
    again)."""
    if offsets not in ("standstill", "none"):
        raise InputError(f"offsets must be 'standstill' or 'none', got {offsets!r}")
    if time_base not in TIME_BASES:
        raise InputError(f"time_base must be 'ay' or 'roll_rate', got {time_base!r}")
    notes: list[str] = []
    figs: dict[str, Any] = {}
    ay, rr, ref = record.ay, record.roll_rate, record.roll_angle
    if offsets == "standstill":
        ay, rr, ref = _offsets(record, notes, figs, policy)
    current = record if ay is record.ay and rr is record.roll_rate else \
        record.replace(ay=ay, roll_rate=rr, roll_angle=ref)
    # from here on the record's own (read-only) arrays: what is not moved below is shared
    # with ``current``, and so is its view
    ay, rr, ref = current.ay, current.roll_rate, current.roll_angle
    view = analysis_view(current, policy)
    delay = _skew(current, skew, notes, figs, policy, view)
    if delay:
        figs["skew"]["time_base"] = time_base
        if time_base == "ay":
            # a_y late by `delay` against the roll rate: delay the roll rate alike
            rr = pre.readonly(pre.shift(rr, record.dt, delay))
            moved = "the roll-rate channel delayed by it (outputs on a_y's time stamps)"
        else:
            ay = pre.readonly(pre.shift(ay, record.dt, -delay))
            if ref is not None:
                ref = pre.readonly(pre.shift(ref, record.dt, -delay))
            moved = "a_y and the reference advanced by it (outputs on the roll rate's stamps)"
        how = "estimated" if figs["skew"]["method"] != "given" else "given"
        notes.append(f"channel skew {how}: a_y {1e3 * delay:+.1f} ms behind the roll rate; "
                     f"compensated, {moved}")
    if ay is current.ay and rr is current.roll_rate and ref is current.roll_angle:
        return current, notes, figs, view
    out = current.replace(ay=ay, roll_rate=rr, roll_angle=ref)
    return out, notes, figs, analysis_view(out, policy, like=(current, view))


BANK_MODES = ("auto", "off")
REFERENCE_FRAMES = ("road", "horizontal")


def road_step(record: Record, *, bank: str = "auto", reference_frame: str = "road"
              ) -> tuple[Record, rd.RoadEstimate | None, list[str]]:
    """Roll to the horizontal and road bank (:mod:`rollid.road`) when the record has speed
    and yaw rate; the record handed on has the bank's rate taken out of its roll rate
    (where the bank is seen to change) and, for a reference roll angle to the horizontal,
    the estimated bank taken out of the reference, so that body roll meets body roll."""
    if bank not in BANK_MODES:
        raise InputError(f"bank must be one of {', '.join(BANK_MODES)}, got {bank!r}")
    if reference_frame not in REFERENCE_FRAMES:
        raise InputError(f"reference_frame must be one of {', '.join(REFERENCE_FRAMES)}, "
                         f"got {reference_frame!r}")
    notes: list[str] = []
    have = record.speed is not None and record.yaw_rate is not None
    if bank == "off" or not have or record.ay_frame != "body":
        if not have:
            text = ("no speed and yaw rate: the road's bank cannot be separated from body "
                    "roll (a changing bank reaches the roll rate as its rate and biases the "
                    "model: 7.5–20 % on the simulated banked paper drive, docs/real-roads.md)")
            if reference_frame == "horizontal" and record.roll_angle is not None:
                text += "; the reference roll angle, to the horizontal, includes the bank"
            notes.append(text)
        return record, None, notes
    conflict = rd.sign_conflict(record.ay, record.speed, record.yaw_rate)
    if conflict is not None:
        notes.append(f"a_y and v·r disagree in sign (correlation {conflict:+.2f}): a sign "
                     "convention problem, not a physical result — one of a_y, the yaw rate "
                     "or the speed is in another frame (SAE/FRD: y right, z down); flip it "
                     "with a leading '-' on its channel (e.g. --yaw-rate -NAME) or "
                     "--imu-frame. Road bank not estimated.")
        return record, None, notes
    first = _run_rls(record, "default", {}, None, bias=False)    # its model only
    est = rd.estimate_road(record.t, record.ay, record.roll_rate, record.speed,
                           record.yaw_rate, record.ax, first.model)
    figs = est.as_dict()
    if est.applied:
        what = "the roll rate was corrected for its rate"
    elif est.body_model == "dynamic":
        what = "the roll rate left as measured (the bank is too steady to matter)"
    else:
        what = "the roll rate left as measured (a bank from a static body model is not "
        what += "trusted for that)"
    notes.append(f"road bank from speed and yaw rate ({est.body_model} body model): "
                 f"{figs['bank_deg_min']:+.2f} to {figs['bank_deg_max']:+.2f} deg, "
                 f"rate {figs['bank_rate_deg_s_rms']:.3f} deg/s RMS; {what}")
    est = dataclasses.replace(est, reference_frame=reference_frame)
    changes: dict[str, Any] = {}
    if est.applied:
        changes["roll_rate"] = est.body_roll_rate
    if reference_frame == "horizontal" and record.roll_angle is not None:
        changes["roll_angle"] = record.roll_angle - est.bank
        notes.append("reference roll angle to the horizontal: the estimated bank taken out "
                     "to compare with the body roll; the roll to the horizontal "
                     "(roll_angle_abs) is compared with the reference as given")
    return (record.replace(**changes) if changes else record), est, notes


# -- disagreement is a finding ----------------------------------------------------------

def _disagreements(results: dict[str, MethodResult], gradient: Any, policy: Policy
                   ) -> list[str]:
    """Warnings when the methods' models disagree beyond their uncertainty, or a dynamic
    model's k/k1 disagrees with the record's static gradient fit."""
    causes = ("likely causes: channel skew, road bank, IMU lever arm, non-linear roll "
              "(large a_y), or a record that does not excite the dynamics")
    out = []
    models = {n: r.model for n, r in results.items() if r.valid and r.model is not None
              and r.model_used == "dynamic"}

    def fold_unc(r: MethodResult) -> float:
        fm = [m for m in r.diagnostics.get("held_out", {}).get("fold_models", []) if m]
        if len(fm) < 2:
            return 0.0
        k1s = [m["k1_1/s2"] for m in fm]
        return 0.5 * (max(k1s) - min(k1s)) / abs(np.mean(k1s))

    names = sorted(models)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            ma, mb = models[a], models[b]
            d1 = abs(ma.k1 - mb.k1) / (0.5 * (ma.k1 + mb.k1))
            dg = abs(ma.roll_gradient - mb.roll_gradient) / \
                (0.5 * (ma.roll_gradient + mb.roll_gradient))
            lim = max(policy.max_method_disagreement,
                      fold_unc(results[a]) + fold_unc(results[b]))
            if max(d1, dg) > lim:
                out.append(f"warning: {a} and {b} disagree (k1 {d1:.1%}, k/k1 {dg:.1%}, more "
                           f"than the {lim:.1%} their uncertainty allows); {causes}")
    if gradient is not None and math.isfinite(gradient.value) and gradient.value > 0:
        half = 0.5 * abs(gradient.ci95[1] - gradient.ci95[0]) / gradient.value
        lim = max(policy.max_gradient_disagreement, half)
        for n in names:
            d = abs(models[n].roll_gradient - gradient.value) / gradient.value
            if d > lim:
                out.append(f"warning: {n}'s gradient {models[n].roll_gradient_deg_per_g:.2f} "
                           f"deg/g disagrees with the record's static gradient fit "
                           f"{gradient.deg_per_g:.2f} deg/g by {d:.0%} (> {lim:.0%}); {causes}")
    return out


def _with_warnings(r: MethodResult, warnings: list[str]) -> MethodResult:
    if not warnings:
        return r
    reasons = tuple(x for x in r.reasons if x != "ok") + tuple(warnings)
    return r.replace(reasons=reasons, diagnostics={**r.diagnostics, "warnings": list(warnings)})


def _check_arguments(methods: tuple[str, ...], config: str, k: float | str,
                     windows: float | None) -> float | None:
    for m in methods:
        if m not in METHODS:
            raise InputError(f"unknown method {m!r}; choose from {', '.join(METHODS)}")
    if config not in CONFIGS:
        raise InputError(f"unknown config {config!r}; choose from {', '.join(CONFIGS)}")
    if windows is not None and not (windows > 0 and math.isfinite(windows)):
        raise InputError(f"windows must be a positive window length in s, got {windows!r}")
    if k in ("rls", "rls-online"):
        return None
    try:
        k_user = float(k)
    except (TypeError, ValueError):
        raise InputError(f"k must be a number in rad/m, 'rls' or 'rls-online', got {k!r}"
                         ) from None
    if not (k_user > 0 and math.isfinite(k_user)):
        raise InputError(f"k must be positive and finite (rad/m), got {k!r}")
    return k_user


def identify_record(
    record: Record,
    *,
    methods: Sequence[str] = METHODS,
    config: str = "default",
    rls: dict[str, Any] | None = None,
    smo: dict[str, Any] | None = None,
    oe: dict[str, Any] | None = None,
    k: float | str = "rls",
    check: bool = True,
    windows: float | None = None,
    offsets: str = "standstill",
    skew: None | str | float = "auto",
    time_base: str = "ay",
    bank: str = "auto",
    reference_frame: str = "road",
    imu_height: float | None = None,
    policy: Policy = DEFAULT_POLICY,
    progress: Callable[[str], None] | None = None,
    _skew_found: tuple[float, float, dict[str, Any]] | None = None,
) -> Identification:
    """Identify the roll model of one record with the chosen methods.

    Parameters
    ----------
    record : a validated :class:`Record`; a road-frame (gravity-compensated) a_y is
        identified with k1' = k1 − g·k and reported in the body frame.
    methods : any of "rls", "smo", "oe" (all by default; "oe", the offline
        output-error fit, is the answer to read when the record is judged dynamic).
    config : "default" (most accurate) or "paper" (as printed in the paper); both go
        through the same model check.
    rls, smo : extra keyword settings for :class:`RecursiveLeastSquares` and
        :class:`~rollid.estimators.observer.SlidingModeObserver`; ``oe`` for
        :class:`~rollid.estimators.oe.OutputError`.
    k : the observer's a-priori k = m_s·h_r/J_xs [rad/m], "rls" to take Method 1's
        final estimate (Method 1 is then run even if not requested; that observer run is
        not causal), or "rls-online" for Method 1's estimate as it evolves (causal).
    check : decide what the record identifies (dynamic | gradient | none) and accept
        a method's dynamic model only if the method, fitted without a block of the
        record, predicts that block's roll rate better than the static gradient model;
        off = trust the estimators (the paper's behaviour): ``identifiable`` is then
        "unchecked".
    windows : also give the verdict online, on sliding windows of this length [s]
        (step half a window; each verdict known at its window's end), in
        ``identifiability["windows"]``.
    offsets, skew, time_base : see :func:`preprocess_record` (skew is estimated and,
        when identifiable and above ``policy.skew_min``, compensated by default).
    bank : "auto" — with speed and yaw rate, estimate the road bank and the roll to the
        horizontal, and take a changing bank's rate out of the roll rate; "off".
    reference_frame : the reference roll angle is "road" (body roll relative to the road,
        as the simulator logs it) or "horizontal" (an INS: body roll plus bank).
    imu_height : height [m] of the accelerometer above the roll axis: a_y,m is corrected
        to the roll axis (:func:`rollid.road.lever_arm_correction`), so that k1, k2, k are
        the roll axis's; default: the apparent model of the sensor as mounted.
    policy : the thresholds (:class:`~rollid.policy.Policy`).
    progress : called with the name of each stage as it starts.

    Clipped a_y or roll rate (held at a limit, :func:`~rollid.preprocess.detect_saturation`)
    beyond ``policy.max_clipped_share`` makes every result invalid and the verdict "none";
    less is named in the notes and in each method's reasons.

    With ``skew="auto"`` and ``policy.transient_skew_compensate`` on (off by default), a
    record with one transient (a step steer) whose skew the band-passed estimate cannot
    separate but the full-band fit of the transient pins (sd ≤ ``policy.skew_max_sd``,
    |delay| ≥ ``policy.skew_min``) is identified again with that skew compensated
    (``_skew_found`` carries it into that second run: internal); by default such a skew
    is named in the verdict's reasons and the dynamics refused.
    """
    methods = tuple(methods)
    k_user = _check_arguments(methods, config, k, windows)
    rd.check_imu_height(imu_height, record.source)
    original = record
    check_excitation(record)
    if progress:
        progress("preprocess")
    notes: list[str] = []
    clipped, clip_msgs, forced_none = _saturation(record, policy, notes)
    record, road, view, figs = _record_steps(
        record, notes, offsets=offsets, skew=skew, time_base=time_base, bank=bank,
        reference_frame=reference_frame, imu_height=imu_height, policy=policy,
        skew_found=_skew_found)
    figs["saturation"] = {ch: {"share": clipped.share[ch], "limits": list(clipped.limits[ch])}
                          for ch in clipped.share}
    if config == "paper":
        notes.append(PAPER_WARNING + f" (this record: {record.fs:.0f} Hz)")
    if record.ay_frame == "road":
        notes.append("road-frame a_y: identified as k1' = k1 − g·k, reported in the body "
                     "frame (small angles)")
    chk = None
    window_verdicts: list[dict[str, Any]] = []
    if check or windows is not None:
        if progress:
            progress("identifiability")
        chk = _Check(record, windows, policy, forced_none, _skew_uncertainty(figs), view)
        found = _transient_skew_found(skew, figs, chk, policy) if _skew_found is None \
            else None
        if found is not None:
            return identify_record(
                original, methods=methods, config=config, rls=rls, smo=smo, oe=oe, k=k,
                check=check, windows=windows, offsets=offsets, skew=skew,
                time_base=time_base, bank=bank, reference_frame=reference_frame,
                imu_height=imu_height, policy=policy, progress=progress,
                _skew_found=(*found, dict(figs["skew"])))
        window_verdicts = chk.windows
        if not check:
            chk = None
    results = _run_methods(record, methods, config, dict(rls or {}), dict(smo or {}),
                           dict(oe or {}), k, k_user, chk, policy, progress)
    gradient = chk.verdict.gradient if chk else idf.best_gradient(view, policy)[0]
    results, warnings = _warned(results, gradient, clip_msgs, forced_none, policy)
    verdict = chk.verdict.as_dict() if chk else {"identifiable": "unchecked", "reasons": [
        "model check off (check=False): nothing was checked"], "figures": {}}
    if window_verdicts:
        verdict["windows"] = window_verdicts
    if warnings:
        verdict["warnings"] = warnings
    return Identification(record=record, methods=results, original=original,
                          notes=tuple(notes), identifiability={**verdict, "preprocessing": figs,
                                                               "policy": policy.as_dict()},
                          road=road)


def _saturation(record: Record, policy: Policy, notes: list[str]
                ) -> tuple[Any, list[str], tuple[str, ...]]:
    """Clipped a_y or roll rate (:func:`~rollid.preprocess.detect_saturation`): named in
    ``notes``; beyond ``policy.max_clipped_share`` the reasons that force every result
    invalid (``forced_none``)."""
    clipped = pre.detect_saturation(record, policy=policy)
    clip_msgs = clipped.describe(record)
    forced_none: tuple[str, ...] = ()
    if clip_msgs:
        heavy = max(clipped.share.values()) > policy.max_clipped_share
        if heavy:
            forced_none = tuple(f"clipped: {m}; no model or gradient is valid from clipped "
                                "data" for m in clip_msgs)
        notes.extend(f"saturation: {m}" for m in clip_msgs)
    return clipped, clip_msgs, forced_none


def _record_steps(record: Record, notes: list[str], *, offsets: str,
                  skew: None | str | float, time_base: str, bank: str,
                  reference_frame: str, imu_height: float | None, policy: Policy,
                  skew_found: tuple[float, float, dict[str, Any]] | None
                  ) -> tuple[Record, Any, Record, dict[str, Any]]:
    """What identify_record does to the record before the check, in order: offsets and
    skew (:func:`_preprocess`), the road (:func:`road_step`), the conventions' notes,
    the lever arm; returns the record, the road, its analysis view and the figures
    (notes appended to ``notes``)."""
    record, pre_notes, figs, view = _preprocess(
        record, offsets=offsets, skew=skew if skew_found is None else skew_found[0],
        time_base=time_base, policy=policy)
    if skew_found is not None:
        delay, sd, first = skew_found
        pre_notes = [n.replace("channel skew given:", "channel skew (transient fit):")
                     for n in pre_notes]
        figs["skew"] = {**figs["skew"], "method": "transient fit", "std_s": sd,
                        "identifiable": True, "band_estimate": first}
        notes.append(f"channel skew: the band-passed estimate could not separate it from the "
                     f"roll lag; the full-band fit of the one transient finds a_y "
                     f"{1e3 * delay:+.1f} ± {1e3 * sd:.1f} ms behind the roll rate, "
                     "compensated below (the record was identified again with it)")
    notes.extend(pre_notes)
    before = record
    record, road, road_notes = road_step(record, bank=bank, reference_frame=reference_frame)
    notes.extend(road_notes)
    if record is not before:
        view = analysis_view(record, policy, like=(before, view))
    # sign conventions, a_y in g: named, not fixed (their band lies far below the view's)
    notes.extend(convention_notes(view))
    if imu_height is not None:
        before = record
        record = record.replace(ay=rd.lever_arm_correction(record.ay, record.roll_rate,
                                                           record.dt, imu_height))
        view = analysis_view(record, policy, like=(before, view))
        notes.append(f"a_y,m moved to the roll axis from a sensor {imu_height:+.3f} m above "
                     "it (a_y + h·φ̈, φ̈ from the roll rate): k1, k2, k are the roll axis's")
    if road is not None:
        figs["road"] = road.as_dict()
    return record, road, view, figs


def _warned(results: dict[str, MethodResult], gradient: Any, clip_msgs: list[str],
            forced_none: tuple[str, ...], policy: Policy
            ) -> tuple[dict[str, MethodResult], list[str]]:
    """Every method's result with the warnings between methods, against the static
    gradient and of clipping (invalid, all of them, when clipping forces it)."""
    warnings = _disagreements(results, gradient, policy)
    if forced_none:
        warnings = list(forced_none) + warnings
    elif clip_msgs:
        warnings = [f"warning: {m}" for m in clip_msgs] + warnings
    results = {n: _with_warnings(r, warnings) for n, r in results.items()}
    if forced_none:
        results = {n: _invalidate(r) for n, r in results.items()}
    return results, warnings


def _transient_skew_found(skew: Any, figs: dict[str, Any], chk: _Check, policy: Policy
                          ) -> tuple[float, float] | None:
    """(delay, sd) [s] to compensate when the model check's full-band fit of a single
    transient pinned a skew the band-passed estimate could not (None: nothing to do)."""
    sk = figs.get("skew", {})
    f = chk.verdict.figures
    if not policy.transient_skew_compensate or skew != "auto" or sk.get("compensated") \
            or "transient_skew_s" not in f:
        return None
    tau, sd = f["transient_skew_s"], f["transient_skew_sd_s"]
    if not (math.isfinite(tau) and sd <= policy.skew_max_sd and abs(tau) >= policy.skew_min
            and abs(tau) > 2.0 * sd):
        return None
    return float(tau), float(sd)


def _skew_uncertainty(figs: dict[str, Any]) -> float:
    """How much skew [s] may be left after preprocessing (0 when the user set it)."""
    sk = figs.get("skew", {})
    if sk.get("method") in ("off", "given") or "std_s" not in sk:
        return 0.0
    sd = sk["std_s"] if math.isfinite(sk["std_s"]) else math.inf
    left = 0.0 if sk.get("compensated") else abs(sk["delay_s"])
    return left + 2.0 * sd


def _invalidate(r: MethodResult) -> MethodResult:
    """No model, no gradient, no roll angle from a model: the data were clipped."""
    nan = constant_series(np.nan, r.t.size)
    return r.replace(
        model=None, valid=False, model_used="none", gradient=math.nan,
        roll_angle_final=nan, roll_rate_final=nan, roll_angle_fused=nan,
        identifiable="none" if r.identifiable != "unchecked" else "unchecked")


def _run_methods(record: Record, methods: tuple[str, ...], config: str,
                 rls: dict[str, Any], smo: dict[str, Any], oe: dict[str, Any], k: float | str,
                 k_user: float | None, chk: _Check | None, policy: Policy,
                 progress: Callable[[str], None] | None) -> dict[str, MethodResult]:
    results: dict[str, MethodResult] = {}
    rls_result = None
    if "rls" in methods or k_user is None:
        if progress:
            progress("rls")
        keep: dict[str, Any] = {}
        rls_result = _run_rls(record, config, rls, chk, policy,
                              bias="rls" in methods or "smo" in methods,
                              keep=keep if "smo" in methods else None)
        if "rls" in methods:
            results["rls"] = rls_result
    if "smo" in methods:
        if progress:
            progress("smo")
        if k == "rls-online":
            assert rls_result is not None
            results["smo"] = _run_smo_k_online(record, config, rls_result, dict(smo or {}),
                                               chk, policy, rls)
        elif k_user is None:
            assert rls_result is not None
            cand = rls_result.diagnostics.get("candidate_in_record_frame")
            if cand is None or not (cand.k > 0):
                results["smo"] = _no_prior(record, config, rls_result, chk, policy)
            else:
                # k is the same in both a_y frames; the candidate is used even where the
                # dynamic model is not identifiable, so the observer's answer is judged too
                results["smo"] = _run_smo(record, config, cand.k, smo, "rls", chk, policy,
                                          rls, k_var=_k_variance(rls_result, record),
                                          k_bias=_k_bias(rls_result),
                                          k_influence=keep.get("k_influence"),
                                          boot=keep.get("boot"))
        else:
            results["smo"] = _run_smo(record, config, k_user, smo, "user", chk, policy, rls)
    if "oe" in methods:
        if progress:
            progress("oe")
        start = None if rls_result is None else \
            rls_result.diagnostics.get("candidate_in_record_frame")
        results["oe"] = _run_oe(record, config, oe, start, chk, policy)
    return results


def _run_smo_k_online(record: Record, config: str, rls_result: MethodResult,
                      options: dict[str, Any], check: _Check | None,
                      policy: Policy = DEFAULT_POLICY,
                      rls_options: dict[str, Any] | None = None) -> MethodResult:
    """Method 2 with k from Method 1 as it evolved (``k="rls-online"``): causal."""
    from .observer_k import BLOCK_S, run_observer_k_online

    out, kh, obs = run_observer_k_online(record.dt, record.ay, record.roll_rate, rls_result.k,
                                         config=config, options=options)
    k1 = np.asarray(out["k1"], dtype=float)
    k2 = np.asarray(out["k2"], dtype=float)
    phi, phid = roll_angle_online(record, k1, k2, kh)
    model, reasons = None, []
    if math.isfinite(k1[-1]) and math.isfinite(k2[-1]):
        model = RollModel(float(k1[-1]), float(k2[-1]), float(kh[-1]))
    else:
        reasons.append("the observer produced no estimate (injection never solvable)")
    diag = {"k_source": "rls-online", "k": float(kh[-1]), "k_block_s": BLOCK_S,
            "k1_nominal": float(obs.k1_nominal), "k2_nominal": float(obs.k2_nominal),
            "psi": float(obs.psi)}
    held = None
    if check is not None and check.verdict.verdict == "dynamic" and model is not None:
        # held out: on each fold the observer takes k from Method 1 run on that fold alone
        held = _held_out(record, check, lambda r: _smo_model(r, config, options, None,
                                                             dict(rls_options or {}),
                                                             check.rls_folds), policy)
    return _finish("smo", config, record, model, reasons, k1, k2, kh, phi, phid, diag, check,
                   held, policy)


def _no_prior(record: Record, config: str, rls_result: MethodResult,
              check: _Check | None, policy: Policy) -> MethodResult:
    nan = constant_series(np.nan, record.n)
    return _finish("smo", config, record, None,
                   ["k was to come from Method 1, which has no estimate: "
                    + "; ".join(rls_result.reasons)],
                   nan, nan, nan, nan, nan, {"k_source": "rls"}, check, None, policy)


# -- Method 3: the offline output-error fit (rollid.offline does the work) ----------------

def _oe_fit(record: Record, config: str, options: dict[str, Any], start: RollModel | None,
            check: _Check | None, policy: Policy, folds: bool = True) -> Any:
    from .offline import fit_record

    if check is not None and "fit_fs" not in options:
        # the check's view (rollid.signals.decimate, ≤ policy.analysis_fs) is what the fit
        # would make of the record itself: fit on it, leaving the FIR's ends out
        v = check.view
        return fit_record(v.ay, v.roll_rate, v.dt, ay_frame=record.ay_frame, start=start,
                          options=options, edge=10 if check.decimation > 1 else 0,
                          folds=folds)
    return fit_record(record.ay, record.roll_rate, record.dt, ay_frame=record.ay_frame,
                      start=start, options=options, folds=folds)


def _oe_model(record: Record, config: str, options: dict[str, Any],
              start: RollModel | None, view_q: int = 1, search: bool = True
              ) -> RollModel | None:
    """Method 3 on a stretch of the record (or of its analysis view, decimated by
    ``view_q``), for its held-out score: the fit alone, without its fold cross-check;
    ``search=False``: from ``start`` alone, not the start grid."""
    from .offline import fit_record

    try:
        res = fit_record(record.ay, record.roll_rate, record.dt, ay_frame=record.ay_frame,
                         start=start, options=options,
                         edge=10 if view_q > 1 and "fit_fs" not in options else None,
                         folds=False, residual_test=False, covariance=False,
                         search=search)
    except (ValueError, ArithmeticError, np.linalg.LinAlgError):
        return None
    m = res.model_in_frame
    return m if m is not None and not res.reasons and not _plausibility(m) else None


def _run_oe(record: Record, config: str, options: dict[str, Any], start: RollModel | None,
            check: _Check | None, policy: Policy = DEFAULT_POLICY) -> MethodResult:
    try:
        res = _oe_fit(record, config, options, start, check, policy)
    except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
        nan = constant_series(np.nan, record.n)
        return _finish("oe", config, record, None, [f"output-error fit failed: {exc}"],
                       nan, nan, nan, nan, nan, {}, check, None, policy)
    model = res.model_in_frame
    n = record.n
    phi: Any
    phid: Any
    if model.k1 != 0:
        online = Lazy(_offline_rows, model, record)
        phi, phid = online.part(0), online.part(1)
    else:
        phi = phid = constant_series(np.nan, n)
    hist = [constant_series(v, n) for v in (model.k1, model.k2, model.k)]
    held = None
    if check is not None and check.verdict.verdict == "dynamic" and not res.reasons:
        # held out like the other methods: the fit re-run on stretches without the block
        # (on the analysis view unless the user set the fit's own rate), each from the
        # whole record's fit alone: the verdict is "dynamic", so the optimum of a
        # training stretch with dynamic excitation lies in that fit's basin, and the start
        # grid (~50 ms a refit at 1 h) would only find it again; the fit itself sees the
        # training samples only.  A stretch without excitation (a step steer's steady
        # part: not scored) keeps the grid, so that it does not just return the start.
        # They keep the fit's low-pass, like the bootstrap refits: an "auto" cut-off comes
        # from a_y alone, which the held-out score takes as known everywhere
        on_view = "fit_fs" not in options
        same = {**options, "lowpass_hz": res.fit.lowpass_hz}
        q = check.decimation if on_view else 1
        held = _held_out(record, check,
                         lambda r: _oe_model(r, config, same, model, q, search=False),
                         policy, on_view,
                         lambda r: _oe_model(r, config, options, start, q))
    out = _finish("oe", config, record, model, list(res.reasons), *hist, phi, phid,
                  res.diagnostics, check, held, policy)
    if not out.valid:
        return out
    warn = res.diagnostics.get("model_error")
    if warn:
        out = out.replace(reasons=tuple(x for x in out.reasons if x != "ok")
                          + (f"warning: {warn}",))
    # the intervals, widened to hold the fit corrected for its bootstrap bias (a_y noise
    # enters an output-error fit as errors in variables)
    src, edge, var = record, None, None
    if check is not None and "fit_fs" not in options:
        src, q = check.view, check.decimation
        edge = 10 if q > 1 else 0
        if q > 1:
            # the view's noise, white at the record's floor, in the view's band: σ²/q
            from .uncertainty import noise_floor

            var = (noise_floor(record.ay, record.dt) / q,
                   noise_floor(record.roll_rate, record.dt) / q)
    # the refits keep the fit's own low-pass (an "auto" cut-off found anew on synthetic
    # data would change the criterion, not show its bias); the fit ran on src's view
    fixed = {**options, "lowpass_hz": res.fit.lowpass_hz}
    bias = _bootstrap_bias(src, model, lambda a, r: _oe_refit(fixed, a, r, src.dt, edge,
                                                              model), var)
    if bias is None:
        return out.replace(uncertainty=res.uncertainty)
    out = out.replace(diagnostics={**out.diagnostics, "bias": bias})
    return _with_uncertainty(out, record, res.fit.cov, res.uncertainty["basis"] + OE_BIAS,
                             bias)


OE_BIAS = ("; widened to hold the fit corrected for its bootstrap bias (a_y noise at "
           "its noise floor, roll-rate noise with the residual's spectrum)")


def _oe_refit(options: dict[str, Any], ay: np.ndarray, rr: np.ndarray, dt: float,
              edge: int | None, start: RollModel) -> np.ndarray | None:
    """Method 3's (k1, k2, k) on signals, from ``start`` (for the bootstrap bias)."""
    from .estimators.oe import OutputError

    fit = OutputError(**options).fit_segments([(ay, rr, dt, None, edge)], start=start,
                                             search=False, covariance=False)
    m = fit.model
    return np.array([m.k1, m.k2, m.k]) if fit.success else None


def identify(
    t: np.ndarray,
    ay: np.ndarray,
    roll_rate: np.ndarray,
    *,
    roll_angle: np.ndarray | None = None,
    speed: np.ndarray | None = None,
    ay_frame: str = "body",
    source: str = "arrays",
    **kwargs: Any,
) -> Identification:
    """Identify from arrays: time [s], a_y [m/s²], roll rate [rad/s].

    ``roll_angle`` [rad] is an optional reference for the error figures, ``speed``
    [m/s] helps find standstill; ``ay_frame`` "body" (chassis-fixed sensor, the
    paper's a_y,m) or "road" (gravity-compensated). Other keywords as for
    :func:`identify_record`.
    """
    record = Record(t=t, ay=ay, roll_rate=roll_rate, roll_angle=roll_angle, speed=speed,
                    ay_frame=ay_frame, source=source)
    return identify_record(record, **kwargs)
