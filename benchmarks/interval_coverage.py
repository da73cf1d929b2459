"""Coverage of the nominal 95 % intervals over many noisy runs with known truth.

Each case is run with ``--runs`` noise seeds (default 60).  For every figure with an
interval (k1, k2, k, f_n, ζ, roll gradient, gain and phase at 1 Hz) the table gives the
share of runs whose interval covers the truth (target 90–98 %), the mean interval
half-width in % of the truth, and ``sd ratio`` = mean reported sd / the sd of the
estimates over the runs (1 = calibrated; < 1: intervals too narrow).  Intervals are the
ones `identify_record` reports (``MethodResult.uncertainty``), preprocessing included.

Cases
* ``linear, white``: the linear plant of `rollid.testing` (simulated 10× finer than
  sampled), 60 s at 100 Hz, white roll-rate noise 0.1 °/s and a_y noise 0.02 m/s².
* ``linear, coloured``: the same plus a roll-rate disturbance low-passed at 1 Hz
  (0.1 °/s RMS): a residual correlated over the roll time scale, which the white-noise
  Cramér–Rao bound does not know about.
* ``sim, small``: the built-in nonlinear simulator (midsize sedan, paper drive, MEMS
  sensor preset, new seed each run) at 0.5 m/s² target lateral acceleration, against its
  small-signal equivalent linear model.
* ``sim, 4 m/s²``: the same at the default 4 m/s²: the car is no longer that linear
  model (digressive dampers, load transfer), and the interval — about the best linear
  fit to *this* drive — is not expected to cover the small-signal model.

Run:  python benchmarks/interval_coverage.py [--runs 60] [--write]
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np
import scipy.signal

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
        return Record(t=d.t, ay=ay, roll_rate=rr, source="linear"), PLANT
    return make


def sim_case(ay_target: float):
    def make(seed: int):
        run = simulate(vehicle="midsize_sedan", manoeuvre="paper", speed_kmh=80.0, fs=100.0,
                       sensor="mems", seed=seed, ay_target=ay_target)
        return run.record, run.equivalent
    return make


CASES = {
    "linear, white": linear_case(False),
    "linear, coloured": linear_case(True),
    "sim, small (0.5 m/s²)": sim_case(0.5),
    "sim, 4 m/s²": sim_case(4.0),
}


def run_case(make, runs: int, methods=("oe",)) -> dict[str, dict[str, dict[str, float]]]:
    """Per method and figure: coverage, mean half-width %, sd ratio."""
    hits: dict[str, dict[str, list[float]]] = {m: {k: [] for k in CI_KEYS} for m in methods}
    vals: dict[str, dict[str, list[float]]] = {m: {k: [] for k in CI_KEYS} for m in methods}
    sds: dict[str, dict[str, list[float]]] = {m: {k: [] for k in CI_KEYS} for m in methods}
    widths: dict[str, dict[str, list[float]]] = {m: {k: [] for k in CI_KEYS} for m in methods}
    for seed in range(runs):
        rec, truth = make(seed)
        tv = figure_values((truth.k1, truth.k2, truth.k))
        res = identify_record(rec, methods=methods, check=False)
        for m in methods:
            u = res[m].uncertainty
            if not u:
                for k in CI_KEYS:
                    hits[m][k].append(0.0)
                continue
            est = figure_values((res[m].model.k1, res[m].model.k2, res[m].model.k))
            for k in CI_KEYS:
                lo, hi = u[f"{k}_ci95"]
                hits[m][k].append(float(lo <= tv[k] <= hi))
                vals[m][k].append(est[k])
                sds[m][k].append(u["sd"][k])
                widths[m][k].append(100 * 0.5 * (hi - lo) / abs(tv[k]))
    out: dict[str, dict[str, dict[str, float]]] = {}
    for m in methods:
        out[m] = {}
        for k in CI_KEYS:
            spread = float(np.std(vals[m][k], ddof=1)) if len(vals[m][k]) > 2 else math.nan
            out[m][k] = {"coverage": 100 * float(np.mean(hits[m][k])),
                         "half_width_pct": float(np.mean(widths[m][k])) if widths[m][k]
                         else math.nan,
                         "sd_ratio": float(np.mean(sds[m][k])) / spread if spread > 0
                         else math.nan,
                         "n": len(hits[m][k])}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=60, help="noise seeds per case (default 60)")
    ap.add_argument("--cases", default="all",
                    help="comma-separated case numbers (1-based) or 'all'")
    ap.add_argument("--write", action="store_true", help=f"write docs/{OUT.name}")
    ap.add_argument("--out", type=Path, default=OUT, help="where --write writes")
    args = ap.parse_args(argv)
    names = list(CASES)
    if args.cases != "all":
        names = [names[int(i) - 1] for i in args.cases.split(",")]
    lines = ["| case | method | figure | coverage % | mean half-width % | sd ratio |",
             "|---|---|---|---|---|---|"]
    print("\n".join(lines), flush=True)
    t0 = time.perf_counter()
    for name in names:
        res = run_case(CASES[name], args.runs)
        for m, figs in res.items():
            for k, f in figs.items():
                lines.append(f"| {name} | {m} | {k} | {f['coverage']:.0f} | "
                             f"{f['half_width_pct']:.3g} | {f['sd_ratio']:.2f} |")
                print(lines[-1], flush=True)
    took = time.perf_counter() - t0
    print(f"({args.runs} runs per case, {took:.0f} s)")
    if args.write:
        text = ("# Coverage of the 95 % intervals\n\nGenerated by "
                "`python benchmarks/interval_coverage.py "
                f"--runs {args.runs} --write`.\n\n" + __doc__.split("\n\n", 1)[1]
                .rsplit("\n\nRun:", 1)[0] + "\n\n" + "\n".join(lines) + "\n")
        tmp = args.out.with_name(args.out.name + ".tmp")
        tmp.write_text(text, encoding="utf-8")
        tmp.replace(args.out)
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
