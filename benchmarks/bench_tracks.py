"""Benchmark of the tracked-trajectories pipeline (issue 5).

Target: 40 individuals x 36,000 frames, 30 thresholds, the whole pipeline
(preprocessing, avalanches with initiators/participants, randomised and
analytic null, leadership with its exact null, threshold scan, exponents)
within 10 s.

Prints the median of several repeats for each stage and, as a baseline
measured in the same run, a plain NumPy version of the core (active counts by
broadcasting, avalanches by a Python loop over run boundaries), with the
ratio. Run: ``.venv/bin/python benchmarks/bench_tracks.py [--repeats 3]``.
"""

from __future__ import annotations

import shutil
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
from _common import median_time, parser

from cascadesweep.analysis.tracks import TrackSettings, detect_track_avalanches, fit_track_exponents
from cascadesweep.io import make_trajectories
from cascadesweep.jobs.track_pipeline import analyse_tracks
from cascadesweep.jobs.tracks import run_tracks_analyse, write_track_analysis


def school(n_frames: int, n_ind: int, seed: int = 0) -> np.ndarray:
    """Walkers with background turns and cascades of large turns (a planted leader)."""
    rng = np.random.default_rng(seed)
    phi = np.minimum(rng.exponential(0.08, (n_frames, n_ind)), np.pi)
    for e in np.flatnonzero(rng.random(n_frames - 20) < 0.01):
        size = rng.integers(1, n_ind)
        who = rng.choice(n_ind - 1, size, replace=False) + 1
        phi[e, 0] = 1.2
        phi[e + rng.integers(1, 12, size), who] = rng.uniform(0.3, 1.5, size)
    theta = np.cumsum(rng.choice([-1.0, 1.0], phi.shape) * phi, axis=0)
    steps = np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    return np.cumsum(steps, axis=0)


def numpy_baseline(phi: np.ndarray, thresholds: np.ndarray) -> int:
    """Plain NumPy: counts by broadcasting, avalanches from the run boundaries."""
    n = 0
    with np.errstate(invalid="ignore"):
        counts = (phi[:, :, None] > thresholds).sum(axis=1)
    for k in range(thresholds.size):
        active = np.concatenate([[0], (counts[:, k] > 0).astype(np.int8), [0]])
        d = np.diff(active)
        starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
        sizes = [counts[s:e, k].sum() for s, e in zip(starts, ends, strict=True)]
        n += len(sizes)
    return n


def main() -> None:
    args = parser(
        __doc__, frames=36_000, individuals=40, thresholds=30, repeats=3, n_boot=20
    ).parse_args()
    warnings.simplefilter("ignore")
    pos = school(args.frames, args.individuals)
    ds = make_trajectories(pos, fps=20)
    thr = tuple(np.round(np.linspace(0.05, 1.5, args.thresholds), 6))
    settings = TrackSettings(thresholds=thr, min_avalanches=1000)
    analyse_tracks(ds.isel(time=slice(0, 2000)), settings)  # compile Numba kernels (cached)

    t_an, result = median_time(lambda: analyse_tracks(ds, settings), args.repeats)
    interval = result.interval or (thr[2], thr[8])
    t_ex, exps = median_time(
        lambda: fit_track_exponents(result.catalogue, interval, n_boot=args.n_boot),
        args.repeats,
    )
    result.exponents = exps

    def write(figures: bool) -> None:
        tmp = Path(tempfile.mkdtemp())
        try:
            write_track_analysis(result, tmp / "out", figures=figures)
        finally:
            shutil.rmtree(tmp)

    t_wr, _ = median_time(lambda: write(False), args.repeats)
    t_fig, _ = median_time(lambda: write(True), max(1, args.repeats - 1))
    tmp = Path(tempfile.mkdtemp())
    try:
        np.save(tmp / "school.npy", pos)
        t0 = time.perf_counter()
        run_tracks_analyse([tmp / "school.npy"], tmp / "out", settings=settings, fps=20)
        t_cmd = time.perf_counter() - t0
    finally:
        shutil.rmtree(tmp)
    phi = np.ascontiguousarray(result.phi.values)
    thr_arr = np.asarray(thr)
    t_core, _ = median_time(lambda: detect_track_avalanches(phi, thr_arr, membership=False), 5)
    t_base, n_base = median_time(lambda: numpy_baseline(phi, thr_arr), 3)
    n_ours = int(result.catalogue.sizes["avalanche"])

    print(
        f"tracked-data pipeline: {args.individuals} individuals x {args.frames} frames, "
        f"{args.thresholds} thresholds, median of {args.repeats}"
    )
    for k, v in result.timings.items():
        print(f"  analyse_tracks stage {k:<14s} {v:7.3f} s (last repeat)")
    print(f"  analyse_tracks (preprocess, avalanches, nulls, leadership)  {t_an:7.3f} s")
    print(f"  exponents (collapse x2 + <s>(t), n_boot={args.n_boot:<3d})            {t_ex:7.3f} s")
    print(
        f"  pipeline total (analysis + exponents)                        {t_an + t_ex:7.3f} s"
        f"   target 10 s: {'OK' if t_an + t_ex <= 10 else 'OVER'}"
    )
    print(f"  command end to end (n_boot=50, figures, MLflow sqlite), once  {t_cmd:7.3f} s")
    print(f"  write Zarr/CSV/JSON                                          {t_wr:7.3f} s")
    print(f"  write with the four figures                                  {t_fig:7.3f} s")
    print(
        f"  core: counts + detection, all thresholds  {t_core * 1e3:8.1f} ms  ({n_ours} avalanches)"
    )
    print(
        f"  baseline: plain NumPy counts + run scan    {t_base * 1e3:8.1f} ms"
        f"  ({n_base} avalanches)"
    )
    print(f"  speed-up of the core over the baseline        {t_base / t_core:8.1f} x")


if __name__ == "__main__":
    main()
