"""Latency and throughput of ``rollid live`` (issue 15).

Run: ``python benchmarks/live.py [--repeat N] [--write]``.

The paper's 100 s drive (midsize sedan, 80 km/h, MEMS sensors, logged at 100 Hz) is
written as CAN frames with the example DBC (22 002 frames: ESC_IMU 100 Hz, speed and yaw
rate 50 Hz, roll reference 20 Hz).  Then:

* **per-frame processing time**: :meth:`rollid.live.LiveSession.process` timed around
  each frame (decode, alignment, both methods on a grid sample, the output line at
  10 Hz written as JSON to /dev/null), after a warm-up pass; p50/p99/p99.9/max over all
  frames, over the IMU frames alone (those that step the estimators) and over the frames
  that also produce an output line.  Configurations: both methods, Method 1 alone, and
  both with the online verdict (``--verdict-window 20``).  Target p99 <= 0.2 ms.
* **replay throughput**: ``rollid live --replay drive.blf --fast --jsonl FILE --quiet``
  in-process, frames per second of the loop as its summary reports (log reading
  included, start-up excluded), best of ``--repeat``; and python-can's LogReader alone
  for comparison.  Target >= 50 000 frames/s.

One process, one thread; numbers depend on the machine and on how busy it is — the
table records the load average before and after.
"""

from __future__ import annotations

import io
import json
import os
import platform
import sys
import tempfile
import time
from contextlib import redirect_stderr
from pathlib import Path

import numpy as np
from _bench import parser, write


def _percentiles(ns: np.ndarray) -> dict[str, float]:
    us = ns / 1000.0
    return {"n": int(us.size), "p50": float(np.percentile(us, 50)),
            "p99": float(np.percentile(us, 99)), "p999": float(np.percentile(us, 99.9)),
            "max": float(us.max())}


def _latency(frames, db, roles, settings, sink) -> dict[str, dict[str, float]]:
    from rollid.live.session import LiveSession, jsonl_writer

    def one_pass():
        sess = LiveSession(db, roles, settings, output_rate=10.0, emit=jsonl_writer(sink))
        ns = np.empty(len(frames), dtype=np.int64)
        cpu = np.empty(len(frames), dtype=np.int64)
        grid = np.zeros(len(frames), dtype=bool)
        outp = np.zeros(len(frames), dtype=bool)
        clock, tclock = time.perf_counter_ns, time.thread_time_ns
        for i, m in enumerate(frames):
            n0, l0 = sess.est.n_grid, sess.count.lines
            c0 = tclock()
            t0 = clock()
            sess.process(m)
            ns[i] = clock() - t0
            cpu[i] = tclock() - c0
            grid[i] = sess.est.n_grid != n0
            outp[i] = sess.count.lines != l0
        return ns, cpu, grid, outp

    one_pass()                                   # warm-up: kernels loaded, caches filled
    ns, cpu, grid, outp = one_pass()
    res = {}
    for part, sel in (("all frames", slice(None)), ("IMU frames (grid step)", grid),
                      ("frames with an output line", outp)):
        res[part] = {"wall": _percentiles(ns[sel]), "cpu": _percentiles(cpu[sel])}
    return res


