"""Batch entry point: a record in, one result per method out.

``identify(t, ay, roll_rate)`` (or :func:`identify_record` with a
:class:`~rollid.record.Record`) validates the input once, runs Method 1
(RLS) and/or Method 2 (sliding-mode observer), converts and checks the final
estimates, and returns the parameter histories and the roll angle online
(causal, with the parameters as they evolved) and offline (re-simulated over
the whole record with the final model).

Configurations: ``config="default"`` is the most accurate set-up measured in
``docs/method.md``; ``config="paper"`` reproduces the recipe of Tafner et al.
(2012) as printed (explicit-Euler differentiator feeding v, constant
forgetting, explicit super-twisting, delayed 2×2 solve).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from .estimators._kernels.lti import varying_simulate
from .estimators.rls import DEFAULT_PRIOR, RecursiveLeastSquares
from .model import RollModel
from .record import InputError, Record
from .result import Identification, MethodResult, settle_time

__all__ = ["METHODS", "identify", "identify_record", "roll_angle_online", "roll_angle_offline"]

METHODS = ("rls", "smo")
CONFIGS = ("default", "paper")

#: Below these RMS levels the record carries no lateral excitation at all.
MIN_AY_RMS = 0.05        # m/s²
MIN_ROLL_RATE_RMS = 1e-4  # rad/s


def roll_angle_offline(model: RollModel, record: Record) -> tuple[np.ndarray, np.ndarray]:
    """φ̂, φ̂̇ over the whole record with a fixed model, started in steady state."""
    x0 = (model.roll_gradient * record.ay[0], record.roll_rate[0])
    return model.simulate(record.ay, record.dt, x0)


def roll_angle_online(
    record: Record, k1: np.ndarray, k2: np.ndarray, k: np.ndarray,
    prior: RollModel = DEFAULT_PRIOR,
) -> tuple[np.ndarray, np.ndarray]:
    """Causal φ̂, φ̂̇ driven by a_y,m with parameter histories (last valid value held)."""
    u = np.ascontiguousarray(record.ay)
    x0 = np.array([prior.roll_gradient * u[0], 0.0])
    x = varying_simulate(u, np.ascontiguousarray(k1, dtype=float),
                         np.ascontiguousarray(k2, dtype=float),
                         np.ascontiguousarray(k, dtype=float), record.dt, x0,
                         np.array([prior.k1, prior.k2, prior.k]))
    return x[:, 0].copy(), x[:, 1].copy()


def _check_excitation(record: Record) -> None:
    ay_rms = float(np.std(record.ay))
    if ay_rms < MIN_AY_RMS:
        raise InputError(f"no lateral excitation: a_y varies by only {ay_rms:.3g} m/s² RMS "
                         f"(at least {MIN_AY_RMS} needed)", source=record.source,
                         channel=record.name_of("ay"))
    p_rms = float(np.std(record.roll_rate))
    if p_rms < MIN_ROLL_RATE_RMS:
        raise InputError(f"roll rate is constant ({p_rms:.3g} rad/s RMS): nothing to identify",
                         source=record.source, channel=record.name_of("roll_rate"))


def _plausibility(model: RollModel) -> list[str]:
    """Reasons why an otherwise convertible estimate is not a passenger-car roll model."""
    reasons = []
    if model.k <= 0:
        reasons.append(f"k = {model.k:.3g} rad/m <= 0: the body would roll into the turn")
    if not model.is_stable:
        reasons.append(f"unstable continuous model (k1 = {model.k1:.3g}, k2 = {model.k2:.3g})")
    return reasons


def _settle(t: np.ndarray, hist: dict[str, np.ndarray]) -> dict[str, float]:
    return {name: settle_time(t, h) for name, h in hist.items()}


def _finish(
    method: str, config: str, record: Record, model: RollModel | None, reasons: list[str],
    k1: np.ndarray, k2: np.ndarray, k: np.ndarray, phi: np.ndarray, phid: np.ndarray,
    diagnostics: dict[str, Any],
) -> MethodResult:
    if model is not None:
        reasons = reasons + _plausibility(model)
    valid = model is not None and not reasons
    if valid:
        phi_f, phid_f = roll_angle_offline(model, record)
    else:
        phi_f = np.full(record.n, np.nan)
        phid_f = np.full(record.n, np.nan)
    hist = {"k1": k1, "k2": k2, "k": k}
    return MethodResult(
        method=method, config=config, model=model if valid else None, valid=valid,
        reasons=tuple(reasons) if reasons else ("ok",), t=record.t, k1=k1, k2=k2, k=k,
        settle=_settle(record.t, hist), roll_angle=phi, roll_rate=phid,
        roll_angle_final=phi_f, roll_rate_final=phid_f,
        diagnostics={**diagnostics, "rejected_model": model if not valid else None},
    )


def _run_rls(record: Record, config: str, options: dict[str, Any]) -> MethodResult:
    if config == "paper":
        est = RecursiveLeastSquares.paper(record.dt, **options)
    else:
        est = RecursiveLeastSquares(record.dt, **options)
    out, state = est.run(record.ay, record.roll_rate)
    model, why = est.model(state)
    reasons = [] if model is not None else [why]
    diag = {"updates": est.n_updates(state), "regression_dt": est.regression_dt,
            "theta": est.theta(state).tolist(),
            "trace_P": float(np.trace(est.covariance(state)))}
    return _finish("rls", config, record, model, reasons, out.k1, out.k2, out.k,
                   out.roll_angle, out.roll_rate, diag)


def _run_smo(record: Record, config: str, k: float, options: dict[str, Any],
             k_source: str) -> MethodResult:
    from .estimators.observer import SlidingModeObserver

    if config == "paper":
        obs = SlidingModeObserver.paper(record.dt, k, **options)
    else:
        obs = SlidingModeObserver(record.dt, k, **options)
    out = obs.run(record.ay, record.roll_rate)
    k1 = np.asarray(out["k1"], dtype=float)
    k2 = np.asarray(out["k2"], dtype=float)
    kh = np.full(record.n, float(k))
    phi, phid = roll_angle_online(record, k1, k2, kh)
    model = None
    reasons: list[str] = []
    if math.isfinite(k1[-1]) and math.isfinite(k2[-1]):
        model = RollModel(float(k1[-1]), float(k2[-1]), float(k))
    else:
        reasons.append("the observer produced no estimate (injection never solvable)")
    diag = {"k_source": k_source, "k": float(k)}
    return _finish("smo", config, record, model, reasons, k1, k2, kh, phi, phid, diag)


def identify_record(
    record: Record,
    *,
    methods: Sequence[str] = METHODS,
    config: str = "default",
    rls: dict[str, Any] | None = None,
    smo: dict[str, Any] | None = None,
    k: float | str = "rls",
    progress: Callable[[str], None] | None = None,
) -> Identification:
    """Identify the roll model of one record with the chosen methods.

    Parameters
    ----------
    record : a validated :class:`Record` (body-frame a_y,m).
    methods : any of "rls", "smo".
    config : "default" (most accurate) or "paper" (as printed in the paper).
    rls, smo : extra keyword settings for :class:`RecursiveLeastSquares` and
        :class:`~rollid.estimators.observer.SlidingModeObserver`.
    k : the observer's a-priori k = m_s·h_r/J_xs [rad/m], or "rls" to take Method 1's
        final estimate (Method 1 is then run even if not requested).
    progress : called with the name of each stage as it starts.
    """
    methods = tuple(methods)
    for m in methods:
        if m not in METHODS:
            raise ValueError(f"unknown method {m!r}; choose from {', '.join(METHODS)}")
    if config not in CONFIGS:
        raise ValueError(f"unknown config {config!r}; choose from {', '.join(CONFIGS)}")
    if record.ay_frame != "body":
        raise InputError("identify expects body-frame (chassis-fixed) a_y,m; convert a "
                         "road-frame a_y first", source=record.source,
                         channel=record.name_of("ay"))
    _check_excitation(record)
    results: dict[str, MethodResult] = {}
    rls_result = None
    need_rls = "rls" in methods or ("smo" in methods and k == "rls")
    if need_rls:
        if progress:
            progress("rls")
        rls_result = _run_rls(record, config, dict(rls or {}))
        if "rls" in methods:
            results["rls"] = rls_result
    if "smo" in methods:
        if progress:
            progress("smo")
        if k == "rls":
            assert rls_result is not None
            if rls_result.model is None:
                results["smo"] = _no_prior(record, config, rls_result)
                return Identification(record=record, methods=results)
            k_val, k_source = rls_result.model.k, "rls"
        else:
            try:
                k_val = float(k)
            except (TypeError, ValueError):
                raise ValueError(f"k must be a number in rad/m or 'rls', got {k!r}") from None
            if not (k_val > 0 and math.isfinite(k_val)):
                raise ValueError(f"k must be positive and finite (rad/m), got {k!r}")
            k_source = "user"
        results["smo"] = _run_smo(record, config, k_val, dict(smo or {}), k_source)
    return Identification(record=record, methods=results)


def _no_prior(record: Record, config: str, rls_result: MethodResult) -> MethodResult:
    nan = np.full(record.n, np.nan)
    return _finish("smo", config, record, None,
                   ["k was to come from Method 1, which has no valid estimate: "
                    + "; ".join(rls_result.reasons)],
                   nan, nan, nan, nan.copy(), nan.copy(), {"k_source": "rls"})


def identify(
    t: np.ndarray,
    ay: np.ndarray,
    roll_rate: np.ndarray,
    *,
    roll_angle: np.ndarray | None = None,
    source: str = "arrays",
    **kwargs: Any,
) -> Identification:
    """Identify from arrays: time [s], a_y,m [m/s², body frame], roll rate [rad/s].

    ``roll_angle`` [rad] is an optional reference for the error figures.
    Other keywords as for :func:`identify_record`.
    """
    record = Record(t=t, ay=ay, roll_rate=roll_rate, roll_angle=roll_angle, source=source)
    return identify_record(record, **kwargs)
