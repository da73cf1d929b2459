"""Real-data study: what rollid identifies on the measured drives, and how well.

Reads ../shared/data/real/ in place (never copies it), prints a table and writes
docs/benchmarks-real-data.md.  Run from the repository root:

    python benchmarks/real_data.py

Loading is done here with pandas (the traps: stored angles are deg·3.14/180,
BMW a_y is road frame, duplicated/irregular stamps -> uniform 100 Hz by linear
interpolation).  TODO: switch to rollid.io.read_record once it is settled.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from rollid.identifiability import assess, gradient_fit
from rollid.model import G
from rollid.preprocess import (
    ay_road_to_body,
    bandpass,
    detect_standstill,
    estimate_offsets,
    estimate_skew,
    remove_offsets,
    roll_rate_bias,
    shift,
)
from rollid.roll_angle import RollAngleFusion, choose_model, static_roll_angle

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data" / "real"
FS = 100.0
K = math.pi / 3.14


def uniform(t, cols):
    t = np.asarray(t, float)
    o = np.argsort(t, kind="stable")
    t = t[o]
    keep = np.r_[True, np.diff(t) > 0]
    tu = np.arange(t[0], t[-1], 1 / FS)
    return tu, {k: np.interp(tu, t[keep], np.asarray(v, float)[o][keep])
                for k, v in cols.items()}


def load_bmw(name):
    d = pd.read_csv(DATA / "roadview_bmw_m8_adma" / f"{name}_car.csv")
    cols = {"ay": d.Acceleration_Y, "rr": d.Roll_Velocity * K, "roll": d.Roll * K}
    if "Velocity_X" in d:
        cols["v"] = d.Velocity_X
    t, c = uniform(d.car_time, cols)
    if "v" not in c:
        i = pd.read_csv(DATA / "roadview_bmw_m8_adma" / f"{name}_input.csv",
                        usecols=["time", "Velocity_X"])
        c["v"] = np.interp(t, i.time.to_numpy(), i.Velocity_X.to_numpy())
    st = detect_standstill(t, speed=c["v"])
    o = estimate_offsets(c["ay"], c["rr"], st, c["roll"])
    c["ay"], c["rr"], c["roll"] = remove_offsets(c["ay"], c["rr"], o, c["roll"])
    return t, c, "road", f"ADMA, ISO 8855 axes; a_y road frame; standstill {o.n_samples} samples"


def load_phone():
    d = pd.read_csv(DATA / "comma2k19_example1" / "csv" / "imu.csv")
    t, c = uniform(d.t_boot_s, {"ay": -d.acc_y_right_mps2, "rr": d.gyro_x_fwd_radps})
    b, bound, src = roll_rate_bias(t, c["rr"])
    c["rr"] = c["rr"] - b
    return t, c, "body", ("phone FRD -> ISO 8855: a_y = -acc_y, roll rate = +gyro_x; gravity "
                          f"included (body frame); no standstill: roll-rate bias from {src}, "
                          "a_y offset (phone mount) not removable")


def eqerr_fit(t, ay, rr, band=(0.1, 3.0)):
    """Unconstrained equation-error fit (filtered regression) used only to show how
    (k1, k2, k) move with skew; it may return unstable models, on purpose."""
    dt = t[1] - t[0]
    by, bu = bandpass(rr, FS, *band), bandpass(ay, FS, *band)
    d1 = np.gradient(by, dt)
    x = np.c_[-by, -d1, np.gradient(bu, dt)]
    th = np.linalg.lstsq(x, np.gradient(d1, dt), rcond=None)[0]
    return th


def errors(phi, ref):
    e = np.degrees(phi - ref)
    return float(np.max(np.abs(e))), float(np.sqrt(np.mean(e * e)))


def main() -> int:
    rows, lines = [], []
    recs = {"BMW M8 DBLane": load_bmw("DBLane"), "BMW M8 Braking": load_bmw("Braking"),
            "comma2k19 phone": load_phone()}
    detail = {}
    for name, (t, c, frame, stmt) in recs.items():
        t0 = time.perf_counter()
        idf = assess(t, c["ay"], c["rr"], ay_frame=frame)
        ch = choose_model(t, c["ay"], c["rr"], ay_frame=frame, gradient=idf.gradient)
        sk = estimate_skew(t, c["ay"], c["rr"])
        dur = time.perf_counter() - t0
        row = {"record": name, "frame": frame, "verdict": idf.verdict, "choice": ch.kind,
               "K0_deg_g": idf.gradient.deg_per_g,
               "ci": tuple(math.degrees(v) * G for v in idf.gradient.ci95),
               "skew_ms": sk.delay * 1e3, "skew_ok": sk.identifiable, "s": dur}
        if "roll" in c:
            ayb = ay_road_to_body(c["ay"], c["roll"]) if frame == "road" else c["ay"]
            row["K0_ref"] = math.degrees(float(ayb @ c["roll"] / (ayb @ ayb))) * G
            f = ch.fusion(1 / FS, ay_frame=frame)
            if f is not None:
                row["fus"] = errors(f.run(c["ay"], c["rr"]), c["roll"])
                row["stat"] = errors(static_roll_angle(c["ay"], f.gradient), c["roll"])
        rows.append(row)
        detail[name] = (idf, ch, sk, stmt)

    hdr = ("| record | a_y frame | identifiable | model used | K0 [deg/g] (95 % CI) | "
           "K0 vs INS | roll err fusion max/RMS [deg] | static K0·a_y max/RMS | skew fit [ms] |")
    lines += [hdr, "|" + "---|" * 9]
    for r in rows:
        fus = "{:.3f} / {:.3f}".format(*r["fus"]) if "fus" in r else "-"
        st = "{:.3f} / {:.3f}".format(*r["stat"]) if "stat" in r else "-"
        ref = "{:.2f}".format(r["K0_ref"]) if "K0_ref" in r else "-"
        skew = f"{r['skew_ms']:+.1f}" if r["skew_ok"] else "not identifiable"
        lines.append(f"| {r['record']} | {r['frame']} | {r['verdict']} | {r['choice']} | "
                     f"{r['K0_deg_g']:.2f} ({r['ci'][0]:.2f}-{r['ci'][1]:.2f}) | {ref} | {fus} | "
                     f"{st} | {skew}"
                     " |")
    lines.append("")
    for name, (idf, ch, sk, stmt) in detail.items():
        lines.append(f"**{name}** — {stmt}.")
        lines += [f"- identifiability: {x}" for x in idf.reasons]
        lines += [f"- model choice: {x}" for x in ch.reasons]
        lines.append(f"- skew: {sk.delay * 1e3:+.1f} ms, "
                     + ("; ".join(sk.reasons) if sk.reasons else "identifiable"))
        lines.append("")

    # How the parameters move with skew (DBLane).
    t, c, frame, _ = recs["BMW M8 DBLane"]
    lines += ["### BMW M8 DBLane: parameters against an imposed a_y skew", "",
              "a_y shifted by the skew (positive = a_y later); then Method 1 (RLS, default "
              "settings, final estimate), an unconstrained equation-error fit (0.1-3 Hz), the "
              "gradient fit, and the roll error of the fusion estimator with that gradient.", "",
              "| skew [ms] | RLS k1, k2, k | eq.-error k1 | k2 | k | K0 [deg/g] | "
              "roll err max/RMS [deg] |", "|---|---|---|---|---|---|---|"]
    for sk_ms in (-20, -10, -5, 0, 5, 10, 20):
        a = shift(c["ay"], 1 / FS, sk_ms * 1e-3)
        k1, k2, k = eqerr_fit(t, a, c["rr"])
        try:
            from rollid.estimators.rls import RecursiveLeastSquares
            est = RecursiveLeastSquares(1 / FS)
            m, why = est.model(est.run(a, c["rr"])[1])
            rls = f"{m.k1:.1f}, {m.k2:+.2f}, {m.k:.3f}" if m is not None else why
        except ImportError:
            rls = "-"
        gf = gradient_fit(t, a, c["rr"], ay_frame=frame)
        e = errors(RollAngleFusion(1 / FS, gradient=gf.value_in_frame).run(a, c["rr"]),
                   c["roll"])
        lines.append(f"| {sk_ms:+d} | {rls} | {k1:.1f} | {k2:+.2f} | {k:.3f} | "
                     f"{gf.deg_per_g:.2f} | {e[0]:.3f} / {e[1]:.3f} |")
    lines += ["", "### BMW M8 DBLane: fusion time constant", "",
              "| tau [s] | roll err max [deg] | RMS [deg] |", "|---|---|---|"]
    gf = detail["BMW M8 DBLane"][0].gradient
    for tau in (0.2, 0.5, 1.0, 2.0, 5.0):
        e = errors(RollAngleFusion(1 / FS, gradient=gf.value_in_frame, tau=tau)
                   .run(c["ay"], c["rr"]), c["roll"])
        lines.append(f"| {tau} | {e[0]:.3f} | {e[1]:.3f} |")
    text = "\n".join(lines)
    print(text)
    out = ROOT / "docs" / "benchmarks-real-data.md"
    out.write_text("# Real-data benchmark\n\nGenerated by `python benchmarks/real_data.py`; "
                   "reference roll = ADMA INS roll with its standstill offset removed.\n\n"
                   + text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
