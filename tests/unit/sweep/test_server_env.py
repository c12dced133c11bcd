"""Every MLflow server the project starts runs without MLflow's job execution (GenAI job
consumers the project never uses): `cascadesweep ui`, the test fixtures, docker-compose.yml."""

from __future__ import annotations

from pathlib import Path

import yaml
from sweep_helpers import MLFLOW_ENV

from cascadesweep.sweep.ui import SERVER_ENV, server_env

COMPOSE = Path(__file__).resolve().parents[3] / "docker-compose.yml"
OFF = {"MLFLOW_SERVER_ENABLE_JOB_EXECUTION": "false"}


def test_ui_and_fixtures_turn_job_execution_off():
    assert OFF.items() <= SERVER_ENV.items() and OFF.items() <= server_env().items()
    assert OFF.items() <= MLFLOW_ENV.items()


def test_compose_mlflow_service_turns_job_execution_off():
    mlflow = yaml.safe_load(COMPOSE.read_text())["services"]["mlflow"]
    env = {k: str(v) for k, v in (mlflow.get("environment") or {}).items()}
    assert OFF.items() <= env.items()


def test_mlflow_reads_the_variable_as_off(monkeypatch):
    from mlflow.environment_variables import MLFLOW_SERVER_ENABLE_JOB_EXECUTION

    monkeypatch.setenv(
        "MLFLOW_SERVER_ENABLE_JOB_EXECUTION", OFF["MLFLOW_SERVER_ENABLE_JOB_EXECUTION"]
    )
    assert MLFLOW_SERVER_ENABLE_JOB_EXECUTION.get() is False
