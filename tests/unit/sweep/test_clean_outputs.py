"""Outputs a user opens directly: a `simulate --out` store opens in xarray without a warning
(the test run turns warnings into errors), and a complete sweep leaves no empty temporaries."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import xarray as xr
from sweep_helpers import write_sweep
from typer.testing import CliRunner

from cascadesweep.cli import app
from cascadesweep.storage.store import RunStore
from cascadesweep.sweep.config import load_sweep
from cascadesweep.sweep.runner import remove_empty_work_dirs, run_sweep


def test_a_simulate_store_opens_in_xarray_without_a_warning(tmp_path):
    out = tmp_path / "run.zarr"
    args = ["simulate", "--l", "8", "--eta", "0.2", "--steps", "500", "--warmup", "100",
            "--no-progress", "--out", str(out)]  # fmt: skip
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with xr.open_zarr(out) as ds:  # xarray's defaults: consolidated metadata first
            assert ds.attrs["L"] == 8 and ds.sizes["avalanche"] == int(ds["n_avalanches"].sum())
            sizes = ds["size"].values
    with xr.open_zarr(out, consolidated=False) as plain:  # the arrays themselves agree
        assert np.array_equal(plain["size"].values, sizes)


def test_a_complete_sweep_leaves_no_empty_temporaries(tmp_path):
    from distributed import Client

    path = write_sweep(tmp_path, grid={"L": [8], "eta": [0.2], "seeds": 2})
    cfg = load_sweep(path, sets=["tracking.enabled=false"])
    with Client(processes=False, n_workers=1, threads_per_worker=1, dashboard_address=None) as c:
        report = run_sweep(cfg, c, progress=False, echo=lambda _m: None)
    assert len(report.computed) == 2
    store = RunStore(cfg.store)
    assert not store.local_backend.work_dir.exists(), sorted(
        p.name for p in store.local_backend.work_dir.rglob("*")
    )
    assert store.complete_keys() == set(report.computed)


def test_a_lease_held_by_another_client_keeps_the_folders(tmp_path):
    store = RunStore(str(tmp_path / "s.zarr"))
    store.ensure()
    lease = store.claim("a" * 24, 60.0)  # another client computing a run now
    assert lease is not None
    remove_empty_work_dirs(store)
    assert store.local_backend.leases_dir.is_dir() and any(store.local_backend.leases_dir.iterdir())
    assert store.local_backend.writes_dir.is_dir()  # not touched while a run is being computed
    lease.release()
    remove_empty_work_dirs(store)
    assert not store.local_backend.work_dir.exists()
    assert Path(store.root).is_dir()  # the store itself stays
