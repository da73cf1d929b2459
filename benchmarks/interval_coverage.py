"""Coverage of the nominal 95 % intervals over many noisy runs with known truth.

Each case is run with ``--runs`` noise seeds (seeds ``--first-seed`` … ; the reported
table uses 0 …, every setting of the intervals was chosen on seeds 1000 … , which the
table does not use).  For every method (oe, rls, smo) and every figure with an interval
(k1, k2, k, f_n, ζ, roll gradient, gain and phase at 1 Hz) the table gives the share of
runs whose interval covers the truth (target 90–98 %; a run without an interval counts
as a miss), the mean interval half-width in % of the truth, ``sd ratio`` = mean
reported sd / the sd of the estimates over the runs (1 = calibrated; < 1: intervals too
narrow), and ``bias/sd`` = (mean estimate − truth) / that spread (a bias the interval
does not know about; |bias/sd| = 0.5 alone costs ~3 points of coverage, 1.0 ~ 12).
Intervals are the ones `identify_record` reports (``MethodResult.uncertainty``),
preprocessing included, check off.

Cases
* ``linear, white``: the linear plant of `rollid.testing` (simulated 10× finer than
  sampled), 60 s at 100 Hz, white roll-rate noise 0.1 °/s and a_y noise 0.02 m/s².
* ``linear, coloured``: the same plus a roll-rate disturbance low-passed at 1 Hz
  (0.1 °/s RMS): a residual correlated over the roll time scale, which the white-noise
  Cramér–Rao bound does not know about.
* ``sim, 0.5 m/s²``: the built-in nonlinear simulator (midsize sedan, paper drive at 80
  km/h, MEMS sensor preset, new noise seed each run; the drive itself is the same in
  every run) at 0.5 m/s² target lateral acceleration.  Truth: the simulator's
  equivalent linear model (`SimulationRun.equivalent`, from the vehicle parameters by
  `rollid.sim.vehicle.equivalent_linear`, no fitting).  It is the simulator's exact
  small-signal model: the least-squares fit of φ̈ on (φ, φ̇, a_y) on the noise-free
  internal truth of a 0.05 m/s² drive gives it to 0.000 %, and at 0.5 m/s² the
  noise-free output-error fit (ideal sensor) is within 0.03 % of it, a twentieth of the
  interval.
* ``sim, 4 m/s²``: the same at the default 4 m/s².  The car is no longer that linear
  model (digressive dampers, load transfer): linear models fitted to the noise-free
  drive by different criteria differ by 0.2–0.5 % from it and from each other (output
  error +0.38/−0.65/−0.64 % on k1/k2/k, equation error on the internal truth
  +0.53/−0.46/−0.45 %), more than the noise-only interval (0.15 %).  No linear model is
  *the* truth there; two are scored: the small-signal model (expected: not covered) and
  the ``OE ceiling``, the output-error best linear model of this drive — the plain peer
  fit of `benchmarks/peer.py` (other code than `oe`) on the simulator's noise-free 1 kHz
  internal truth of the same drive — which is what a noise-only interval of an
  output-error fit can claim to cover (rls and smo minimise other criteria, so it is not
  their pseudo-truth).

After the table: in how many runs oe warned that its residual is correlated with a_y
(`diagnostics.input_correlation`, p < 10⁻³: the linear model misses part of the
response, and the intervals do not cover that).

Run:  python benchmarks/interval_coverage.py [--runs 200] [--first-seed 0] [--write]
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np
import scipy.signal
from _bench import write
from peer import ceiling_of  # benchmarks/peer.py: the plain output-error peer

from rollid.identify import identify_record
from rollid.model import RollModel
from rollid.record import Record
from rollid.sim import simulate
from rollid.testing import linear_drive
from rollid.uncertainty import CI_KEYS, figure_values

OUT = Path(__file__).resolve().parent.parent / "docs" / "benchmarks-oe.md"
PLANT = RollModel(120.0, 7.5, 0.95)


def linear_case(coloured: bool):
    d = linear_drive(PLANT, fs=100.0, duration=60.0)
    b, a = scipy.signal.butter(2, 1.0, fs=100.0)

    def make(seed: int):
        rng = np.random.default_rng(seed)
        rr = d.roll_rate + math.radians(0.1) * rng.standard_normal(d.t.size)
        if coloured:
            c = scipy.signal.lfilter(b, a, rng.standard_normal(d.t.size + 500))[500:]
            rr = rr + math.radians(0.1) * c / np.std(c)
        ay = d.ay + 0.02 * rng.standard_normal(d.t.size)
        return Record(t=d.t, ay=ay, roll_rate=rr, source="linear"), {"plant": PLANT}
    return make


_CEILING: dict[float, RollModel] = {}


def sim_case(ay_target: float, ceiling: bool = False):
    def make(seed: int):
        run = simulate(vehicle="midsize_sedan", manoeuvre="paper", speed_kmh=80.0, fs=100.0,
                       sensor="mems", seed=seed, ay_target=ay_target)
        truths = {"small-signal": run.equivalent}
        if ceiling:
            if ay_target not in _CEILING:
                # the drive is the same for every seed (only the sensor noise changes)
                _CEILING[ay_target] = ceiling_of(run)
            truths["OE ceiling"] = _CEILING[ay_target]
        return run.record, truths
    return make


CASES = {
    "linear, white": linear_case(False),
    "linear, coloured": linear_case(True),
    "sim, 0.5 m/s²": sim_case(0.5),
    "sim, 4 m/s²": sim_case(4.0, ceiling=True),
}
METHODS = ("oe", "rls", "smo")


def run_case(make, runs: int, first_seed: int = 0, methods=METHODS
             ) -> tuple[dict[tuple[str, str], dict[str, dict[str, float]]], int]:
    """Per (truth, method) and figure: coverage %, mean half-width %, sd ratio, bias/sd;
    and in how many runs oe warned of model error (residual correlated with a_y)."""
    est: dict[str, dict[str, list[float]]] = {m: {k: [] for k in CI_KEYS} for m in methods}
    ivs: dict[str, dict[str, list]] = {m: {k: [] for k in CI_KEYS} for m in methods}
    truths: dict[str, RollModel] = {}
    warned = 0
    for seed in range(first_seed, first_seed + runs):
        rec, truths = make(seed)
        res = identify_record(rec, methods=methods, check=False)
        if "oe" in methods:
            warned += any("correlated with a_y" in x for x in res["oe"].reasons)
        for m in methods:
            u = res[m].uncertainty
            mod = res[m].model
            e = figure_values((mod.k1, mod.k2, mod.k)) if mod is not None else None
            for k in CI_KEYS:
                ivs[m][k].append((u[f"{k}_ci95"], u["sd"][k]) if u else None)
                est[m][k].append(e[k] if e is not None else math.nan)
    out: dict[tuple[str, str], dict[str, dict[str, float]]] = {}
    for tname, truth in truths.items():
        tv = figure_values((truth.k1, truth.k2, truth.k))
        for m in methods:
            figs = {}
            for k in CI_KEYS:
                vals = np.array(est[m][k])
                ok = np.isfinite(vals)
                hits, widths, sds = [], [], []
                for iv in ivs[m][k]:
                    if iv is None or not np.all(np.isfinite(iv[0])):
                        hits.append(0.0)
                        continue
                    (lo, hi), sd = iv
                    hits.append(float(lo <= tv[k] <= hi))
                    widths.append(100 * 0.5 * (hi - lo) / abs(tv[k]))
                    sds.append(sd)
                spread = float(np.std(vals[ok], ddof=1)) if ok.sum() > 2 else math.nan
                figs[k] = {
                    "coverage": 100 * float(np.mean(hits)),
                    "half_width_pct": float(np.mean(widths)) if widths else math.nan,
                    "sd_ratio": float(np.mean(sds)) / spread if sds and spread > 0
                    else math.nan,
                    "bias_sd": (float(np.mean(vals[ok])) - tv[k]) / spread if spread > 0
                    else math.nan,
                    "n": len(hits), "n_intervals": len(widths)}
            out[(tname, m)] = figs
    return out, warned


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    # 200: with 60 runs a calibrated 95 % interval reads 90–100 % by sampling alone
    ap.add_argument("--runs", type=int, default=200, help="noise seeds per case (default 200)")
    ap.add_argument("--first-seed", type=int, default=0,
                    help="first noise seed (default 0, the reported set; the settings were "
                         "chosen on 1000 and up)")
    ap.add_argument("--cases", default="all",
                    help="comma-separated case numbers (1-based) or 'all'")
    ap.add_argument("--methods", default=",".join(METHODS),
                    help=f"comma-separated methods (default {','.join(METHODS)})")
    ap.add_argument("--write", action="store_true", help=f"write docs/{OUT.name}")
    ap.add_argument("--out", type=Path, default=OUT, help="where --write writes")
    args = ap.parse_args(argv)
    names = list(CASES)
    if args.cases != "all":
        names = [names[int(i) - 1] for i in args.cases.split(",")]
    methods = tuple(args.methods.split(","))
    lines = ["| case | truth | method | figure | coverage % | mean half-width % | sd ratio | "
             "bias/sd |", "|---|---|---|---|---|---|---|---|"]
    print("\n".join(lines), flush=True)
    t0 = time.perf_counter()
    warn_lines = []
    for name in names:
        res, warned = run_case(CASES[name], args.runs, args.first_seed, methods)
        if "oe" in methods:
            warn_lines.append(f"| {name} | {warned} of {args.runs} |")
        for (tname, m), figs in res.items():
            for k, f in figs.items():
                miss = "" if f["n_intervals"] == f["n"] else \
                    f" ({f['n'] - f['n_intervals']} runs without one)"
                lines.append(f"| {name} | {tname} | {m} | {k} | {f['coverage']:.0f}{miss} | "
                             f"{f['half_width_pct']:.3g} | {f['sd_ratio']:.2f} | "
                             f"{f['bias_sd']:+.2f} |")
                print(lines[-1], flush=True)
    if warn_lines:
        lines += ["", "oe's model-error warning (residual correlated with a_y, p < 10⁻³):", "",
                  "| case | runs warned |", "|---|---|"] + warn_lines
        print("\n".join(lines[-len(warn_lines) - 5:]))
    took = time.perf_counter() - t0
    print(f"({args.runs} runs per case from seed {args.first_seed}, {took:.0f} s)")
    if args.write:
        text = ("# Coverage of the 95 % intervals\n\nGenerated by "
                "`python benchmarks/interval_coverage.py "
                f"--runs {args.runs} --first-seed {args.first_seed} --write`.\n\n"
                + __doc__.split("\n\n", 1)[1].rsplit("\n\nRun:", 1)[0] + "\n\n"
                + "\n".join(lines) + "\n")
        write(args, text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
