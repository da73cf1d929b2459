"""Roll angle without trusting a dynamic model, and the honest choice of model.

- :func:`static_roll_angle`: the static gradient model φ̂ = K0·a_y.
- :class:`RollAngleFusion`: a complementary filter.  The integrated measured roll
  rate is right at high frequencies and drifts at low ones; the model
  reference r (K0·a_y, or the roll angle a dynamic model simulates from a_y) is
  right at low frequencies and wrong around the roll eigenfrequency.  With
  a = 1/τ::

      dφ̂/dt = φ̇_m + (r − φ̂)/τ   ⇔   φ̂ = s/(s + a)·(φ̇_m/s) + a/(s + a)·r

  the two weights add up to one at every frequency (Higgins 1975, "A comparison
  of complementary and Kalman filtering", IEEE TAES 11(3)).  A roll-rate bias b
  leaves a steady error τ·b; the model error enters only below 1/(2πτ).
  Discretised exactly for a ZOH roll-rate increment (trapezoidal)::

      φ̂_k = c·(φ̂_{k−1} + T·(φ̇_k + φ̇_{k−1})/2) + (1 − c)·r_k,   c = e^(−T/τ)

  which keeps the complementary property exactly and has a bounded state.
- :func:`choose_model`: a dynamic model is used only if it is stable, plausible
  and predicts the roll rate on data it was not fitted on better than the
  static gradient model; otherwise the gradient model is used, and it says so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numba as nb
import numpy as np

from .fits import GradientFit, as_record, plausible
from .frames import model_body_to_road
from .identifiability import best_gradient, cross_validate, gradient_ok, score_held_out
from .model import G, RollModel
from .policy import DEFAULT_POLICY, Policy
from .record import InputError, Record, check_signal

__all__ = ["ModelChoice", "RollAngleFusion", "choose_model", "fuse_reference",
           "static_roll_angle"]

#: Default time constant [s] of the complementary filter: crossover 0.16 Hz, well
#: below any car's roll eigenfrequency (≥ 1 Hz), so the static model's error
#: ((f/f_n)² in gain, the lag k2/k1) is weighted out, while a residual gyro
#: bias of 0.1 °/s costs only 0.1°.
TAU_DEFAULT = 1.0
#: Time constant [s] for fusing a *dynamic* model's roll angle with the roll rate: the
#: model already carries the roll dynamics, so the roll rate need only correct what the
#: model gets wrong around and above f_n (measured in docs/method.md: 0.3 s roughly
#: halved the model-mismatch error on the simulated cars and cut the a_y-noise error by
#: 30 % on the linear plant, where 1 s was already worse than the model alone).
TAU_DYNAMIC = 0.3


def static_roll_angle(ay: np.ndarray, gradient: float) -> np.ndarray:
    """φ̂ = K0·a_y [rad]; ``gradient`` must be the one for the frame of ``ay``."""
    return float(gradient) * check_signal(ay, "ay")


@nb.njit(cache=True)
def _fusion_kernel(ay, rate, state, c, dt, mode, k0, phi_d, g0, g1):  # pragma: no cover
    """state = [phi_hat, x1, x2, u_prev, rate_prev, started]."""
    n = ay.shape[0]
    out = np.empty(n)
    p, x1, x2, up, rp, started = state[0], state[1], state[2], state[3], state[4], state[5]
    for i in range(n):
        u = ay[i]
        w = rate[i]
        if started == 0.0:
            # Start at the static roll of the first sample (the car is assumed
            # not to be rolling at the very first instant).
            x1 = k0 * u
            x2 = 0.0
            p = k0 * u
            started = 1.0
        else:
            if mode == 1:
                du = u - up
                n1 = phi_d[0, 0] * x1 + phi_d[0, 1] * x2 + g0[0] * up + g1[0] * du
                n2 = phi_d[1, 0] * x1 + phi_d[1, 1] * x2 + g0[1] * up + g1[1] * du
                x1 = n1
                x2 = n2
            r = k0 * u if mode == 0 else x1
            p = c * (p + 0.5 * dt * (w + rp)) + (1.0 - c) * r
        up = u
        rp = w
        out[i] = p
    state[0], state[1], state[2], state[3], state[4], state[5] = p, x1, x2, up, rp, started
    return out


@dataclass(frozen=True)
class RollAngleFusion:
    """Causal, streaming complementary filter for the roll angle.

    Parameters
    ----------
    dt : sample interval [s].
    gradient : K0 [rad per m/s²] for the static reference r = K0·a_y (in the
        frame of the a_y that will be fed), or
    model : a :class:`RollModel` whose simulated roll angle is the reference
        (again in the frame of the a_y fed: use ``model_body_to_road`` for road
        a_y).  Exactly one of the two.
    tau : time constant [s] (crossover 1/(2πτ) Hz).

    ``state = f.initial_state(); phi, state = f.process(ay, roll_rate, state)``;
    one sample at a time, chunks or the whole record give the same numbers.
    """

    dt: float
    gradient: float | None = None
    model: RollModel | None = None
    tau: float = TAU_DEFAULT

    def __post_init__(self) -> None:
        if not (self.dt > 0 and math.isfinite(self.dt)):
            raise InputError(f"RollAngleFusion: dt must be positive, got {self.dt!r}")
        if not (self.tau > 0 and math.isfinite(self.tau)):
            raise InputError(f"RollAngleFusion: tau must be positive, got {self.tau!r}")
        if (self.gradient is None) == (self.model is None):
            raise InputError("RollAngleFusion: give exactly one of gradient or model")
        if self.gradient is not None and not math.isfinite(self.gradient):
            raise InputError(f"RollAngleFusion: gradient must be finite, got {self.gradient!r}")
        if self.model is not None and not self.model.is_stable:
            raise InputError(f"RollAngleFusion: the model must be stable, got {self.model}")

    def initial_state(self) -> np.ndarray:
        """[φ̂, x1, x2, a_y previous, roll rate previous, started]."""
        return np.zeros(6)

    def process(self, ay: np.ndarray, roll_rate: np.ndarray,
                state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Roll angle φ̂ [rad] for each sample, and the new state."""
        ay = np.ascontiguousarray(check_signal(ay, "ay"))
        rr = np.ascontiguousarray(check_signal(roll_rate, "roll_rate", n=ay.size))
        st = np.array(state, dtype=np.float64, copy=True)
        if st.shape != (6,):
            raise InputError(f"RollAngleFusion: state must have shape (6,), got {st.shape}")
        c = math.exp(-self.dt / self.tau)
        if self.model is not None:
            phi_d, g0, g1 = self.model.discretize_foh(self.dt)
            mode, k0 = 1, self.model.roll_gradient
        else:
            phi_d, g0, g1 = np.zeros((2, 2)), np.zeros(2), np.zeros(2)
            mode, k0 = 0, float(self.gradient)
        out = _fusion_kernel(ay, rr, st, c, self.dt, mode, k0, phi_d, g0, g1)
        return out, st

    def run(self, ay: np.ndarray, roll_rate: np.ndarray) -> np.ndarray:
        """φ̂ over a whole record from the initial state."""
        return self.process(ay, roll_rate, self.initial_state())[0]


