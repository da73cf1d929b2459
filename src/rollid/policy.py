"""The one threshold policy: every number that turns figures into a verdict.

A :class:`Policy` is a frozen value passed down from :func:`rollid.identify.identify_record`
(default ``Policy()``) to every analysis that decides something: the model check
(:mod:`rollid.identifiability`), the fits (:mod:`rollid.fits`), the preprocessing
(:mod:`rollid.preprocess`: skew, saturation) and the settle time (:mod:`rollid.result`).
No module keeps a threshold of its own as a global; a study of the thresholds changes
one object (``Policy(max_cv_ratio=0.9)``) and nothing else.

Which thresholds were chosen on which data is written in ``docs/verdicts.md``; the
calibration benchmark ``benchmarks/verdicts.py`` chooses on one part of its simulated
records and reports on the other.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from .errors import InputError

__all__ = ["DEFAULT_POLICY", "Policy"]


@dataclass(frozen=True)
class Policy:
    """Thresholds of the model check, skew, saturation, disagreement and settle time.

    Excitation and the roll gradient
    --------------------------------
    min_ay_band_rms : band-passed a_y RMS [m/s²] below which nothing is identified
        (0.03 g: the roll it causes, ~0.1°, is the size of an INS roll error). Distinct
        from :data:`rollid.record.MIN_AY_RMS`, the gate's "does a_y vary at all".
    min_coherence : mean coherence of roll rate with a_y below 0.5·f_n for the roll
        to count as driven by a_y; a record with almost no a_y power outside its DC
        level (a steady circle) has a low coherence although its gradient fit is
        excellent, so a gradient fit with R² ≥ ``quasi_static_r2`` overrides it.
    quasi_static_r2 : gradient-fit R² that shows the roll follows a_y statically even
        when the spectral coherence is low (ISO 4138 circle, ramp steer).
    static_lag_s, static_inertia_s2, static_error : a sample counts as quasi-static when
        a roll lag of ``static_lag_s`` (k2/k1 of a car: 0.03–0.1 s) at its a_y slope, and
        ``static_inertia_s2`` (1/k1 of the softest car, f_n = 1 Hz) at its a_y curvature,
        each move the roll by at most ``static_error`` of the record's a_y span (the
        quasi-static gradient fit uses only those).
    min_straight_s : [s] of straight driving (a_y near its lowest level and steady) from
        which the quasi-static fit takes the roll-rate bias; with less it fits it jointly.
    min_gradient_r2 : share of the band-passed roll-angle variance the static gradient
        model must explain to be used.
    max_gradient_spread : relative disagreement of the gradient between folds.
    max_gradient_ci : relative half-width of the quasi-static gradient's 95 % interval
        above which it is not used (e.g. a ramp steer without reference whose gyro bias is
        known only from a second of straight driving).
    max_static_frequency : [Hz] power-weighted a_y frequency above which the roll is not
        static (the static gain error is ≈ (f/f_n)²).
    plausible_gradient_deg_per_g, plausible_fn_hz, plausible_zeta : physically plausible
        ranges of a road vehicle's roll (generous around 2–8 deg/g, 1–3 Hz, 0.2–0.8).

    The dynamic model
    -----------------
    min_dynamic_share : coherent a_y power share above 0.5·f_n needed to see k1 and k2
        separately (a record below that carries k/k1 only).
    max_fn_sd, max_zeta_sd : Cramér–Rao relative standard deviations of the
        output-error fit's f_n and ζ.
    max_skew_k2 : share of k2 by which a channel skew the data cannot exclude (the skew
        estimate's |delay| + 2 sd, or 2 sd after compensation) could move the damping
        (k1·τ/k2) above which the dynamics are refused.  Calibrated on the calibration
        half of ``benchmarks/verdicts.py``: every value in 0.09–0.18 gives the same, best
        count of right verdicts there (0.25, the old ``max_zeta_sd``, let a step steer with
        a 10 ms skew through as dynamic with k2 4 % off); 0.12 is inside that plateau.
    transient_skew : 1 (default) — on a record with one transient whose skew the
        band-passed estimate cannot pin, ask Method 3's full-band fit with the skew
        fitted; where it pins the skew (sd ≤ ``skew_max_sd``) what it leaves (|τ̂| + 2 sd)
        bounds the skew left; 0 — off.  A skew-0 step steer is then no longer refused
        because the band-passed estimate cannot exclude ~10 ms.
    transient_skew_compensate : 1 — a skew that fit pins (|τ̂| ≥ ``skew_min``, > 2 sd) is
        compensated and the record identified again; 0 (default) — the dynamics are
        refused with a reason naming the skew to give.  Off because with it the
        one-transient fits at 4 m/s² (compensated right) are 3–8 % off the ground-truth
        linear model (nonlinear springs and dampers on one event): on the calibration
        half and the extra records of ``benchmarks/verdicts.py`` compensating gave 254/270
        and 494/519 right with 1 and 3 judged dynamic > 5 % off; bounding only, with the
        sd criterion, scored on the same runs' saved figures: 257/270 and 500/519, none.
    max_damping_nonlinearity : relative change of the roll damping between small and the
        record's large roll rates (:func:`rollid.identifiability.damping_nonlinearity`:
        a cubic roll-rate term fitted beside the linear model) above which the dynamics
        are refused: the roll is then not linear and the linear model's k2 depends on
        how it is fitted.  Calibrated on the calibration half of
        ``benchmarks/verdicts.py`` (run with the rule off, every threshold scored on the
        saved figures): 0.04–0.06 give the most right verdicts (254/270) and none judged
        dynamic > 5 % off (4 with the rule off; 0.07–0.09: 251, 2); 0.05 is inside.
    max_fn_spread, max_zeta_spread : relative fold disagreement of f_n and ζ (only
        where both folds carry dynamic excitation, see ``min_fold_share``).
    min_fold_share : share of the record's band-passed a_y energy a fold must hold
        for its own fit to count in the fold-agreement test (a step steer has its one
        transient in one fold).
    single_tone_share : share of the in-band a_y power within ±20 % of its dominant
        frequency above which the record is one tone: it then gives the gain and phase
        there, and the dynamics are not claimed.
    max_transient_disagreement : where no block can be held out (one transient), a
        method's model must agree with the record's full-band output-error fit within this
        in each of k1, k2 and k (it was 5 % in k1 and k/k1 only, which let models with k2
        6 % off through).  Calibrated on the calibration half of
        ``benchmarks/verdicts.py`` (run with 0.2, then every threshold scored on the saved
        figures): 0.025 and 0.03 give the most right verdicts (242/270), 0.025 one judged
        dynamic > 5 % off fewer; 0.05 gives 239, 0.01 gives 239.
    max_cv_ratio : held-out roll-rate error of the dynamic model / the static model's.
    min_held_out_r2 : share of the held-out band-passed roll rate a method's model must
        explain (the static model is a weak baseline on a sweep: beating it is not enough).
    max_gradient_disagreement also refuses a dynamic model whose k/k1 is that far from a
    reliable static gradient fit (below).

    Folds, bands, rates
    -------------------
    n_folds : number of contiguous blocks of the record (blocked cross-validation).
        A candidate is fitted on the other blocks and scored on one.
    block_s : [s] length of the interleaved blocks of the output-error structure test.
    gradient_band, dynamic_band : [Hz] band-passes of the gradient and dynamic fits.
    f_n_default : [Hz] roll eigenfrequency assumed when nothing better is known.
    analysis_fs : [Hz] the analysis view's highest rate: the skew estimate, the model check,
        the held-out scores and the oe fit run on the record decimated to at most this
        (``rollid.signals.decimate``; 100 Hz keeps 20 Hz flat, roll dynamics are < 5 Hz).
    max_bias_bound : [rad/s] a roll-rate bias is taken from the record mean only when
        its error bound ((φ_end − φ_start)/T ≤ 3°/T) is below this.

    Channel skew
    ------------
    skew_search : [s] the a_y–roll-rate delay is searched within ±this.
    skew_min : [s] a delay identified with |delay| at least this is compensated (below,
        the 3-tap RLS absorbs it and a shift would only add interpolation error).
    skew_max_sd : [s] standard deviation above which the delay is "not separable from
        the roll lag" (and the verdict's uncertainty is widened instead).

    Saturation
    ----------
    clip_min_run_s : [s] a channel held exactly at its record extreme for at least this
        long (and ``clip_min_samples`` samples) counts as clipped.
    clip_min_samples : fewest samples of such a run.
    clip_corner_share : for a_y: the slope next to the held run must reach this share of
        the record's 99th-percentile a_y slope (clipping hits the rail at speed; a
        steady corner is reached smoothly).
    max_clipped_share : share of samples clipped above which no model is reported valid.

    Disagreement
    ------------
    max_method_disagreement : relative k1 (and gradient) difference between methods,
        beyond the combined uncertainty, that is reported as a finding.
    max_gradient_disagreement : relative difference between a dynamic model's k/k1 and
        the record's static gradient fit (beyond the fit's 95 % interval) reported.

    Settle time
    -----------
    settle_band : relative band around the final value each parameter must stay in.
    settle_roll_error : the online roll angle must stay within this share of the peak
        roll angle of the final model's roll angle.
    settle_margin : [s] error figures start this long after the settle time.
    """

    min_ay_band_rms: float = 0.3
    min_coherence: float = 0.6
    quasi_static_r2: float = 0.95
    static_lag_s: float = 0.1
    static_inertia_s2: float = 1.0 / (2.0 * math.pi) ** 2
    static_error: float = 0.01
    min_straight_s: float = 0.5
    min_gradient_r2: float = 0.7
    max_gradient_spread: float = 0.15
    max_gradient_ci: float = 0.1
    max_static_frequency: float = 0.6
    plausible_gradient_deg_per_g: tuple[float, float] = (0.3, 15.0)
    plausible_fn_hz: tuple[float, float] = (0.3, 6.0)
    plausible_zeta: tuple[float, float] = (0.05, 2.0)

    min_dynamic_share: float = 0.05
    max_fn_sd: float = 0.10
    max_zeta_sd: float = 0.25
    max_skew_k2: float = 0.12
    transient_skew: float = 1.0
    transient_skew_compensate: float = 0.0
    max_damping_nonlinearity: float = 0.05
    max_fn_spread: float = 0.10
    max_zeta_spread: float = 0.25
    min_fold_share: float = 0.2
    single_tone_share: float = 0.9
    max_transient_disagreement: float = 0.025
    max_cv_ratio: float = 0.8
    min_held_out_r2: float = 0.9

    n_folds: int = 2
    block_s: float = 5.0
    gradient_band: tuple[float, float] = (0.05, 1.0)
    dynamic_band: tuple[float, float] = (0.1, 5.0)
    f_n_default: float = 1.5
    analysis_fs: float = 100.0
    max_bias_bound: float = math.radians(0.05)

    skew_search: float = 0.1
    skew_min: float = 0.003
    skew_max_sd: float = 0.002

    clip_min_run_s: float = 0.05
    clip_min_samples: int = 5
    clip_corner_share: float = 0.1
    max_clipped_share: float = 0.002

    max_method_disagreement: float = 0.05
    max_gradient_disagreement: float = 0.10

    settle_band: float = 0.05
    settle_roll_error: float = 0.05
    settle_margin: float = 2.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            vals = v if isinstance(v, tuple) else (v,)
            if not all(isinstance(x, int | float) and math.isfinite(x) and x >= 0
                       for x in vals):
                raise InputError(f"Policy.{f.name} must be finite and non-negative, got {v!r}")
            if isinstance(v, tuple) and not (len(v) == 2 and v[0] < v[1]):
                raise InputError(f"Policy.{f.name} must be a range (low, high), got {v!r}")
        if self.n_folds < 2:
            raise InputError(f"Policy.n_folds must be at least 2, got {self.n_folds}")

    def replace(self, **changes: Any) -> Policy:
        """A policy with some thresholds changed (validated like any other)."""
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready: every threshold by name (ranges as lists)."""
        return {k: (list(v) if isinstance(v, tuple) else v)
                for k, v in dataclasses.asdict(self).items()}


#: The policy used when none is given.
DEFAULT_POLICY = Policy()
