"""What `rollid identify` cannot go below: the floor under issue 14's end-to-end target.

`rollid identify FILE` on one hour at 1 kHz (3.6 M samples) with the identifiability
check is to reach 2 M samples per CPU-second, i.e. 1.8 s of CPU from process start to the
results written (issue 14, item 6; `benchmarks/batch.py --identify-only` measures it).
This script measures, each in a fresh process and in CPU seconds (user + sys, from
os.wait4), what any such run pays before it has done any analysis:

1. the interpreter's start (`python -c pass`);
2. the declared dependencies that the identify path uses — numpy, pyarrow.parquet,
   scipy.signal (which itself imports scipy.stats, optimize, linalg, special, fft),
   scipy.optimize, numba — and numba's first load of a cached kernel (a trivial one
   from a fresh cache, so that nothing of rollid is in it);
3. in one more fresh process with those already imported: reading the file
   (`rollid.io.read_records`), one pass of each online estimator at the record's rate
   (Method 1 and Method 2 keeping only their final values: the pass every result needs)
   and the 100 Hz analysis view (`identify.analysis_view`), each timed on its own.

Their sum is a lower bound: it leaves out the model check, the offline fit, every
interval, held-out score, bootstrap and settle time, which the results must also hold.
The full run (`--compare`) is timed as `benchmarks/batch.py` does.

Run:  python benchmarks/floor.py [--compare] [--repeat 3] [--write] [--out PATH]
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
from _bench import parser, write

from rollid.io import write_table
from rollid.model import RollModel
from rollid.testing import linear_drive

SRC = str(Path(__file__).resolve().parents[1] / "src")
TARGET_S = 3.6e6 / 2e6

_DEPS = r"""
import sys
import numpy, pyarrow.parquet, scipy.signal, scipy.optimize, scipy.fft  # noqa: F401
import numba
sys.path.insert(0, sys.argv[1])
import floor_kernel
floor_kernel.f(numpy.ones(3))
"""

_KERNEL = "import numba\n\n\n@numba.njit(cache=True)\ndef f(x):\n    return x.sum()\n"

_WORK = r"""
import json, sys, time
import numpy, pyarrow.parquet, scipy.signal, scipy.optimize, scipy.fft, numba  # noqa: F401
from rollid.io import read_records
from rollid.estimators.rls import RecursiveLeastSquares
from rollid.estimators.observer import SlidingModeObserver
from rollid.identify import analysis_view
from rollid.stream import run_chunked
cpu = time.process_time
# numba's own first load is step 2's; the kernels' loads are not analysis: paid here first
tiny = numpy.zeros(64)
run_chunked(RecursiveLeastSquares(1e-3), tiny, tiny)
run_chunked(SlidingModeObserver(1e-3, 1.0), tiny, tiny)
out = {}
t = cpu()
rec = read_records(sys.argv[1])[0]
out["read"] = cpu() - t
t = cpu()
_, state = run_chunked(RecursiveLeastSquares(rec.dt), rec.ay, rec.roll_rate)
out["Method 1 pass"] = cpu() - t
t = cpu()
run_chunked(SlidingModeObserver(rec.dt, 1.0), rec.ay, rec.roll_rate, ("k1", "k2"), last=True)
out["Method 2 pass"] = cpu() - t
t = cpu()
analysis_view(rec)
out["analysis view"] = cpu() - t
print(json.dumps(out))
"""


def child_cpu(args: list[str], env: dict) -> tuple[float, str]:
    """A new process's own CPU seconds (user + sys) and its stdout."""
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        proc = subprocess.Popen(args, env=env, stdout=out, stderr=err)
        _, status, usage = os.wait4(proc.pid, 0)
        if os.waitstatus_to_exitcode(status) != 0:
            err.seek(0)
            raise SystemExit(f"{args[:3]} failed: {err.read().decode(errors='replace')[-400:]}")
        out.seek(0)
        return usage.ru_utime + usage.ru_stime, out.read().decode()


