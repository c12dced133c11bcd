"""docker-compose.yml: valid for docker-compose, loopback-only ports, the tested processes."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest
import yaml
from sweep_helpers import MLFLOW_PROGRAM, SCHEDULER_PROGRAM, WORKER_FLAGS, WORKER_PROGRAM

ROOT = Path(__file__).resolve().parents[3]
COMPOSE = ROOT / "docker-compose.yml"


def _published(service: dict) -> list[str]:
    out = []
    for port in service.get("ports", []):
        out.append(port if isinstance(port, str) else f"{port.get('host_ip', '')}:{port}")
    return out


@pytest.mark.compose  # runs docker-compose itself: an external program
def test_docker_compose_config_passes():
    exe = shutil.which("docker-compose")
    if exe is None:
        pytest.skip("docker-compose is not installed (the CI script installs it)")
    proc = subprocess.run(
        [exe, "-f", str(COMPOSE), "--profile", "submit", "config"],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=ROOT,
        env={**os.environ, "POSTGRES_PASSWORD": "test-only-password"},  # required, no default
    )
    assert proc.returncode == 0, proc.stderr
    resolved = yaml.safe_load(proc.stdout)
    services = resolved["services"]
    assert {"postgres", "mlflow", "scheduler", "worker", "submit"} <= set(services)
    for name, service in services.items():
        for port in _published(service):
            assert port.startswith("127.0.0.1:"), (name, port)


def test_compose_services_are_the_processes_the_tests_start():
    spec = yaml.safe_load(COMPOSE.read_text())
    services = spec["services"]
    sched = services["scheduler"]["command"]
    worker = services["worker"]["command"]
    mlflow = services["mlflow"]["command"]
    assert sched[:2] == SCHEDULER_PROGRAM
    assert worker[:2] == WORKER_PROGRAM
    assert mlflow[:2] == MLFLOW_PROGRAM
    flags = worker[worker.index(WORKER_FLAGS[0]) : worker.index(WORKER_FLAGS[0]) + 2]
    assert flags == WORKER_FLAGS
    sched_port = sched[sched.index("--port") + 1]
    assert f"tcp://scheduler:{sched_port}" in worker
    # MLflow by PostgreSQL, artifacts on a volume, reachable by its service name
    backend = mlflow[mlflow.index("--backend-store-uri") + 1]
    assert backend.startswith("postgresql+psycopg://") and "@postgres:" in backend
    assert mlflow[mlflow.index("--artifacts-destination") + 1] == "/mlartifacts"
    allowed = mlflow[mlflow.index("--allowed-hosts") + 1].split(",")
    assert "mlflow" in allowed and "mlflow:5000" in allowed
    assert any(v.endswith(":/mlartifacts") for v in services["mlflow"]["volumes"])
    # every published port is loopback-only
    for name, service in services.items():
        for port in service.get("ports", []):
            assert str(port).startswith("127.0.0.1:"), (name, port)
    # workers and the client share the store volume at the same path
    submit = services["submit"]
    assert "data:/data" in services["worker"]["volumes"] and "data:/data" in submit["volumes"]
    cmd = submit["command"]
    assert cmd[:2] == ["cascadesweep", "submit"]
    assert cmd[cmd.index("--scheduler") + 1] == f"tcp://scheduler:{sched_port}"
    assert cmd[cmd.index("--tracking-uri") + 1] == "http://mlflow:5000"
    config = Path(cmd[2])
    assert (ROOT / "configs" / config.name).exists()
    store = yaml.safe_load((ROOT / "configs" / config.name).read_text())["store"]
    assert (config.parent / store).resolve().parts[:2] == ("/", "data")


def test_image_installs_this_project():
    text = (ROOT / "Dockerfile").read_text()
    assert "COPY cascadesweep" in text and "pip install" in text
    ignored = (ROOT / ".dockerignore").read_text().split()
    assert ".venv" in ignored and "data" in ignored
