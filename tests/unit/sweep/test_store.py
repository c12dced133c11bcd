"""Run store: atomic visibility, torn groups never read, checksums, local and fsspec stores."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from sweep_helpers import group_files

from cascadesweep.errors import StoreError
from cascadesweep.storage.store import RunStore
from cascadesweep.sweep.stored import store_run

CATALOGUE_SRC = """
import numpy as np
from cascadesweep.catalogue import build_catalogue

def make(seed, kernel_seconds=0.25, n=40):
    rng = np.random.default_rng(seed)
    recs = []
    for _ in range(2):
        d = rng.integers(1, 6, n); s = d + rng.integers(0, 9, n)
        ni = np.minimum(s, rng.integers(1, 4, n))
        recs.append(np.stack([s, d, np.arange(n) * 20, rng.integers(-1, 250, n), ni], 1))
    return build_catalogue(
        thresholds=np.array([0.5, 1.2]), records=recs, dropped=np.array([1, 2]),
        turning_hist=rng.integers(0, 50, 2000), polarization=rng.random(30), sample_every=10,
        polarization_mean=0.7, activity=rng.integers(0, 4, (2, 25)),
        attrs={"L": 8 + seed % 2 * 4, "eta": 0.1, "seed": seed, "run_key": f"k{seed:04d}",
               "steps": 1000, "warmup": 100, "rho": 1.0, "kernel_seconds": kernel_seconds,
               "particle_updates_per_second": 64000 / kernel_seconds},
    )
