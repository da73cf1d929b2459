"""Real roads: roll to the horizontal on the KITTI drives, bank on simulated banked roads.

Part 1 — every KITTI drive of at least 7 s in ../shared/data/real/kitti_oxts/ (or
$ROLLID_SHARED_DATA/real/kitti_oxts/), read in place with rollid.io: the roll angle to the
horizontal of rollid.road (Kalman filter + RTS smoother of the roll rate with Euler
kinematics and the kinematic roll asin((a_y,m − v·r)/g)) against the INS roll, RMS and max
error after the first 5 s, beside the plain complementary filter (τ = 2 s) the issue
measured and rollid's own causal filter.  The filter's noise settings were chosen on the
calibration half (odd positions in name order; ``--tune`` repeats that grid search) and the
table reports both halves.  With ``--verdicts`` also the verdict rollid identify gives on each
drive (slow: a full identification per drive).

Part 2 — the built-in simulator on a banked and crowned road (bank 1.5° + 2° sine over
300 m): k1, k2, k against the same drive on a flat road, bank RMS error, for the three
cars, with the road step on and off.

    python benchmarks/real_roads.py [--tune] [--verdicts] [--write] [--out PATH]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
from _bench import REAL_DATA, parser, write

from rollid.identify import identify_record
from rollid.io import read_record
from rollid.road import (
    HorizonFilter,
    complementary_baseline,
    estimate_road,
    euler_roll_rate,
    kinematic_roll,
    pitch_from_ax,
)
from rollid.sim import simulate

DATA = REAL_DATA
KITTI = DATA / "kitti_oxts"
SKIP_S = 5.0


def kitti_drives() -> list[Path]:
    return sorted(KITTI.glob("*_oxts.csv.gz"))


def load(path: Path):
    # check=False: drives without lateral excitation still have a roll to the horizontal
    return read_record(path, ay="ay", roll_rate="wx", roll_angle="roll", speed="vf",
                       check=False)


def rms(e: np.ndarray) -> float:
    return float(np.degrees(np.sqrt(np.mean(e ** 2))))


def tune(recs) -> tuple[float, float]:
    """Grid search of (q, r) on the calibration drives; the score is the issue's two
    targets together, median + 90th percentile of the per-drive RMS error."""
    best = None
    for q in (1e-6, 3e-6, 1e-5):
        for r in (3e-5, 1e-4, 3e-4):
            errs = []
            for rec in recs:
                late = rec.t - rec.t[0] >= SKIP_S
                rate = euler_roll_rate(rec.roll_rate, rec.yaw_rate,
                                       pitch_from_ax(rec.ax, rec.speed, rec.dt))
                hf = HorizonFilter(rec.dt, rate_noise=q, kin_noise=r)
                out = hf.smooth(kinematic_roll(rec.ay, rec.speed, rec.yaw_rate), rate)
                errs.append(rms((out.roll_angle - rec.roll_angle)[late]))
            med, p90 = float(np.median(errs)), float(np.percentile(errs, 90))
            print(f"  tune q={q:g} r={r:g}: median {med:.4f}, p90 {p90:.4f} deg")
            if best is None or med + p90 < best[0]:
                best = (med + p90, q, r)
    assert best is not None
    return best[1], best[2]


def part_kitti(args) -> list[str]:
    paths = kitti_drives()
    if not paths:
        return [f"KITTI drives not found at {KITTI}: part 1 skipped"]
    recs = []
    for i, p in enumerate(paths):
        try:
            rec = load(p)
        except ValueError as exc:          # InputError: e.g. a 2 s drive
            print(f"  {p.name}: {str(exc).split(': ', 1)[-1]}")
            continue
        if rec.duration >= 7.0:
            recs.append((i, p, rec))
    calib = [r for i, _, r in recs if i % 2 == 1]
    if args.tune:
        q, r = tune(calib)
        print(f"chosen on the calibration half: q={q:g}, r={r:g}")
    lines = ["| drive | half | s | complementary τ=2 s RMS | rollid online RMS | rollid "
             "offline RMS | offline max | bank range [deg] | verdict |",
             "|---|---|---|---|---|---|---|---|---|"]
    rows = []
    for i, p, rec in recs:
        late = rec.t - rec.t[0] >= SKIP_S
        base = complementary_baseline(rec.ay, rec.roll_rate, rec.speed, rec.yaw_rate, rec.dt)
        est = estimate_road(rec.t, rec.ay, rec.roll_rate, rec.speed, rec.yaw_rate, rec.ax)
        e_off = (est.roll_horizontal - rec.roll_angle)[late]
        verdict = ""
        if args.verdicts:
            try:
                res = identify_record(rec, methods=("rls",), reference_frame="horizontal")
                verdict = f"{res['rls'].identifiable} / {res['rls'].model_used}"
            except ValueError as exc:            # InputError: no lateral excitation
                verdict = "refused: " + str(exc).split(": ")[-1].split(" (")[0]
        row = dict(name=p.name[:21], half="report" if i % 2 == 0 else "calib",
                   dur=rec.duration, base=rms((base - rec.roll_angle)[late]),
                   online=rms((est.roll_horizontal_online - rec.roll_angle)[late]),
                   off=rms(e_off), mx=float(np.degrees(np.max(np.abs(e_off)))),
                   bank=(float(np.degrees(est.bank.min())), float(np.degrees(est.bank.max()))),
                   verdict=verdict)
        rows.append(row)
        lines.append(f"| {row['name']} | {row['half']} | {row['dur']:.0f} | {row['base']:.3f} | "
                     f"{row['online']:.3f} | {row['off']:.3f} | {row['mx']:.2f} | "
                     f"{row['bank'][0]:+.1f} … {row['bank'][1]:+.1f} | {verdict} |")
    lines.append("")
    lines.append("| drives | n | complementary median / p90 / max | rollid online median / "
                 "p90 | rollid offline median / p90 / max | drives where offline > "
                 "complementary |")
    lines.append("|---|---|---|---|---|---|")
    for label, sel in (("all", rows), ("calibration half", [r for r in rows
                                                            if r["half"] == "calib"]),
                       ("report half", [r for r in rows if r["half"] == "report"])):
        b = np.array([r["base"] for r in sel])
        o = np.array([r["online"] for r in sel])
        f = np.array([r["off"] for r in sel])
        worse = [f"{r['name'][11:]} (+{r['off'] - r['base']:.3f})" for r in sel
                 if r["off"] > r["base"]]
        lines.append(f"| {label} | {len(sel)} | {np.median(b):.3f} / "
                     f"{np.percentile(b, 90):.3f} / {b.max():.3f} | {np.median(o):.3f} / "
                     f"{np.percentile(o, 90):.3f} | {np.median(f):.3f} / "
                     f"{np.percentile(f, 90):.3f} / {f.max():.3f} | "
                     f"{len(worse)}: {', '.join(worse) or '-'} |")
    return lines


BANK_PROFILE = (np.linspace(0, 3000, 301),
                np.radians(2.0 * np.sin(2 * np.pi * np.linspace(0, 3000, 301) / 300.0) + 1.5))


def part_sim() -> list[str]:
    lines = ["| car | sensor | road step | k1 vs flat | k2 vs flat | k vs flat | bank RMS error "
             "[deg] | roll to horizontal RMS error [deg] |", "|---|---|---|---|---|---|---|---|"]
    for car in ("compact_car", "midsize_sedan", "suv"):
        for sensor in ("ideal", "mems"):
            kw = dict(vehicle=car, sensor=sensor, fs=100, seed=1)
            flat = identify_record(simulate(**kw).record, methods=("rls",))["rls"].model
            run = simulate(bank_profile=BANK_PROFILE, **kw)
            truth = run.table["bank_angle_true"].to_numpy()
            abs_truth = run.table["roll_angle_abs_true"].to_numpy()
            for bank in ("auto", "off"):
                res = identify_record(run.record, methods=("rls",), bank=bank)
                m = res["rls"].model

                def pct(a, b):
                    return "-" if a is None else f"{100 * (a / b - 1):+.2f} %"
                be = rms(res.road.bank - truth) if res.road is not None else float("nan")
                he = (rms(res.road.roll_horizontal - abs_truth) if res.road is not None
                      else float("nan"))
                if m is None:
                    # the verdict refused the dynamic model (the bank's rate in the roll
                    # rate): say what was used instead of three empty cells
                    ks = f"no dynamic model: {res['rls'].model_used} used | | "
                else:
                    ks = (f"{pct(m.k1, flat.k1)} | {pct(m.k2, flat.k2)} | "
                          f"{pct(m.k, flat.k)} | ")
                lines.append(f"| {car} | {sensor} | {bank} | {ks}{be:.3f} | {he:.3f} |")
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = parser(__doc__, "benchmarks-real-roads.md")
    ap.add_argument("--tune", action="store_true",
                    help="repeat the grid search of the filter's noise settings on the "
                         "calibration half")
    ap.add_argument("--verdicts", action="store_true",
                    help="also run rollid identify on each KITTI drive (slow)")
    ap.add_argument("--no-sim", action="store_true", help="skip part 2 (the simulator)")
    args = ap.parse_args(argv)
    t0 = time.time()
    text = ["# Real roads: roll to the horizontal and road bank", "",
            "Generated by `python benchmarks/real_roads.py"
            + (" --verdicts" if args.verdicts else "") + " --write`. Errors after the first "
            f"{SKIP_S:g} s of each drive, against the OXTS RT3003 INS roll (to the "
            "horizontal; its own accuracy about 0.03°).", "",
            "## KITTI drives of at least 7 s", ""]
    text += part_kitti(args)
    if not args.no_sim:
        text += ["", "## Simulated banked and crowned road (bank 1.5° + 2° sine over 300 m, "
                 "paper drive at 80 km/h, 100 Hz)", ""]
        text += part_sim()
    text += ["", f"Run time {time.time() - t0:.0f} s."]
    out = "\n".join(text) + "\n"
    print(out)
    write(args, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
