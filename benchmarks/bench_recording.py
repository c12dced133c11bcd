"""Trajectory recording overhead: frames recorded per second and the kernel rate it leaves.

For each school size, in one process after the JIT warm-up: the same run
(perturbed leader, eta = 0.2, from the end of a short warm-up) advanced
``S`` steps without recording (the baseline, :meth:`Simulation.advance` in
chunks of 10^4 steps, as :func:`cascadesweep.model.simulate` does) and with
every step recorded, or every 10th, by
:func:`cascadesweep.recording.record_trajectories` (a Python loop over
``Simulation.advance(every)`` that copies and unwraps the positions). Medians of
``--repeats`` runs, CPU seconds of this process.

Run:  NUMBA_NUM_THREADS=1 .venv/bin/python benchmarks/bench_recording.py [--quick]
Prints figures; asserts nothing about timings.
"""

from __future__ import annotations

import argparse
import os
import time
import warnings

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np
from _common import cpu_model

from cascadesweep.model import Simulation, make_params
from cascadesweep.recording import TrajectoryRecording, record_trajectories

WARMUP = 200


def _cpu(fn) -> float:
    c0 = time.process_time()
    fn()
    return time.process_time() - c0


def measure(L: int, steps: int, repeats: int) -> dict[str, float]:
    params = make_params(L=L, eta=0.2, steps=steps, warmup=WARMUP, seed=1, threshold_factors=(2.5,))
    n = params.n_particles
    record_trajectories(params, TrajectoryRecording(frames=5))  # JIT and caches

    def plain() -> None:
        sim = Simulation(params)
        sim.advance(WARMUP)
        while not sim.complete:
            sim.advance(10_000)

    def recorded(every: int):
        frames = steps // every + 1
        return lambda: record_trajectories(params, TrajectoryRecording(frames=frames, every=every))

    out: dict[str, float] = {"N": n}
    t_plain = np.median([_cpu(plain) for _ in range(repeats)])
    out["plain_rate"] = n * (WARMUP + steps) / t_plain
    for every in (1, 10):
        t = np.median([_cpu(recorded(every)) for _ in range(repeats)])
        out[f"rate_{every}"] = n * (WARMUP + steps) / t
        out[f"fps_{every}"] = (steps // every + 1) / t
        out[f"ratio_{every}"] = t_plain / t
        out[f"extra_us_{every}"] = (t - t_plain) / (steps // every + 1) * 1e6
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--sizes", type=int, nargs="*", default=[4, 10, 20, 40])
    ap.add_argument("--repeats", type=int, default=None)
    args = ap.parse_args()
    steps = 2000 if args.quick else 10_000
    repeats = args.repeats or (3 if args.quick else 5)
    warnings.simplefilter("ignore")
    print(f"{cpu_model()}; load average {os.getloadavg()[0]:.1f}; one thread "
          f"(NUMBA_NUM_THREADS={os.environ['NUMBA_NUM_THREADS']}); {steps} recorded steps, "
          f"medians of {repeats}, CPU seconds")  # fmt: skip
    print("M/s = million particle-updates per CPU second; frames/s = frames recorded per CPU s;")
    print("ratio = kernel rate with recording / without (same run, same process);")
    print("us/frame = extra CPU time per recorded frame")
    print(f"{'N':>6} {'plain M/s':>10} | {'every 1: M/s':>12} {'frames/s':>9} {'ratio':>6} "
          f"{'us/frame':>8} | {'every 10: M/s':>13} {'frames/s':>9} {'ratio':>6} "
          f"{'us/frame':>8}")  # fmt: skip
    for L in args.sizes:
        r = measure(L, steps, repeats)
        print(
            f"{int(r['N']):6d} {r['plain_rate'] / 1e6:10.2f} | {r['rate_1'] / 1e6:12.2f} "
            f"{r['fps_1']:9.0f} {r['ratio_1']:6.3f} {r['extra_us_1']:8.1f} | "
            f"{r['rate_10'] / 1e6:13.2f} {r['fps_10']:9.0f} {r['ratio_10']:6.3f} "
            f"{r['extra_us_10']:8.1f}"
        )


if __name__ == "__main__":
    main()
