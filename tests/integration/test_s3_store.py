"""The Zarr store on S3 for real: moto's server on 127.0.0.1 (tests/fixtures/s3_helpers.py), s3fs.

Credentials come from the environment (AWS_ACCESS_KEY_ID, AWS_SECRET_ACCESS_KEY),
the endpoint from the sweep file's ``store_options``, as docs/how-to/s3.md documents.
Objects are compared with a local reference store computed serially, read
straight from S3 with s3fs (no cascadesweep code), byte for byte except the
two timing attributes of each group's zarr.json.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import uuid
from pathlib import Path

import psutil
import pytest
from process_helpers import (
    listening_addresses,
    start_process,
    stop_process,
    tail,
    tree_pids,
    wait_until,
)
from sweep_helpers import (
    BIN,
    VOLATILE,
    assert_same_run,
    cli_process,
    free_port,
    group_files,
    reference_store,
    running,
    scheduler_cmd,
    wait_for_port,
    wait_workers,
    worker_cmd,
    write_sweep,
)

from cascadesweep.errors import StoreError
from cascadesweep.storage.store import RunStore
from cascadesweep.sweep.config import load_sweep
from cascadesweep.sweep.plan import plan_runs

pytestmark = [pytest.mark.integration, pytest.mark.s3, pytest.mark.timeout(600)]

# Every command in its own process, as users run them: s3fs caches file systems (with their
# credentials and connections) per process, which in-process calls would share.
cli = cli_process

HANG_PRELOAD = Path(__file__).resolve().parents[1] / "fixtures" / "hang_before_marker.py"


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The tiny sweep computed serially into a local store."""
    d = tmp_path_factory.mktemp("s3-ref")
    cfg = load_sweep(write_sweep(d, name="tiny"))
    return reference_store(cfg, d / "ref.zarr")


def _s3_sweep(directory: Path, s3, bucket: str, name: str = "tiny", **changes) -> Path:
    return write_sweep(
        directory, name=name, store=f"s3://{bucket}/sweeps/{name}.zarr",
        store_options={"endpoint_url": s3.endpoint}, tracking={"enabled": False}, **changes,
    )  # fmt: skip


def _bucket(s3) -> str:
    name = f"cs-{uuid.uuid4().hex[:12]}"
    s3.make_bucket(name)
    return name


def _objects(fs, root: str, key: str) -> dict[str, bytes]:
    base = f"{root}/runs/{key}"
    return {p[len(base) + 1 :]: fs.cat_file(p) for p in fs.find(base)}


def _assert_same_as_reference(fs, root: str, ref: Path, keys) -> None:
    listed = sorted(p.rsplit("/", 1)[-1] for p in fs.ls(f"{root}/runs", detail=False))
    assert listed == sorted([*keys, "zarr.json"])  # every run once, the group's metadata
    for key in keys:
        got, want = _objects(fs, root, key), group_files(ref, key)
        assert sorted(got) == sorted(want), key
        for rel in want:
            if rel == "zarr.json":
                a, b = json.loads(got[rel]), json.loads(want[rel])
                for meta in (a, b):
                    for v in VOLATILE:
                        meta["attributes"].pop(v, None)
                assert a == b, key
            else:
                assert got[rel] == want[rel], f"{key}/{rel}"


