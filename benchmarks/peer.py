"""Method 3 (`oe`) against a plain output-error least-squares peer, side by side.

The peer is what anyone would write in a few dozen lines: `scipy.optimize.least_squares`
on (k1, k2, k, roll-rate bias), finite-difference Jacobian, the roll rate simulated from
a_y with `RollModel.simulate` (exact first-order hold) over the whole record at its own
rate, started in steady state at the first sample, from a typical car.  `oe` is
`rollid.estimators.oe.OutputError()` with its defaults (decimated view ≤ 200 Hz,
sensitivity-equation Jacobian, input pre-filter, fitted initial state and bias, start
from a grid by variable projection).  Both run on the same records, in the same
process, one after the other; times are CPU seconds (`time.process_time`) of the fit
alone, the best of three.

Records: the linear plant of `rollid.testing` (simulated 10× finer than sampled; truth
exact) clean and with white sensor noise, and the built-in nonlinear simulator
(`rollid.sim`: three cars × three dynamic manoeuvres × ideal/MEMS sensors, 100 Hz).
For the simulator the reference ("ceiling") is the best linear model in the
output-error sense: the peer fitted to the simulator's noise-free internal truth at its
1 kHz integration step (interpolation error 10⁻⁵); the deviations of both fits from the
small-signal equivalent model are shown too (the nonlinear car is not that linear
model: digressive dampers, load transfer).  `max e_φ` is the roll angle of each model
simulated from the measured a_y over the whole record against the reference roll angle
(the ceiling's column: the ceiling model, same simulation).
The last table is the speed case of issue 11: `identify_record(methods=("oe",))` on 100 s
of 1 kHz (check included), and the fits alone.

Run:  python benchmarks/peer.py [--write] [--quick]
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np
import scipy.optimize
from _bench import write

from rollid.estimators.oe import OutputError
from rollid.estimators.rls import DEFAULT_PRIOR
from rollid.identify import identify_record, roll_angle_offline
from rollid.model import RollModel
from rollid.record import Record
from rollid.sim import list_vehicles, simulate
from rollid.testing import linear_drive

OUT = Path(__file__).resolve().parent.parent / "docs" / "benchmarks-peer.md"


def peer_fit(ay: np.ndarray, rr: np.ndarray, dt: float) -> RollModel:
    """The plain output-error fit: finite differences, whole record, full rate."""
    def resid(p: np.ndarray) -> np.ndarray:
        m = RollModel(*p[:3])
        x0 = (m.roll_gradient * ay[0], rr[0]) if m.k1 else (0.0, rr[0])
        return m.simulate(ay, dt, x0)[1] + p[3] - rr

    p0 = np.array([DEFAULT_PRIOR.k1, DEFAULT_PRIOR.k2, DEFAULT_PRIOR.k, 0.0])
    res = scipy.optimize.least_squares(resid, p0, x_scale="jac")
    return RollModel(*res.x[:3])


def oe_fit(ay: np.ndarray, rr: np.ndarray, dt: float) -> RollModel:
    return OutputError().fit(ay, rr, dt).model


def timed(fn, *args, repeat: int = 3):
    best, out = math.inf, None
    for _ in range(repeat):
        t0 = time.process_time()
        out = fn(*args)
        best = min(best, time.process_time() - t0)
    return out, best


def pct(m: RollModel, ref: RollModel) -> str:
    return " / ".join(f"{100 * (getattr(m, a) / getattr(ref, a) - 1):+.3f}"
                      for a in ("k1", "k2", "k"))


def max_e_phi(m: RollModel, rec: Record) -> float:
    if rec.roll_angle is None or not m.is_stable:
        return math.nan
    phi, _ = roll_angle_offline(m, rec)
    return math.degrees(float(np.max(np.abs(phi - rec.roll_angle))))


def records(quick: bool, seed: int = 1, noisy_only: bool = False):
    """The records; ``seed`` is the simulator's (manoeuvre and sensor noise) and, + 6, the
    linear plant's noise seed (7 for the first table)."""
    plants = [RollModel(120.0, 7.5, 0.95), RollModel(200.0, 12.0, 1.4),
              RollModel(60.0, 6.0, 0.45)]
    for m in plants[:1] if quick else plants:
        d = linear_drive(m, fs=100.0, duration=100.0)
        for noise in ("noisy",) if noisy_only else ("clean", "noisy"):
            rr, ay = d.roll_rate, d.ay
            if noise == "noisy":
                rng = np.random.default_rng(seed + 6)
                rr = rr + math.radians(0.1) * rng.standard_normal(rr.size)
                ay = ay + 0.02 * rng.standard_normal(ay.size)
            rec = Record(t=d.t, ay=ay, roll_rate=rr, roll_angle=d.roll_angle,
                         source="linear")
            yield (f"linear f_n {m.natural_frequency_hz:.2f} Hz, {noise}", rec, m, None)
    cars = list_vehicles()[:1] if quick else list_vehicles()
    mans = ("paper",) if quick else ("paper", "random", "pseudo_random")
    for car in cars:
        for man in mans:
            for sensor in ("ideal", "mems"):
                run = simulate(vehicle=car, manoeuvre=man, speed_kmh=80.0, fs=100.0,
                               sensor=sensor, seed=seed)
                yield (f"{car} {man} {sensor}", run.record, ceiling_of(run), run.equivalent)


