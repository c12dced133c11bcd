"""The Zarr store on S3 for real: moto's server on 127.0.0.1 (tests/fixtures/s3_helpers.py), s3fs.

Credentials come from the environment (AWS_ACCESS_KEY_ID, AWS_SECRET_ACCESS_KEY),
the endpoint from the sweep file's ``store_options``, as docs/how-to/s3.md documents.
Objects are compared with a local reference store computed serially, read
straight from S3 with s3fs (no cascadesweep code), byte for byte except the
two timing attributes of each group's zarr.json.
"""

from __future__ import annotations

import os
import uuid
from pathlib import Path

import pytest
from s3_helpers import assert_same_as_reference, cli_fresh, new_bucket, s3_sweep
from sweep_helpers import assert_same_run, cli_process, write_sweep
from sweep_helpers import cli as cli_in_process

from cascadesweep.errors import StoreError
from cascadesweep.storage.store import RunStore
from cascadesweep.sweep.config import load_sweep
from cascadesweep.sweep.plan import plan_runs

pytestmark = [pytest.mark.integration, pytest.mark.s3, pytest.mark.timeout(600)]

# The first submit in its own process, as users run it (the credentials come from the process's
# environment); the commands that follow run in this process without s3fs's cached file
# systems (cli_fresh), which a process would not have either.
cli = cli_process


def test_sweep_on_s3_status_verify_and_recompute(tmp_path, s3, s3_reference):
    assert s3.listening() == [s3.endpoint.removeprefix("http://")]
    bucket = new_bucket(s3)
    path = s3_sweep(tmp_path, s3, bucket)
    cfg = load_sweep(path)
    keys = sorted(s.key for s in plan_runs(cfg))
    proc = cli("submit", str(path), "--no-progress")
    assert proc.returncode == 0, proc.stderr
    n = len(keys)
    assert n == 4 and f"{n}/{n} runs stored ({n} computed now)" in proc.stdout
    fs, root = s3.fs(), f"{bucket}/sweeps/tiny.zarr"
    assert_same_as_reference(fs, root, s3_reference, keys)
    assert sorted(p.rsplit("/", 1)[-1] for p in fs.ls(f"{root}/complete", detail=False)) == [
        *keys,
        "zarr.json",
    ]
    status = cli_fresh("status", str(path), "--verify")
    assert status.returncode == 0, status.stderr
    assert f"runs: {n}/{n} complete" in status.stdout and "checksums: 0 corrupted" in status.stdout

    # corrupted after completion (same size, one byte changed): verify names it, submit fixes it
    victim = keys[3]
    chunk = f"{root}/runs/{victim}/turning_hist/c/0"
    data = bytearray(fs.cat_file(chunk))
    data[len(data) // 2] ^= 0x55
    fs.pipe_file(chunk, bytes(data))
    status = cli_fresh("status", str(path), "--verify")
    assert status.returncode == 1 and f"checksums: 1 corrupted: {victim}" in status.stdout
    with pytest.raises(StoreError, match="checksums"):
        RunStore(cfg.store, cfg.store_options).open_run(victim)
    again = cli_fresh("submit", str(path), "--no-progress", "--verify")
    assert again.returncode == 0, again.stderr
    assert "(1 computed now)" in again.stdout
    assert_same_as_reference(s3.fs(), root, s3_reference, keys)
    ds = RunStore(cfg.store, cfg.store_options).open_run(victim)
    assert ds.attrs["run_key"] == victim

    # export from S3, import into a local store: the same runs, byte for byte
    archive = tmp_path / "tiny.zip"
    exported = cli_fresh("export", str(path), "--out", str(archive))
    assert exported.returncode == 0, exported.stderr
    assert f"exported {n} runs" in exported.stdout
    (tmp_path / "local").mkdir()
    local = write_sweep(tmp_path / "local", name="tiny")
    imported = cli_fresh("import", str(archive), str(local))
    assert imported.returncode == 0, imported.stderr
    assert f"imported {n} runs" in imported.stdout
    local_store = Path(load_sweep(local).store)
    for key in keys:
        assert_same_run(local_store, s3_reference, key)


def test_a_bucket_that_does_not_exist_fails_before_any_run(tmp_path, s3):
    path = s3_sweep(tmp_path, s3, f"missing-{uuid.uuid4().hex[:8]}")
    proc = cli("submit", str(path), "--no-progress")
    assert proc.returncode == 2, proc.stderr
    assert "store: cannot write s3://missing-" in proc.stderr
    assert "The specified bucket does not exist" in proc.stderr
    assert "nothing was submitted" in proc.stderr and proc.stderr.count("error:") == 1


@pytest.mark.parametrize("which", ["key", "secret"])
def test_wrong_credentials_fail_before_any_run(tmp_path, s3, which, monkeypatch):
    bucket = new_bucket(s3)
    path = s3_sweep(tmp_path, s3, bucket)
    env = {**os.environ}
    env["AWS_ACCESS_KEY_ID" if which == "key" else "AWS_SECRET_ACCESS_KEY"] = "WRONG0123456789"
    proc = cli("submit", str(path), "--no-progress", env=env)
    assert proc.returncode == 2, proc.stderr
    assert f"store: cannot write s3://{bucket}/sweeps/tiny.zarr: access denied" in proc.stderr
    assert "check the credentials" in proc.stderr and "AWS_SECRET_ACCESS_KEY" in proc.stderr
    assert s3.fs().ls(bucket) == []  # nothing written, not even the probe


def test_local_stores_take_no_store_options(tmp_path):
    path = write_sweep(tmp_path, store_options={"endpoint_url": "http://127.0.0.1:1"})
    proc = cli_in_process("validate", str(path))  # no S3 reached: no process of its own needed
    assert proc.returncode == 2
    assert "store_options: only URL stores" in proc.stderr
