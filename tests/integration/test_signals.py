"""Signals and killed clients, on real processes: the UI server, Ctrl-C twice, kill -9.

* ``cascadesweep ui`` gets SIGTERM or SIGHUP: the MLflow server it started (and
  that server's own workers) must be gone and its port free;
* ``cascadesweep submit`` gets Ctrl-C (SIGINT to its process group, as a
  terminal sends it), then a second one while stopping: it must say so, exit
  130 without a traceback, leave no worker behind, and its message must give
  the number of runs that ``cascadesweep status`` then finds;
* a submitting client killed with SIGKILL leaves the sweep's MLflow parent run
  ``RUNNING``: the next ``track`` or ``submit`` marks it ``KILLED`` with the
  store's true counts (real SQLite tracking store).
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import socket
import sqlite3
import subprocess
import time
from pathlib import Path
from typing import Any

import psutil
import pytest
from sweep_helpers import (
    HOST,
    cli,
    cli_job,
    completion_markers,
    free_port,
    stop,
    wait_for_http,
    write_sweep,
)

from cascadesweep.sweep.config import load_sweep
from cascadesweep.sweep.plan import plan_runs
from cascadesweep.sweep.tracking import TAG_STALE
from cascadesweep.tracking.client import TAG_ROLE, tracking_client

pytestmark = pytest.mark.integration

# runs of about a second each on one worker, so a signal lands mid-sweep
SLOW_SWEEP: dict[str, Any] = {
    "grid": {"L": [32], "eta": [0.1, 0.2], "thresholds": [{"factor": 2.5}], "seeds": 4},
    "model": {"perturbations": 60, "warmup": 200, "trace_frames": 100, "sample_every": 50},
    "cluster": {"kind": "local", "workers": 1},
}


def _wait_for(predicate: Any, proc: subprocess.Popen[str], timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if proc.poll() is not None:
            _, err = proc.communicate()
            raise AssertionError(f"{what}: the process exited with {proc.returncode}\n{err}")
        assert time.monotonic() < deadline, f"{what}: not after {timeout} s"
        time.sleep(0.05)


def _port_is_free(port: int) -> bool:
    """A new server could listen on ``port`` (closed connections in TIME_WAIT do not count)."""
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # fails only if one listens
        try:
            s.bind((HOST, port))
        except OSError:
            return False
    return True


def _gone(procs: list[psutil.Process], timeout: float = 30) -> list[psutil.Process]:
    """Those of ``procs`` still running after ``timeout`` s (PID reuse is told apart)."""
    _, alive = psutil.wait_procs(procs, timeout=timeout)
    return [p for p in alive if p.is_running() and p.status() != psutil.STATUS_ZOMBIE]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP], ids=["SIGTERM", "SIGHUP"])
def test_ui_stops_the_mlflow_server_on_termination(tmp_path: Path, sig: signal.Signals) -> None:
    path = write_sweep(tmp_path, name="ui")
    port = free_port()
    ui = cli_job("ui", str(path), "--port", str(port))
    children: list[psutil.Process] = []
    try:
        wait_for_http(f"http://{HOST}:{port}/health", timeout=180)
        children = psutil.Process(ui.pid).children(recursive=True)
        assert children, "no MLflow server process under `cascadesweep ui`"
        ui.send_signal(sig)
        ui.communicate(timeout=60)
    finally:
        if ui.poll() is None:
            stop(ui, sig_kill=True)
    assert ui.returncode == 128 + sig
    left = _gone(children)
    for p in left:  # teardown of what the command failed to stop, by PID
        with contextlib.suppress(psutil.NoSuchProcess):
            p.kill()
    assert not left, [p.pid for p in left]
    assert _port_is_free(port)


def test_ctrl_c_twice_reports_what_status_finds(tmp_path: Path) -> None:
    path = write_sweep(tmp_path, name="ctrlc", **SLOW_SWEEP)
    cfg = load_sweep(path)
    planned = len(plan_runs(cfg))
    store = Path(cfg.store)
    proc = cli_job("submit", str(path), "--no-track", "--no-progress")
    group: list[psutil.Process] = []
    try:
        _wait_for(lambda: len(completion_markers(store)) >= 1, proc, 300, "first run stored")
        group = psutil.Process(proc.pid).children(recursive=True)
        os.killpg(proc.pid, signal.SIGINT)
        time.sleep(0.3)
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            stop(proc, sig_kill=True)
    assert proc.returncode == 130, err
    assert "Traceback" not in err, err
    assert "already stopping" in err, err
    assert "distributed." not in err, err  # no Dask worker or nanny notes on the way out
    assert len([ln for ln in err.splitlines() if "runs are stored" in ln]) == 1, err
    match = re.search(r"(\d+) of (\d+) runs are stored", err)
    assert match is not None, err
    said, of = int(match.group(1)), int(match.group(2))
    assert of == planned and 1 <= said < planned
    assert not _gone(group), "workers outlived the client"
    status = cli("status", str(path))
    assert status.returncode == 0, status.stderr
    assert f"runs: {said}/{planned} complete" in status.stdout
    assert len(completion_markers(store)) == said


def _parent_created(cfg: Any) -> bool:
    """The client created its parent run: read from the SQLite file itself, read-only.

    (An MLflow client here would race the submitting client's schema migration.)
    """
    db = cfg.tracking_uri.removeprefix("sqlite:///")
    if not Path(db).exists():
        return False
    try:
        with contextlib.closing(sqlite3.connect(f"file:{db}?mode=ro", uri=True)) as con:
            rows = con.execute(
                "SELECT COUNT(*) FROM tags WHERE key = ? AND value = 'sweep'", (TAG_ROLE,)
            ).fetchone()
    except sqlite3.Error:
        return False
    return bool(rows and rows[0])


def _parent(cfg: Any) -> Any:
    client = tracking_client(cfg.tracking_uri)
    exp = client.get_experiment_by_name(cfg.name)
    if exp is None:
        return None
    runs = client.search_runs([exp.experiment_id], filter_string=f"tags.`{TAG_ROLE}` = 'sweep'")
    return runs[0] if runs else None


def _history(cfg: Any, run_id: str, key: str) -> list[float]:
    client = tracking_client(cfg.tracking_uri)
    return [m.value for m in client.get_metric_history(run_id, key)]


@pytest.mark.parametrize("next_command", ["track", "submit"])
def test_a_killed_client_parent_run_is_marked_killed(tmp_path: Path, next_command: str) -> None:
    path = write_sweep(tmp_path, name=f"kill9-{next_command}", **SLOW_SWEEP)
    cfg = load_sweep(path)
    planned = len(plan_runs(cfg))
    store = Path(cfg.store)
    proc = cli_job("submit", str(path), "--no-progress")
    group: list[psutil.Process] = []
    try:
        _wait_for(lambda: len(completion_markers(store)) >= 1 and _parent_created(cfg), proc, 300,
                  "first run stored and parent run created")  # fmt: skip
        group = psutil.Process(proc.pid).children(recursive=True)
        proc.kill()  # the client only, as `kill -9 PID` does
        proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            stop(proc, sig_kill=True)
        for p in _gone(group, timeout=60):  # workers orphaned by the kill, stopped by PID
            with contextlib.suppress(psutil.NoSuchProcess):
                p.kill()
    stored = len(completion_markers(store))
    assert 1 <= stored < planned
    before = _parent(cfg)
    assert before.info.status == "RUNNING"  # what a SIGKILL leaves behind

    if next_command == "track":
        res = cli("track", str(path))
        assert res.returncode == 0, res.stderr
        after = _parent(cfg)
        assert after.info.run_id == before.info.run_id
        assert after.info.status == "KILLED"
        assert after.data.metrics["runs_done"] == stored
        assert after.data.metrics["runs_planned"] == planned
        assert TAG_STALE in after.data.tags and str(proc.pid) in after.data.tags[TAG_STALE]
    else:
        res = cli("submit", str(path), "--no-progress")
        assert res.returncode == 0, res.stderr
        assert f"client pid {proc.pid}" in res.stderr and "marked KILLED" in res.stderr
        after = _parent(cfg)
        assert after.info.run_id == before.info.run_id
        assert after.info.status == "FINISHED"
        assert str(proc.pid) in after.data.tags[TAG_STALE]
        # the count logged when the stale run was closed is the store's at that moment
        assert stored in _history(cfg, after.info.run_id, "runs_done")
        assert after.data.metrics["runs_done"] == planned