def fuse_reference(reference: np.ndarray, roll_rate: np.ndarray, dt: float,
                   tau: float = TAU_DYNAMIC) -> np.ndarray:
    """The complementary filter of a given roll-angle reference r [rad] (e.g. a model's
    online φ̂, itself causal) with the measured roll rate [rad/s]; causal.

    It is :class:`RollAngleFusion` with the static reference K0·a_y for K0 = 1 and r
    fed in place of a_y.
    """
    return RollAngleFusion(dt, gradient=1.0, tau=tau).run(reference, roll_rate)


@dataclass(frozen=True)
class ModelChoice:
    """Which model gives the roll angle, and why.

    kind : "dynamic" (use ``model``), "gradient" (use φ = K0·a_y, fused with the
        roll rate) or "none" (no trustworthy roll model: integrated roll rate only).
    model : the accepted dynamic model (body frame), else ``None``.
    gradient : the roll gradient fit (body frame ``value``); for kind "dynamic"
        the model's k/k1 is the one to quote.
    reasons, figures : the decision in words and numbers.
    """

    kind: str
    model: RollModel | None
    gradient: GradientFit | None
    reasons: tuple[str, ...]
    figures: dict[str, Any] = field(default_factory=dict)

    def fusion(self, dt: float, ay_frame: str = "body",
               tau: float = TAU_DEFAULT) -> RollAngleFusion | None:
        """The roll-angle estimator for this choice and a_y frame (None for "none")."""
        if self.kind == "dynamic" and self.model is not None:
            m = model_body_to_road(self.model) if ay_frame == "road" else self.model
            return RollAngleFusion(dt, model=m, tau=tau)
        if self.kind == "gradient" and self.gradient is not None:
            k = self.gradient.value_in_frame if ay_frame == self.gradient.ay_frame else (
                self.gradient.value if ay_frame == "body" else
                self.gradient.value / (1.0 - G * self.gradient.value))
            return RollAngleFusion(dt, gradient=k, tau=tau)
        return None


