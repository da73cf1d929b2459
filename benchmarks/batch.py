"""Speed of fleet runs: `rollid batch` with 1 and 2 workers, the per-file overhead, and
`rollid identify` end to end on one hour of 1 kHz Parquet.

1. N simulated drives (rollid.sim: three built-in cars, several manoeuvres and seeds,
   30 s at 100 Hz with the MEMS sensor model, Parquet) through `rollid.batch.run_batch` on
   a LocalCluster of 1 and of 2 worker processes. Workers are started and warmed (one task
   each) before the clock starts; cluster start and the first task per worker (imports,
   numba kernels loaded from the cache=True disk cache) are reported separately.
   Target: 2 workers >= 1.7x the throughput of 1 worker on a 2-core machine.
2. Per-file overhead: wall time x workers minus the compute time inside the tasks
   (`elapsed_s`, measured in map_file), per file: scheduling, transfer of the rows,
   collecting them. Target < 50 ms.
3. `python -m rollid identify FILE.parquet --json OUT` as a new process (start to results
   written) on one hour at 1 kHz (3.6 M samples) with the identifiability check, in
   samples per second of wall time and of the process's own CPU time (user + sys, from
   os.wait4). Target 2 M samples/s on one core. Then the same steps (imports, read, each
   stage of identify_record, scores, JSON) timed one by one in a second process: where
   the CPU time goes. `--identify-only` runs this part alone. rollid is byte-compiled
   first (as `pip install` does), so that no process pays for compiling its sources.

The machine is shared: the load average before each part is printed with it.

Run:  python benchmarks/batch.py [--drives 100] [--write] [--out PATH]
"""

from __future__ import annotations

import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd
from _bench import parser, write

from rollid import batch
from rollid.io import write_table
from rollid.model import RollModel
from rollid.testing import linear_drive

CARS = ("midsize_sedan", "suv", "compact_car")
MANOEUVRES = ("paper", "sine", "random", "step")


def load() -> str:
    return f"load {os.getloadavg()[0]:.1f}"


def make_drives(folder: Path, n: int, duration: float) -> list[Path]:
    from rollid.sim import list_vehicles, simulate

    cars = [c for c in CARS if c in list_vehicles()] or list_vehicles()[:1]
    paths = []
    for i in range(n):
        run = simulate(cars[i % len(cars)], MANOEUVRES[i % len(MANOEUVRES)], speed_kmh=80.0,
                       fs=100.0, sensor="mems", seed=i, duration=duration)
        p = folder / f"drive_{i:03d}.parquet"
        run.write(p)
        paths.append(p)
    return paths


def timed_batch(paths: list[Path], workers: int) -> dict:
    t0 = time.perf_counter()
    with batch.open_client(workers=workers) as client:
        t_start = time.perf_counter() - t0
        # first task on every worker: imports and the numba kernels from their disk cache
        warm = [client.submit(batch.map_file, str(paths[i]), pure=False, workers=[w])
                for i, w in enumerate(client.scheduler_info()["workers"])]
        cold = [f.result()["elapsed_s"].iloc[0] for f in warm]
        t_warm = time.perf_counter() - t0 - t_start
        t1 = time.perf_counter()
        table, summary = batch.run_batch(paths, {}, client=client)
        wall = time.perf_counter() - t1
    per_file = table.groupby("file")["elapsed_s"].first()
    return {"workers": workers, "start_s": t_start, "warm_s": t_warm, "cold_task_s": cold,
            "wall_s": wall, "files": summary.files, "ok": summary.ok,
            "failed": summary.failed, "compute_s": float(per_file.sum()),
            "median_task_s": float(per_file.median()), "samples": summary.samples,
            "overhead_ms": 1e3 * (wall * workers - float(per_file.sum())) / summary.files}


def identify_end_to_end(folder: Path) -> dict:
    truth = RollModel(200.0, 12.0, 1.4)
    d = linear_drive(truth, fs=1000.0, duration=3600.0, oversample=2)
    rng = np.random.default_rng(1)
    table = pd.DataFrame({"t": d.t, "ay": d.ay + 0.05 * rng.standard_normal(d.t.size),
                          "roll_rate": d.roll_rate + 2e-3 * rng.standard_normal(d.t.size)})
    path = folder / "hour_1kHz.parquet"
    write_table(path, table, {"t": "s", "ay": "m/s^2", "roll_rate": "rad/s"})
    n = len(table)
    del table, d
    out = folder / "hour.json"
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1] / "src")
           + os.pathsep + os.environ.get("PYTHONPATH", "")}
    compile_package(env)
    before = load()
    t0 = time.perf_counter()
    with tempfile.TemporaryFile() as err:
        proc = subprocess.Popen([sys.executable, "-m", "rollid", "identify", str(path),
                                 "--json", str(out)], env=env, stdout=subprocess.DEVNULL,
                                stderr=err)
        # the child's own CPU time (user + sys): on a shared machine wall time also counts
        # the other processes' turns
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        rc = os.waitstatus_to_exitcode(status)
        err.seek(0)
        tail = err.read().decode(errors="replace")[-500:]
    if rc != 0 or not out.exists():
        raise SystemExit(f"rollid identify failed ({rc}): {tail}")
    cpu = usage.ru_utime + usage.ru_stime
    stages = identify_stages(path, folder / "hour-stages.json", env)
    return {"samples": n, "wall_s": wall, "rate": n / wall, "cpu_s": cpu,
            "cpu_rate": n / cpu, "load": before, "stages": stages}


