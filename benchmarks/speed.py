"""Speed of the recursions and of the whole identification, in one run.

Samples per second (best of several repeats, one core) of: the bare
4-parameter RLS update (eq. 18, compiled), the whole Method-1 chain, the
observer, the implicit Levant differentiator, ``identify`` on a 100 s record
at 1 kHz (in CPU seconds: the two online methods, all three methods without and
with the identifiability check, Method 3 alone), a plain-Python
loop of the same RLS with numpy 4×4 operations, and padasip's ``FilterRLS`` on
the same 4-parameter regression.

Run:  python benchmarks/speed.py [--write] [--out PATH]
"""

from __future__ import annotations

import os
import platform
import sys
import time

import numba as nb
import numpy as np
from _bench import parser, write

from rollid import RollModel
from rollid.estimators.differentiators import LevantDifferentiator
from rollid.estimators.observer import SlidingModeObserver
from rollid.estimators.rls import RecursiveLeastSquares
from rollid.identify import identify
from rollid.testing import linear_drive

TRUTH = RollModel(200.0, 12.0, 1.4)


def best(fn, repeats=5):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def best_cpu(fn, repeats=3):
    """Least CPU time (this process, all threads) over ``repeats`` runs."""
    times = []
    for _ in range(repeats):
        t0 = time.process_time()
        fn()
        times.append(time.process_time() - t0)
    return min(times)


def regression(n, seed=0):
    rng = np.random.default_rng(seed)
    psi = rng.standard_normal((n, 4))
    theta = np.array([-1.8, 0.9, 0.3, 0.2])
    y = psi @ theta + 0.01 * rng.standard_normal(n)
    return psi, y


def python_rls(psi, y, lam=0.999):
    theta = np.zeros(4)
    P = 1e3 * np.eye(4)
    for i in range(y.size):
        x = psi[i]
        px = P @ x
        g = px / (lam + x @ px)
        theta = theta + g * (y[i] - x @ theta)
        P = (P - np.outer(g, px)) / lam
    return theta


@nb.njit(cache=False)
def rls_update_bare(psi, y, theta, P, lam):
    """The textbook 4-parameter RLS update (eq. 18) over the rows of ``psi``.

    θ and the symmetric P live in scalars for the whole loop (ten unique entries
    of P), so each step is one dependent chain of about 60 flops. It lives here,
    not in the package: it only measures what the recursion alone costs (the production
    kernel, tested against weighted least squares, does more per sample). Returns (θ, P)
    as new arrays.
    """
    t0, t1, t2, t3 = theta[0], theta[1], theta[2], theta[3]
    p00, p01, p02, p03 = P[0, 0], P[0, 1], P[0, 2], P[0, 3]
    p11, p12, p13 = P[1, 1], P[1, 2], P[1, 3]
    p22, p23 = P[2, 2], P[2, 3]
    p33 = P[3, 3]
    il = 1.0 / lam
    for i in range(y.shape[0]):
        x0, x1, x2, x3 = psi[i, 0], psi[i, 1], psi[i, 2], psi[i, 3]
        g0 = p00 * x0 + p01 * x1 + p02 * x2 + p03 * x3
        g1 = p01 * x0 + p11 * x1 + p12 * x2 + p13 * x3
        g2 = p02 * x0 + p12 * x1 + p22 * x2 + p23 * x3
        g3 = p03 * x0 + p13 * x1 + p23 * x2 + p33 * x3
        inv = 1.0 / (lam + x0 * g0 + x1 * g1 + x2 * g2 + x3 * g3)
        e = (y[i] - x0 * t0 - x1 * t1 - x2 * t2 - x3 * t3) * inv
        t0 += g0 * e
        t1 += g1 * e
        t2 += g2 * e
        t3 += g3 * e
        h0, h1, h2, h3 = g0 * inv, g1 * inv, g2 * inv, g3 * inv
        p00 = (p00 - g0 * h0) * il
        p01 = (p01 - g0 * h1) * il
        p02 = (p02 - g0 * h2) * il
        p03 = (p03 - g0 * h3) * il
        p11 = (p11 - g1 * h1) * il
        p12 = (p12 - g1 * h2) * il
        p13 = (p13 - g1 * h3) * il
        p22 = (p22 - g2 * h2) * il
        p23 = (p23 - g2 * h3) * il
        p33 = (p33 - g3 * h3) * il
    th = np.array([t0, t1, t2, t3])
    Pn = np.array([[p00, p01, p02, p03], [p01, p11, p12, p13],
                   [p02, p12, p22, p23], [p03, p13, p23, p33]])
    return th, Pn


