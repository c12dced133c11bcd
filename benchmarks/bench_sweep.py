"""Sweep-service scaling and overhead: the same sweep on 1 and 2 local workers.

    .venv/bin/python benchmarks/bench_sweep.py [--task-seconds 10] [--tasks 4] [--repeats 3]

Every task is one run of about ``--task-seconds`` of kernel time (the run
length is calibrated in this process first). For each worker count a local
cluster is started and warmed (Numba cache loaded on every worker); then the
sweep is submitted ``--repeats`` times, each into a fresh store with MLflow
tracking on (local SQLite), so every repeat computes and stores every run.

Printed per worker count (medians over repeats): wall time of the submission,
total kernel seconds reported by the runs, and the overhead

    overhead = (workers * wall - sum(kernel seconds)) / sum(kernel seconds),

i.e. every worker-second not spent in the kernel (scheduling, store writes,
tracking, idle tail) as a fraction of kernel time, and the critical-path
overhead (wall - busiest worker's kernel seconds) / busiest worker's kernel
seconds, which leaves out the idle tail of an uneven split; then the
speed-up wall(1 worker) / wall(2 workers), and the same at equal per-task
kernel time (on a shared 2-core machine each kernel slows down when two
run). Cluster start-up is excluded (paid once per session). Timings are only
comparable on an otherwise idle machine: the load average is printed before
and after.
"""

from __future__ import annotations

import json
import math
import os
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import yaml
from _common import parser


def _calibrate(L: int, eta: float) -> float:
    """Particle updates per second of the kernel in this process (after JIT)."""
    from cascadesweep.model import SimulationParams, simulate

    p = SimulationParams(L=L, eta=eta, steps=250 * 20, warmup=0, threshold_factors=(2.5,))
    simulate(p)
    ds = simulate(p)
    return float(ds.attrs["particle_updates_per_second"])


def _warm_worker() -> float:
    """Load the Numba cache and the Zarr write path on a worker (untimed)."""
    from cascadesweep.model import SimulationParams, simulate
    from cascadesweep.storage.store import RunStore
    from cascadesweep.sweep.stored import store_run

    t0 = time.perf_counter()
    ds = simulate(SimulationParams(L=8, eta=0.2, steps=500, warmup=0))
    with tempfile.TemporaryDirectory() as tmp:
        store_run(RunStore(tmp), "warm", ds)
    return time.perf_counter() - t0


def _sweep_file(directory: Path, name: str, workers: int, args: Any, perturbations: int) -> Path:
    data = {
        "name": name,
        "grid": {
            "L": [args.L],
            "eta": [args.eta],
            "thresholds": [{"factor": 2.5}, {"factor": 2.8}],
            "seeds": args.tasks,
        },
        "model": {"perturbations": perturbations, "warmup": 0, "trace_frames": 1000},
        "store": f"{name}.zarr",
        "tracking": {"uri": f"sqlite:///{directory / 'mlflow.db'}"},
        "cluster": {"kind": "local", "workers": workers},
        "retries": 0,
    }
    path = directory / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def main() -> None:
    ap = parser(__doc__, task_seconds=10.0, tasks=4, repeats=3, L=32, eta=0.2)
    ap.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = ap.parse_args()

    from cascadesweep.sweep.cluster import open_client
    from cascadesweep.sweep.config import load_sweep
    from cascadesweep.sweep.runner import run_sweep
    from cascadesweep.sweep.tracking import SweepTracker

    load0 = os.getloadavg()
    ups = _calibrate(args.L, args.eta)
    n = round(args.L**2)
    perturbations = max(1, math.ceil(args.task_seconds * ups / (n * 250)))
    print(
        f"calibration: {ups / 1e6:.2f} M particle-updates/s -> {perturbations} perturbations "
        f"({perturbations * 250} steps) per run at L={args.L}; {args.tasks} runs per sweep"
    )
    results: dict[int, dict[str, Any]] = {}
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
        root = Path(tmp)
        for workers in (1, 2):
            walls: list[float] = []
            kernels: list[float] = []
            busiest: list[float] = []
            warm = load_sweep(_sweep_file(root, f"bench-w{workers}-warm", workers, args, 1))
            with open_client(warm, echo=lambda m: None) as client:
                # untimed: Numba cache on every worker, MLflow import and database creation
                client.run(_warm_worker)
                SweepTracker(warm, echo=lambda m: None).start()
                for r in range(args.repeats):
                    path = _sweep_file(root, f"bench-w{workers}-r{r}", workers, args, perturbations)
                    cfg = load_sweep(path)
                    t0 = time.perf_counter()
                    report = run_sweep(cfg, client, progress=False, echo=lambda m: None)
                    wall = time.perf_counter() - t0
                    assert len(report.computed) == args.tasks, report
                    walls.append(wall)
                    kernels.append(report.kernel_seconds)
                    per_worker: dict[str, float] = {}
                    for worker, seconds in report.tasks.values():
                        per_worker[worker] = per_worker.get(worker, 0.0) + seconds
                    busiest.append(max(per_worker.values()))
                    print(
                        f"  workers={workers} repeat={r}: wall {wall:7.2f} s, kernel "
                        f"{report.kernel_seconds:7.2f} s, tracking "
                        f"{'ok' if report.tracking_error is None else report.tracking_error}"
                    )
            wall, kernel = statistics.median(walls), statistics.median(kernels)
            critical = statistics.median((w - b) / b for w, b in zip(walls, busiest, strict=True))
            results[workers] = {
                "wall_s": wall,
                "kernel_s": kernel,
                "overhead": (workers * wall - kernel) / kernel,
                "critical_overhead": critical,
                "mean_task_kernel_s": kernel / args.tasks,
                "walls": walls,
            }
    speedup = results[1]["wall_s"] / results[2]["wall_s"]
    load1 = os.getloadavg()
    print()
    print(
        f"{'workers':>7} {'wall s':>8} {'kernel s':>9} {'task s':>7} {'overhead':>9} "
        f"{'critical':>9}"
    )
    for w, r in results.items():
        print(
            f"{w:>7} {r['wall_s']:>8.2f} {r['kernel_s']:>9.2f} {r['mean_task_kernel_s']:>7.2f} "
            f"{100 * r['overhead']:>8.2f}% {100 * r['critical_overhead']:>8.2f}%"
        )
    k1 = results[1]["mean_task_kernel_s"]
    k2 = results[2]["mean_task_kernel_s"]
    print(
        f"kernel time per task grew {k2 / k1:.2f}x with 2 workers (CPU contention); "
        f"speed-up at equal per-task kernel time {speedup * k2 / k1:.2f}x"
    )
    print(f"speed-up 1 -> 2 workers: {speedup:.2f}x (target >= 1.8x); overhead target <= 5%")
    print(f"load average before {load0[0]:.2f}, after {load1[0]:.2f} (cores: {os.cpu_count()})")
    if args.json:
        args.json.write_text(
            json.dumps({"results": results, "speedup": speedup, "load": [load0, load1]}, indent=2)
        )


if __name__ == "__main__":
    main()
