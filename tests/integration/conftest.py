"""Fixtures of the integration tests (real programs); helpers: tests/fixtures/sweep_helpers.py."""

from __future__ import annotations

import pytest

# Real components of the distributed tests (tests/fixtures/*_helpers.py): each fixture starts
# its program on 127.0.0.1, stops it by PID, fails if a process is left behind, and skips
# with the reason when the component is not installed (.ci/run installs them all).
from compose_helpers import compose_stack  # noqa: F401
from s3_helpers import s3, s3_reference, s3_server  # noqa: F401
from slurm_helpers import slurm, slurm_session  # noqa: F401
from sweep_helpers import (
    free_port,
    mlflow_cmd,
    running,
    scheduler_cmd,
    wait_for_http,
    wait_for_port,
    wait_workers,
    worker_cmd,
)


@pytest.fixture(scope="module")
def dask_scheduler(tmp_path_factory):
    """A separately started `dask scheduler` and two `dask worker` processes on 127.0.0.1.

    Module-scoped: one file uses it (test_integration_sweep.py), and three idle Dask processes
    kept to the end of the session cost more CPU than the tests they serve (docs/testing.md).
    """
    logs = tmp_path_factory.mktemp("dask-logs")
    port = free_port()
    with running(scheduler_cmd(port), logs / "scheduler.log") as sched:
        wait_for_port(port, sched)
        with (
            running(worker_cmd(port, "w1"), logs / "w1.log"),
            running(worker_cmd(port, "w2"), logs / "w2.log"),
        ):
            wait_workers(port, 2)
            yield f"tcp://127.0.0.1:{port}"


@pytest.fixture(scope="session")
def mlflow_server(tmp_path_factory):
    """A separately started `mlflow server` (SQLite backend, proxied artifacts)."""
    root = tmp_path_factory.mktemp("mlflow-server")
    port = free_port()
    with running(mlflow_cmd(port, root), root / "server.log") as proc:
        # readiness only: its first start took over 90 s beside a sweep and other test runs
        wait_for_http(f"http://127.0.0.1:{port}/health", proc, timeout=300)
        yield f"http://127.0.0.1:{port}"
