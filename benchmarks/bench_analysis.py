"""Benchmark of the scaling analysis: selection, moment analysis, one collapse fit with errors.

Targets: the avalanche selection (induced and first, automatic windows) over
10^7 avalanches within 2 s; the moment analysis with 200 bootstrap resamples
and its systematic refits over 10^7 avalanches spread over 6 sizes, and one
collapse fit with bootstrap errors, each within 30 s. Baselines measured in
the same run:

* selection: the same selection written with pandas groupby (a window per
  cell from the histogram of since_perturbation; the first avalanche per
  run and perturbation by ``idxmin``);

* moments: a naive run bootstrap that rebuilds each resample from the raw
  avalanches and takes the powers again (timed on a few replicates, scaled
  to 200);
* collapse: the paper's objective evaluated by fitting fresh splines to the
  rescaled curves at every trial point, against the translated cached
  splines the engine uses.

Usage::

    .venv/bin/python benchmarks/bench_analysis.py [--avalanches 10000000] [--repeats 3]
"""

from __future__ import annotations

import time

import numpy as np
import pandas as pd
import xarray as xr
from _common import median_time, parser
from scipy.interpolate import make_interp_spline

from cascadesweep.analysis.collapse import (
    _curves_from,
    _prepare,
    _rescale,
    collapse_ccdfs,
    collapse_objective,
)
from cascadesweep.analysis.moments import DEFAULT_Q, fit_moment_scaling
from cascadesweep.analysis.selection import choose_window, select
from cascadesweep.analysis.synthetic import truncated_power_law, with_perturbations

L_VALUES = [16, 32, 64, 128, 256, 512]


def _naive_bootstrap_replicate(size, L, run, rng) -> np.ndarray:
    logs = []
    for x in np.unique(L):
        runs = np.unique(run[L == x])
        pick = rng.choice(runs, runs.size, replace=True)
        s = np.concatenate([size[run == r] for r in pick]).astype(np.float64)
        logs.append([np.log(np.mean(s**q)) for q in DEFAULT_Q])
    return np.array(logs)


def _naive_objective(cv, tau, c, n_interp=10):
    X, Y = _rescale(cv, tau, c)
    lo, hi = max(x[0] for x in X), min(x[-1] for x in X)
    grid = np.linspace(lo, hi, n_interp)
    vals = np.array([make_interp_spline(x, y, k=2)(grid) for x, y in zip(X, Y, strict=True)])
    return float(vals.var(axis=0).sum())


def _as_dataset(smp) -> xr.Dataset:
    n = smp.size.size
    return xr.Dataset(
        {
            "size": ("avalanche", smp.size),
            "duration": ("avalanche", smp.duration),
            "start": ("avalanche", smp.start),
            "since_perturbation": ("avalanche", smp.since),
        },
        coords={
            "run_key": ("avalanche", np.char.add("run", smp.run.astype(str))),
            "rule": ("avalanche", np.full(n, "c2.5")),
            "L": ("avalanche", smp.L.astype(np.int64)),
            "eta": ("avalanche", np.full(n, 0.2)),
            "variant": ("avalanche", np.full(n, "perturbed_leader")),
            "perturb_every": ("avalanche", np.full(n, smp.period)),
        },
    )


def _pandas_selection(ds: xr.Dataset, first: bool) -> int:
    """The baseline: the same selection with pandas groupby."""
    df = pd.DataFrame(
        {name: np.asarray(ds[name].values) for name in
         ("run_key", "rule", "L", "eta", "variant", "start", "since_perturbation")}
    )  # fmt: skip
    period = int(ds["perturb_every"].values[0])
    windows = {}
    for cell, group in df.groupby(["variant", "L", "eta", "rule"]):
        s = group["since_perturbation"].to_numpy()
        windows[cell] = choose_window(np.bincount(s[s >= 0], minlength=period)[:period]).window
    w = df.set_index(["variant", "L", "eta", "rule"]).index.map(windows).to_numpy()
    picked = df[(df["since_perturbation"] >= 0) & (df["since_perturbation"] < w)]
    if first:
        pert = picked["start"] - picked["since_perturbation"]
        idx = picked.assign(pert=pert).groupby(["run_key", "rule", "pert"])["start"].idxmin()
        return int(idx.size)
    return len(picked)


