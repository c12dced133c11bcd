"""A tracking URI with a password, end to end: no file the run wrote and no line it printed has it.

A real ``mlflow server`` on 127.0.0.1 (SQLite backend, proxied artifacts) is
reached as ``http://alice:PASSWORD@127.0.0.1:PORT`` written in the sweep file;
a real ``cascadesweep submit`` process runs a tiny sweep into it. Then every
file under the test's folder (the store, the server's database and WAL, its
artifacts ``config/<sweep>.yaml`` and ``config/resolved.json``, its log) is
grepped for the password, and so is everything the commands printed. A second
submit points ``--tracking-uri`` at a port nothing listens on, with another
password: its "tracking disabled" note must not show it either.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from sweep_helpers import cli, free_port, mlflow_cmd, running, wait_for_http, write_sweep

pytestmark = pytest.mark.integration

SECRET = "Zq7hunter2-file"
SECRET_CLI = "Zq7hunter2-option"
SWEEP = {
    "grid": {"L": [8], "eta": [0.2], "thresholds": [{"factor": 2.5}], "seeds": 2},
    "model": {"perturbations": 2, "warmup": 100, "trace_frames": 50, "sample_every": 50},
    "cluster": {"kind": "local", "workers": 1},
}


def files_holding(root: Path, secret: str, skip: Path) -> list[str]:
    """Every file under ``root`` (but ``skip``, the user's own sweep file) containing ``secret``."""
    return sorted(
        str(p.relative_to(root))
        for p in root.rglob("*")
        if p.is_file() and p != skip and secret.encode() in p.read_bytes()
    )


def test_no_password_on_disk_or_screen(tmp_path: Path) -> None:
    server_root = tmp_path / "server"
    server_root.mkdir()
    work = tmp_path / "work"
    work.mkdir()
    port = free_port()
    with running(mlflow_cmd(port, server_root), server_root / "server.log") as proc:
        wait_for_http(f"http://127.0.0.1:{port}/health", proc, timeout=300)  # a loaded machine
        uri = f"http://alice:{SECRET}@127.0.0.1:{port}"
        path = write_sweep(work, "secret", tracking={"uri": uri}, **SWEEP)
        assert SECRET in path.read_text()  # the user wrote it there: the control

        checked = cli("validate", str(path), timeout=120)
        first = cli("submit", str(path), "--no-progress", timeout=300)
        dead = free_port()
        second = cli(
            "submit", str(path), "--no-progress",
            "--tracking-uri", f"http://bob:{SECRET_CLI}@127.0.0.1:{dead}", timeout=300,
        )  # fmt: skip
    for result in (checked, first, second):
        assert result.returncode == 0, result.stdout + result.stderr
    assert "tracking disabled" not in first.stderr, first.stderr  # MLflow took basic auth
    assert "tracking disabled" in second.stderr, second.stderr
    assert f"bob:***@127.0.0.1:{dead}" in second.stderr
    assert "alice:***@127.0.0.1" in checked.stdout
    for result in (checked, first, second):
        for secret in (SECRET, SECRET_CLI):
            assert secret not in result.stdout + result.stderr

    resolved = list(server_root.rglob("resolved.json"))
    copies = list(server_root.rglob("secret.yaml"))
    assert len(resolved) == 1 and len(copies) == 1, sorted(server_root.rglob("*"))
    assert f'"uri": "http://alice:***@127.0.0.1:{port}"' in resolved[0].read_text()
    assert f"alice:***@127.0.0.1:{port}" in copies[0].read_text()
    assert (work / "data" / "secret.zarr").is_dir()
    for secret in (SECRET, SECRET_CLI):
        assert files_holding(tmp_path, secret, skip=path) == []
