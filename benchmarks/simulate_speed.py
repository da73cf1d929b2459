"""How long the simulator takes for the paper's 100 s drive, and how well a linear roll
model fits it.

Run: ``python benchmarks/simulate_speed.py [--repeat N]``.  Prints, per built-in car, the
wall time of :func:`rollid.sim.simulate` for the paper's drive (100 s, 80 km/h, 4 m/s²,
MEMS sensors, internal RK4 at 1 kHz, logged at 100 Hz), of the compiled integration alone,
and the deviation of a least-squares fit on the noise-free truth from the equivalent
linear parameters.  Single-threaded (numba kernels are serial).
"""

from __future__ import annotations

import time

import numpy as np
from _bench import parser

from rollid.sim import list_vehicles, simulate
from rollid.sim import run as sim_run


def main() -> None:
    ap = parser(__doc__, None)  # prints only: its numbers are quoted in docs/simulator.md
    ap.add_argument("--repeat", type=int, default=3, help="timed repetitions per car")
    args = ap.parse_args()

    t0 = time.perf_counter()
    simulate("midsize_sedan", "straight", duration=1.0)
    print(f"first call (import + load of the cached compiled kernels): "
          f"{time.perf_counter() - t0:.2f} s")

    print(f"{'vehicle':14s} {'simulate [s]':>12s} {'kernel [s]':>10s} {'steps/s':>9s} "
          f"{'fit-eq k1':>9s} {'k2':>7s} {'k':>7s}")
    for name in list_vehicles():
        simulate(name)  # warm the amplitude cache: repeated runs of one set-up reuse it
        times = []
        for _ in range(args.repeat):
            t1 = time.perf_counter()
            run = simulate(name)
            times.append(time.perf_counter() - t1)
        # The integration alone (what the numba kernel costs).
        kern = []
        orig = sim_run._run_kernel

        def timed(*a, _orig=orig, _kern=kern):
            t2 = time.perf_counter()
            out = _orig(*a)
            _kern.append(time.perf_counter() - t2)
            return out

        sim_run._run_kernel = timed
        try:
            simulate(name)
        finally:
            sim_run._run_kernel = orig
        n_steps = run.internal["t"].size - 1
        fit, eq = run.meta["ground_truth_fit"], run.equivalent
        dev = [100 * (fit[k] / getattr(eq, k) - 1) for k in ("k1", "k2", "k")]
        print(f"{name:14s} {min(times):12.3f} {kern[-1]:10.3f} {n_steps / kern[-1]:9.3g} "
              f"{dev[0]:+8.2f}% {dev[1]:+6.2f}% {dev[2]:+6.2f}%")
    amp_t = time.perf_counter()
    sim_run._AMP_CACHE.clear()
    sim_run.steering_amplitude(sim_run.load_vehicle("suv"), 80 / 3.6, 4.0)
    print(f"steering-amplitude search (once per vehicle/speed/target): "
          f"{time.perf_counter() - amp_t:.3f} s")
    print(f"numpy {np.__version__}")


if __name__ == "__main__":
    main()
