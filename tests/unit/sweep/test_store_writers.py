"""Nothing lost, nothing run twice: identical bytes per key, racing writers, leases, markers."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from cascadesweep.catalogue import build_catalogue
from cascadesweep.storage.run_meta import summary_digest
from cascadesweep.storage.store import RunStore
from cascadesweep.sweep.stored import store_run, verify_run_summary


def make(seed: int, kernel_seconds: float = 0.25) -> xr.Dataset:
    rng = np.random.default_rng(seed)
    recs = []
    for _ in range(2):
        n = 30
        d = rng.integers(1, 6, n)
        s = d + rng.integers(0, 9, n)
        recs.append(np.stack([s, d, np.arange(n) * 20, rng.integers(-1, 250, n), np.ones(n)], 1))
    return build_catalogue(
        thresholds=np.array([0.5, 1.2]),
        rules=["abs0.5", "c2.5"],
        records=recs,
        dropped=np.array([1, 2]),
        turning_hist=rng.integers(0, 50, 2000),
        polarization=rng.random(30),
        sample_every=10,
        polarization_mean=0.7,
        activity=rng.integers(0, 4, (2, 25)),
        attrs={
            "L": 8,
            "eta": 0.15,
            "seed": seed,
            "steps": 1000,
            "warmup": 100,
            "variant": "perturbed_leader",
            "perturb_every": 250,
            "kernel_seconds": kernel_seconds,
            "particle_updates_per_second": 64000 / kernel_seconds,
            "package_version": f"0.{seed}",
        },
    )


def _files(root: Path, key: str) -> dict[str, bytes]:
    base = root / "runs" / key
    return {p.relative_to(base).as_posix(): p.read_bytes() for p in base.rglob("*") if p.is_file()}


def test_same_key_same_bytes_whatever_the_timings(tmp_path):
    """Timings and versions go to the marker: two computations write identical groups."""
    a, b = RunStore(tmp_path / "a.zarr"), RunStore(tmp_path / "b.zarr")
    store_run(a, "k", make(3, kernel_seconds=1.0))
    store_run(b, "k", make(3, kernel_seconds=7.5))
    assert _files(tmp_path / "a.zarr", "k") == _files(tmp_path / "b.zarr", "k")
    # ... and reading puts the timings back, from the marker
    assert a.open_run("k").attrs["kernel_seconds"] == 1.0
    assert b.open_run("k").attrs["kernel_seconds"] == 7.5
    group_attrs = json.loads((tmp_path / "a.zarr" / "runs" / "k" / "zarr.json").read_text())
    assert "kernel_seconds" not in group_attrs["attributes"]


WRITER = textwrap.dedent(
    """
    import sys, time
    sys.path.insert(0, {tests!r})
    from test_store_writers import make
    from cascadesweep.storage.store import RunStore
    from cascadesweep.sweep.stored import store_run, verify_run_summary
    from cascadesweep.sweep.stored import store_run
    store = RunStore(sys.argv[1])
    me = int(sys.argv[2])
    while time.time() < float(sys.argv[3]):
        time.sleep(0.001)
    for key in range(20):
        store_run(store, f"k{{key:03d}}", make(key, kernel_seconds=0.1 + me))
    """
)


@pytest.mark.integration  # real processes (the thing tested): not the default tier
def test_racing_writer_processes_of_the_same_keys_all_verify(tmp_path):
    """Six processes write the same 20 keys at once, with different timings: every key ends
    complete and verified, no writer fails, nothing is left in the store's temporaries."""
    import time

    root = tmp_path / "s.zarr"
    RunStore(root).ensure()
    script = tmp_path / "writer.py"
    script.write_text(WRITER.format(tests=str(Path(__file__).parent)))
    go = time.time() + 3.0
    procs = [
        subprocess.Popen(
            [sys.executable, str(script), str(root), str(i), str(go)],
            stderr=subprocess.PIPE,
            text=True,
        )
        for i in range(6)
    ]
    errors = [p.communicate(timeout=300)[1] for p in procs]
    assert [p.returncode for p in procs] == [0] * 6, errors
    store = RunStore(root)
    assert store.complete_keys() == {f"k{k:03d}" for k in range(20)}
    assert all(verify_run_summary(store, k) for k in store.complete_keys())
    assert os.listdir(store.local_backend.writes_dir) == []
    for k in range(20):
        xr.testing.assert_equal(store.open_run(f"k{k:03d}")[["size"]], make(k)[["size"]])


