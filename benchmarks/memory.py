"""Peak memory of reading and identifying long records (issue 13, bounded memory).

Writes a record of HOURS at FS (default 1 h at 1 kHz) as Parquet, MDF4 and CSV, each with
the five channels rollid reads plus EXTRA channels it does not, and measures in a fresh
process each (peak RSS from ``os.wait4``'s ``ru_maxrss``):

- ``read``: ``rollid.io.read_records(file)`` alone (what the readers cost);
- ``identify``: ``rollid identify FILE`` (reader, identifiability check and the three
  methods), with its defaults: a record whose channels exceed
  ``rollid.io.ondisk.DEFAULT_BUDGET`` is read out of core (``docs/architecture.md``).

The signals are a linear roll plant driven by a band-limited random a_y (scipy.lfilter,
cheap to make for hours of data), with sensor noise, so the identification does its full
work.  Targets from the issue: 1 h at 1 kHz <= 600 MB, 10 h <= 2 GB peak RSS.

Run:  python benchmarks/memory.py [--hours 1 10] [--formats parquet mf4 csv] [--write]
"""

from __future__ import annotations

import argparse
import os
import platform
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _bench import parser, write

ROOT = Path(__file__).resolve().parents[1]
TARGET_MB = {1.0: 600.0, 10.0: 2048.0}


def make_table(hours: float, fs: float, extra: int, seed: int = 1):
    import pandas as pd
    import scipy.signal

    n = int(round(hours * 3600 * fs)) + 1
    rng = np.random.default_rng(seed)
    t = np.arange(n) / fs
    # a_y: white noise through a 0.1-2 Hz band-pass, scaled to about 2 m/s^2 RMS
    b, a = scipy.signal.butter(2, [0.1, 2.0], btype="band", fs=fs)
    ay = scipy.signal.lfilter(b, a, rng.standard_normal(n))
    ay *= 2.0 / np.std(ay)
    # roll plant phi'' + k2 phi' + k1 phi = k a_y, discretised (bilinear)
    k1, k2, k = 120.0, 9.0, 1.2
    bd, ad = scipy.signal.bilinear([k], [1.0, k2, k1], fs=fs)
    phi = scipy.signal.lfilter(bd, ad, ay)
    rr = np.gradient(phi, t)
    cols = {"t": t, "ay": ay + 0.02 * rng.standard_normal(n),
            "roll_rate": rr + 0.002 * rng.standard_normal(n), "roll_angle": phi,
            "speed": np.full(n, 20.0)}
    for i in range(extra):
        cols[f"unused_{i}"] = rng.standard_normal(n).astype(np.float32)
    units = {"t": "s", "ay": "m/s^2", "roll_rate": "rad/s", "roll_angle": "rad",
             "speed": "m/s", **{f"unused_{i}": "m/s^2" for i in range(extra)}}
    return pd.DataFrame(cols), units


def _make_files(hours: float, fs: float, extra: int, paths: list[Path]) -> None:
    """Write the record to ``paths`` (by suffix).  Run in a child process: a child's
    ``ru_maxrss`` starts at its parent's RSS at fork time (Linux keeps the high-water mark
    across exec), so the measuring process must never hold the table itself."""
    from rollid.io import write_table

    table, units = make_table(hours, fs, extra)
    for path in paths:
        write_table(path, table, units)


def peak_rss_mb(cmd: list[str], env: dict[str, str]) -> tuple[float, float, int, str, float]:
    """Run ``cmd``; return (peak RSS [MB], wall time [s], exit status, last stderr line,
    CPU time [s] = user + system)."""
    t0 = time.perf_counter()
    with tempfile.TemporaryFile() as err:
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err, env=env)
        _, status, usage = os.wait4(proc.pid, 0)
        proc.returncode = os.waitstatus_to_exitcode(status)
        err.seek(0)
        lines = err.read().decode(errors="replace").strip().splitlines()
    wall = time.perf_counter() - t0
    return (usage.ru_maxrss / 1024.0, wall, proc.returncode, (lines[-1] if lines else ""),
            usage.ru_utime + usage.ru_stime)


