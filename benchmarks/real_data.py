"""Real-data study: what rollid identifies on the measured drives, and how well.

Reads ../shared/data/real/ (or $ROLLID_SHARED_DATA/real/) in place (never copies it),
prints a table and, with --write, replaces docs/benchmarks-real-data.md.  Run from the
repository root:

    python benchmarks/real_data.py [--write] [--out PATH]

Files are read with rollid.io.read_record (the traps: stored angles are
deg·3.14/180, BMW a_y is road frame, duplicated/irregular stamps are merged and
resampled) and offsets removed as identify does (rollid.identify.preprocess_record).
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np
from _bench import REAL_DATA, parser, write

from rollid.identifiability import assess, gradient_fit
from rollid.identify import preprocess_record
from rollid.io import read_record
from rollid.model import G
from rollid.preprocess import (
    ay_road_to_body,
    bandpass,
    estimate_skew,
    shift,
)
from rollid.roll_angle import RollAngleFusion, choose_model, static_roll_angle

DATA = REAL_DATA
FS = 100.0

INS_UNITS = {"roll_rate": "deg314/s", "roll_angle": "deg314"}  # degrees·3.14/180


def _channels(rec):
    # what the methods see: offsets at standstill (or a roll-rate bias) removed
    rec, notes, figs = preprocess_record(rec)
    c = {"ay": np.asarray(rec.ay), "rr": np.asarray(rec.roll_rate)}
    if rec.roll_angle is not None:
        c["roll"] = np.asarray(rec.roll_angle)
    return np.asarray(rec.t), c, notes


def load_bmw(name):
    t, c, notes = _channels(read_record(DATA / "roadview_bmw_m8_adma" / f"{name}_car.csv",
                                        units=INS_UNITS, ay_frame="road"))
    return t, c, "road", "ADMA, ISO 8855 axes; a_y road frame; " + notes[0]


def load_phone():
    t, c, notes = _channels(read_record(DATA / "comma2k19_example1" / "csv" / "imu.csv",
                                        time="t_boot_s", ay="-acc_y_right_mps2",
                                        roll_rate="gyro_x_fwd_radps"))
    return t, c, "body", ("phone FRD -> ISO 8855: a_y = -acc_y, roll rate = +gyro_x; gravity "
                          "included (body frame); " + notes[0])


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


def main(argv: list[str] | None = None) -> int:
    args = parser(__doc__, "benchmarks-real-data.md").parse_args(argv)
    if not DATA.is_dir():
        print(f"real_data.py: the measured drives are not at {DATA} (set ROLLID_SHARED_DATA "
              "to the folder holding real/)", file=sys.stderr)
        return 2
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
    write(args, "# Real-data benchmark\n\nGenerated by `python benchmarks/real_data.py --write`; "
          "reference roll = ADMA INS roll with its standstill offset removed.\n\n"
          + text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
