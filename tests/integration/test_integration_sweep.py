"""The sweep service end to end on real Dask and MLflow processes on 127.0.0.1.

"Byte for byte" here means: every array chunk and array metadata file of a run
group is identical, and the group's zarr.json is identical once the two timing
attributes (kernel_seconds, particle_updates_per_second) are removed; see
``sweep_helpers.assert_same_run``. Reference stores are computed serially in
the test process, without Dask.
"""

from __future__ import annotations

import math
import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import psutil
import pytest
from sweep_helpers import (
    BIN,
    assert_same_run,
    cli,
    count_avalanches,
    free_port,
    mlflow_search,
    reference_store,
    rest_metrics,
    rest_tags,
    running,
    scheduler_cmd,
    stop,
    stored_keys,
    wait_for_port,
    wait_workers,
    worker_cmd,
    write_sweep,
)

from cascadesweep.storage.store import RunStore
from cascadesweep.sweep.cluster import open_client
from cascadesweep.sweep.config import load_sweep
from cascadesweep.sweep.plan import plan_runs
from cascadesweep.sweep.runner import run_sweep

pytestmark = pytest.mark.integration

# Heavier runs (about 0.3-1 s each) so that faults land mid-sweep.
FAULT_MODEL = {"perturbations": 60, "warmup": 500, "trace_frames": 100, "sample_every": 50}


@pytest.fixture(scope="module")
def fault_reference(tmp_path_factory):
    d = tmp_path_factory.mktemp("fault-ref")
    cfg = load_sweep(write_sweep(d, name="faulty", model=FAULT_MODEL))
    return reference_store(cfg, d / "ref.zarr")


def _assert_store_equals(store_dir: Path, ref_dir: Path, cfg) -> None:
    keys = sorted(s.key for s in plan_runs(cfg))
    assert stored_keys(store_dir) == keys  # every key once, nothing else
    assert RunStore(store_dir).complete_keys() == set(keys)
    for key in keys:
        assert_same_run(store_dir, ref_dir, key)


def test_local_cluster_sweep_end_to_end(tmp_path):
    from mlflow import MlflowClient

    cfg = load_sweep(write_sweep(tmp_path, cluster=None))  # the default: 2 local workers
    notes: list[str] = []
    with open_client(cfg, echo=notes.append) as client:
        assert len(client.scheduler_info()["workers"]) == 2
        report = run_sweep(cfg, client, progress=False, echo=notes.append)
        again = run_sweep(cfg, client, progress=False, echo=notes.append)
    assert again.computed == [] and again.already_done == 12  # re-submitting computes nothing
    assert any("dashboard http://127.0.0.1:" in n for n in notes)
    specs = plan_runs(cfg)
    assert len(specs) == 12 and sorted(report.computed) == sorted(s.key for s in specs)
    store_dir = Path(cfg.store)
    assert stored_keys(store_dir) == sorted(s.key for s in specs)
    ref = reference_store(cfg, tmp_path / "ref.zarr")
    for spec in specs:
        assert_same_run(store_dir, ref, spec.key)

    client = MlflowClient(cfg.tracking_uri)
    exp = client.get_experiment_by_name("tiny")
    runs = client.search_runs([exp.experiment_id])
    parent = [r for r in runs if r.data.tags.get("cascadesweep.role") == "sweep"]
    cells = [r for r in runs if r.data.tags.get("cascadesweep.role") == "cell"]
    assert len(parent) == 1 and parent[0].info.status == "FINISHED"
    assert len(cells) == 2 * 2 * 2
    for run in cells:
        L, eta = int(run.data.params["L"]), float(run.data.params["eta"])
        keys = [s.key for s in specs if s.cell["L"] == L and s.cell["eta"] == eta]
        value = float(run.data.params["threshold_rad"])
        assert run.data.metrics["runs_done"] == 3
        assert run.data.metrics["avalanches"] == count_avalanches(store_dir, keys, value)
        assert run.data.metrics["particle_updates_per_second"] > 0
        assert run.info.status == "FINISHED"
    assert parent[0].data.metrics["runs_done"] == 12


