"""Reading run groups: Zarr alone (what RunStore does) against Zarr through Dask (the baseline).

``RunStore.open_group`` opens a run with ``xarray.open_zarr(..., chunks=None)``: the arrays
are read by Zarr into NumPy, with no Dask graph, so a distributed ``Client`` that is the
process's default never receives the read. The baseline is the same call with open_zarr's
default chunks (one Dask task per chunk, computed by ``load()``). Both read the same groups,
written here from real runs of the model (L = 32, ``--steps`` recorded steps)::

    .venv/bin/python benchmarks/bench_store_read.py --runs 30 --repeats 5
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
import xarray as xr
from _common import cpu_model, parser

from cascadesweep.model import simulate
from cascadesweep.params import SimulationParams
from cascadesweep.storage.store import RunStore
from cascadesweep.sweep.stored import store_run


def catalogue(seed: int, steps: int) -> xr.Dataset:
    """A real run of the perturbed-leader model at L = 32 (the kernels' catalogue)."""
    return simulate(SimulationParams(L=32, eta=0.2, seed=seed, steps=steps, warmup=500))


def read_all(targets: list[object], dask: bool) -> float:
    """CPU seconds to open and load every group."""
    t0 = time.process_time()
    for target in targets:
        kw = {} if dask else {"chunks": None}
        with xr.open_zarr(target, consolidated=False, zarr_format=3, **kw) as ds:
            ds.load()
    return time.process_time() - t0


def main() -> None:
    args = parser(__doc__, runs=30, repeats=5, steps=20_000).parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        store = RunStore(Path(tmp) / "s.zarr")
        keys = [f"k{i:04d}" for i in range(args.runs)]
        for i, key in enumerate(keys):
            store_run(store, key, catalogue(i, args.steps))
        targets = [store.backend.zarr_target(k) for k in keys]
        xr.testing.assert_equal(store.open_group(keys[0]), catalogue(0, args.steps))
        times: dict[str, list[float]] = {"dask (baseline)": [], "zarr alone": []}
        for _ in range(args.repeats):  # interleaved: both see the same machine load
            times["dask (baseline)"].append(read_all(targets, dask=True))
            times["zarr alone"].append(read_all(targets, dask=False))
    print(
        f"machine: {cpu_model()}; {args.runs} run groups (L = 32, {args.steps} steps), "
        f"median of {args.repeats}"
    )
    medians = {name: float(np.median(v)) for name, v in times.items()}
    for name, value in medians.items():
        print(f"  {name:16s} {value:7.3f} CPU-s  ({1e3 * value / args.runs:.1f} ms per group)")
    print(f"  ratio dask / zarr: {medians['dask (baseline)'] / medians['zarr alone']:.2f}")


if __name__ == "__main__":
    main()