def choose_model(
    record: Record | np.ndarray, ay: np.ndarray | None = None,
    roll_rate: np.ndarray | None = None, *,
    dynamic: RollModel | None = None, gradient: GradientFit | None = None,
    ay_frame: str = "body", fit_dynamic: Any = None, f_n_hint: float | None = None,
    held_out: dict[str, Any] | None = None, reference: RollModel | None = None,
    policy: Policy = DEFAULT_POLICY, cv: dict[str, Any] | None = None,
) -> ModelChoice:
    """Choose between a dynamic model and the static gradient model, honestly.

    ``dynamic`` is the candidate (body frame), e.g. from an identifier run on the whole
    record; ``None`` lets the output-error fit propose one.  It is accepted only if

    1. it is stable and physically plausible (:func:`~rollid.fits.plausible`);
    2. in two-fold interleaved cross-validation the dynamic structure, re-fitted on each
       fold (by ``fit_dynamic(t, ay, roll_rate, train_mask, start)``, default the output-error
       fit), predicts the other fold's band-passed roll rate with at most
       ``policy.max_cv_ratio`` times the error of the static gradient model re-fitted on
       the same fold; and
    3. the candidate's own method, fitted on data that exclude the test block, meets that
       ratio on it: ``held_out`` is :func:`~rollid.identifiability.score_held_out` of
       the method's fold fits (what :func:`rollid.identify.identify_record` passes).
       Without ``held_out`` the candidate counts as fitted elsewhere and is scored on
       this whole record.  Where no block can be scored (one transient), the candidate
       must agree with ``reference`` (the record's own output-error model) within
       ``policy.max_transient_disagreement`` in k1, k2 and k.

    Its own covariance plays no part.  Otherwise the gradient model is used if it is
    reproducible and explains the roll; else "none".

    ``cv``: :func:`~rollid.identifiability.cross_validate` of this record with these
    ``fit_dynamic`` and ``f_n_hint`` when the caller has it already (the identify check
    makes it once per record for all methods); computed here otherwise.
    """
    rec = as_record(record if isinstance(record, Record) else None,
                    None if isinstance(record, Record) else record, ay, roll_rate,
                    ay_frame=ay_frame)
    gf = gradient if gradient is not None else best_gradient(rec, policy)[0]
    reasons: list[str] = []
    figs: dict[str, Any] = {"gradient_deg_per_g": gf.deg_per_g, "gradient_r2": gf.r2,
                            "gradient_fold_spread": gf.spread}
    if cv is None:
        cv = cross_validate(rec, f_n_hint=f_n_hint, fit_dynamic=fit_dynamic, policy=policy)
    figs["cv_ratio"] = cv["cv_ratio"]
    figs["cv_r2_static"] = cv["cv_r2_static"]
    if dynamic is not None and held_out is None:
        cand = model_body_to_road(dynamic) if rec.ay_frame == "road" else dynamic
        everywhere = np.ones(rec.n, bool)
        held_out = score_held_out(rec, [(everywhere, everywhere, cand)], policy=policy)
        held_out = {**held_out, "scored_on": "whole record (model fitted elsewhere)"}
    if held_out is not None:
        figs["cv_ratio_candidate"] = held_out["cv_ratio"]
        figs["cv_candidate_n_scored"] = held_out["n_scored"]
    if dynamic is None:
        folds = [m for m in cv["fold_models"] if m is not None]
        if len(folds) == 2 and all(m.is_stable for m in folds):
            # The proposal: the fold models' mean (each was fitted on half the data).
            dynamic = RollModel(*(0.5 * (getattr(folds[0], a) + getattr(folds[1], a))
                                  for a in ("k1", "k2", "k")))
    ok_dyn = dynamic is not None
    lim = policy.max_cv_ratio
    if dynamic is None:
        reasons.append("no stable dynamic model to test")
    else:
        ok, why = plausible(dynamic, policy)
        if not ok:
            ok_dyn = False
            reasons.append("dynamic model rejected: " + "; ".join(why))
        if cv["n_scored"] and not cv["cv_ratio"] <= lim:
            ok_dyn = False
            reasons.append(f"dynamic structure does not predict held-out roll rate better "
                           f"than the static gradient model (error ratio "
                           f"{cv['cv_ratio']:.2f} > {lim})")
        if ok_dyn and not gradient_ok(gf, policy) and math.isfinite(gf.value) and gf.value > 0:
            # a reliable static gradient is an independent check of the model's k/k1
            half = 0.5 * abs(gf.ci95[1] - gf.ci95[0]) / gf.value
            glim = max(policy.max_gradient_disagreement, half)
            dg = abs(dynamic.roll_gradient - gf.value) / gf.value
            figs["candidate_vs_static_gradient"] = dg
            if dg > glim:
                ok_dyn = False
                reasons.append(f"the model's gradient {dynamic.roll_gradient_deg_per_g:.2f} "
                               f"deg/g disagrees with the record's static gradient fit "
                               f"{gf.deg_per_g:.2f} deg/g by {dg:.0%} (> {glim:.0%})")
        if held_out is not None and held_out["n_scored"]:
            if not held_out.get("r2", 1.0) >= policy.min_held_out_r2:
                ok_dyn = False
                reasons.append(f"the method's model explains only {held_out['r2']:.0%} of "
                               f"the held-out roll rate (< {policy.min_held_out_r2:.0%})")
            if not held_out["cv_ratio"] <= lim:
                ok_dyn = False
                who = ("the candidate model (fitted elsewhere) predicts this record's"
                       if "scored_on" in held_out else
                       "the method, fitted without the test block, predicts its")
                reasons.append(f"{who} roll rate no better than the static model (error "
                               f"ratio {held_out['cv_ratio']:.2f} > {lim})")
        elif reference is not None and ok_dyn:
            d = {a: abs(getattr(dynamic, a) / getattr(reference, a) - 1)
                 for a in ("k1", "k2", "k")}
            figs["candidate_vs_reference"] = d
            lim = policy.max_transient_disagreement
            if max(d.values()) > lim:
                ok_dyn = False
                reasons.append(f"no block could be held out (one transient) and the model "
                               f"disagrees with the record's output-error fit (k1 "
                               f"{d['k1']:.1%}, k2 {d['k2']:.1%}, k {d['k']:.1%}; > "
                               f"{lim:.0%})")
        elif not cv["n_scored"]:
            ok_dyn = False
            reasons.append("no block could be held out and nothing to check the model "
                           "against")
    if ok_dyn:
        score = figs.get("cv_ratio_candidate", math.nan)
        return ModelChoice("dynamic", dynamic, gf, (
            "dynamic model accepted: held-out roll-rate error "
            + (f"{score:.2g}x the static gradient model's" if math.isfinite(score) else
               "not testable (one transient); agrees with the record's output-error fit"),),
            {**figs, **dynamic.summary()})
    bad = gradient_ok(gf, policy)
    if not bad and gf.value > 0:
        return ModelChoice("gradient", None, gf, (
            *reasons, f"static gradient model used for the roll angle: "
            f"{gf.deg_per_g:.2f} deg/g (body frame, from the {gf.source})"), figs)
    return ModelChoice("none", None, gf, (
        *reasons, f"the gradient is not reliable either (R² {gf.r2:.2f}, fold spread "
        f"{gf.spread:.0%}): no roll model; roll angle from the roll rate alone"), figs)
