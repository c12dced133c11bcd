"""A Dask worker killed between a run's data and its marker, with the store on S3 (moto).

The worker hangs in ``tests/fixtures/hang_before_marker.py`` (a ``--preload``) once a run's
data objects are on the server and before its completion marker is, and is killed there:
readers must not see the run, ``status`` counts it as torn, and the next ``submit`` on a
healthy worker recomputes it. The store is then compared with a local reference computed
serially, object by object (tests/fixtures/s3_helpers.py). Its own file, apart from
``test_s3_store.py``, so that pytest-xdist runs the two long S3 tests side by side.
"""

from __future__ import annotations

import signal
import subprocess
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
from s3_helpers import assert_same_as_reference, cli_fresh, new_bucket, run_objects, s3_sweep
from sweep_helpers import (
    BIN,
    free_port,
    running,
    scheduler_cmd,
    wait_for_port,
    wait_workers,
    worker_cmd,
)

from cascadesweep.errors import StoreError
from cascadesweep.storage.store import RunStore
from cascadesweep.sweep.config import load_sweep
from cascadesweep.sweep.plan import plan_runs

pytestmark = [pytest.mark.integration, pytest.mark.s3, pytest.mark.timeout(600)]

# The client that is interrupted runs as its own process; the commands around it run in this
# process without s3fs's cached file systems (cli_fresh), as a fresh process would start.
HANG_PRELOAD = Path(__file__).resolve().parents[1] / "fixtures" / "hang_before_marker.py"


def test_worker_killed_between_data_and_marker(tmp_path, s3, s3_reference):
    bucket = new_bucket(s3)
    path = s3_sweep(tmp_path, s3, bucket)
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
        assert run_objects(fs, root, torn), "the data objects were not written"
        assert not fs.exists(f"{root}/complete/{torn}/zarr.json")
        store = RunStore(cfg.store, cfg.store_options)
        assert torn not in store.complete_keys() and store.torn_keys() == {torn}
        with pytest.raises(StoreError, match="not complete"):
            store.open_run(torn)
        status = cli_fresh("status", str(path))
        assert "torn groups (ignored, recomputed on submit): 1" in status.stdout
        assert f"runs: 0/{len(keys)} complete" in status.stdout
        client.send_signal(signal.SIGINT)
        _out, err = client.communicate(timeout=120)
        assert client.returncode == 130, err
        # a healthy worker: the next submit recomputes the torn run with the others
        with running(worker_cmd(port, "healthy"), logs / "healthy.log", env=s3.env):
            wait_workers(port, 1)
            again = cli_fresh("submit", str(path), "--scheduler", address, "--no-progress")
    assert again.returncode == 0, again.stderr
    n = len(keys)
    assert n == 4 and f"{n}/{n} runs stored ({n} computed now)" in again.stdout
    assert RunStore(cfg.store, cfg.store_options).torn_keys() == set()
    assert_same_as_reference(s3.fs(), root, s3_reference, keys)
