"""What one local Dask worker process costs before its first run: CPU seconds per worker.

Starts the sweep's local cluster (``cascadesweep.sweep.cluster.local_cluster``) with
``--workers`` workers and reads each worker process's CPU time after it has started, then after
it has imported the run task's module (``cascadesweep.sweep.runner``: xarray, Zarr, Numba and
the package). The baseline in the same run is the start alone::

    .venv/bin/python benchmarks/bench_worker_start.py --workers 2
"""

from __future__ import annotations

import os
import time

import psutil
from _common import cpu_model, parser


def _cpu(pids: list[int]) -> list[float]:
    return [sum(psutil.Process(p).cpu_times()[:2]) for p in pids]


def _import_runner() -> None:
    import cascadesweep.sweep.runner  # noqa: F401


def main() -> None:
    args = parser(__doc__, workers=2).parse_args()
    from distributed import Client

    from cascadesweep.sweep.cluster import local_cluster

    t0 = time.perf_counter()
    cluster = local_cluster(args.workers)
    client = Client(cluster)
    wall = time.perf_counter() - t0
    try:
        pids = sorted(client.run(os.getpid).values())
        time.sleep(1.0)  # let the workers settle after their start
        started = _cpu(pids)
        client.run(_import_runner)
        imported = _cpu(pids)
    finally:
        client.close()
        cluster.close()
    print(f"machine: {cpu_model()}; {args.workers} local workers, cluster up in {wall:.1f} s wall")
    for pid, a, b in zip(pids, started, imported, strict=True):
        print(f"  worker {pid}: started {a:.2f} CPU-s (baseline), +{b - a:.2f} importing runs")


if __name__ == "__main__":
    main()