_CEILINGS: dict[tuple, RollModel] = {}


def ceiling_of(run) -> RollModel:
    """The best linear model in the output-error sense: the plain fit on the simulator's
    noise-free internal truth at its 1 kHz step (where the FOH's interpolation error is
    10⁻⁵); the same for every sensor preset of one car and manoeuvre."""
    key = (str(run.meta["vehicle"]), str(run.meta["manoeuvre"]), run.meta.get("seed"))
    if key not in _CEILINGS:
        tr = run.internal
        dt = float(tr["t"][1] - tr["t"][0])
        _CEILINGS[key] = peer_fit(tr["ay_true"], tr["roll_rate_true"], dt)
    return _CEILINGS[key]


SEEDS = (1, 2, 3, 4, 5)
SEEDS_DOC = (
    "One seed is one noise realisation: a sensor's noise moves both fits alike (on the "
    "MEMS drives by about −0.05 %, the same for both), and the peer's own bias (its "
    "first-order hold, +0.03 to +0.2 %, plain on the noise-free rows) can cancel it by "
    "chance. So the comparison is made over five seeds (simulator seeds 1–5: manoeuvre and "
    "noise; linear plant: noise seeds 7–11), as the RMS of each parameter's error over the "
    "seeds, on every record that has noise or a random manoeuvre (a clean linear record "
    "is the same for every seed).")


def seeds_table(quick: bool) -> tuple[list[str], str]:
    """RMS error over SEEDS per record and parameter, peer against oe."""
    errs: dict[str, list[tuple[list[float], list[float]]]] = {}
    for seed in SEEDS:
        for name, rec, ref, _ in records(quick, seed=seed, noisy_only=True):
            mp = peer_fit(rec.ay, rec.roll_rate, rec.dt)
            mo = oe_fit(rec.ay, rec.roll_rate, rec.dt)
            errs.setdefault(name, []).append(
                ([100 * (getattr(mp, a) / getattr(ref, a) - 1) for a in ("k1", "k2", "k")],
                 [100 * (getattr(mo, a) / getattr(ref, a) - 1) for a in ("k1", "k2", "k")]))
    rows = [f"| record (over seeds {SEEDS[0]}–{SEEDS[-1]}) | peer RMS e_k1/e_k2/e_k % | "
            "oe RMS e_k1/e_k2/e_k % |", "|---|---|---|"]
    worse = []
    for name, pairs in errs.items():
        p = np.sqrt(np.mean(np.square([a for a, _ in pairs]), axis=0))
        o = np.sqrt(np.mean(np.square([b for _, b in pairs]), axis=0))
        if np.any(o > p + 0.01):
            worse.append(name)
        rows.append(f"| {name} | {' / '.join(f'{x:.3f}' for x in p)} | "
                    f"{' / '.join(f'{x:.3f}' for x in o)} |")
    verdict = (f"Over the seeds: oe's RMS error above the peer's by more than 0.01 % on some "
               f"parameter on {len(worse)} of {len(errs)} records"
               f"{': ' + ', '.join(worse) if worse else ''}.")
    return rows, verdict