def main() -> None:
    ap = parser(__doc__, "benchmarks-memory.md")
    ap.add_argument("--hours", type=float, nargs="+", default=[1.0],
                    help="record lengths [h] (default: 1; the issue also asks for 10)")
    ap.add_argument("--fs", type=float, default=1000.0, help="sample rate [Hz]")
    ap.add_argument("--formats", nargs="+", default=["parquet", "mf4", "csv"],
                    choices=["parquet", "mf4", "csv"], help="file formats to measure")
    ap.add_argument("--extra", type=int, default=5, help="channels rollid does not read")
    ap.add_argument("--no-identify", action="store_true",
                    help="measure the reader only (not `rollid identify`)")
    ap.add_argument("--identify-max-hours", type=float, default=10.0,
                    help="run `rollid identify` only on records up to this long [h]; longer "
                    "ones are measured for the reader alone (default: %(default)s)")
    ap.add_argument("--long-formats", nargs="+", default=["parquet", "mf4", "csv"],
                    choices=["parquet", "mf4", "csv"],
                    help="formats for records longer than --identify-max-hours (writing a "
                    "10 h CSV takes a long time)")
    ap.add_argument("--baseline-s", type=float, default=60.0,
                    help="length [s] of the short Parquet record whose `rollid identify` "
                    "peak is reported as the fixed part (interpreter, libraries, compiled "
                    "kernels; default: %(default)s)")
    ap.add_argument("--dir", type=Path, default=None,
                    help="folder for the generated files (default: a temporary one)")
    ap.add_argument("--make", nargs="+", help=argparse.SUPPRESS)
    ap.add_argument("--make-hours", type=float, help=argparse.SUPPRESS)
    args = ap.parse_args()

    if args.make:
        _make_files(args.make_hours, args.fs, args.extra, [Path(p) for p in args.make])
        return
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT / "src") + os.pathsep + env.get("PYTHONPATH", "")
    rows = []
    with tempfile.TemporaryDirectory(dir=args.dir) as tmp:
        base_path = Path(tmp) / "baseline.parquet"
        subprocess.run([sys.executable, __file__, "--make", str(base_path), "--make-hours",
                        str(args.baseline_s / 3600.0), "--fs", str(args.fs), "--extra",
                        str(args.extra)], check=True, env=env)
        base_mb, _, base_rc, base_err, _ = peak_rss_mb(
            [sys.executable, "-m", "rollid", "identify", str(base_path)], env)
        if base_rc:
            raise SystemExit(f"baseline identify failed: {base_err}")
        print(f"baseline ({args.baseline_s:g} s record): identify {base_mb:.0f} MB", flush=True)
        for hours in args.hours:
            n = int(round(hours * 3600 * args.fs)) + 1
            long_ = hours > args.identify_max_hours
            fmts = args.long_formats if long_ else args.formats
            paths = [Path(tmp) / f"rec_{hours:g}h.{fmt}" for fmt in fmts]
            t0 = time.perf_counter()
            subprocess.run([sys.executable, __file__, "--make", *map(str, paths),
                            "--make-hours", str(hours), "--fs", str(args.fs),
                            "--extra", str(args.extra)], check=True, env=env)
            wrote = time.perf_counter() - t0
            for fmt, path in zip(fmts, paths, strict=True):
                size = path.stat().st_size / 2**20
                read_cmd = [sys.executable, "-c",
                            "import sys; from rollid.io import read_records; "
                            "read_records(sys.argv[1])", str(path)]
                r_mb, r_s, r_rc, r_err, r_cpu = peak_rss_mb(read_cmd, env)
                if args.no_identify or long_:
                    i_mb, i_s, i_rc, i_err, i_cpu = float("nan"), float("nan"), 0, "", \
                        float("nan")
                else:
                    i_mb, i_s, i_rc, i_err, i_cpu = peak_rss_mb(
                        [sys.executable, "-m", "rollid", "identify", str(path)], env)
                rows.append((hours, fmt, n, size, wrote, r_mb, r_cpu, r_rc, i_mb, i_cpu,
                             i_s, i_rc, i_err if i_rc else ""))
                print(f"{hours:g} h {fmt:8s} {size:8.0f} MB file  read {r_mb:7.0f} MB "
                      f"{r_cpu:6.1f} s CPU (rc {r_rc})  identify {i_mb:7.0f} MB {i_cpu:6.1f} s "
                      f"CPU {i_s:6.1f} s wall (rc {i_rc}) {i_err if i_rc else ''}",
                      flush=True)
                path.unlink()

    lines = [
        "# Peak memory: reading and identifying long records",
        "",
        f"`python benchmarks/memory.py {shlex.join(sys.argv[1:])}` on {platform.machine()} "
        f"({os.cpu_count()} cores, Python "
        f"{platform.python_version()}); a fresh process per cell, peak RSS from "
        "`os.wait4` (`ru_maxrss`), started by a process that holds no data (the files are "
        "written by another child: Linux carries a parent's RSS into a child's high-water "
        "mark). Each file holds the 5 channels rollid reads (t, ay, "
        f"roll_rate, roll_angle, speed) and {args.extra} float32 channels it does not, at "
        f"{args.fs:g} Hz. Targets (issue 13): 1 h <= 600 MB, 10 h <= 2 GB. Peak RSS is not "
        "affected by the machine's load; the times are CPU (user + system) of the child, "
        "and the wall times, shared with other work on the machine, are distorted by it.",
        "",
        f"Fixed part: `rollid identify` on a {args.baseline_s:g} s record of the same kind "
        f"peaks at **{base_mb:.0f} MB** (interpreter, numpy/scipy/pyarrow/numba — pandas only "
        "for CSV —, "
        "compiled kernels; the data are negligible). \"record\" below is the five channels "
        "read, as float64 (what `rollid identify` must hold while it works on the record "
        "in memory).",
        "",
        "| record | format | samples | file [MB] | record [MB] | read: peak RSS [MB] "
        "| read CPU [s] | identify: peak RSS [MB] | identify CPU [s] | identify wall [s] "
        "| target [MB] | met |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for (hours, fmt, n, size, _w, r_mb, r_cpu, r_rc, i_mb, i_cpu, i_s, i_rc,
         i_err) in rows:
        target = TARGET_MB.get(hours)
        worst = i_mb if np.isfinite(i_mb) else r_mb
        met = "—" if target is None else ("yes" if worst <= target and not (r_rc or i_rc)
                                          else "no")
        status = "" if not (r_rc or i_rc) else f" (exit {r_rc or i_rc}: {i_err})"
        if not np.isfinite(i_mb):
            met = "reader only"
        lines.append(f"| {hours:g} h | {fmt} | {n:,} | {size:.0f} | {5 * 8 * n / 2**20:.0f} "
                     f"| {r_mb:.0f} | {r_cpu:.1f} | {i_mb:.0f} | {i_cpu:.1f} | "
                     f"{i_s:.1f}{status} | "
                     f"{'—' if target is None else f'{target:.0f}'} | {met} |")
    from rollid.io.ondisk import DEFAULT_BUDGET

    skipped = [h for h in args.hours if h > args.identify_max_hours]
    lines += ["", f"Records whose channels exceed {DEFAULT_BUDGET / 2**20:.0f} MiB "
              "(`rollid.io.ondisk.DEFAULT_BUDGET`) are read out of core: chunk by chunk into "
              "nameless temporary files that the Record maps read-only, their resident "
              "pages given back as the work moves on (docs/architecture.md, \"Records too "
              "big for memory\"); the record column is what they would hold in memory. The "
              "bytes then sit in the kernel's page cache (reclaimable, not the process's "
              "RSS). What remains above the fixed part is each stage's full-length and "
              "analysis-view temporaries (the preprocessed channels, the 100 Hz view, the "
              "fits and covariances on it)."
              + (f" `rollid identify` was not run on the {', '.join(f'{h:g} h' for h in skipped)}"
                 f" record(s) (`--identify-max-hours {args.identify_max_hours:g}`)."
                 if skipped else ""), ""]
    text = "\n".join(lines)
    print()
    print(text)
    write(args, text)


if __name__ == "__main__":
    main()