def main() -> None:
    args = parser(
        __doc__, avalanches=10_000_000, runs_per_size=50, repeats=3, collapse_boot=100
    ).parse_args()

    per_run = args.avalanches // (len(L_VALUES) * args.runs_per_size)
    t0 = time.perf_counter()
    smp = truncated_power_law(
        L_VALUES,
        tau_s=1.5,
        D=2.0,
        z=1.0,
        n_runs=args.runs_per_size,
        n_per_run=per_run,
        seed=1,
        rounding="rint",
    )
    n = smp.size.size
    print(
        f"catalogue: {n:,} avalanches, {len(L_VALUES)} sizes x {args.runs_per_size} runs "
        f"(generated in {time.perf_counter() - t0:.1f} s)"
    )

    # -- avalanche selection -------------------------------------------------------------------
    t0 = time.perf_counter()
    mixed = with_perturbations(smp, period=250, background_per_frame=0.002, seed=3)
    ds = _as_dataset(mixed)
    print(
        f"selection catalogue: {ds.sizes['avalanche']:,} avalanches with a spontaneous "
        f"background (built in {time.perf_counter() - t0:.1f} s)"
    )
    for kind in ("induced", "first"):
        t_sel, out = median_time(lambda kind=kind: select(ds, kind), args.repeats)
        t_pd, n_pd = median_time(
            lambda kind=kind: _pandas_selection(ds, kind == "first"), max(1, args.repeats - 2)
        )
        same = n_pd == out.sizes["avalanche"]
        print(
            f"selection {kind}: median {t_sel:.2f} s ({out.sizes['avalanche']:,} kept)  "
            f"[target 2 s]; pandas groupby {t_pd:.2f} s: x{t_pd / t_sel:.1f}, same count: {same}"
        )

    # -- moment analysis, 200 bootstrap resamples -------------------------------------------
    t_mom, res = median_time(
        lambda: fit_moment_scaling(smp.size, smp.L, smp.run, n_boot=200), args.repeats
    )
    rng = np.random.default_rng(0)
    n_naive = 2
    t1 = time.perf_counter()
    for _ in range(n_naive):
        _naive_bootstrap_replicate(smp.size, smp.L, smp.run, rng)
    t_naive = (time.perf_counter() - t1) / n_naive * 200
    print(
        f"moment analysis (size, {DEFAULT_Q.size} orders, 200 resamples, sensitivity): "
        f"median {t_mom:.2f} s over {args.repeats} repeats  [target 30 s]"
    )
    print(
        f"  D = {res.slope:.4f} +- {res.slope_err:.4f} (stat) +- {res.slope_sys:.4f} (sys) "
        f"(truth 2), tau_s = {res.tau:.4f} +- {res.tau_err:.4f} +- {res.tau_sys:.4f} "
        f"(truth 1.5), q range {res.q_range}, {len(res.sensitivity)} refits"
    )
    print(
        f"  naive run bootstrap (resample raw avalanches, recompute powers): "
        f"{t_naive:.1f} s for 200 (from {n_naive}); speed-up x{t_naive / t_mom:.1f}"
    )

    # -- one collapse fit with bootstrap errors ------------------------------------------------
    # sizes floor(x): the ccdfs are exactly the scaling form at integers (a perfect collapse)
    exact = truncated_power_law(
        L_VALUES, tau_s=1.5, D=2.0, z=None, n_runs=args.runs_per_size, n_per_run=per_run, seed=2
    )
    Ls = np.unique(exact.L)
    curves = [exact.size[exact.L == x] for x in Ls]
    runs = [exact.run[exact.L == x] for x in Ls]
    t_col, col = median_time(
        lambda: collapse_ccdfs(curves, Ls, runs, n_boot=args.collapse_boot, seed=1),
        max(1, args.repeats - 1),
    )
    print(
        f"collapse fit ({len(Ls)} curves, multistart, {args.collapse_boot} bootstrap refits): "
        f"median {t_col:.2f} s  [target 30 s]"
    )
    print(
        f"  tau = {col.tau:.4f} +- {col.tau_err:.4f}, D = {col.exponent:.4f} +- "
        f"{col.exponent_err:.4f}, quality {col.quality:.2f}"
    )
    lam, data, _, _ = _prepare(curves, Ls, runs, 40, 10, None)
    cv = _curves_from(lam, data, None)
    pts = [(1.4 + 0.01 * i, 1.8 + 0.004 * i) for i in range(100)]
    t2 = time.perf_counter()
    fast = [collapse_objective(cv, a, b) for a, b in pts]
    t_fast = (time.perf_counter() - t2) / len(pts)
    t3 = time.perf_counter()
    slow = [_naive_objective(cv, a, b) for a, b in pts]
    t_slow = (time.perf_counter() - t3) / len(pts)
    agree = np.allclose(fast, slow, rtol=1e-6, atol=1e-12)
    print(
        f"  objective: {t_fast * 1e6:.0f} us (translated cached splines) vs "
        f"{t_slow * 1e6:.0f} us (fresh splines): x{t_slow / t_fast:.1f}, values agree: {agree}"
    )


if __name__ == "__main__":
    main()