def main(argv=None):
    ap = parser(__doc__, "benchmarks-speed.md")
    args = ap.parse_args(argv)
    rows = []

    def add(name, n, seconds, note=""):
        rows.append((name, n, seconds, n / seconds, note))
        print(f"{name:55s} {n:>10d} {seconds * 1e3:10.2f} ms {n / seconds / 1e6:10.3f} M/s",
              flush=True)

    n_big = 10_000_000
    psi, y = regression(n_big)
    th = np.zeros(4)
    P = 1e3 * np.eye(4)
    rls_update_bare(psi[:10], y[:10], th.copy(), P.copy(), 0.999)  # compile
    add("RLS update, bare 4-parameter kernel (eq. 18)", n_big,
        best(lambda: rls_update_bare(psi, y, th.copy(), P.copy(), 0.999)))

    drive = linear_drive(TRUTH, fs=100.0, duration=1000.0)
    ay, p = drive.ay, drive.roll_rate
    est = RecursiveLeastSquares(0.01)
    est.run(ay[:100], p[:100])
    add("Method 1 chain (filter, regression, forgetting, z->s, φ̂), 100 Hz", ay.size,
        best(lambda: est.run(ay, p), 3))

    obs = SlidingModeObserver(0.01, TRUTH.k)
    obs.run(ay[:100], p[:100])
    add("Method 2 observer (implicit super-twisting + injection RLS), 100 Hz", ay.size,
        best(lambda: obs.run(ay, p), 3))

    lev = LevantDifferentiator(0.01)
    lev.differentiate(ay[:100])
    add("Levant differentiator, implicit", ay.size, best(lambda: lev.differentiate(ay), 3))

    # the identify rows in CPU seconds (this process): the machine may be shared
    d1k = linear_drive(TRUTH, fs=1000.0, duration=100.0)
    identify(d1k.t, d1k.ay, d1k.roll_rate)  # compile every kernel on the way
    add("identify(), rls + smo, 100 s at 1 kHz, check=False (CPU s)", d1k.t.size,
        best_cpu(lambda: identify(d1k.t, d1k.ay, d1k.roll_rate, methods=("rls", "smo"),
                                  check=False), 5),
        "the two online estimators with their intervals (covariance, bootstrap bias)")
    add("identify(), rls + smo + oe, 100 s at 1 kHz, check=False (CPU s)", d1k.t.size,
        best_cpu(lambda: identify(d1k.t, d1k.ay, d1k.roll_rate, check=False), 5))
    add("identify(), rls + smo + oe, 100 s at 1 kHz, with identifiability check (CPU s)",
        d1k.t.size, best_cpu(lambda: identify(d1k.t, d1k.ay, d1k.roll_rate), 3))
    # issue 11.4: Method 3 alone with the check, target < 0.3 s of compute
    identify(d1k.t, d1k.ay, d1k.roll_rate, methods=("oe",))
    add("identify(), oe only, 100 s at 1 kHz, with identifiability check (CPU s)",
        d1k.t.size, best_cpu(lambda: identify(d1k.t, d1k.ay, d1k.roll_rate,
                                              methods=("oe",)), 3),
        "target < 0.3 s of compute")

    n_small = 50_000
    add("RLS update, plain Python loop with numpy 4x4", n_small,
        best(lambda: python_rls(psi[:n_small], y[:n_small]), 2))
    try:
        import padasip

        def run_padasip():
            f = padasip.filters.FilterRLS(n=4, mu=0.999, w="zeros")
            f.run(y[:n_small], psi[:n_small])

        add("padasip FilterRLS, same 4-parameter regression", n_small, best(run_padasip, 2))
    except ImportError:
        print("padasip not installed (pip install '.[bench]'): row left out")

    rate = {name: r for name, _, _, r, _ in rows}
    bare = rate["RLS update, bare 4-parameter kernel (eq. 18)"]
    ratios = [f"- bare RLS kernel / plain Python loop: "
              f"{bare / rate['RLS update, plain Python loop with numpy 4x4']:.0f}×"]
    if "padasip FilterRLS, same 4-parameter regression" in rate:
        ratios.append(f"- bare RLS kernel / padasip FilterRLS: "
                      f"{bare / rate['padasip FilterRLS, same 4-parameter regression']:.0f}×")
    table = ["| what | samples | time ms | M samples/s |", "|---|---:|---:|---:|"]
    table += [f"| {name} | {n} | {s * 1e3:.2f} | {r / 1e6:.3f} |" for name, n, s, r, _ in rows]
    text = "\n".join([
        "# Speed benchmark", "",
        f"One core, best of repeats. Machine: {platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} cores, Python {platform.python_version()}. "
        "Targets: RLS update ≥ 25 M samples/s, whole identify ≥ 5 M samples/s, ≥ 100× padasip. "
        "The identifiability check (output-error fits and cross-validation on a ≤ 200 Hz "
        "view) is an offline analysis per record and is timed separately. The identify() "
        "rows are CPU seconds of this process (user + sys), the others wall time; every "
        "identify() includes each method's 95 % intervals (covariance and bootstrap bias "
        "refits).",
        "", *table, "", *ratios, "", "Generated by `python benchmarks/speed.py`.", ""])
    print("\n".join(ratios))
    write(args, text)


if __name__ == "__main__":
    sys.exit(main())
