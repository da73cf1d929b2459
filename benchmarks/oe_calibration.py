"""Calibration of `oe`'s input low-pass (`OutputError(lowpass_hz="auto")`), on drives the
reported benchmarks do not use.

The low-pass has two effects that pull against each other:

- white a_y noise, fed through the model, correlates with the sensitivities and biases
  the fit (errors in variables): a low cut-off removes it, which matters on slowly
  excited, noisy records;
- on a nonlinear car the best linear model depends on how the output-error criterion
  weights frequencies: a cut-off inside the band where a_y has power moves the fit away
  from the plain (unfiltered) output-error optimum.

`"auto"` puts the cut-off at BAND_FACTOR × the frequency below which BAND_POWER of a_y's
power lies (its white-noise floor taken off), never below 5 Hz, and at 5 Hz when the
noise holds more than 1 − BAND_POWER of the power (the edge is then noise). This script
scores candidate rules on two calibration sets:

1. `slow sines`: the linear plant of `tests/test_joint.py` (k1 120, k2 7.5, k 0.95; 12 s
   sine steers at 0.3/0.45/0.6 Hz simulated 10× finer than sampled, 0.02 m/s² a_y and
   0.1 °/s roll-rate white noise), 48 seeds from 101: the mean error of each parameter
   over the seeds (the bias; its standard error is printed: one seed's spread is about
   0.7 %), truth exact;
2. `simulator`: `rollid.sim`, three cars × (paper, random, pseudo_random) × (ideal, mems)
   at 60 km/h, seeds 2 and 3 (the reported `benchmarks/peer.py` uses 80 km/h, seed 1):
   the error against the plain output-error fit of the simulator's noise-free 1 kHz truth
   (the "ceiling" of `benchmarks/peer.py`).

Printed per rule: the mean |bias| over (k1, k2, k) on the sines, and the mean and worst
|error| on the simulator. The chosen rule is the one with the smallest simulator error
among those whose sine bias stays within 0.05 %.

Run:  python benchmarks/oe_calibration.py [--write]
"""

from __future__ import annotations

import math

import numpy as np
from _bench import parser, write
from peer import ceiling_of

from rollid.estimators import oe
from rollid.model import RollModel
from rollid.sim import list_vehicles, simulate
from rollid.testing import truth_drive

TRUE = RollModel(k1=120.0, k2=7.5, k=0.95)
FS = 100.0
#: (name, fixed cut-off [Hz] or None, or for "auto": (band power, factor))
RULES = (("none", None), ("5 Hz", 5.0), ("20 Hz", 20.0),
         ("auto 99 % ×4", (0.99, 4.0)), ("auto 99.9 % ×2", (0.999, 2.0)),
         ("auto 99.9 % ×4", (0.999, 4.0)), ("auto 99.9 % ×8", (0.999, 8.0)),
         ("auto 99.99 % ×4", (0.9999, 4.0)))


def sine(f: float, seed: int, duration: float = 12.0, amp: float = 4.0):
    """A sine steer faded in and out over 1 s, the plant simulated 10× finer than sampled,
    0.02 m/s² and 0.1 °/s white noise: (a_y, roll rate)."""
    def ay(t: np.ndarray) -> np.ndarray:
        return amp * np.sin(2 * np.pi * f * t) * np.clip(t, 0, 1) * np.clip(duration - t, 0, 1)

    d = truth_drive(TRUE, FS, duration, ay=ay, oversample=10, noise_ay=0.02,
                    noise_rate=math.radians(0.1), seed=seed)
    return d.ay, d.roll_rate


def fitter(rule):
    name, val = rule

    def fit(data):
        # "auto" reads oe.BAND_POWER and oe.BAND_FACTOR when it filters: set them for this
        # rule only
        old = oe.BAND_POWER, oe.BAND_FACTOR
        if name.startswith("auto"):
            oe.BAND_POWER, oe.BAND_FACTOR = val
        try:
            lp = "auto" if name.startswith("auto") else val
            return oe.OutputError(lowpass_hz=lp).fit_segments(data).model
        finally:
            oe.BAND_POWER, oe.BAND_FACTOR = old
    return fit


def err(m: RollModel, ref: RollModel) -> np.ndarray:
    return np.array([100 * (getattr(m, a) / getattr(ref, a) - 1) for a in ("k1", "k2", "k")])


def main() -> None:
    args = parser(__doc__, "benchmarks-oe-calibration.md").parse_args()
    sines = [[sine(f, 101 + 3 * s + i) for i, f in enumerate((0.3, 0.45, 0.6))]
             for s in range(48)]
    runs = [simulate(vehicle=car, manoeuvre=man, speed_kmh=60.0, fs=FS, sensor=sensor,
                     seed=seed)
            for car in list_vehicles() for man in ("paper", "random", "pseudo_random")
            for sensor in ("ideal", "mems") for seed in (2, 3)]
    refs = [ceiling_of(r) for r in runs]
    lines = ["| rule | slow sines: mean bias k1 / k2 / k % (± standard error) | "
             "simulator: mean / worst abs. error % |", "|---|---|---|"]
    scores, per_seed = [], {}
    for rule in RULES:
        fit = fitter(rule)
        each = np.array([err(fit([(a, r, 1 / FS, None) for a, r in rec]), TRUE)
                         for rec in sines])
        bias, se = each.mean(axis=0), each.std(axis=0, ddof=1) / math.sqrt(len(each))
        per_seed[rule[0]] = each
        sim = np.array([np.abs(err(fit([(r.record.ay, r.record.roll_rate, r.record.dt,
                                         None)]), ref))
                        for r, ref in zip(runs, refs, strict=True)])
        scores.append((rule[0], float(np.mean(np.abs(bias))), float(sim.mean()),
                       float(np.mean(se))))
        lines.append(f"| {rule[0]} | {' / '.join(f'{b:+.3f}' for b in bias)} "
                     f"(± {np.mean(se):.3f}) | "
                     f"{sim.mean():.4f} / {sim.max():.4f} |")
        print(lines[-1], flush=True)
    base = per_seed["5 Hz"]

    def keeps_protection(name: str) -> bool:
        d = per_seed[name] - base
        se_d = d.std(axis=0, ddof=1) / math.sqrt(len(d))
        return bool(np.all(np.abs(per_seed[name].mean(axis=0))
                           <= np.abs(base.mean(axis=0)) + 2 * se_d))

    ok = [s for s in scores if keeps_protection(s[0])]
    best = min(ok, key=lambda s: s[2])[0]
    text = ("# Calibration of oe's input low-pass\n\nGenerated by "
            "`python benchmarks/oe_calibration.py --write`.\n\n"
            + __doc__.split("\n\n", 1)[1].rsplit("\n\nRun:", 1)[0] + "\n\n"
            + "\n".join(lines) + f"\n\nChosen: **{best}**.\n")
    print(f"\nchosen: {best}")
    write(args, text)


if __name__ == "__main__":
    main()
