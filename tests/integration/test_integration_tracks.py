"""``cascadesweep tracks analyse`` logging to a separately started `mlflow server` on 127.0.0.1."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from tracks_helpers import independent_turners, walk_from_turns
from typer.testing import CliRunner

from cascadesweep.cli import app


@pytest.fixture
def rng(tracks_rng: np.random.Generator) -> np.random.Generator:
    """This module draws from the tracked-data seed (``tracks_rng``, tests/conftest.py)."""
    return tracks_rng


def _mlflow_runs(uri: str, experiment: str) -> list:
    from mlflow import MlflowClient

    client = MlflowClient(tracking_uri=uri)
    exp = client.get_experiment_by_name(experiment)
    assert exp is not None
    return client.search_runs([exp.experiment_id])


@pytest.mark.integration
def test_tracking_to_a_real_mlflow_server(
    tmp_path: Path, rng: np.random.Generator, mlflow_server: str
):
    """The session's separately started `mlflow server` on 127.0.0.1 receives the run."""
    pos = walk_from_turns(rng, independent_turners(rng, 3000, 6, 0.2))
    np.save(tmp_path / "group.npy", pos)
    uri = mlflow_server
    res = CliRunner().invoke(
        app,
        [
            "tracks",
            "analyse",
            str(tmp_path / "group.npy"),
            "--fps",
            "25",
            "--out",
            str(tmp_path / "out"),
            "--tracking-uri",
            uri,
            "--experiment",
            "fish",
            "--no-figures",
            "--thresholds",
            "0.2:0.5:4",
            "--interval",
            "0.2,0.4",
            "--n-boot",
            "0",
        ],
        catch_exceptions=False,
    )
    assert res.exit_code == 0, res.output
    runs = _mlflow_runs(uri, "fish")  # no other test of the session logs to "fish"
    assert len(runs) == 1 and runs[0].info.status == "FINISHED"
    assert runs[0].data.params["fps"] == "25.0"
    assert not (tmp_path / "out" / "mlflow.db").exists()  # nothing tracked locally
