"""Kernel throughput: particle-updates per second, one thread, against a NumPy/SciPy baseline.

Perturbed leader, 4 thresholds, eta = 0.2, at L = 32, 64, 128, 220 (N = L^2),
after JIT warm-up; medians of several repeats, in two states:

* fresh: the first steps from a uniform random start, where every size has
  the same density and neighbour statistics (the test of cost linear in N);
* steady: after the warm-up of a sweep run, the production rate, under both
  position updates (``current``: r += v0 e(t), the paper's Eq. 1, whose flock
  keeps condensing at eta = 0.2; ``new``: r += v0 e(t+1), which stays near
  uniform density). The default warm-up is the 50 000 steps of
  configs/paper/fss_size_range_new_update.yaml, measured to reach the new
  update's steady state (docs/results.md, "Stationarity"); the current update
  has none, so its "steady" rate is the rate at that age. The cost per particle
  grows with the neighbours per particle (printed).

The baseline is the same step written with NumPy and scipy.spatial.cKDTree
(periodic box) from a uniform start, measured in the same run. Also the peak
memory of a whole run at 10^4 and 10^6 steps at L = 16 in a fresh subprocess:
resident size sampled at every chunk after the JIT (compiling can dominate the
process's ru_maxrss, also printed).

Run:  NUMBA_NUM_THREADS=1 .venv/bin/python benchmarks/bench_kernel.py [--quick]
Prints figures; asserts nothing about timings.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
import warnings

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np
from scipy.spatial import cKDTree

from cascadesweep.catalogue import N_TURNING_BINS
from cascadesweep.model import Simulation, make_params

THRESHOLDS = dict(thresholds=(1.8, 2.0), threshold_factors=(2.5, 2.8))


def params_for(L: int, steps: int = 10**7, warmup: int = 0, seed: int = 1, update: str = "current"):
    return make_params(
        L=L, eta=0.2, steps=steps, warmup=warmup, seed=seed, position_update=update, **THRESHOLDS
    )


def _timed(fn) -> tuple[float, float]:
    """(CPU seconds of this process, wall seconds) of ``fn()``."""
    c0, w0 = time.process_time(), time.perf_counter()
    fn()
    return time.process_time() - c0, time.perf_counter() - w0


FRESH_STEPS = 200


def fresh_rate(L: int, repeats: int, seconds: float) -> tuple[float, float]:
    """Median rate over the first FRESH_STEPS steps from a uniform random start.

    Every size then sees the same density and neighbour statistics, so the
    ratio between sizes measures how the cost scales with N alone. Each
    repeat runs enough fresh simulations (seeds differ) to last ~``seconds``.
    Returns (particle-updates per CPU second, neighbours per particle at the end).
    """
    Simulation(params_for(L)).advance(2)  # JIT warm-up
    n = L * L
    per_sim = n * FRESH_STEPS
    count = max(1, int(seconds * 2e7 / per_sim))
    rates, nbrs = [], []
    for r in range(repeats):
        sims = [Simulation(params_for(L, seed=1000 * r + k + 1)) for k in range(count)]

        def run(sims=sims) -> None:
            for sim in sims:
                sim.advance(FRESH_STEPS)

        cpu, _ = _timed(run)
        rates.append(count * per_sim / cpu)
        nbrs.append(neighbours_per_particle(sims[-1]))
    return float(np.median(rates)), float(np.median(nbrs))


def steady_rate(
    L: int, repeats: int, seconds: float, warmup: int, update: str
) -> tuple[float, float, float]:
    """Median rate after ``warmup`` steps (the production state of a sweep run).

    Returns (updates per CPU second, per wall second, neighbours per particle at the end).
    """
    sim = Simulation(params_for(L, update=update))
    sim.advance(warmup)
    n = sim.params.n_particles
    cpu, _ = _timed(lambda: sim.advance(20))
    steps = max(20, int(seconds / max(cpu / 20, 1e-6)))
    times = [_timed(lambda: sim.advance(steps)) for _ in range(repeats)]
    cpu_rate, wall_rate = (float(np.median([n * steps / t[k] for t in times])) for k in (0, 1))
    return cpu_rate, wall_rate, neighbours_per_particle(sim)


def neighbours_per_particle(sim: Simulation) -> float:
    """Mean number of neighbours within R (self excluded): the cost grows with clustering."""
    x, y, L = sim.x, sim.y, float(sim.params.L)
    tree = cKDTree(np.column_stack([x % L, y % L]), boxsize=L)
    return 2.0 * len(tree.query_pairs(sim.params.R)) / x.shape[0]


class NumpyVicsek:
    """The same perturbed-leader step with NumPy and cKDTree (no Numba)."""

    def __init__(self, L: int, eta: float = 0.2, seed: int = 1) -> None:
        rng = np.random.default_rng(seed)
        self.L, self.eta, self.n = float(L), eta, L * L
        self.pos = rng.uniform(0, L, (self.n, 2))
        self.theta = rng.uniform(-np.pi, np.pi, self.n)
        self.rng = rng
        self.thr = np.sort(np.array([1.8, 2.0, 2.5 * np.pi * eta, 2.8 * np.pi * eta]))
        self.hist = np.zeros(N_TURNING_BINS, np.int64)
        self.step_no = 0

    def step(self) -> None:
        n, L = self.n, self.L
        if self.step_no % 250 == 0:
            self.theta[0] = (self.theta[0] + self.rng.uniform(-np.pi, np.pi) + np.pi) % (
                2 * np.pi
            ) - np.pi
        self.pos %= L  # cKDTree wants [0, L)
        tree = cKDTree(self.pos, boxsize=L)
        pairs = tree.query_pairs(1.0, output_type="ndarray")
        c, s = np.cos(self.theta), np.sin(self.theta)
        i, j = pairs[:, 0], pairs[:, 1]
        vx = c + np.bincount(i, c[j], n) + np.bincount(j, c[i], n)
        vy = s + np.bincount(i, s[j], n) + np.bincount(j, s[i], n)
        near_leader = np.zeros(n, bool)
        near_leader[j[i == 0]] = True
        near_leader[i[j == 0]] = True
        vx[~near_leader] += c[0]
        vy[~near_leader] += s[0]
        new = np.arctan2(vy, vx) + self.eta * np.pi * self.rng.uniform(-1, 1, n)
        new[0] = self.theta[0]
        self.pos += 0.03 * np.column_stack([c, s])
        self.pos %= L
        phi = np.abs((new - self.theta + np.pi) % (2 * np.pi) - np.pi)[1:]
        self.counts = (phi[:, None] > self.thr[None, :]).sum(axis=0)
        b = np.minimum((phi * (N_TURNING_BINS / np.pi)).astype(np.int64), N_TURNING_BINS - 1)
        self.hist += np.bincount(b, minlength=N_TURNING_BINS)
        self.theta = (new + np.pi) % (2 * np.pi) - np.pi
        self.step_no += 1


def numpy_rate(L: int, repeats: int, seconds: float) -> float:
    """Median particle-updates per CPU second of the NumPy/cKDTree step."""
    model = NumpyVicsek(L)
    for _ in range(5):
        model.step()
    cpu, _ = _timed(model.step)
    steps = max(3, int(seconds / max(cpu, 1e-6)))

    def run() -> None:
        for _ in range(steps):
            model.step()

    return float(np.median([model.n * steps / _timed(run)[0] for _ in range(repeats)]))


_MEMORY_CHILD = """
import os, resource, sys, warnings
from cascadesweep.model import make_params, simulate
steps = int(sys.argv[1])
kw = dict(L=16, eta=0.2, warmup=1000, seed=2, thresholds=(1.8, 2.0), threshold_factors=(2.5, 2.8))
simulate(make_params(steps=100, **kw))  # JIT compile or cache load first: its peak is not the run's
page = os.sysconf("SC_PAGE_SIZE")
peak = [0]
def sample(done, total):
    with open("/proc/self/statm") as f:
        peak[0] = max(peak[0], int(f.read().split()[1]) * page // 1024)
ds = simulate(make_params(steps=steps, **kw), progress=sample)
print(peak[0], resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, ds.sizes["avalanche"])
"""


def peak_memory_kib(steps: int) -> tuple[int, int, int]:
    """(peak RSS sampled at every chunk of the run, process ru_maxrss, avalanches), KiB."""
    out = subprocess.run(
        [sys.executable, "-c", _MEMORY_CHILD, str(steps)],
        capture_output=True, text=True, check=True,
    ).stdout.split()  # fmt: skip
    return int(out[0]), int(out[1]), int(out[2])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer, shorter repeats")
    ap.add_argument("--sizes", type=int, nargs="*", default=[32, 64, 128, 220])
    ap.add_argument("--no-memory", action="store_true")
    ap.add_argument("--warmup", type=int, default=None, help="steps before the steady rate")
    ap.add_argument(
        "--updates", nargs="*", default=["current", "new"], choices=["current", "new"],
        help="position updates of the steady rate",
    )  # fmt: skip
    args = ap.parse_args()
    repeats, seconds = (3, 0.5) if args.quick else (5, 2.0)
    if args.warmup is None:
        args.warmup = 5000 if args.quick else 50_000
    warnings.simplefilter("ignore")
    threads = os.environ["NUMBA_NUM_THREADS"]
    print(f"one thread (NUMBA_NUM_THREADS={threads}), {repeats} repeats of ~{seconds:g} s, medians")
    print("perturbed leader, eta = 0.2, 4 thresholds")
    print("M/s = million particle-updates per CPU second (wall-clock rate in brackets)")
    print(f"fresh: the first {FRESH_STEPS} steps from a uniform start (same density at every L)")
    print(f"steady <update>: after {args.warmup} steps, as in a sweep run")
    print("ratio: fresh kernel rate / NumPy+cKDTree rate (both from a uniform start)")
    header = f"{'L':>5} {'N':>7} {'fresh M/s':>10} {'nbrs':>5}"
    for update in args.updates:
        header += f" {'steady ' + update + ' M/s':>20} {'nbrs':>6}"
    print(header + f" {'numpy M/s':>10} {'ratio':>6}")
    fresh: dict[int, float] = {}
    steady: dict[str, dict[int, float]] = {u: {} for u in args.updates}
    for L in args.sizes:
        f, f_nbrs = fresh_rate(L, repeats, seconds)
        line = f"{L:5d} {L * L:7d} {f / 1e6:10.2f} {f_nbrs:5.2f}"
        for update in args.updates:
            k, k_wall, nbrs = steady_rate(L, repeats, seconds, args.warmup, update)
            steady[update][L] = k
            line += f" {k / 1e6:11.2f} ({k_wall / 1e6:6.2f}) {nbrs:6.2f}"
        b = numpy_rate(L, repeats, seconds / 2)
        fresh[L] = f
        print(line + f" {b / 1e6:10.3f} {f / b:6.1f}")
    if 32 in fresh and 220 in fresh:
        print(f"rate(L=220) / rate(L=32): fresh {fresh[220] / fresh[32]:.3f} (1 = linear in N)")
    if {"current", "new"} <= set(args.updates):
        ratios = ", ".join(
            f"L={L}: {steady['new'][L] / steady['current'][L]:.2f}" for L in args.sizes
        )
        print(f"steady rate new / current (same run): {ratios}")
    if not args.no_memory:
        big_steps = 10**5 if args.quick else 10**6
        (small, small_max, n_small), (big, big_max, n_big) = (
            peak_memory_kib(s) for s in (10**4, big_steps)
        )
        print(
            f"peak RSS during a run at L=16 (sampled every chunk, after the JIT): 1e4 steps "
            f"{small / 1024:.1f} MiB ({n_small} avalanches), {big_steps:.0e} steps "
            f"{big / 1024:.1f} MiB ({n_big} avalanches), ratio {big / small:.3f}; "
            f"process maxrss {small_max / 1024:.1f} / {big_max / 1024:.1f} MiB"
        )


if __name__ == "__main__":
    main()
