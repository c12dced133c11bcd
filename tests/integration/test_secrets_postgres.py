"""A PostgreSQL tracking URI with its password: nowhere in the database, the files or the output.

The leak as first found: ``postgresql://mlflow:PASSWORD@...`` in the sweep
file was written in clear into the MLflow artifact ``config/resolved.json``
(and the sweep file's own copy). A real PostgreSQL server on 127.0.0.1
(tests/fixtures/postgres_helpers.py) is the tracking store of a real
``cascadesweep submit``; then every file under the test's folder (store,
MLflow's local artifacts) and every table of the tracking database (params,
tags, ...) are searched for the password, and so is the output.
"""

from __future__ import annotations

import pytest
from postgres_helpers import postgres_missing, running_postgres
from sweep_helpers import cli, free_port, write_sweep

pytestmark = [pytest.mark.integration, pytest.mark.postgres]

PASSWORD = "Zq7pg-hunter2"
SWEEP = {
    "grid": {"L": [8], "eta": [0.2], "thresholds": [{"factor": 2.5}], "seeds": 2},
    "model": {"perturbations": 2, "warmup": 100, "trace_frames": 50, "sample_every": 50},
    "cluster": {"kind": "local", "workers": 1},
}


@pytest.fixture
def postgres():
    why = postgres_missing()
    if why:
        pytest.skip(why)
    with running_postgres(free_port(), "mlflow", PASSWORD, "mlflow") as server:
        yield server


def test_postgres_password_is_redacted_everywhere(tmp_path, postgres) -> None:
    uri = postgres.uri()
    assert PASSWORD in uri
    path = write_sweep(tmp_path, "pgsecret", tracking={"uri": uri}, **SWEEP)
    checked = cli("validate", str(path), cwd=tmp_path, timeout=300)
    run = cli("submit", str(path), "--no-progress", cwd=tmp_path, timeout=600)
    status = cli("status", str(path), cwd=tmp_path, timeout=300)
    for result in (checked, run, status):
        assert result.returncode == 0, result.stderr
        assert PASSWORD not in result.stdout + result.stderr
    assert "tracking disabled" not in run.stderr, run.stderr
    assert "postgresql+psycopg://mlflow:***@127.0.0.1" in checked.stdout

    written = [p for p in tmp_path.rglob("*") if p.is_file() and p != path]
    resolved = [p for p in written if p.name == "resolved.json"]
    assert len(resolved) == 1, written  # MLflow's local artifacts for a database store
    assert "postgresql+psycopg://mlflow:***@127.0.0.1" in resolved[0].read_text()
    assert [str(p) for p in written if PASSWORD.encode() in p.read_bytes()] == []

    tables = [
        r[0] for r in postgres.query("SELECT tablename FROM pg_tables WHERE schemaname='public'")
    ]
    assert {"params", "tags", "experiments", "runs"} <= set(tables)
    for table in tables:
        rows = postgres.query(f'SELECT * FROM "{table}"')
        assert not [r for r in rows if PASSWORD in repr(r)], table
    (count,) = postgres.query("SELECT count(*) FROM runs")[0]
    assert count >= 2  # the sweep's run and its cell