#: The CLI's steps, one after the other in a fresh process, each timed in CPU seconds:
#: the same calls `rollid identify FILE --json OUT` makes (cli/identify.py), so the stages
#: add up to about the end-to-end CPU time above.
_STAGES = r"""
import json, sys, time
cpu = time.process_time
c = cpu()
import rollid.cli
rollid.cli._tune_malloc()   # as rollid.cli.main does
import rollid.cli.identify  # noqa: F401  (what `python -m rollid identify` imports)
from rollid.identify import identify_record
from rollid.io import read_records, results_dict, results_document
from rollid.io.safe_write import write_text
out = {"imports": cpu() - c}
c = cpu()
rec, = read_records(sys.argv[1])
out["read"] = cpu() - c
marks = []
ident = identify_record(rec, progress=lambda name: marks.append((name, cpu())))
marks.append(("end", cpu()))
for (name, a), (_, b) in zip(marks[:-1], marks[1:]):
    out["identify: " + name] = b - a
c = cpu()
data = results_dict(ident)
out["results (scores)"] = cpu() - c
c = cpu()
write_text(sys.argv[2], json.dumps(results_document([data]), indent=2, allow_nan=False))
out["JSON written"] = cpu() - c
print(json.dumps(out))
"""


def compile_package(env: dict) -> None:
    """Byte-compile the rollid that ``env`` imports, in place (``__pycache__``), as
    ``pip install`` does.  A source tree run with PYTHONDONTWRITEBYTECODE set (this
    machine's environment) would compile its ~40 modules afresh in every process: 0.06 s
    CPU of the imports (measured on 1 h at 1 kHz) that an installed rollid never pays."""
    import compileall

    where = subprocess.run(
        [sys.executable, "-c", "import importlib.util as u; "
         "print(u.find_spec('rollid').submodule_search_locations[0])"],
        env=env, capture_output=True, text=True, check=True).stdout.strip()
    compileall.compile_dir(where, quiet=1)


