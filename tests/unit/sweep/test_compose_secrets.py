"""docker-compose.yml has no default database password and says so when it is missing."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[3]
COMPOSE = ROOT / "docker-compose.yml"


def _config(env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    exe = shutil.which("docker-compose")
    if exe is None:
        pytest.skip("docker-compose is not installed (the CI script installs it)")
    clean = {k: v for k, v in os.environ.items() if k != "POSTGRES_PASSWORD"}
    return subprocess.run(
        [exe, "-f", str(COMPOSE), "--profile", "submit", "config"],
        capture_output=True, text=True, timeout=60, cwd=ROOT, env={**clean, **env},
    )  # fmt: skip


@pytest.mark.compose  # runs docker-compose itself: an external program
def test_compose_refuses_to_start_without_a_password() -> None:
    proc = _config({})
    assert proc.returncode != 0
    assert "POSTGRES_PASSWORD" in proc.stderr


@pytest.mark.compose  # runs docker-compose itself: an external program
def test_the_password_given_reaches_postgres_and_mlflow() -> None:
    proc = _config({"POSTGRES_PASSWORD": "a-real-secret"})
    assert proc.returncode == 0, proc.stderr
    services = yaml.safe_load(proc.stdout)["services"]
    assert services["postgres"]["environment"]["POSTGRES_PASSWORD"] == "a-real-secret"
    backend = services["mlflow"]["command"][services["mlflow"]["command"].index(
        "--backend-store-uri") + 1]  # fmt: skip
    # +psycopg: the psycopg (3) driver of the image (pip extra "postgres")
    assert backend.startswith("postgresql+psycopg://mlflow:a-real-secret@postgres:")


def test_no_password_is_written_in_the_file() -> None:
    text = COMPOSE.read_text()
    assert ":-" not in text.split("POSTGRES_PASSWORD", 1)[1].split("\n", 1)[0]
    assert "mlflow:mlflow@" not in text