def test_an_edited_marker_summary_is_not_trusted(tmp_path):
    root = tmp_path / "s.zarr"
    store = RunStore(root)
    store_run(store, "k", make(1))
    path = root / "complete" / "k" / "zarr.json"
    meta = json.loads(path.read_text())
    marker = meta["attributes"]["cascadesweep_complete"]
    marker["summary"]["n_avalanches"] = [999, 999]
    path.write_text(json.dumps(meta))
    # the summary no longer matches its digest: the run is not complete (recomputed)
    assert store.summaries() == {}
    # an edit that also fixes the digest is caught by recomputing the summary from the data
    marker["summary_sha256"] = summary_digest(marker["summary"])
    path.write_text(json.dumps(meta))
    assert store.summaries()["k"]["n_avalanches"] == [999, 999]
    assert store.verify_run("k") and not verify_run_summary(store, "k")


def test_a_lease_is_exclusive_and_a_dead_holders_lease_is_taken_over(tmp_path):
    store = RunStore(tmp_path / "s.zarr")
    store.ensure()
    lease = store.claim("k")
    assert lease is not None
    assert store.claim("k") is None  # held by a live process (this one)
    lease.release()
    again = store.claim("k")
    assert again is not None
    again.release()
    # a lease of a process that is gone is stale at once
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    import socket

    (store.local_backend.leases_dir / "k").write_text(
        json.dumps({"token": "x", "host": socket.gethostname(), "pid": dead.pid})
    )
    taken = store.claim("k")
    assert taken is not None
    # and one not renewed for longer than the TTL is stale too
    taken.release()
    (store.local_backend.leases_dir / "k").write_text(
        json.dumps({"token": "y", "host": "elsewhere", "pid": 1})
    )
    assert store.claim("k", ttl_s=3600) is None
    old = 10**9
    os.utime(store.local_backend.leases_dir / "k", (old, old))
    assert store.claim("k", ttl_s=3600) is not None


def test_clean_temporaries_removes_stale_leases_and_old_temporaries(tmp_path):
    root = tmp_path / "s.zarr"
    store = RunStore(root)
    store.ensure()
    store.local_backend.leases_dir.mkdir()
    (store.local_backend.leases_dir / "k").write_text(
        json.dumps({"token": "z", "host": "elsewhere", "pid": 1})
    )
    os.utime(store.local_backend.leases_dir / "k", (10**9, 10**9))
    (store.local_backend.writes_dir / "k-0123").mkdir()
    os.utime(store.local_backend.writes_dir / "k-0123", (10**9, 10**9))
    (store.local_backend.writes_dir / "marker-k-0456").mkdir()  # fresh: a write in progress, kept
    # an older version's temporaries inside the store: cleaned, then the empty folder goes
    (root / ".tmp").mkdir()
    (root / ".tmp" / "zarr.json").write_text("{}")
    (root / ".tmp" / "k-old").mkdir()
    os.utime(root / ".tmp" / "k-old", (10**9, 10**9))
    assert store.clean_temporaries(older_than_s=3600) == 3
    assert sorted(os.listdir(store.local_backend.writes_dir)) == ["marker-k-0456"]
    assert os.listdir(store.local_backend.leases_dir) == []
    assert not (root / ".tmp").exists()