def main() -> None:
    ap = parser(__doc__, "benchmarks-live.md")
    ap.add_argument("--repeat", type=int, default=3, help="replay repetitions (best taken)")
    args = ap.parse_args()

    import can

    from rollid.cli import run as cli_run
    from rollid.io.can import load_dbc, write_can_log
    from rollid.live.dbc import resolve_roles
    from rollid.live.engine import LiveSettings
    from rollid.sim import simulate

    load0 = os.getloadavg()
    tmp = Path(tempfile.mkdtemp(prefix="rollid-bench-live-"))
    sim = simulate("midsize_sedan", "paper", speed_kmh=80, fs=100, sensor="mems", seed=1)
    write_can_log(sim, tmp / "drive.blf")
    write_can_log(sim, tmp / "drive.asc")
    db = load_dbc(tmp / "drive.dbc")
    roles = resolve_roles(db, {}, source="drive.dbc")
    frames = list(can.LogReader(str(tmp / "drive.blf")))

    lat: dict[str, dict[str, dict[str, float]]] = {}
    with open(os.devnull, "w") as sink:
        for name, st in (("both methods", LiveSettings(fs=100.0)),
                         ("Method 1 only", LiveSettings(fs=100.0, methods=("rls",))),
                         ("both + verdict window 20 s",
                          LiveSettings(fs=100.0, verdict_window=20.0))):
            lat[name] = _latency(frames, db, roles, st, sink)
            print(f"latency measured: {name}", file=sys.stderr)

    thr: dict[str, float] = {}
    for suffix in ("blf", "asc"):
        best = best_cpu = 0.0
        for _ in range(args.repeat):
            t0, c0 = time.perf_counter(), time.process_time()
            n = sum(1 for _ in can.LogReader(str(tmp / f"drive.{suffix}")))
            best = max(best, n / (time.perf_counter() - t0))
            best_cpu = max(best_cpu, n / (time.process_time() - c0))
        thr[f"LogReader alone, .{suffix}"] = (best, best_cpu)
        for label, extra in (("both methods", []), ("Method 1 only", ["--method", "rls"])):
            best = best_cpu = 0.0
            for _ in range(args.repeat):
                err = io.StringIO()
                with redirect_stderr(err):
                    code = cli_run(["live", "--replay", str(tmp / f"drive.{suffix}"), "--dbc",
                                    str(tmp / "drive.dbc"), "--jsonl", str(tmp / "o.jsonl"),
                                    "--fast", "--quiet", *extra])
                if code != 0:
                    raise SystemExit(f"rollid live failed: {err.getvalue()}")
                summ = err.getvalue().splitlines()
                line = next(x for x in summ if "frames/s" in x)
                fps = float(line.split("(")[1].split(" frames/s")[0])
                fpc = float(line.split("; ")[1].split(" per CPU")[0])
                best = max(best, fps)
                best_cpu = max(best_cpu, fpc)
            thr[f"rollid live --fast, .{suffix}, {label}"] = (best, best_cpu)
    last = json.loads((tmp / "o.jsonl").read_text().splitlines()[-1])
    load1 = os.getloadavg()

    rows = ["| configuration | frames | CPU p50 [µs] | CPU p99 [µs] | CPU p99.9 [µs] | "
            "CPU max [µs] | wall p50 [µs] | wall p99 [µs] | wall max [µs] |",
            "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for name, parts in lat.items():
        for part, pw in parts.items():
            c, w = pw["cpu"], pw["wall"]
            rows.append(f"| {name}: {part} | {c['n']} | {c['p50']:.1f} | {c['p99']:.1f} | "
                        f"{c['p999']:.1f} | {c['max']:.0f} | {w['p50']:.1f} | {w['p99']:.1f} "
                        f"| {w['max']:.0f} |")
    trows = ["| replay | frames per CPU second | frames per wall second |", "|---|---:|---:|"]
    trows += [f"| {k} | {c:,.0f} | {w:,.0f} |" for k, (w, c) in thr.items()]
    ok_lat = {n: lat[n]["all frames"]["cpu"]["p99"] <= 200.0 for n in lat}
    ok_lat_w = {n: lat[n]["all frames"]["wall"]["p99"] <= 200.0 for n in lat}
    key = "rollid live --fast, .blf, both methods"
    ok_thr, ok_thr_w = thr[key][1] >= 50_000, thr[key][0] >= 50_000
    text = "\n".join([
        "# `rollid live`: latency and throughput",
        "",
        "Written by `python benchmarks/live.py --write`; see the script's docstring for what "
        "is timed.",
        f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}; load average {load0[0]:.1f} before, "
        f"{load1[0]:.1f} after (other jobs were running: the numbers are upper bounds for "
        "an idle core).",
        "",
        "Drive: the paper's 100 s at 80 km/h, MEMS sensors, 22 002 frames "
        "(`rollid simulate --out drive.blf`).",
        "",
        "## Processing time per frame (target p99 <= 200 µs, both methods)",
        "",
        *rows,
        "",
        "CPU: the thread's own CPU time around each frame (`time.thread_time_ns`), what a "
        "core of its own would take; wall: `time.perf_counter_ns`, which on a busy machine "
        "also counts the time other processes held the core.",
        "",
        "Target p99 <= 200 µs (all frames): "
        + "; ".join(f"{n}: CPU {'met' if ok_lat[n] else 'NOT met'}, wall "
                    f"{'met' if ok_lat_w[n] else 'NOT met'}" for n in lat) + ".",
        "",
        "## Replay throughput (target >= 50 000 frames/s with --fast)",
        "",
        *trows,
        "",
        "Frames per CPU second: frames / `time.process_time()` of the loop (what the summary "
        "of `rollid live` prints); per wall second: frames / elapsed time.",
        "",
        f"Target >= 50 000 frames/s (BLF, both methods): per CPU second "
        f"{'met' if ok_thr else 'NOT met'}, per wall second "
        f"{'met' if ok_thr_w else 'NOT met'} on this run.",
        "",
        f"Final Method 1 estimate of the replay: k1 = {last['rls']['k1']:.5g} 1/s², "
        f"k2 = {last['rls']['k2']:.4g} 1/s, k = {last['rls']['k']:.4g} rad/m.",
        "",
    ])
    print(text)
    write(args, text)


if __name__ == "__main__":
    main()