def make_hour(folder: Path) -> Path:
    """benchmarks/batch.py's hour: a linear plant at 1 kHz with sensor noise."""
    d = linear_drive(RollModel(200.0, 12.0, 1.4), fs=1000.0, duration=3600.0, oversample=2)
    rng = np.random.default_rng(1)
    table = pd.DataFrame({"t": d.t, "ay": d.ay + 0.05 * rng.standard_normal(d.t.size),
                          "roll_rate": d.roll_rate + 2e-3 * rng.standard_normal(d.t.size)})
    path = folder / "hour_1kHz.parquet"
    write_table(path, table, {"t": "s", "ay": "m/s^2", "roll_rate": "rad/s"})
    return path


def measure(path: Path, folder: Path, repeat: int) -> dict[str, float]:
    env = {**os.environ, "PYTHONPATH": SRC + os.pathsep + os.environ.get("PYTHONPATH", ""),
           "OPENBLAS_NUM_THREADS": "1"}
    kdir = folder / "kernel"
    kdir.mkdir(exist_ok=True)
    (kdir / "floor_kernel.py").write_text(_KERNEL)
    child_cpu([sys.executable, "-c", _DEPS, str(kdir)], env)       # the cache, written once
    best: dict[str, float] = {}
    for _ in range(repeat):
        row = {"interpreter": child_cpu([sys.executable, "-c", "pass"], env)[0]}
        deps = child_cpu([sys.executable, "-c", _DEPS, str(kdir)], env)[0]
        row["dependencies and numba's first load"] = deps - row["interpreter"]
        _, text = child_cpu([sys.executable, "-c", _WORK, str(path)], env)
        row.update(json.loads(text.strip().splitlines()[-1]))
        for k, v in row.items():
            best[k] = min(best.get(k, v), v)
    return best


def main(argv=None):
    ap = parser(__doc__, "benchmarks-floor.md")
    ap.add_argument("--repeat", type=int, default=3,
                    help="fresh processes per step; the least CPU is kept (default 3)")
    ap.add_argument("--compare", action="store_true",
                    help="also time the full `rollid identify` run (benchmarks/batch.py's)")
    args = ap.parse_args(argv)
    before = f"load {os.getloadavg()[0]:.1f}"
    with tempfile.TemporaryDirectory(prefix="rollid-bench-floor-") as tmp:
        folder = Path(tmp)
        path = make_hour(folder)
        best = measure(path, folder, args.repeat)
        full = None
        if args.compare:
            sys.path.insert(0, str(Path(__file__).resolve().parent))
            from batch import identify_end_to_end

            full = identify_end_to_end(folder)
    floor = sum(best.values())
    rows = ["| step (fresh process, CPU s, least of "
            f"{args.repeat}) | CPU s | share of the 1.8 s target |", "|---|---:|---:|"]
    for k, v in best.items():
        rows.append(f"| {k} | {v:.3f} | {v / TARGET_S:.0%} |")
    rows.append(f"| **floor (sum)** | **{floor:.3f}** | **{floor / TARGET_S:.0%}** |")
    text = ["# The floor under `rollid identify`'s end-to-end speed", "",
            "Written by `python benchmarks/floor.py --write` "
            f"({before} before the run; {os.cpu_count()} cores). "
            "One hour at 1 kHz (3.6 M samples, Parquet); issue 14's target is 2 M samples per "
            f"CPU-second, {TARGET_S:.1f} s for this record.", "", *rows, ""]
    if full is not None:
        text += [f"The full run on the same file (`benchmarks/batch.py`'s measurement, "
                 f"{full['load']}): CPU {full['cpu_s']:.2f} s = "
                 f"{full['cpu_rate'] / 1e6:.2f} M samples per CPU-second.", ""]
    text += ["The floor leaves out everything the results hold beyond one pass per online "
             "method: the model check, the offline fit, the intervals (covariances, "
             "bootstrap bias), the held-out scores and the settle times.", ""]
    print("\n".join(text))
    write(args, "\n".join(text))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