def test_external_scheduler_and_mlflow_server(tmp_path, dask_scheduler, mlflow_server):
    path = write_sweep(tmp_path, name="remote")
    proc = cli(
        "submit", str(path), "--scheduler", dask_scheduler, "--tracking-uri", mlflow_server,
        "--no-progress",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "12/12 runs stored (12 computed now)" in proc.stdout
    assert f"scheduler {dask_scheduler}; dashboard" in proc.stderr
    cfg = load_sweep(path)
    runs = mlflow_search(mlflow_server, "remote")
    roles = [rest_tags(r).get("cascadesweep.role") for r in runs]
    assert roles.count("sweep") == 1 and roles.count("cell") == 8
    for run in runs:
        if rest_tags(run).get("cascadesweep.role") == "cell":
            assert rest_metrics(run)["runs_done"] == 3
            assert run["info"]["status"] == "FINISHED"
    assert len(RunStore(cfg.store).complete_keys()) == 12
    # status table
    status = cli("status", str(path))
    assert status.returncode == 0 and "runs: 12/12 complete" in status.stdout
    assert status.stdout.count("3/3") == 8


def test_killing_a_worker_mid_sweep(tmp_path, fault_reference):
    logs = tmp_path / "logs"
    logs.mkdir()
    port = free_port()
    path = write_sweep(tmp_path, name="faulty", model=FAULT_MODEL, retries=2)
    cfg = load_sweep(path)
    with running(scheduler_cmd(port), logs / "s.log") as sched:
        wait_for_port(port, sched)
        with running(worker_cmd(port, "a"), logs / "a.log") as victim:
            with running(worker_cmd(port, "b"), logs / "b.log"):
                wait_workers(port, 2)
                client_proc = subprocess.Popen(
                    [str(BIN / "cascadesweep"), "submit", str(path), "--scheduler",
                     f"tcp://127.0.0.1:{port}", "--no-track", "--no-progress"],
                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                )  # fmt: skip
                store = RunStore(cfg.store)
                deadline = time.monotonic() + 120
                while time.monotonic() < deadline and len(store.complete_keys()) < 2:
                    time.sleep(0.02)
                n_before = len(store.complete_keys())
                # kill -9 the whole worker (nanny and its worker process)
                tree = [psutil.Process(victim.pid), *psutil.Process(victim.pid).children(True)]
                for p in tree:
                    p.send_signal(signal.SIGKILL)
                _out, err = client_proc.communicate(timeout=300)
                stop(victim)
    assert 2 <= n_before < 12, "the worker was not killed mid-sweep"
    assert client_proc.returncode == 0, err
    _assert_store_equals(Path(cfg.store), fault_reference, cfg)


def test_interrupted_client_resumes_without_recomputing(tmp_path, dask_scheduler, fault_reference):
    path = write_sweep(tmp_path, name="faulty", model=FAULT_MODEL)
    cfg = load_sweep(path)
    args = [str(BIN / "cascadesweep"), "submit", str(path), "--scheduler", dask_scheduler,
            "--no-track", "--no-progress"]  # fmt: skip
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    store = RunStore(cfg.store)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(store.complete_keys()) < 3:
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    _out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "submit the same file again to resume" in err
    time.sleep(1.0)  # let tasks already running on the workers finish their atomic writes
    done = store.complete_keys()
    assert 3 <= len(done) < 12, "the client was not interrupted mid-sweep"
    marks = {k: os.stat(Path(cfg.store) / "complete" / k / "zarr.json") for k in done}
    again = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    for key, st in marks.items():
        now = os.stat(Path(cfg.store) / "complete" / key / "zarr.json")
        assert (now.st_ino, now.st_mtime_ns) == (st.st_ino, st.st_mtime_ns), key
    computed = int(again.stdout.split("(")[1].split(" computed")[0])
    assert computed <= 12 - len(done)
    _assert_store_equals(Path(cfg.store), fault_reference, cfg)


def test_torn_and_corrupted_groups_are_recomputed_never_read(
    tmp_path, dask_scheduler, fault_reference
):
    path = write_sweep(tmp_path, name="faulty", model=FAULT_MODEL)
    cfg = load_sweep(path)
    store_dir = Path(cfg.store)
    shutil.copytree(fault_reference, store_dir)
    keys = sorted(s.key for s in plan_runs(cfg))
    torn, corrupt = keys[0], keys[1]
    # torn: the marker never landed and a chunk is short (a crashed object-store upload)
    shutil.rmtree(store_dir / "complete" / torn)
    chunk = store_dir / "runs" / torn / "size" / "c" / "0"
    chunk.write_bytes(chunk.read_bytes()[:-1])
    # corrupted after completion: same size, flipped byte
    chunk = store_dir / "runs" / corrupt / "turning_hist" / "c" / "0"
    data = bytearray(chunk.read_bytes())
    data[len(data) // 2] ^= 0x55
    chunk.write_bytes(bytes(data))
    store = RunStore(store_dir)
    assert torn not in store.complete_keys()
    with pytest.raises(Exception, match="checksums"):
        store.open_run(corrupt)
    table, _ = store.load_catalogue(sorted(store.complete_keys() - {corrupt}))
    assert set(table["run_key"].values.tolist()) == set(keys) - {torn, corrupt}
    proc = cli(
        "submit", str(path), "--scheduler", dask_scheduler, "--no-track", "--no-progress",
        "--verify",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "(2 computed now)" in proc.stdout
    _assert_store_equals(store_dir, fault_reference, cfg)


def test_tracking_down_then_caught_up(tmp_path, dask_scheduler, mlflow_server):
    dead = f"http://127.0.0.1:{free_port()}"
    path = write_sweep(tmp_path, name="offline")
    proc = cli("submit", str(path), "--scheduler", dask_scheduler, "--tracking-uri", dead,
               "--no-progress")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "12/12 runs stored" in proc.stdout
    assert "tracking disabled" in proc.stderr and "cascadesweep sync" in proc.stderr
    # the next submit, with the server back, computes nothing and catches tracking up
    again = cli("submit", str(path), "--scheduler", dask_scheduler, "--tracking-uri",
                mlflow_server, "--no-progress")  # fmt: skip
    assert again.returncode == 0, again.stderr
    assert "(0 computed now)" in again.stdout
    after_submit = mlflow_search(mlflow_server, "offline")
    done = [rest_metrics(r).get("runs_done") for r in after_submit
            if rest_tags(r).get("cascadesweep.role") == "cell"]  # fmt: skip
    assert done == [3.0] * 8
    # and `track` is idempotent: the same runs, no duplicates
    track = cli("track", str(path), "--tracking-uri", mlflow_server)
    assert track.returncode == 0, track.stderr
    runs = mlflow_search(mlflow_server, "offline")
    cells = [r for r in runs if rest_tags(r).get("cascadesweep.role") == "cell"]
    assert len(cells) == 8
    assert [rest_tags(r).get("cascadesweep.role") for r in runs].count("sweep") == 1
    cfg = load_sweep(path)
    specs = plan_runs(cfg)
    for run in cells:
        tags = rest_tags(run)
        L = int(tags["cascadesweep.cell"].split(",")[0].split("=")[1])
        eta = float(tags["cascadesweep.cell"].split(",")[1].split("=")[1])
        rule = tags["cascadesweep.cell"].split("rule=")[1]
        value = 1.4 if rule == "abs1.4" else 2.5 * math.pi * eta
        keys = [s.key for s in specs if s.cell["L"] == L and s.cell["eta"] == eta]
        assert rest_metrics(run)["runs_done"] == 3
        assert rest_metrics(run)["avalanches"] == count_avalanches(Path(cfg.store), keys, value)
    # the tracking server down for `track` itself is a clear error
    down = cli("track", str(path), "--tracking-uri", dead)
    assert down.returncode == 2 and "unreachable" in down.stderr


def test_target_cells_receive_seeds_until_they_hold_the_target(tmp_path, dask_scheduler):
    from distributed import Client

    from cascadesweep.sweep.plan import summarize_cells

    target = 15
    path = write_sweep(
        tmp_path,
        name="target",
        grid={"L": [8], "eta": [0.1, 0.2], "seeds": 1, "target_avalanches": target,
              "max_seeds": 100},
    )  # fmt: skip
    cfg = load_sweep(path).with_overrides(scheduler=dask_scheduler, track=False)
    with Client(dask_scheduler, timeout="20s") as client:
        report = run_sweep(cfg, client, progress=False, echo=lambda m: None)
    store = RunStore(cfg.store)
    summaries = store.summaries()
    cells = summarize_cells(cfg, plan_runs(cfg, summaries), summaries)
    assert len(cells) == 4
    for cell in cells:
        # counted again from the catalogues themselves
        keys = cell.keys_done
        assert count_avalanches(Path(cfg.store), keys, cell.threshold) == cell.avalanches
    by_group: dict[float, list] = {}
    for cell in cells:
        by_group.setdefault(cell.eta, []).append(cell)
    for eta, group in by_group.items():
        assert min(c.avalanches for c in group) >= target, (eta, group)
        assert group[0].runs_done > 1  # one seed was not enough: seeds were added
    assert len(report.computed) == len(summaries) <= 2 * 100
