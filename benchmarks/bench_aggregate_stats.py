"""Benchmark of aggregation: per-run statistics on the workers against all avalanches in the client.

A synthetic store (truncated power laws with ``s_c ~ L**2``, integer sizes,
durations with noise; one eta, one threshold rule, runs spread evenly over
``L`` = 16, 32, 64, 128) of ``--avalanches`` avalanches in ``--runs`` runs is
written by the workers of a 2-worker LocalCluster (``RunStore.write_run``,
markers and all). Then ``cascadesweep aggregate``'s job
(:func:`cascadesweep.jobs.aggregate.run_aggregate`, default bootstraps: 200
moment replicates, 50 per collapse) runs in a fresh client process per
measurement, connected to that cluster:

* ``catalogue``: today's path, every avalanche loaded into the client
  (``method="catalogue"``);
* ``stats cold``: the statistics path with no cache (``<store>/stats`` deleted
  first): one task per run on the workers opens the run, reduces it, caches it;
* ``stats warm``: the statistics path again, reading the cached statistics.

Each measurement gives the job's wall time and the client process's peak
resident memory (``ru_maxrss``; the workers are other processes), and its
growth over the same process just before the job (imports and the Dask
client already in). Medians over ``--repeats``, in interleaved order, with the
ratios to the catalogue path; the exponents tables of the paths are compared
(they must be equal). The CPU model comes from ``lscpu``.

Usage::

    .venv/bin/python benchmarks/bench_aggregate_stats.py [--avalanches 100000000]
        [--runs 1000] [--repeats 3] [--store DIR] [--skip-catalogue]

The target is 10^8 avalanches in 1,000 runs; on a small shared machine run
it at the largest size that completes (the catalogue path needs ~0.3 kB of
client memory per avalanche).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml
from _common import cpu_model, parser

L_VALUES = [16, 32, 64, 128]
ETA, FACTOR = 0.2, 2.5


def _build_run(store_url: str, index: int, L: int, n: int) -> int:
    """Write one synthetic run (on a worker); returns its avalanche count."""
    from cascadesweep.analysis.synthetic import to_catalogues, truncated_power_law
    from cascadesweep.storage.store import RunStore
    from cascadesweep.sweep.stored import store_run

    sample = truncated_power_law(
        [L], tau_s=1.5, D=2.0, z=1.0, n_runs=1, n_per_run=n, seed=1000 + index,
        rounding="rint", duration_noise=0.2,
    )  # fmt: skip
    (ds,) = to_catalogues(
        sample, eta=ETA, thresholds=[FACTOR * math.pi * ETA],
        extra_attrs={"threshold_factors": [FACTOR]}, key_prefix=f"bench{index:05d}",
        rules=[f"c{FACTOR:g}"],
    )  # fmt: skip
    store_run(RunStore(store_url), str(ds.attrs["run_key"]), ds)
    return int(ds.sizes["avalanche"])


def _sweep_file(folder: Path, store: Path, runs: int) -> Path:
    doc = {
        "name": "bench-aggregate",
        "grid": {
            "L": L_VALUES,
            "eta": [ETA],
            "thresholds": [{"factor": FACTOR}],
            "seeds": max(1, runs // len(L_VALUES)),
        },
        "model": {"perturbations": 4, "warmup": 200, "trace_frames": 100, "sample_every": 50},
        "store": str(store),
        "tracking": {"enabled": False},
    }
    path = folder / "bench.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def _child(args: argparse.Namespace) -> None:
    """One measurement, in a fresh process: print wall time and memory as JSON."""
    from distributed import Client

    from cascadesweep.analysis.finite_size import Bootstrap
    from cascadesweep.jobs.aggregate import run_aggregate
    from cascadesweep.sweep.cluster import Compute
    from cascadesweep.sweep.config import load_sweep

    cfg = load_sweep(args.config)
    client = Client(args.address, timeout="30s")
    base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    t0 = time.perf_counter()
    catalogue = args.child == "catalogue"
    report = run_aggregate(
        cfg,
        boot=Bootstrap(args.n_boot, args.collapse_boot),
        track=False,
        method="catalogue" if catalogue else "stats",
        compute=Compute() if catalogue else Compute(client=client),
    )
    wall = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    rows = [c.row() for c in report.cells]
    client.close()
    print(
        json.dumps({"wall": wall, "peak_mib": peak, "base_mib": base, "rows": rows}, default=repr)
    )


def _measure(mode: str, config: Path, address: str, args: argparse.Namespace) -> dict:
    cmd = [
        sys.executable, __file__, "--child", mode, "--config", str(config), "--address", address,
        "--n-boot", str(args.n_boot), "--collapse-boot", str(args.collapse_boot),
    ]  # fmt: skip
    out = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if out.returncode != 0:
        raise RuntimeError(f"{mode} failed ({out.returncode}):\n{out.stderr[-3000:]}")
    return dict(json.loads(out.stdout.strip().splitlines()[-1]))


def _same_tables(a: list[dict], b: list[dict]) -> bool:
    for ra, rb in zip(a, b, strict=True):
        for k in set(ra) | set(rb):
            va, vb = ra.get(k), rb.get(k)
            if va != vb and not (va != va and vb != vb):  # NaN == NaN here
                return False
    return True


def main() -> None:
    ap = parser(
        __doc__,
        ("child", "config", "address"),
        avalanches=1e8,
        runs=1000,
        repeats=3,
        n_boot=200,
        collapse_boot=50,
    )
    ap.add_argument("--store", type=Path, default=None, help="Keep (or reuse) the store here.")
    ap.add_argument("--skip-catalogue", action="store_true", help="Only the statistics path.")
    args = ap.parse_args()
    if args.child:
        _child(args)
        return
    from distributed import Client

    from cascadesweep.storage.store import RunStore
    from cascadesweep.sweep.cluster import local_cluster

    n_total, n_runs = int(args.avalanches), int(args.runs)
    per_run = n_total // n_runs
    folder = Path(tempfile.mkdtemp(prefix="bench-agg-")) if args.store is None else args.store
    folder.mkdir(parents=True, exist_ok=True)
    store_dir = folder / "bench.zarr"
    config = _sweep_file(folder, store_dir, n_runs)
    print(f"CPU: {cpu_model()}, {os.cpu_count()} CPUs; load average {os.getloadavg()[0]:.1f}")
    print(f"store: {store_dir}: {n_runs} runs x {per_run} avalanches = {per_run * n_runs:.3g}")
    cluster = local_cluster(2)
    client = Client(cluster)
    try:
        store = RunStore(str(store_dir))
        have = len(store.complete_keys()) if store.exists() else 0
        if have != n_runs:
            t0 = time.perf_counter()
            Ls = [L_VALUES[i % len(L_VALUES)] for i in range(n_runs)]
            futs = [
                client.submit(_build_run, str(store_dir), i, Ls[i], per_run, pure=False)
                for i in range(n_runs)
            ]
            written = sum(client.gather(futs))
            print(f"wrote {written:.3g} avalanches in {time.perf_counter() - t0:.0f} s")
        size = sum(f.stat().st_size for f in (store_dir / "runs").rglob("*") if f.is_file())
        print(f"store on disk: {size / 2**20:.0f} MiB")
        modes = ["stats cold", "stats warm"] + ([] if args.skip_catalogue else ["catalogue"])
        results: dict[str, list[dict]] = {m: [] for m in modes}
        for r in range(args.repeats):
            for mode in modes:
                if mode == "stats cold":
                    shutil.rmtree(store_dir / "stats", ignore_errors=True)
                res = _measure(mode, config, cluster.scheduler_address, args)
                results[mode].append(res)
                print(
                    f"  repeat {r + 1} {mode:>10}: {res['wall']:7.1f} s, client peak "
                    f"{res['peak_mib']:7.0f} MiB (+{res['peak_mib'] - res['base_mib']:.0f})",
                    flush=True,
                )
    finally:
        client.close()
        cluster.close()
    print()
    print(
        f"| path ({per_run * n_runs:.3g} avalanches, {n_runs} runs, 2 workers) | wall (median) "
        "| client peak RSS | growth during the job | wall / catalogue | peak / catalogue |"
    )
    print("|---|---|---|---|---|---|")
    med = {
        m: {k: statistics.median(x[k] for x in v) for k in ("wall", "peak_mib", "base_mib")}
        for m, v in results.items()
    }
    ref = med.get("catalogue")
    for mode, m in med.items():
        ratio_w = f"{m['wall'] / ref['wall']:.3f}" if ref else "-"
        ratio_m = f"{m['peak_mib'] / ref['peak_mib']:.3f}" if ref else "-"
        print(
            f"| {mode} | {m['wall']:.1f} s | {m['peak_mib']:.0f} MiB "
            f"| {m['peak_mib'] - m['base_mib']:.0f} MiB | {ratio_w} | {ratio_m} |"
        )
    if "catalogue" in results:
        same = all(
            _same_tables(results["catalogue"][0]["rows"], results[m][i]["rows"])
            for m in ("stats cold", "stats warm")
            for i in range(args.repeats)
        )
        print(f"\nexponents tables of both paths equal: {same}")
    if args.store is None:
        shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    main()