def test_a_schema_1_run_is_still_read_with_rule_labels(tmp_path):
    """A run written by schema 1 (no rule labels) opens in the current schema."""
    root = tmp_path / "s.zarr"
    store = RunStore(root)
    ds = make(2)
    store_run(store, "k", ds)
    # rewrite the group as schema 1 wrote it: no rule labels, no index coordinates
    group = root / "runs" / "k"
    old = xr.open_zarr(group, consolidated=False).load()
    old = old.drop_vars(
        ["rule", "threshold_rule", "threshold_index", "turning_bin", "sample", "trace_frame"],
        errors="ignore",  # a store leaves trace_frame out (catalogue.IMPLICIT_INDEXES)
    )
    old.attrs.update(
        schema_version=1, threshold_factors="[2.5]", thresholds="[0.5]", eta=1.2 / (2.5 * np.pi)
    )
    legacy = tmp_path / "legacy.zarr"
    for var in old.variables.values():
        var.encoding = {}
    old.to_zarr(legacy, zarr_format=3, consolidated=False)
    from cascadesweep.catalogue import upgrade_catalogue

    up = upgrade_catalogue(xr.open_zarr(legacy, consolidated=False).load())
    assert up["threshold_rule"].values.tolist() == ["abs0.5", "c2.5"]
    assert (up["rule"].values == np.where(up["threshold"].values == 0.5, "abs0.5", "c2.5")).all()
    assert up.attrs["schema_version"] == 2 and up.attrs["upgraded_from_schema"] == 1


@pytest.mark.integration  # real processes (the thing tested): not the default tier
@pytest.mark.parametrize("n", [2])
def test_two_clients_computing_one_run_compute_it_once(tmp_path, n):
    """Two worker processes handed the same run at the same instant: one computes, the
    other waits on its lease and returns the stored run."""
    import time

    from cascadesweep.params import make_params
    from cascadesweep.sweep.plan import run_key

    params = make_params(L=12, eta=0.2, steps=20_000, warmup=200, threshold_factors=(2.5,))
    key = run_key(params)
    root = tmp_path / "s.zarr"
    RunStore(root).ensure()
    script = tmp_path / "client.py"
    script.write_text(
        textwrap.dedent(
            f"""
            import json, sys, time
            from cascadesweep.params import make_params
            from cascadesweep.sweep.runner import execute_run
            p = make_params(L=12, eta=0.2, steps=20_000, warmup=200, threshold_factors=(2.5,))
            while time.time() < float(sys.argv[1]):
                time.sleep(0.001)
            out = execute_run(p, {key!r}, {str(root)!r}, 2000)
            print(json.dumps(out["computed"]))
            """
        )
    )
    go = time.time() + 4.0
    procs = [
        subprocess.Popen([sys.executable, str(script), str(go)], stdout=subprocess.PIPE, text=True)
        for _ in range(n)
    ]
    flags = [json.loads(p.communicate(timeout=300)[0]) for p in procs]
    assert sorted(flags) == [False, True]
    assert verify_run_summary(RunStore(root), key)


def test_the_store_is_self_describing_and_temporaries_stay_outside(tmp_path):
    """open_datatree sees runs and markers only, a run opens with xarray's defaults and no
    warning, and the root group names the versions and the sweeps."""
    import warnings

    root = tmp_path / "s.zarr"
    store = RunStore(root)
    store.ensure(sweep="alpha")
    store_run(store, "k", make(1))
    store.ensure(sweep="beta")
    lease = store.claim("other")  # a lease and a write folder exist beside the store
    assert lease is not None
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        tree = xr.open_datatree(root, engine="zarr", consolidated=False)
        assert set(tree.children) == {"runs", "complete"}
        assert set(tree["runs"].children) == {"k"}
        ds = xr.open_zarr(root / "runs" / "k")
        assert ds["size"].attrs["units"] == "particles" and "long_name" in ds["size"].attrs
    meta = json.loads((root / "zarr.json").read_text())["attributes"]["cascadesweep"]
    from cascadesweep.kernels import RESULTS_VERSION
    from cascadesweep.params import SCHEMA_VERSION

    assert meta["sweeps"] == ["alpha", "beta"]
    assert (meta["schema_version"], meta["results_version"]) == (SCHEMA_VERSION, RESULTS_VERSION)
    lease.release()
