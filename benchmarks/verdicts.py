"""Calibration of the verdicts on known truth: given against deserved.

Builds simulated records with the built-in nonlinear simulator (``rollid.sim``: three
cars, every manoeuvre, three speeds, ideal / MEMS / INS sensors, roll-rate skew 0–50 ms,
the sensor presets' biases, half the records without the reference roll angle, several
seeds), runs ``identify_record`` with its defaults on each, and compares, per record and
method, the verdict the method gives (its ``model_used``) with the one the record deserves:

- **tone** for a record whose a_y is at one frequency (the ISO 7401 continuous sine),
  whatever its models: gain and phase at one frequency are two numbers for three
  unknowns and a skew, so what it can honestly say is that gain and phase (issue 8,
  item 5), not a model or a gradient that happens to be close.  Given "tone": no model
  and no gradient used, and the verdict states the tone's gain and phase; it is right
  only if they are within 1 % and 1° of the truth there;
- **dynamic** otherwise, when the method's dynamic model (its candidate, accepted or
  not) is within 3 % in k1, k2 and k of the run's ground-truth linear model (``run.meta
  ["ground_truth_fit"]``: the least-squares roll model of the noise-free simulated motion,
  the best any linear model can do on that run), *and* it beats the static gradient model
  on held-out data: on a second drive of the same car, manoeuvre, speed, a_y level and
  sensor (another seed, aligned channels) that neither fit has seen, its roll angle is
  closer to the true roll angle than the record's gradient fit times a_y (only random
  steering draws its steering from the seed; for the deterministic manoeuvres the
  motion repeats and the sensor noise is new);
- **gradient** otherwise, when the record's gradient fit (``best_gradient``) is within
  5 % of that model's k/k1;
- **none** otherwise.

It prints the confusion matrix, the parameter and roll-angle errors per verdict given,
and the two targets: no record judged dynamic whose model is > 5 % off; ≥ 95 % of the
records get the verdict they deserve.  Records are split by index parity: the even
ones ("calibration") were used to choose the thresholds of ``rollid.policy.Policy``, the
odd ones ("report") were not; the docs quote the report half.  ``--subset extra``: --n
more records from another grid seed (configurations of the report half left out), for
calibration only.

Run:  python benchmarks/verdicts.py [--n 180] [--subset report|calibration|all|extra]
      [--jobs 1] [--write]       (--write: docs/benchmarks-verdicts.md)
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
from _bench import DOCS, write

VEHICLES = ("compact_car", "midsize_sedan", "suv")
MANOEUVRES = ("paper", "step", "sine", "random", "single_sine", "pseudo_random", "circle",
              "ramp_steer")
SPEEDS = (60.0, 80.0, 110.0)
SENSORS = ("ideal", "mems", "ins")
SKEWS = (0.0, 0.01, 0.02, 0.05)
AY_TARGETS = (2.0, 4.0)
VERDICTS = ("dynamic", "gradient", "tone", "none")
#: manoeuvres at one steering frequency: gain and phase there, not three parameters
SINGLE_TONE = ("sine", "single_sine")
#: the one whose a_y is a single frequency (single_sine is one period: a broad pulse)
TONE_MANOEUVRES = ("sine",)
DYN_TOL, FALSE_DYN_TOL, GRAD_TOL = 0.03, 0.05, 0.05
TONE_GAIN_TOL, TONE_PHASE_TOL_DEG = 0.01, 1.0
#: seed offset of the held-out drive (the same case driven again, channels aligned)
HELD_OUT_SEED = 100_000
#: grid seed of the extra calibration records (--subset extra; seeds of the drives offset
#: by EXTRA_SEED too, so that no drive repeats one of the standard grid's)
EXTRA_SEED = 7_919


def grid(n: int, seed: int = 2026) -> list[dict[str, Any]]:
    """``n`` cases drawn without replacement from the full grid (seeded: the same list
    on every machine), each manoeuvre equally often."""
    full = list(itertools.product(VEHICLES, SPEEDS, SENSORS, SKEWS, AY_TARGETS, (True, False)))
    rng = np.random.default_rng(seed)
    out = []
    per = int(math.ceil(n / len(MANOEUVRES)))
    for mi, man in enumerate(MANOEUVRES):
        pick = rng.choice(len(full), size=per, replace=False)
        for j, p in enumerate(pick):
            veh, spd, sen, skew, ay, ref = full[p]
            out.append({"vehicle": veh, "manoeuvre": man, "speed_kmh": spd, "sensor": sen,
                        "skew": skew, "ay_target": ay, "reference": ref,
                        "seed": int(1000 * mi + j) + (0 if seed == 2026 else seed)})
    order = rng.permutation(len(out))
    return [dict(out[i], index=k) for k, i in enumerate(order[:n])]


def _model_error(m: Any, eq: Any) -> float:
    if m is None:
        return math.inf
    return max(abs(getattr(m, a) / getattr(eq, a) - 1) for a in ("k1", "k2", "k"))


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x * x)))


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, float | int | str | bool) or x is None:
        return x
    if hasattr(x, "summary"):
        return _jsonable(x.summary())
    return repr(x)


def _detail(res: Any, r: Any, eq: Any) -> dict[str, Any]:
    """The figures behind a verdict (for --save: study a miss without re-running)."""
    idf = res.identifiability
    figs = idf.get("figures", {})
    oe_err = math.nan
    if "oe_k1" in figs:
        from rollid.model import RollModel
        oe_err = _model_error(RollModel(figs["oe_k1"], figs["oe_k2"], figs["oe_k"]), eq)
    return _jsonable({
        "verdict_reasons": idf.get("reasons", []), "figures": figs,
        "skew": idf.get("preprocessing", {}).get("skew", {}),
        "check_oe_error": oe_err, "reasons": list(r.reasons),
        "model_choice": r.diagnostics.get("model_choice", {}),
        "held_out": {k: v for k, v in r.diagnostics.get("held_out", {}).items()
                     if k != "fold_models"},
        "truth": {"k1": eq.k1, "k2": eq.k2, "k": eq.k},
        "candidate": None if (c := r.diagnostics.get("candidate_in_record_frame")) is None
        else {"k1": c.k1, "k2": c.k2, "k": c.k}})


def _tone_check(res: Any, eq: Any, skew: float) -> dict[str, float] | None:
    """What a single-frequency record says (gain and phase of φ/a_y at its frequency)
    against the truth there: the true model's gain, and its phase minus the skew left in
    the record (the simulated roll rate is late by ``skew``; a compensated delay is
    taken off)."""
    st = res.identifiability.get("figures", {}).get("single_tone")
    if not st:
        return None
    sk = res.identifiability.get("preprocessing", {}).get("skew", {})
    left = skew + (sk.get("delay_s", 0.0) if sk.get("compensated") else 0.0)
    f0 = st["f_Hz"]
    gain, phase = eq.gain_phase(f0)
    true_gain = math.degrees(float(gain)) * 9.80665
    true_phase = float(phase) - 360.0 * f0 * left
    return {"f_Hz": f0, "gain_error": st["gain_deg_per_g"] / true_gain - 1,
            "phase_error_deg": st["phase_deg"] - true_phase}


def run_case(case: dict[str, Any]) -> list[dict[str, Any]]:
    """Simulate one case, identify it, and return one row per method."""
    from rollid.identifiability import best_gradient
    from rollid.identify import analysis_view, identify_record, roll_angle_offline
    from rollid.policy import DEFAULT_POLICY
    from rollid.record import InputError
    from rollid.sim import simulate

    run = simulate(case["vehicle"], case["manoeuvre"], speed_kmh=case["speed_kmh"], fs=100.0,
                   sensor=case["sensor"], seed=case["seed"], ay_target=case["ay_target"],
                   skew=case["skew"])
    rec = run.record if case["reference"] else run.record.replace(roll_angle=None)
    small = run.equivalent
    gt = run.meta.get("ground_truth_fit")
    # The truth: the best linear roll model of this run's noise-free motion (with a
    # nonlinear suspension it differs from the small-signal equivalent, e.g. digressive
    # dampers lower the effective k2 at large roll rates).
    from rollid.model import RollModel
    eq = RollModel(gt["k1"], gt["k2"], gt["k"]) if gt else small
    phi_true = run.table["roll_angle_true"].to_numpy()
    peak = float(np.max(np.abs(phi_true))) or 1.0
    base = {k: case[k] for k in ("index", "vehicle", "manoeuvre", "speed_kmh", "sensor",
                                 "skew", "ay_target", "reference", "seed")}
    t0 = time.perf_counter()
    try:
        res = identify_record(rec, policy=DEFAULT_POLICY.replace(**case.get("policy", {})))
    except InputError as exc:
        return [dict(base, method=m, given="refused", deserved="none", right=True,
                     note=exc.problem,
                     model_error=math.nan, small_signal_error=math.nan, grad_error=math.nan,
                     roll_error_pct=math.nan,
                     seconds=time.perf_counter() - t0) for m in ("rls", "smo", "oe")]
    secs = time.perf_counter() - t0
    gf = best_gradient(analysis_view(res.record))[0]
    grad_err = abs(gf.value / eq.roll_gradient - 1) if math.isfinite(gf.value) else math.inf
    tone = _tone_check(res, eq, case["skew"])
    tone_ok = tone is not None and abs(tone["gain_error"]) <= TONE_GAIN_TOL and \
        abs(tone["phase_error_deg"]) <= TONE_PHASE_TOL_DEG
    # held-out data for "beats the gradient": the same case driven again (another seed,
    # aligned channels); neither the candidate nor the gradient fit has seen it
    held = simulate(case["vehicle"], case["manoeuvre"], speed_kmh=case["speed_kmh"],
                    fs=100.0, sensor=case["sensor"], seed=case["seed"] + HELD_OUT_SEED,
                    ay_target=case["ay_target"], skew=0.0)
    held_phi = held.table["roll_angle_true"].to_numpy()
    e_static_held = _rms(gf.value * held.record.ay - held_phi) if math.isfinite(gf.value) \
        else math.inf
    rows = []
    for name, r in res.methods.items():
        cand = r.diagnostics.get("candidate_in_record_frame")
        m_err = _model_error(cand, eq)
        deserved = "none"
        if case["manoeuvre"] in TONE_MANOEUVRES:
            deserved = "tone"
        elif m_err <= DYN_TOL and cand is not None and cand.is_stable:
            phi_dyn = roll_angle_offline(cand, held.record)[0]
            if _rms(phi_dyn - held_phi) < e_static_held:
                deserved = "dynamic"
        if deserved == "none" and grad_err <= GRAD_TOL:
            deserved = "gradient"
        given = r.model_used if (r.valid or r.model_used == "gradient") else "none"
        if given == "none" and tone is not None:
            given = "tone"
        right = given == deserved or (given in ("refused", "tone") and deserved == "none")
        if deserved == "tone":
            right = given == "tone" and tone_ok
        phi = r.roll_angle_final
        roll_err = (100 * float(np.max(np.abs(phi - phi_true))) / peak
                    if np.all(np.isfinite(phi)) else math.nan)
        used_grad_err = abs(r.gradient / eq.roll_gradient - 1) if math.isfinite(r.gradient) \
            else math.nan
        rows.append(dict(base, method=name, given=given, deserved=deserved, right=right,
                         verdict=res.identifiability.get("identifiable"), tone=tone,
                         detail=_detail(res, r, eq),
                         model_error=m_err if given == "dynamic" else math.nan,
                         small_signal_error=_model_error(cand, small)
                         if given == "dynamic" else math.nan,
                         candidate_error=m_err, grad_error=used_grad_err,
                         roll_error_pct=roll_err, seconds=secs,
                         note="; ".join(r.reasons)[:160]))
    return rows


def confusion(rows: list[dict[str, Any]]) -> tuple[list[str], dict[str, Any]]:
    given_cats = (*VERDICTS, "refused")
    c = Counter((r["deserved"], r["given"]) for r in rows)
    lines = ["| deserved \\ given | " + " | ".join(given_cats) + " | total |",
             "|---|" + "---|" * (len(given_cats) + 1)]
    for d in VERDICTS:
        tot = sum(c[(d, g)] for g in given_cats)
        lines.append(f"| **{d}** | " + " | ".join(str(c[(d, g)]) for g in given_cats)
                     + f" | {tot} |")
    ok = sum(1 for r in rows if r["right"])
    false_dyn = [r for r in rows if r["given"] == "dynamic" and r["model_error"] > FALSE_DYN_TOL]
    multi = [r for r in rows if r["manoeuvre"] not in SINGLE_TONE]
    ok_multi = sum(1 for r in multi if r["right"])
    stats = {"n": len(rows), "right": ok, "share_right": ok / max(1, len(rows)),
             "n_multi": len(multi), "right_multi": ok_multi,
             "false_dynamic": len(false_dyn), "false_dynamic_rows": false_dyn}
    return lines, stats


def per_verdict(rows: list[dict[str, Any]]) -> list[str]:
    lines = ["| given | n | model error % (median / max) | vs small-signal equivalent % | "
             "gradient error % (median / max) | final roll-angle error % of peak "
             "(median / max) |", "|---|---|---|---|---|---|"]

    def mm(vals: list[float]) -> str:
        v = [100 * x if not isinstance(x, str) else x for x in vals if math.isfinite(x)]
        return f"{np.median(v):.2f} / {np.max(v):.2f}" if v else "-"

    for g in (*VERDICTS, "refused"):
        sel = [r for r in rows if r["given"] == g]
        if not sel:
            continue
        roll = [r["roll_error_pct"] / 100 for r in sel]
        lines.append(f"| {g} | {len(sel)} | {mm([r['model_error'] for r in sel])} | "
                     f"{mm([r['small_signal_error'] for r in sel])} | "
                     f"{mm([r['grad_error'] for r in sel])} | {mm(roll)} |")
    return lines


def by_manoeuvre(rows: list[dict[str, Any]]) -> list[str]:
    lines = ["| manoeuvre | n | right | given dynamic / gradient / tone / none | deserved "
             "dynamic / gradient / tone / none |", "|---|---|---|---|---|"]
    for man in MANOEUVRES:
        sel = [r for r in rows if r["manoeuvre"] == man]
        if not sel:
            continue
        g = Counter(r["given"] for r in sel)
        d = Counter(r["deserved"] for r in sel)
        right = sum(r["right"] for r in sel)
        lines.append(f"| {man} | {len(sel)} | {right} | {g['dynamic']} / {g['gradient']} / "
                     f"{g['tone']} / {g['none'] + g['refused']} | {d['dynamic']} / "
                     f"{d['gradient']} / {d['tone']} / {d['none']} |")
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=180, help="number of records (default 180)")
    ap.add_argument("--subset", choices=("report", "calibration", "all", "extra"),
                    default="report",
                    help="which records to evaluate: odd indices (report, default), even "
                         "(calibration, used to choose the thresholds), all, or extra: "
                         "--n more records drawn with another seed, all for calibration "
                         "(never reported)")
    ap.add_argument("--jobs", type=int, default=1, help="worker processes (default 1)")
    ap.add_argument("--write", action="store_true",
                    help="write docs/benchmarks-verdicts.md (default: print only)")
    ap.add_argument("--list", action="store_true", help="print each row as it comes")
    ap.add_argument("--policy", metavar="NAME=VALUE", action="append", default=[],
                    help="run with this Policy threshold changed (repeatable; for studies "
                         "on the calibration half, e.g. --policy max_skew_k2=0.18)")
    ap.add_argument("--save", metavar="PATH", type=Path, default=None,
                    help="also write every row with the figures behind its verdict as JSON "
                         "(to study the misses without re-running)")
    args = ap.parse_args(argv)
    if args.n < 1:
        ap.error("--n must be at least 1")
    changes: dict[str, Any] = {}
    from rollid.policy import DEFAULT_POLICY

    for item in args.policy:
        name, _, value = item.partition("=")
        if not hasattr(DEFAULT_POLICY, name) or not value:
            ap.error(f"--policy {item!r}: expected NAME=VALUE with NAME a Policy field")
        try:
            changes[name] = type(getattr(DEFAULT_POLICY, name))(float(value))
            DEFAULT_POLICY.replace(**changes)
        except (TypeError, ValueError) as exc:
            ap.error(f"--policy {item!r}: {exc}")
    cases = [dict(c, policy=changes)
             for c in grid(args.n, seed=EXTRA_SEED if args.subset == "extra" else 2026)]
    if args.subset == "extra":
        # a configuration (all but the seed) that is also in the report half is left out:
        # a deterministic manoeuvre would drive the same truth again
        def key(c: dict[str, Any]) -> tuple[Any, ...]:
            return tuple(c[k] for k in ("vehicle", "manoeuvre", "speed_kmh", "sensor", "skew",
                                        "ay_target", "reference"))
        report = {key(c) for c in grid(180) if c["index"] % 2 == 1}
        cases = [c for c in cases if key(c) not in report]
    if args.subset in ("report", "calibration"):
        parity = 1 if args.subset == "report" else 0
        cases = [c for c in cases if c["index"] % 2 == parity]
    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = []
    if args.jobs > 1:
        with ProcessPoolExecutor(args.jobs) as ex:
            for rr in ex.map(run_case, cases):
                rows.extend(rr)
    else:
        for c in cases:
            rr = run_case(c)
            rows.extend(rr)
            if args.list:
                for r in rr:
                    print(f"{r['index']:4d} {r['vehicle']:13s} {r['manoeuvre']:13s} "
                          f"{r['sensor']:5s} skew {1e3 * r['skew']:4.0f} ms ref "
                          f"{int(r['reference'])} {r['method']}: given {r['given']:8s} "
                          f"deserved {r['deserved']:8s} cand err "
                          f"{100 * r.get('candidate_error', math.nan):6.1f} % | "
                          f"{r['note'][:110]}", flush=True)
    elapsed = time.perf_counter() - t0
    if args.save is not None:
        # the same atomic replace as a table (a temporary beside it, then os.replace)
        write(argparse.Namespace(write=True, out=args.save),
              json.dumps(_jsonable(rows), indent=1, default=repr))
    conf, st = confusion(rows)
    out = [f"# Verdicts against known truth ({args.subset} subset)", "",
           f"{len(cases)} simulated records, {st['n']} verdicts (one per record and method), "
           "generated by "
           f"`python benchmarks/verdicts.py --n {args.n} --subset {args.subset}"
           + "".join(f" --policy {k}={v}" for k, v in changes.items()) + "` "
           f"({elapsed:.0f} s). Deserved dynamic: the method's model within "
           f"{DYN_TOL:.0%} (k1, k2, k) of the run's ground-truth linear model (least squares on "
           "the noise-free simulated motion) and its roll angle better than the static "
           "gradient model's on held-out data (the same case driven again with another "
           "seed, channels aligned); deserved gradient: the record's "
           f"gradient fit within {GRAD_TOL:.0%}; deserved tone: a_y at one frequency "
           f"({', '.join(TONE_MANOEUVRES)}): right when the result uses no model and no "
           f"gradient and gives the tone's gain and phase within {TONE_GAIN_TOL:.0%} and "
           f"{TONE_PHASE_TOL_DEG:.0f}° of the truth; else none. Given: the method's "
           "`model_used` (tone = none, with the tone's gain and phase; refused = the input "
           "gate refused the record).", "",
           "## Confusion matrix (rows: deserved, columns: given)", "", *conf, "",
           f"- right: {st['right']} of {st['n']} ({st['share_right']:.1%}); target ≥ 95 %",
           f"- right without the single-frequency manoeuvres ({', '.join(SINGLE_TONE)}): "
           f"{st['right_multi']} of {st['n_multi']} "
           f"({st['right_multi'] / max(1, st['n_multi']):.1%})",
           f"- judged dynamic with a model > {FALSE_DYN_TOL:.0%} off: {st['false_dynamic']};"
           " target 0", "", "## Errors per verdict given", "", *per_verdict(rows), "",
           "## Per manoeuvre", "", *by_manoeuvre(rows), ""]
    tones = {r["index"]: r["tone"] for r in rows if r.get("tone")}
    if tones:
        ge = [abs(t["gain_error"]) for t in tones.values()]
        pe = [abs(t["phase_error_deg"]) for t in tones.values()]
        sel = [r for r in rows if r["index"] in tones]
        d = Counter(r["deserved"] for r in sel)
        g = Counter(r["given"] for r in sel)
        out += ["## Single-frequency records: what they can honestly say", "",
                f"{len(tones)} records have a_y at one frequency (the verdict gives the "
                "roll's gain and phase there instead of a model). Against the truth at that "
                "frequency (the ground-truth model's gain, and its phase less the skew left "
                f"in the record): gain error median {100 * np.median(ge):.1f} %, max "
                f"{100 * np.max(ge):.1f} %; phase error median {np.median(pe):.1f}°, max "
                f"{np.max(pe):.1f}°. Their verdicts (per method): deserved dynamic / "
                f"gradient / tone / none {d['dynamic']} / {d['gradient']} / {d['tone']} / "
                f"{d['none']}, given {g['dynamic']} / {g['gradient']} / {g['tone']} / "
                f"{g['none'] + g['refused']}.", ""]
    if st["false_dynamic_rows"]:
        out += ["## Judged dynamic with a model > 5 % off", ""]
        for r in st["false_dynamic_rows"]:
            out.append(f"- #{r['index']} {r['vehicle']} {r['manoeuvre']} {r['sensor']} skew "
                       f"{1e3 * r['skew']:.0f} ms {r['method']}: {100 * r['model_error']:.1f} %")
        out.append("")
    wrong = [r for r in rows if not r["right"]]
    if wrong:
        out += ["## Records not given the verdict they deserve", ""]
        for r in wrong:
            out.append(f"- #{r['index']} {r['vehicle']} {r['manoeuvre']} {r['speed_kmh']:.0f} "
                       f"km/h {r['sensor']} skew {1e3 * r['skew']:.0f} ms ay {r['ay_target']}"
                       f" ref {int(r['reference'])} {r['method']}: given {r['given']}, "
                       f"deserved {r['deserved']} (candidate "
                       f"{100 * r.get('candidate_error', math.nan):.1f} % off)")
        out.append("")
    text = "\n".join(out)
    print(text)
    if args.write:
        write(argparse.Namespace(write=True, out=DOCS / "benchmarks-verdicts.md"), text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