"""
_ns: dict = {}
exec(CATALOGUE_SRC, _ns)
make = _ns["make"]


@pytest.fixture(params=["local", "memory"])
def store(request, tmp_path):
    if request.param == "local":
        yield RunStore(tmp_path / "s.zarr")
    else:
        url = f"memory://{tmp_path.name}/s.zarr"
        yield RunStore(url)
        import fsspec

        fsspec.filesystem("memory").rm(f"/{tmp_path.name}", recursive=True)


def test_roundtrip_and_summary(store):
    ds = make(1)
    marker = store_run(store, "k0001", ds)
    assert store.complete_keys() == {"k0001"}
    back = store.open_run("k0001")
    xr.testing.assert_identical(back, ds)
    s = marker["summary"]
    assert s["n_avalanches"] == [40, 40] and s["dropped"] == [1, 2]
    assert s["L"] == 12 and s["seed"] == 1 and s["particle_updates"] == 144 * 1100
    assert store.summaries() == {"k0001": s}
    # idempotent: a second write of a complete key writes nothing and returns the marker
    assert store_run(store, "k0001", make(1, kernel_seconds=9.0)) == marker


def test_reads_stay_in_this_process_whatever_dask_scheduler_is_the_default(store):
    """A distributed ``Client`` made the default (a notebook's, or one a failed start left
    behind) sets Dask's ``scheduler``; reading a run must not send work there: its workers
    may not see the store, and a test process hung on one such read (2026-12-25)."""
    import dask

    ds = make(2)
    store_run(store, "k0002", ds)

    def elsewhere(*args, **kwargs):
        raise AssertionError("a read was sent to the default Dask scheduler")

    with dask.config.set(scheduler=elsewhere):
        back = store.open_run("k0002")
        avalanches, runs = store.load_catalogue()
    xr.testing.assert_identical(back, ds)
    assert int(avalanches.sizes["avalanche"]) == 80 and list(runs["run_key"].values) == ["k0002"]


def test_content_digest_ignores_timings_only(store):
    a = store_run(store, "a", make(3, kernel_seconds=0.1))
    b = store_run(store, "b", make(3, kernel_seconds=7.0))
    ds = make(3)
    ds["size"].values[0] += 1
    c = store_run(store, "c", ds)
    assert a["content_sha256"] == b["content_sha256"] != c["content_sha256"]


def test_load_catalogue_concatenates_complete_runs(store):
    for seed in range(3):
        store_run(store, f"k{seed:04d}", make(seed))
    table, runs = store.load_catalogue()
    assert table.sizes["avalanche"] == 3 * 80
    assert sorted(set(table["seed"].values.tolist())) == [0, 1, 2]
    assert runs.sizes["run"] == 3
    one, _ = store.load_catalogue(["k0002"])
    assert one.sizes["avalanche"] == 80
    with pytest.raises(StoreError, match="not complete"):
        store.load_catalogue(["nope"])


def test_torn_groups_are_invisible_and_replaced(tmp_path):
    root = tmp_path / "s.zarr"
    store = RunStore(root)
    store_run(store, "good", make(1))
    # A crash between making the group visible and writing its marker leaves this:
    shutil.copytree(root / "runs" / "good", root / "runs" / "torn")
    # A crash in the middle of an object-store upload leaves a group missing files and a
    # marker that does not match (simulated by truncating a chunk after marking):
    store_run(store, "cut", make(2))
    chunk = root / "runs" / "cut" / "size" / "c" / "0"
    chunk.write_bytes(chunk.read_bytes()[:-3])
    assert store.complete_keys() == {"good"}
    assert store.torn_keys() == {"torn", "cut"}
    for key in ("torn", "cut"):
        with pytest.raises(StoreError, match="not complete"):
            store.open_run(key)
    table, _ = store.load_catalogue()
    assert table.sizes["avalanche"] == 80  # only the good run is read
    # writing the key again replaces the torn group with a complete one
    store_run(store, "cut", make(2))
    assert store.complete_keys() == {"good", "cut"}
    xr.testing.assert_identical(store.open_run("cut"), make(2))


def test_same_size_corruption_is_never_read(tmp_path):
    store = RunStore(tmp_path / "s.zarr")
    store_run(store, "k", make(4))
    chunk = tmp_path / "s.zarr" / "runs" / "k" / "duration" / "c" / "0"
    data = bytearray(chunk.read_bytes())
    data[-1] ^= 0xFF
    chunk.write_bytes(bytes(data))
    assert not store.verify_run("k")
    with pytest.raises(StoreError, match="checksums"):
        store.open_run("k")
    store.invalidate("k")
    assert store.complete_keys() == set()


def test_concurrent_writers_of_one_key_leave_one_complete_group(tmp_path):
    store = RunStore(tmp_path / "s.zarr")
    ds = make(5)
    errors: list[BaseException] = []

    def write():
        try:
            store_run(RunStore(tmp_path / "s.zarr"), "k", ds)
        except BaseException as exc:  # pragma: no cover - reported below
            errors.append(exc)

    threads = [threading.Thread(target=write) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    assert store.complete_keys() == {"k"} and store.verify_run("k")
    assert sorted(os.listdir(tmp_path / "s.zarr" / "runs")) == ["k", "zarr.json"]
    assert os.listdir(store.local_backend.writes_dir) == []


def test_reader_never_sees_a_partial_run_while_a_writer_works(tmp_path):
    root = tmp_path / "s.zarr"
    RunStore(root).ensure()
    done = threading.Event()
    seen: set[str] = set()
    failures: list[str] = []

    def read_loop():
        reader = RunStore(root)
        while not done.is_set():
            for key in reader.complete_keys():
                try:
                    ds = reader.open_run(key)
                except Exception as exc:  # pragma: no cover - the failure we look for
                    failures.append(f"{key}: {exc}")
                else:
                    assert int(ds["n_avalanches"].sum()) == 80
                    seen.add(key)

    t = threading.Thread(target=read_loop)
    t.start()
    writer = RunStore(root)
    for seed in range(8):
        store_run(writer, f"k{seed:04d}", make(seed))
    done.set()
    t.join()
    assert not failures
    assert seen  # the reader did read runs while they were being added


@pytest.mark.integration  # real processes (the thing tested): not the default tier
def test_a_writer_killed_mid_write_leaves_only_complete_runs(tmp_path):
    root = tmp_path / "s.zarr"
    script = tmp_path / "writer.py"
    script.write_text(
        CATALOGUE_SRC
        + "\nimport sys\nfrom cascadesweep.storage.store import RunStore\n"
        + "from cascadesweep.sweep.stored import store_run\n"
        + "st = RunStore(sys.argv[1])\nprint('ready', flush=True)\n"
        + "for seed in range(400):\n    store_run(st, f'k{seed:04d}', make(seed))\n"
    )
    proc = subprocess.Popen([sys.executable, str(script), str(root)], stdout=subprocess.PIPE)
    assert proc.stdout is not None and proc.stdout.readline().strip() == b"ready"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and len(RunStore(root).complete_keys()) < 5:
        time.sleep(0.01)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    proc.stdout.close()
    store = RunStore(root)
    complete = store.complete_keys()
    assert 5 <= len(complete) < 400
    for key in complete:
        assert store.verify_run(key)
        xr.testing.assert_identical(store.open_run(key), make(int(key[1:])))
    # whatever the kill left behind (a temporary, a group without marker) is not a run
    leftovers = os.listdir(RunStore(root).local_backend.writes_dir)
    assert set(store.torn_keys()) | set(complete) == set(os.listdir(root / "runs")) - {"zarr.json"}
    # re-writing every key completes the store; identical content to a clean write
    for seed in range(len(complete) + 2):
        store_run(store, f"k{seed:04d}", make(seed))
    clean = RunStore(tmp_path / "clean.zarr")
    for seed in range(len(complete) + 2):
        key = f"k{seed:04d}"
        store_run(clean, key, make(seed))
        a = group_files(root, key)
        b = group_files(tmp_path / "clean.zarr", key)
        assert a == b
    del leftovers


def test_marker_is_a_zarr_group_and_the_store_walks_without_warnings(tmp_path):
    import zarr

    store = RunStore(tmp_path / "s.zarr")
    store_run(store, "k", make(6))
    root = zarr.open_group(str(tmp_path / "s.zarr"), mode="r")
    names = {name for name, _ in root.members(max_depth=None)}
    assert {"runs", "complete", "runs/k", "complete/k", "runs/k/size"} <= names
    marker = json.loads((tmp_path / "s.zarr" / "complete" / "k" / "zarr.json").read_text())
    assert marker["attributes"]["cascadesweep_complete"]["key"] == "k"
    assert np.array_equal(root["runs/k/size"][:], make(6)["size"].values)


def test_store_error_on_unwritable_location(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    with pytest.raises(StoreError, match="cannot write run"):
        store_run(RunStore(blocker / "s.zarr"), "k", make(1))


def test_clean_temporaries_removes_only_old_ones(tmp_path):
    store = RunStore(tmp_path / "s.zarr")
    store.ensure()
    old = store.local_backend.writes_dir / "k-old"
    new = store.local_backend.writes_dir / "k-new"
    old.mkdir()
    new.mkdir()
    os.utime(old, (time.time() - 7200, time.time() - 7200))
    assert store.clean_temporaries(older_than_s=3600) == 1
    assert not old.exists() and new.exists()


def test_file_url_is_a_local_store(tmp_path):
    store = RunStore(f"file://{tmp_path / 's.zarr'}")
    assert store.local
    store_run(store, "k", make(1))
    assert (Path(tmp_path) / "s.zarr" / "runs" / "k" / "zarr.json").exists()
