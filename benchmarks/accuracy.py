"""Accuracy of both methods on a linear plant with known k1, k2, k.

The plant of SPEC §7 (k1 = 200 1/s², k2 = 12 1/s, k = 1.4 rad/m) driven like
the paper (ramp, steps, sweep 0.1–4 Hz, 100 s), simulated 16× finer than sampled
(rollid.testing.truth_drive), at 100 Hz and 1 kHz,
noise-free and with white noise σ(a_y,m) = 0.05 m/s², σ(φ̇) = 0.1 °/s over
several seeds, for the paper-faithful and the default configuration of each
method.  Errors of the roll angle are against the true (noise-free) φ and φ̇,
after each method's own settle time (at least 10 s).

Run:  python benchmarks/accuracy.py [--seeds N] [--write] [--out PATH]
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np
from _bench import parser, write

from rollid import RollModel
from rollid.identify import identify
from rollid.result import SETTLE_MARGIN, error_figures
from rollid.scores import SETTLED
from rollid.testing import truth_drive

TRUTH = RollModel(200.0, 12.0, 1.4)
SIGMA_AY = 0.05                 # m/s²
SIGMA_P = math.radians(0.1)     # rad/s


def measured(fs, seed):
    """The plant simulated 16× finer than sampled, with the sensors' noise (seed) or none."""
    noisy = seed is not None
    return truth_drive(TRUTH, fs, oversample=16, noise_ay=SIGMA_AY if noisy else 0.0,
                       noise_rate=SIGMA_P if noisy else 0.0, seed=seed)


def one_run(fs, config, seed):
    drive = measured(fs, seed)
    ay, p = drive.ay, drive.roll_rate
    # the paper's recipe is shown as it is: no identifiability check to reject its estimates
    res = identify(drive.t, ay, p, config=config, check=config != "paper")
    rows = {}
    for name, r in res.methods.items():
        row = {"valid": r.valid}
        m = r.model or r.diagnostics.get("rejected_model")
        if m is not None:
            row.update(e_k1=100 * (m.k1 / TRUTH.k1 - 1), e_k2=100 * (m.k2 / TRUTH.k2 - 1),
                       e_k=100 * (m.k / TRUTH.k - 1))
        else:
            row.update(e_k1=math.nan, e_k2=math.nan, e_k=math.nan)
        settle = r.settle_time
        row["settle"] = settle
        # a method that never settles (the paper's recipe) is judged over the second half
        t_from = max(10.0, settle) + SETTLE_MARGIN if settle < 50.0 else 50.0
        ef = error_figures(drive.t, drive.roll_angle, r.roll_angle, drive.roll_rate_true,
                           r.roll_rate, t_from)
        row.update(phi_deg=ef.max_phi_deg, phi_pct=ef.max_phi_pct, phid=ef.max_phidot_dps)
        if r.valid:
            fu = error_figures(drive.t, drive.roll_angle, r.roll_angle_fused, None, None, t_from)
            row.update(fus_deg=fu.max_phi_deg, fus_pct=fu.max_phi_pct)
        else:
            row.update(fus_deg=math.nan, fus_pct=math.nan)
        if r.valid:
            ff = error_figures(drive.t, drive.roll_angle, r.roll_angle_final,
                               drive.roll_rate_true, r.roll_rate_final, 0.0)
            row.update(fin_deg=ff.max_phi_deg, fin_pct=ff.max_phi_pct)
        else:
            row.update(fin_deg=math.nan, fin_pct=math.nan)
        rows[name] = row
    return rows


def fmt(vals, digits=2):
    vals = np.asarray(vals, dtype=float)
    if vals.size == 1:
        return f"{vals[0]:+.{digits}f}" if np.isfinite(vals[0]) else "n/a"
    if not np.all(np.isfinite(vals)):
        return "n/a"
    return f"{vals.mean():+.{digits}f} ± {vals.std():.{digits}f}"


def main(argv=None):
    ap = parser(__doc__, "benchmarks-accuracy.md")
    ap.add_argument("--seeds", type=int, default=5, help="noise seeds (default: %(default)s)")
    args = ap.parse_args(argv)
    header = ("| fs | noise | method | config | e_k1 % | e_k2 % | e_k % | settle s | "
              "max e_φ deg | max e_φ % | max e_φ̇ °/s | fused: max e_φ deg | % | "
              "final model: max e_φ deg | % |")
    lines = [header, "|" + "---|" * 15]
    t0 = time.perf_counter()
    for fs in (100.0, 1000.0):
        for noisy in (False, True):
            seeds = list(range(args.seeds)) if noisy else [None]
            for config in ("paper", "default"):
                runs = [one_run(fs, config, s) for s in seeds]
                for method in ("rls", "smo"):
                    rs = [r[method] for r in runs if method in r]
                    if not rs:
                        continue
                    col = {k: [r[k] for r in rs] for k in rs[0]}
                    valid = sum(col["valid"])
                    lines.append(
                        f"| {fs:g} Hz | {'yes' if noisy else 'no'} | {method} | {config}"
                        + ("" if valid == len(rs) else f" ({valid}/{len(rs)} valid)")
                        + f" | {fmt(col['e_k1'])} | {fmt(col['e_k2'])} | {fmt(col['e_k'])}"
                        f" | {fmt(col['settle'], 1)} | {fmt(col['phi_deg'], 3)}"
                        f" | {fmt(col['phi_pct'])} | {fmt(col['phid'], 3)}"
                        f" | {fmt(col['fus_deg'], 3)} | {fmt(col['fus_pct'])}"
                        f" | {fmt(col['fin_deg'], 3)} | {fmt(col['fin_pct'])} |")
                    print(lines[-1], flush=True)
    took = time.perf_counter() - t0
    text = "\n".join([
        "# Accuracy benchmark (linear plant)", "",
        f"Plant k1 = {TRUTH.k1:g} 1/s², k2 = {TRUTH.k2:g} 1/s, k = {TRUTH.k:g} rad/m "
        f"(f_n = {TRUTH.natural_frequency_hz:.2f} Hz, ζ = {TRUTH.damping_ratio:.2f}), "
        "paper-like drive of 100 s, simulated 16× finer than sampled "
        "(`rollid.testing.truth_drive`). Noise: σ(a_y,m) = 0.05 m/s², σ(φ̇) = 0.1 °/s, "
        f"{args.seeds} seeds (mean ± std). Online errors (φ̂ computed causally with the "
        f"parameters as they evolved) from {SETTLE_MARGIN:g} s after each method's settle "
        f"time (≥ 10 s; settled = {SETTLED}; a method that never settles before 50 s is "
        "judged from 50 s), against "
        "the true φ, φ̇; 'fused' is the online φ̂ fused causally with the measured roll rate "
        "(complementary filter, τ = 0.3 s); final-model errors over the whole record, "
        "re-simulated with the final parameters. Paper (noise-free, its own drive): max |e_φ| "
        "0.08° / 4 % RLS, 0.04° / 2 % observer; max |e_φ̇| 0.99 °/s and 0.42 °/s.", "",
        *lines, "", f"Generated by `python benchmarks/accuracy.py --write` in {took:.0f} s.",
        ""])
    write(args, text)


if __name__ == "__main__":
    sys.exit(main())
