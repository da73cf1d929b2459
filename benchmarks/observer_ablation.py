"""Method 2 (super-twisting observer): the default, the paper's recipe, one change at a time.

Linear plants simulated 16× finer than sampled (``rollid.testing.truth_drive``: the
continuous plant between samples, not the discretisation the observer assumes), driven by
``rollid.testing.ramp_steps_sweep`` (ramp to 4 m/s², steps ±3 m/s², linear sweep 0.1-4 Hz
of 3 m/s², 100 s). "light": k1 = 200, k2 = 12, k = 1.4; "real poles": k1 = 40, k2 = 20,
k = 0.5. Estimate at the end of the record, true k given, nominal k̄1, k̄2 = 1.3× the truth
unless the row says −30 %. Noisy: σ(a_y,m) = 0.05 m/s², σ(φ̇) = 0.1 °/s over --seeds seeds
(mean ± sd; "worst" = largest |error| of k1 or k2 over them). max e_φ: the roll angle
simulated from the true a_y,m with the identified model against the true one, t ≥ 40 s,
worst of the first 3 noisy seeds.

The default's alignment rule ("smooth" against "central" and "quartic") was chosen on a
separate calibration set, printed first: four other plants, the paper-like drive of
``rollid.testing.paper_like_ay`` (80 s, 2.5 m/s²), 50/100/200 Hz, nominal k̄1 −20 %,
k̄2 +20 %, noise-free and two noise seeds (11, 12). Neither those plants nor that drive
appear in the table below or in any test. The rule's own (discretisation) error shows
noise-free; with noise the worst error is mostly the noise's (each rule sees the same
noise, so "wins" there compare the noise's error plus the rule's).

Run:  python benchmarks/observer_ablation.py [--seeds N] [--write] [--out PATH]
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np
from _bench import parser, write

from rollid.estimators.observer import SlidingModeObserver
from rollid.model import RollModel
from rollid.testing import ramp_steps_sweep, truth_drive

PLANTS = {"light": (200.0, 12.0, 1.4), "real poles": (40.0, 20.0, 0.5)}
SIGMA_AY, SIGMA_RR = 0.05, math.radians(0.1)
DURATION = 100.0
#: calibration set (chooses the default alignment): plants and drive used nowhere else
CALIBRATION_PLANTS = [(100.0, 8.0, 1.0), (300.0, 20.0, 2.0), (60.0, 6.0, 0.8),
                      (150.0, 30.0, 1.2)]
#: (row label, preset, nominal factor, settings)
ROWS = [
    ("paper (k̄ +30 %)", "paper", 1.3, {}),
    ("paper (k̄ −30 %)", "paper", 0.7, {}),
    ("default (k̄ +30 %)", "default", 1.3, {}),
    ("default (k̄ −30 %)", "default", 0.7, {}),
    ("default, explicit Euler", "default", 1.3, {"discretization": "explicit"}),
    ("default, explicit Euler, drive dudt (v of the previous sample)", "default", 1.3,
     {"discretization": "explicit", "drive": "dudt"}),
    ("default, align none", "default", 1.3, {"align": "none"}),
    ("default, align central", "default", 1.3, {"align": "central"}),
    ("default, align quartic", "default", 1.3, {"align": "quartic"}),
    ("default, regressors unfiltered", "default", 1.3, {"filter_regressors": False}),
    ("default, solver delayed", "default", 1.3, {"solver": "delayed"}),
    ("default, solver delayed det_min 0.5", "default", 1.3, {"solver": "delayed",
                                                              "det_min": 0.5}),
    ("default, roll_rate_noise 0 (Ψ model only)", "default", 1.3, {"roll_rate_noise": 0.0}),
]


def drive(params, fs, seed):
    noisy = seed is not None
    return truth_drive(RollModel(*params), fs, DURATION - 1.0 / fs,
                       ay=lambda t: ramp_steps_sweep(t, DURATION), oversample=16,
                       noise_ay=SIGMA_AY if noisy else 0.0,
                       noise_rate=SIGMA_RR if noisy else 0.0, seed=seed)


def one(d, params, preset, factor, kw, phi_err):
    k1, k2, k = params
    dt = 1.0 / d.fs
    make = SlidingModeObserver.paper if preset == "paper" else SlidingModeObserver
    out = make(dt, k, factor * k1, factor * k2, **kw).run(d.ay, d.roll_rate)
    e1 = 100 * (out["k1"][-1] / k1 - 1)
    e2 = 100 * (out["k2"][-1] / k2 - 1)
    ephi = math.nan
    if phi_err:
        if np.isfinite(e1) and np.isfinite(e2) and out["k2"][-1] > 0 and out["k1"][-1] > 0:
            phi, _ = RollModel(out["k1"][-1], out["k2"][-1], k).simulate(d.ay_true, dt)
            tail = d.t >= 40.0
            ephi = math.degrees(float(np.max(np.abs(phi[tail] - d.roll_angle[tail]))))
        else:
            ephi = math.inf
    return e1, e2, ephi


ALIGN_RULES = ("smooth", "central", "quartic")


def calibration() -> list[str]:
    lines = ["| rate | align | noise-free: median worst error of k1, k2 | max | best of the "
             "three | noisy: median | max | best |", "|---|---|---|---|---|---|---|---|"]
    for fs in (50.0, 100.0, 200.0):
        err = {al: {False: [], True: []} for al in ALIGN_RULES}
        for p in CALIBRATION_PLANTS:
            for seed in (None, 11, 12):
                d = truth_drive(RollModel(*p), fs, 80.0, amplitude=2.5, oversample=16,
                                noise_ay=SIGMA_AY if seed else 0.0,
                                noise_rate=SIGMA_RR if seed else 0.0, seed=seed)
                for al in ALIGN_RULES:
                    out = SlidingModeObserver(1 / fs, p[2], 0.8 * p[0], 1.2 * p[1],
                                              align=al).run(d.ay, d.roll_rate)
                    err[al][seed is not None].append(max(abs(out["k1"][-1] / p[0] - 1),
                                                         abs(out["k2"][-1] / p[1] - 1)))
        arr = {al: {nz: np.array(v) for nz, v in e.items()} for al, e in err.items()}
        for al in ALIGN_RULES:
            cells = []
            for nz in (False, True):
                e = arr[al][nz]
                best = np.all([e <= arr[o][nz] for o in ALIGN_RULES if o != al], axis=0)
                cells += [f"{100 * np.median(e):.4f} %", f"{100 * e.max():.4f} %",
                          f"{int(best.sum())}/{e.size}"]
            lines.append(f"| {fs:g} Hz | {al} | " + " | ".join(cells) + " |")
            print(lines[-1], flush=True)
    return lines


def main(argv: list[str] | None = None) -> None:
    ap = parser(__doc__, "benchmarks-observer-ablation.md")
    ap.add_argument("--seeds", type=int, default=20, help="noise seeds (default: %(default)s)")
    args = ap.parse_args(argv)
    seeds = list(range(100, 100 + args.seeds))
    lines = ["| configuration | plant | rate | k1 noise-free | k2 noise-free | k1 noisy (mean ± sd)"
             " | k2 noisy (mean ± sd) | worst noisy | max e_φ noisy [°] |",
             "|---|---|---|---|---|---|---|---|---|"]
    t0 = time.perf_counter()
    cal = calibration()
    cache = {}
    for label, preset, factor, kw in ROWS:
        for pname, params in PLANTS.items():
            for fs in (100.0, 1000.0):
                def get(seed, pname=pname, params=params, fs=fs):
                    key = (pname, fs, seed)
                    if key not in cache:
                        cache[key] = drive(params, fs, seed)
                    return cache[key]

                c1, c2, _ = one(get(None), params, preset, factor, kw, False)
                runs = np.array([one(get(s), params, preset, factor, kw, i < 3)
                                 for i, s in enumerate(seeds)])
                worst = np.nanmax(np.abs(runs[:, :2])) if runs.size else math.nan
                ephi = np.max(runs[:3, 2])
                lines.append(
                    f"| {label} | {pname} | {fs:g} Hz | {c1:+.3f} % | {c2:+.3f} % | "
                    f"{np.mean(runs[:, 0]):+.3f} ± {np.std(runs[:, 0]):.3f} % | "
                    f"{np.mean(runs[:, 1]):+.3f} ± {np.std(runs[:, 1]):.3f} % | "
                    f"{worst:.2f} % | "
                    + ("diverges (k2 < 0)" if not np.isfinite(ephi) else f"{ephi:.4f}") + " |")
                print(lines[-1], flush=True)
    took = time.perf_counter() - t0
    write(args, "# Method 2 ablation (observer)\n\n" + __doc__.split("\n\n")[1] + "\n\n"
          + __doc__.split("\n\n")[2] + "\n\n## Calibration set\n\n" + "\n".join(cal)
          + "\n\n## Ablation (reported set)\n\n" + "\n".join(lines)
          + f"\n\nGenerated by `python benchmarks/observer_ablation.py --write` "
          f"({args.seeds} seeds) in {took:.0f} s.\n")


if __name__ == "__main__":
    sys.exit(main())