def test_sweep_on_s3_status_verify_and_recompute(tmp_path, s3, reference):
    assert s3.listening() == [s3.endpoint.removeprefix("http://")]
    bucket = _bucket(s3)
    path = _s3_sweep(tmp_path, s3, bucket)
    cfg = load_sweep(path)
    keys = sorted(s.key for s in plan_runs(cfg))
    proc = cli("submit", str(path), "--no-progress")
    assert proc.returncode == 0, proc.stderr
    assert "12/12 runs stored (12 computed now)" in proc.stdout
    fs, root = s3.fs(), f"{bucket}/sweeps/tiny.zarr"
    _assert_same_as_reference(fs, root, reference, keys)
    assert sorted(p.rsplit("/", 1)[-1] for p in fs.ls(f"{root}/complete", detail=False)) == [
        *keys,
        "zarr.json",
    ]
    status = cli("status", str(path), "--verify")
    assert status.returncode == 0, status.stderr
    assert "runs: 12/12 complete" in status.stdout and "checksums: 0 corrupted" in status.stdout

    # corrupted after completion (same size, one byte changed): verify names it, submit fixes it
    victim = keys[3]
    chunk = f"{root}/runs/{victim}/turning_hist/c/0"
    data = bytearray(fs.cat_file(chunk))
    data[len(data) // 2] ^= 0x55
    fs.pipe_file(chunk, bytes(data))
    status = cli("status", str(path), "--verify")
    assert status.returncode == 1 and f"checksums: 1 corrupted: {victim}" in status.stdout
    with pytest.raises(StoreError, match="checksums"):
        RunStore(cfg.store, cfg.store_options).open_run(victim)
    again = cli("submit", str(path), "--no-progress", "--verify")
    assert again.returncode == 0, again.stderr
    assert "(1 computed now)" in again.stdout
    _assert_same_as_reference(s3.fs(), root, reference, keys)
    ds = RunStore(cfg.store, cfg.store_options).open_run(victim)
    assert ds.attrs["run_key"] == victim

    # export from S3, import into a local store: the same runs, byte for byte
    archive = tmp_path / "tiny.zip"
    exported = cli("export", str(path), "--out", str(archive))
    assert exported.returncode == 0, exported.stderr
    assert "exported 12 runs" in exported.stdout
    (tmp_path / "local").mkdir()
    local = write_sweep(tmp_path / "local", name="tiny")
    imported = cli("import", str(archive), str(local))
    assert imported.returncode == 0, imported.stderr
    assert "imported 12 runs" in imported.stdout
    local_store = Path(load_sweep(local).store)
    for key in keys:
        assert_same_run(local_store, reference, key)


def test_worker_killed_between_data_and_marker(tmp_path, s3, reference):
    bucket = _bucket(s3)
    path = _s3_sweep(tmp_path, s3, bucket)
    cfg = load_sweep(path)
    keys = sorted(s.key for s in plan_runs(cfg))
    fs, root = s3.fs(), f"{bucket}/sweeps/tiny.zarr"
    logs = tmp_path / "logs"
    logs.mkdir()
    signal_file = tmp_path / "marker-signal"
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    with running(scheduler_cmd(port), logs / "scheduler.log") as sched:
        wait_for_port(port, sched)
        victim = start_process(
            [*worker_cmd(port, "victim"), "--preload", str(HANG_PRELOAD)],
            logs / "victim.log",
            env={**s3.env, "CASCADESWEEP_TEST_MARKER_SIGNAL": str(signal_file)},
        )
        try:
            wait_workers(port, 1)
            bound = listening_addresses([*tree_pids(sched), *tree_pids(victim)])
            assert len(bound) >= 4 and all(a.startswith("127.0.0.1:") for a in bound), bound
            client = subprocess.Popen(
                [str(BIN / "cascadesweep"), "submit", str(path), "--scheduler", address,
                 "--no-progress"],
                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            )  # fmt: skip

            def at_marker() -> bool:
                assert client.poll() is None, client.communicate()
                return signal_file.exists()

            wait_until(at_marker, 300, f"no marker was reached:\n{tail(logs / 'victim.log')}")
            torn = signal_file.read_text()
            tree = [psutil.Process(victim.pid), *psutil.Process(victim.pid).children(True)]
            for p in tree:
                p.send_signal(signal.SIGKILL)
            psutil.wait_procs(tree, timeout=10)
        finally:
            stop_process(victim)
        # the run's data is on the server, its marker is not: the run does not exist for readers
        assert _objects(fs, root, torn), "the data objects were not written"
        assert not fs.exists(f"{root}/complete/{torn}/zarr.json")
        store = RunStore(cfg.store, cfg.store_options)
        assert torn not in store.complete_keys() and store.torn_keys() == {torn}
        with pytest.raises(StoreError, match="not complete"):
            store.open_run(torn)
        status = cli("status", str(path))
        assert "torn groups (ignored, recomputed on submit): 1" in status.stdout
        assert "runs: 0/12 complete" in status.stdout
        client.send_signal(signal.SIGINT)
        _out, err = client.communicate(timeout=120)
        assert client.returncode == 130, err
        # a healthy worker: the next submit recomputes the torn run with the others
        with running(worker_cmd(port, "healthy"), logs / "healthy.log", env=s3.env):
            wait_workers(port, 1)
            again = cli("submit", str(path), "--scheduler", address, "--no-progress")
    assert again.returncode == 0, again.stderr
    assert "12/12 runs stored (12 computed now)" in again.stdout
    assert RunStore(cfg.store, cfg.store_options).torn_keys() == set()
    _assert_same_as_reference(s3.fs(), root, reference, keys)


def test_a_bucket_that_does_not_exist_fails_before_any_run(tmp_path, s3):
    path = _s3_sweep(tmp_path, s3, f"missing-{uuid.uuid4().hex[:8]}")
    proc = cli("submit", str(path), "--no-progress")
    assert proc.returncode == 2, proc.stderr
    assert "store: cannot write s3://missing-" in proc.stderr
    assert "The specified bucket does not exist" in proc.stderr
    assert "nothing was submitted" in proc.stderr and proc.stderr.count("error:") == 1


@pytest.mark.parametrize("which", ["key", "secret"])
def test_wrong_credentials_fail_before_any_run(tmp_path, s3, which, monkeypatch):
    bucket = _bucket(s3)
    path = _s3_sweep(tmp_path, s3, bucket)
    env = {**os.environ}
    env["AWS_ACCESS_KEY_ID" if which == "key" else "AWS_SECRET_ACCESS_KEY"] = "WRONG0123456789"
    proc = cli("submit", str(path), "--no-progress", env=env)
    assert proc.returncode == 2, proc.stderr
    assert f"store: cannot write s3://{bucket}/sweeps/tiny.zarr: access denied" in proc.stderr
    assert "check the credentials" in proc.stderr and "AWS_SECRET_ACCESS_KEY" in proc.stderr
    assert s3.fs().ls(bucket) == []  # nothing written, not even the probe


def test_local_stores_take_no_store_options(tmp_path):
    path = write_sweep(tmp_path, store_options={"endpoint_url": "http://127.0.0.1:1"})
    proc = cli("validate", str(path))
    assert proc.returncode == 2
    assert "store_options: only URL stores" in proc.stderr