def speed_table(quick: bool) -> list[str]:
    run = simulate(vehicle="midsize_sedan", manoeuvre="paper", speed_kmh=80.0, fs=1000.0,
                   sensor="mems", seed=1)
    rec = run.record
    identify_record(rec, methods=("oe",))        # compile and warm the caches
    rows = ["| 100 s at 1 kHz (midsize sedan, paper, mems) | CPU s (best of 3) |", "|---|---|"]
    _, t_id = timed(lambda: identify_record(rec, methods=("oe",)))
    _, t_chk = timed(lambda: identify_record(rec, methods=("oe",), check=False))
    _, t_fit = timed(lambda: OutputError().fit(rec.ay, rec.roll_rate, rec.dt))
    rows += [f"| `identify_record(methods=(\"oe\",))`, identifiability check included | "
             f"{t_id:.3f} |",
             f"| `identify_record(methods=(\"oe\",), check=False)` (fit, fold check, roll angle) "
             f"| {t_chk:.3f} |",
             f"| `OutputError().fit` alone (decimation included) | {t_fit:.3f} |"]
    if not quick:
        _, t_peer = timed(peer_fit, rec.ay, rec.roll_rate, rec.dt, repeat=1)
        rows.append(f"| peer fit at 1 kHz (once) | {t_peer:.3f} |")
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help=f"write {OUT.name} into docs/")
    ap.add_argument("--quick", action="store_true", help="one plant and one car only")
    ap.add_argument("--out", type=Path, default=OUT, help="where --write writes")
    args = ap.parse_args(argv)
    warm = linear_drive(RollModel(120.0, 7.5, 0.95), fs=100.0, duration=20.0)
    oe_fit(warm.ay, warm.roll_rate, 0.01)                                   # compile
    head = ["| record | peer e_k1/e_k2/e_k % | oe e_k1/e_k2/e_k % | peer CPU s | oe CPU s | "
            "max e_φ deg peer / oe / ceiling | vs equivalent % peer; oe |",
            "|---|---|---|---|---|---|---|"]
    lines = list(head)
    print("\n".join(head), flush=True)
    worse = []
    for name, rec, ref, equiv in records(args.quick):
        mp, tp = timed(peer_fit, rec.ay, rec.roll_rate, rec.dt)
        mo, to = timed(oe_fit, rec.ay, rec.roll_rate, rec.dt)
        ep = [abs(getattr(mp, a) / getattr(ref, a) - 1) for a in ("k1", "k2", "k")]
        eo = [abs(getattr(mo, a) / getattr(ref, a) - 1) for a in ("k1", "k2", "k")]
        if any(o > p + 1e-4 for o, p in zip(eo, ep, strict=True)):
            worse.append(name)
        lines.append(
            f"| {name} | {pct(mp, ref)} | {pct(mo, ref)} | {tp:.3f} | {to:.3f} | "
            f"{max_e_phi(mp, rec):.4f} / {max_e_phi(mo, rec):.4f} / {max_e_phi(ref, rec):.4f} | "
            f"{pct(mp, equiv) + '; ' + pct(mo, equiv) if equiv is not None else '-'} |")
        print(lines[-1], flush=True)
    summary = (f"Seed 1 alone: oe worse than the peer by more than 0.01 % on some parameter "
               f"on {len(worse)} of {len(lines) - 2} records"
               f"{': ' + ', '.join(worse) if worse else ''}.")
    print(summary)
    seeds, verdict = seeds_table(args.quick)
    print("\n".join(seeds))
    print(verdict)
    speed = speed_table(args.quick)
    print("\n".join(speed))
    if args.write:
        text = ("# `oe` against a plain output-error peer\n\nGenerated by "
                "`python benchmarks/peer.py --write`.\n\n" + __doc__.split("\n\n", 1)[1]
                .rsplit("\n\nRun:", 1)[0] + "\n\nErrors against the reference (linear: the "
                "plant; simulator: the ground-truth fit).\n\n" + "\n".join(lines) + "\n\n"
                + summary + "\n\n" + SEEDS_DOC + "\n\n" + "\n".join(seeds) + "\n\n"
                + verdict + "\n\n" + "\n".join(speed) + "\n")
        write(args, text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