def identify_stages(path: Path, out: Path, env: dict) -> dict[str, float]:
    """CPU seconds per step of `rollid identify` (imports, read, each stage of
    identify_record, the results' scores, the JSON) in a fresh process (rollid
    byte-compiled first: :func:`compile_package`)."""
    compile_package(env)
    res = subprocess.run([sys.executable, "-c", _STAGES, str(path), str(out)], env=env,
                         capture_output=True, text=True, check=False)
    if res.returncode != 0:
        raise SystemExit(f"stage timing failed: {res.stderr[-500:]}")
    import json

    return json.loads(res.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = parser(__doc__, "benchmarks-batch.md")
    ap.add_argument("--drives", type=int, default=100, help="simulated drives (default 100)")
    ap.add_argument("--duration", type=float, default=30.0,
                    help="length of each drive [s] (default 30)")
    ap.add_argument("--skip-identify", action="store_true",
                    help="leave out the 1 h / 1 kHz identify run")
    ap.add_argument("--identify-only", action="store_true",
                    help="run only the 1 h / 1 kHz identify measurement (print, no table)")
    args = ap.parse_args(argv)
    if args.identify_only:
        with tempfile.TemporaryDirectory(prefix="rollid-bench-identify-") as tmp:
            e2e = identify_end_to_end(Path(tmp))
        print(f"identify 1 h at 1 kHz, new process to JSON written: wall {e2e['wall_s']:.2f} s"
              f" ({e2e['rate'] / 1e6:.3f} M samples/s), CPU user+sys {e2e['cpu_s']:.2f} s "
              f"({e2e['cpu_rate'] / 1e6:.3f} M samples per CPU-second; target 2.0), "
              f"{e2e['load']}")
        print("\n".join(_stage_lines(e2e["stages"])))
        return 0
    with tempfile.TemporaryDirectory(prefix="rollid-bench-batch-") as tmp:
        folder = Path(tmp)
        print(f"simulating {args.drives} drives of {args.duration:g} s ...", flush=True)
        paths = make_drives(folder, args.drives, args.duration)
        runs = []
        for w in (1, 2):
            lw = load()
            r = timed_batch(paths, w)
            r["load"] = lw
            runs.append(r)
            print(f"{w} worker(s): {r['wall_s']:.2f} s for {r['files']} files "
                  f"({r['files'] / r['wall_s']:.2f} files/s), overhead "
                  f"{r['overhead_ms']:.1f} ms/file, {lw}", flush=True)
        e2e = None if args.skip_identify else identify_end_to_end(folder)
        if e2e:
            print(f"identify 1 h at 1 kHz: {e2e['wall_s']:.2f} s, "
                  f"{e2e['rate'] / 1e6:.3f} M samples/s, CPU {e2e['cpu_s']:.2f} s "
                  f"({e2e['cpu_rate'] / 1e6:.3f} M samples per CPU-second), {e2e['load']}",
                  flush=True)
    one, two = runs
    speedup = one["wall_s"] / two["wall_s"]
    rows = ["| workers | files (ok/failed) | wall s | files/s | samples/s | compute in tasks s "
            "| median task ms | overhead ms/file | cluster start s | first task per worker s "
            "| load before |", "|---:|---|---:|---:|---:|---:|---:|---:|---:|---|---|"]
    for r in runs:
        rows.append(
            f"| {r['workers']} | {r['files']} ({r['ok']}/{r['failed']}) | {r['wall_s']:.2f} | "
            f"{r['files'] / r['wall_s']:.2f} | {r['samples'] / r['wall_s']:,.0f} | "
            f"{r['compute_s']:.2f} | {1e3 * r['median_task_s']:.0f} | {r['overhead_ms']:.1f} | "
            f"{r['start_s']:.1f} | {', '.join(f'{c:.2f}' for c in r['cold_task_s'])} | "
            f"{r['load']} |")
    verdict_speed = "met" if speedup >= 1.7 else "NOT met"
    verdict_over = ("met" if max(r["overhead_ms"] for r in runs) < 50 else "NOT met")
    overheads = ", ".join(f"{r['overhead_ms']:.1f}" for r in runs)
    lines = [
        "# Batch benchmark", "",
        f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}; shared with other work (load average before "
        "each run in the table). Generated by `python benchmarks/batch.py --write`.", "",
        f"## `rollid batch` on {args.drives} simulated drives", "",
        f"Drives from `rollid.sim` ({', '.join(CARS)}; {', '.join(MANOEUVRES)}), "
        f"{args.duration:g} s at 100 Hz, MEMS sensor, Parquet; the default methods (rls, smo, "
        "oe) with the identifiability check. Cluster start and the first task per worker are "
        "outside the wall time.", "", *rows, "",
        f"- speed-up 2 vs 1 worker: **{speedup:.2f}×** (target ≥ 1.7×: {verdict_speed})",
        f"- per-file overhead (wall × workers − compute in tasks, per file): "
        f"{overheads} ms (target < 50 ms: "
        f"{verdict_over})",
        "- the first task on a fresh worker pays the imports and loads the numba kernels "
        "from their `cache=True` disk cache (once per worker process); later tasks take the "
        f"median task time ({1e3 * statistics.median([r['median_task_s'] for r in runs]):.0f}"
        " ms)", ""]
    if e2e:
        lines += [
            "## `rollid identify` end to end, 1 h at 1 kHz", "",
            "`python -m rollid identify hour.parquet --json out.json` in a new process "
            "(start to results written), 3.6 M samples (linear plant, noisy a_y and roll "
            "rate), the default methods with the identifiability check, one core.", "",
            "| samples | wall s | M samples/s (wall) | CPU s (user+sys) | M samples per "
            "CPU-second | target M samples/s | load before |",
            "|---:|---:|---:|---:|---:|---:|---|",
            f"| {e2e['samples']} | {e2e['wall_s']:.2f} | {e2e['rate'] / 1e6:.3f} | "
            f"{e2e['cpu_s']:.2f} | {e2e['cpu_rate'] / 1e6:.3f} | 2.0 | {e2e['load']} |", "",
            f"Target ≥ 2 M samples/s on one core (judged by CPU time): "
            f"{'met' if e2e['cpu_rate'] >= 2e6 else 'NOT met'}.", "",
            "Where the CPU time goes: the same steps in a second fresh process, each timed "
            "(CPU s; `identify:` rows are the stages of `identify_record`, named by its "
            "progress callback; the run's own numba kernels come from the disk cache).", "",
            *_stage_lines(e2e["stages"]), ""]
    text = "\n".join(lines)
    print("\n" + text)
    write(args, text)


def _stage_lines(stages: dict[str, float]) -> list[str]:
    total = sum(stages.values())
    rows = ["| step | CPU s | share |", "|---|---:|---:|"]
    rows += [f"| {k} | {v:.2f} | {v / total:.0%} |" for k, v in stages.items()]
    rows.append(f"| total | {total:.2f} | 100% |")
    return rows


if __name__ == "__main__":
    sys.exit(main())
