"""Tracking that survives two clients and a full disk; SIGTERM to ``submit`` is Ctrl-C.

* two real ``cascadesweep submit`` processes started at once on one fresh
  sweep (one fresh SQLite tracking file): both finish, neither loses
  tracking, the database passes SQLite's integrity check at MLflow's current
  schema and ``sync`` then works;
* a database whose creation hits the file-size limit (``RLIMIT_FSIZE``, what a
  full disk looks like to a writer; root ignores permissions but not limits)
  is not left half-migrated: there is no database, and the next client
  creates a complete one;
* SIGTERM to a real ``submit`` (``kill PID``, not its process group): exit
  128 + 15, the Ctrl-C message with the count that ``status`` finds, no
  traceback, no lease left in the store, no worker left running.
"""

from __future__ import annotations

import contextlib
import re
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest
from sweep_helpers import cli, cli_job, completion_markers, stop, write_sweep

from cascadesweep.sweep.config import load_sweep
from cascadesweep.sweep.plan import plan_runs

pytestmark = pytest.mark.integration

TINY = {
    "grid": {"L": [8], "eta": [0.2], "thresholds": [{"factor": 2.5}], "seeds": 2},
    "model": {"perturbations": 2, "warmup": 100, "trace_frames": 50, "sample_every": 50},
    "cluster": {"kind": "local", "workers": 1},
}
# runs of about a second each on one worker, so that the signal lands mid-sweep
SLOW = {
    "grid": {"L": [32], "eta": [0.1, 0.2], "thresholds": [{"factor": 2.5}], "seeds": 4},
    "model": {"perturbations": 60, "warmup": 200, "trace_frames": 100, "sample_every": 50},
    "cluster": {"kind": "local", "workers": 1},
}


def _head_revision() -> str:
    from alembic.script import ScriptDirectory
    from mlflow.store.db.utils import _get_alembic_config

    return str(ScriptDirectory.from_config(_get_alembic_config("sqlite://")).get_current_head())


def _check_database(db: Path) -> None:
    """SQLite's integrity check passes and the schema is MLflow's current one."""
    with contextlib.closing(sqlite3.connect(f"file:{db}?mode=ro", uri=True)) as con:
        assert con.execute("PRAGMA integrity_check").fetchone() == ("ok",)
        versions = con.execute("SELECT version_num FROM alembic_version").fetchall()
    assert versions == [(_head_revision(),)]


def test_two_concurrent_first_submits_leave_a_usable_sqlite_store(tmp_path: Path) -> None:
    path = write_sweep(tmp_path, "twice", **TINY)
    cfg = load_sweep(path)
    db = Path(cfg.tracking_uri.removeprefix("sqlite:///"))
    assert not db.exists()
    procs = [cli_job("submit", str(path), "--no-progress") for _ in range(2)]
    try:
        outs = [p.communicate(timeout=600) for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                stop(p, sig_kill=True)
    for p, (_, err) in zip(procs, outs, strict=True):
        assert p.returncode == 0, err
        assert "tracking disabled" not in err and "Traceback" not in err, err
        assert "tracking was not updated" not in err, err
    _check_database(db)
    synced = cli("sync", str(path), timeout=300)
    assert synced.returncode == 0, synced.stderr
    from cascadesweep.tracking.client import TAG_ROLE, tracking_client

    client = tracking_client(cfg.tracking_uri)
    exp = client.get_experiment_by_name("twice")
    assert exp is not None
    runs = client.search_runs([exp.experiment_id], filter_string=f"tags.`{TAG_ROLE}` = 'cell'")
    assert [r.data.metrics["runs_done"] for r in runs] == [2.0]


BUILD_UNDER_A_LIMIT = """
import resource, sys
from pathlib import Path
from cascadesweep.tracking.client import create_sqlite_once
soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
resource.setrlimit(resource.RLIMIT_FSIZE, (int(sys.argv[2]), hard))
try:
    create_sqlite_once(Path(sys.argv[1]))
except Exception as exc:
    print("refused:", type(exc).__name__)
else:
    print("built")
"""


def test_a_database_creation_cut_short_by_a_full_disk_leaves_no_broken_file(
    tmp_path: Path,
) -> None:
    db = tmp_path / "track" / "mlflow.db"
    run = subprocess.run(
        [sys.executable, "-c", BUILD_UNDER_A_LIMIT, str(db), str(200 * 1024)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert "refused: OperationalError" in run.stdout, run.stdout + run.stderr[-2000:]
    assert not db.exists()
    assert sorted(p.name for p in db.parent.iterdir()) == ["mlflow.db.lock"]  # no temporaries
    from cascadesweep.tracking.client import tracking_client

    client = tracking_client(f"sqlite:///{db}")  # the next client builds it whole
    assert client.create_experiment("after") is not None
    _check_database(db)


def test_sigterm_to_submit_behaves_like_ctrl_c(tmp_path: Path) -> None:
    path = write_sweep(tmp_path, "term", **SLOW)
    cfg = load_sweep(path)
    planned = len(plan_runs(cfg))
    store = Path(cfg.store)
    proc = cli_job("submit", str(path), "--no-progress")
    group: list[psutil.Process] = []
    try:
        deadline = time.monotonic() + 300
        while len(completion_markers(store)) < 1:
            assert proc.poll() is None, proc.communicate()[1]
            assert time.monotonic() < deadline, "no run stored after 300 s"
            time.sleep(0.05)
        group = psutil.Process(proc.pid).children(recursive=True)
        proc.send_signal(signal.SIGTERM)  # the client only, as `kill PID` does
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            stop(proc, sig_kill=True)
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert "Traceback" not in err, err
    match = re.search(r"interrupted by SIGTERM after [\d.]+ s: (\d+) of (\d+) runs are stored", err)
    assert match is not None, err
    assert "submit the same file again to resume" in err
    said, of = int(match.group(1)), int(match.group(2))
    assert of == planned and 1 <= said < planned
    _, alive = psutil.wait_procs(group, timeout=30)
    assert not [p for p in alive if p.status() != psutil.STATUS_ZOMBIE], "workers outlived it"
    leases = Path(f"{store}.tmp") / "leases"
    assert not leases.is_dir() or not list(leases.iterdir()), list(leases.iterdir())
    status = cli("status", str(path))
    assert status.returncode == 0, status.stderr
    assert f"runs: {said}/{planned} complete" in status.stdout
