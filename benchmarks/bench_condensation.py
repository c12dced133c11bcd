"""The kernel's rate over a long run: the flock condenses, neighbours grow, updates slow down.

The kernel's cost per particle grows with its neighbours within R. From a
uniform start the density is 1 everywhere (3.5 neighbours); after the 5000
warm-up steps of a sweep run the flock has begun to condense; over the
250 000 recorded steps of a run it keeps condensing into dense clusters.
This benchmark runs one simulation and prints, per stretch of steps, the
particle updates per CPU second and the mean number of neighbours within R
(counted with scipy's periodic cKDTree, outside the timing). Baseline in
the same run: the first stretch.

Usage::

    NUMBA_NUM_THREADS=1 .venv/bin/python benchmarks/bench_condensation.py [--L 32] \
        [--steps 200000] [--position-update current|new]

Issue 21's long probes (does the flock ever stop condensing?)::

    NUMBA_NUM_THREADS=1 .venv/bin/python benchmarks/bench_condensation.py --L 64 --steps 1000000 \
        --stretches 20 --eta 0.2 --position-update current
"""

from __future__ import annotations

import time

import numpy as np
from _common import cpu_model, parser
from scipy.spatial import cKDTree

from cascadesweep.model import Simulation, make_params


def main() -> None:
    ap = parser(__doc__, L=32, eta=0.2, steps=200_000, stretches=10)
    ap.add_argument("--position-update", choices=["current", "new"], default="current")
    args = ap.parse_args()
    p = make_params(
        L=args.L,
        eta=args.eta,
        steps=args.steps,
        warmup=5000,
        threshold_factors=(2.5, 2.8),
        position_update=args.position_update,
    )
    sim = Simulation(p)
    sim.advance(1)  # compile
    sim.advance(4999)
    n = p.n_particles
    chunk = args.steps // args.stretches
    print(
        f"{cpu_model()}; L={args.L} (N={n}), eta={args.eta}, perturbed leader, "
        f"position update {args.position_update}, one thread"
    )
    print("| steps | M updates / CPU s | neighbours within R | polarization | rate / first |")
    print("|---|---|---|---|---|")
    first = None
    for i in range(args.stretches):
        t0 = time.process_time()
        sim.advance(chunk)
        rate = n * chunk / (time.process_time() - t0) / 1e6
        first = first or rate
        pos = np.stack([sim.x, sim.y], axis=1) % args.L
        nb = cKDTree(pos, boxsize=args.L).query_ball_point(pos, p.R, return_length=True).mean()
        pol = float(np.hypot(sim.c.mean(), sim.s.mean()))
        step = 5000 + (i + 1) * chunk
        row = f"| {step} | {rate:.1f} | {nb - 1:.2f} | {pol:.3f} | {rate / first:.2f} |"
        print(row, flush=True)


if __name__ == "__main__":
    main()
