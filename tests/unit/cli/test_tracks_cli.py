"""``cascadesweep tracks analyse``: real TRex data end to end, local MLflow, errors, exit codes."""

from __future__ import annotations

import json
import re
import subprocess
import warnings
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from sweep_helpers import cli
from tracks_helpers import TRACKS_FIGURES
from typer.testing import CliRunner

from cascadesweep.analysis.trajectories import TrajectoryWarning
from cascadesweep.cli import app
from cascadesweep.errors import InputError

FAST = ["--thresholds", "0.1:0.3:5", "--min-avalanches", "300", "--n-boot", "4"]


def _mlflow_runs(uri: str, experiment: str) -> list:
    from mlflow import MlflowClient

    client = MlflowClient(tracking_uri=uri)
    exp = client.get_experiment_by_name(experiment)
    assert exp is not None
    return client.search_runs([exp.experiment_id])


def test_analyse_shared_trex_end_to_end(trex_locusts: Path, tmp_path: Path):
    out = tmp_path / "locusts"
    args = ["tracks", "analyse", str(trex_locusts), "--fps", "5", "--out", str(out)]
    args += ["--min-speed", "1.0", *FAST]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")  # MLflow's own deprecation noise is not under test
        res = CliRunner().invoke(app, args, catch_exceptions=False)
    assert res.exit_code == 0, res.output
    gaps = [w for w in caught if issubclass(w.category, TrajectoryWarning)]
    assert gaps and "gaps longer than 3 frames" in str(gaps[0].message)
    assert "15 individuals, 4545 frames" in res.output
    # how many leadership tests, and how many exceedances chance alone gives
    assert re.search(
        r"leadership: \d+ tests .*, \d+ outside the 99% null interval, "
        r"[\d.]+ expected by chance; --fdr 0.05",
        res.output,
    ), res.output
    for name in (
        "catalogue.zarr",
        "null_catalogue.zarr",
        "analysis.zarr",
        "exponents.json",
        "leadership.csv",
        "threshold_scan.csv",
        "mlflow.db",
    ):
        assert (out / name).exists(), name
    figs = sorted(p.name for p in (out / "figures").iterdir())
    assert figs == TRACKS_FIGURES
    summary = json.loads((out / "exponents.json").read_text())
    assert summary["source"]["fps"] == 5 and summary["source"]["n_individuals"] == 15
    assert summary["interval"] is not None
    assert summary["exponents"]["tau_s"] > 1 and summary["exponents"]["sigma_s"] > 0
    cat = xr.open_zarr(out / "catalogue.zarr", consolidated=False)
    assert cat.attrs["source_software"] == "TRex"
    assert int(cat["initiator_count"].sum()) == int(cat["n_initiators"].sum())
    runs = _mlflow_runs(f"sqlite:///{out / 'mlflow.db'}", "tracks")
    assert len(runs) == 1
    run = runs[0]
    assert run.info.status == "FINISHED"
    assert run.data.metrics["tau_s"] == pytest.approx(summary["exponents"]["tau_s"])
    assert run.data.params["min_speed"] == "1.0"
    from mlflow import MlflowClient

    arts = MlflowClient(f"sqlite:///{out / 'mlflow.db'}").list_artifacts(run.info.run_id, "figures")
    assert len(arts) == 4


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return cli("tracks", "analyse", *args, cwd=cwd)  # the console script's main(), in-process


def test_bad_input_exit_code_and_nothing_written(tmp_path: Path):
    np.save(tmp_path / "one.npy", np.random.default_rng(0).uniform(0, 9, (200, 1, 2)))
    res = _cli(str(tmp_path / "one.npy"), "--out", str(tmp_path / "o1"), "--no-track", cwd=tmp_path)
    assert res.returncode == 2  # main() turns the error into a message and exit code 2
    assert "at least 2 individuals" in res.stderr and "Traceback" not in res.stderr
    assert not (tmp_path / "o1").exists()

    def invoke(*args: str) -> BaseException | None:
        r = CliRunner().invoke(app, ["tracks", "analyse", *args])
        return r.exception

    (tmp_path / "exists").mkdir()
    exc = invoke(str(tmp_path / "one.npy"), "--out", str(tmp_path / "exists"))
    assert isinstance(exc, InputError) and "already exists" in str(exc)  # before any reading
    exc = invoke(
        str(tmp_path / "one.npy"), "--out", str(tmp_path / "o2"), "--thresholds", "0.5,0.2"
    )
    assert isinstance(exc, InputError) and "strictly increasing" in str(exc)
    exc = invoke(str(tmp_path / "missing.npy"), "--out", str(tmp_path / "o3"))
    assert isinstance(exc, InputError) and "do not exist" in str(exc)
    exc = invoke(str(tmp_path / "one.npy"), "--out", str(tmp_path / "o4"), "--interval", "0.3")
    assert isinstance(exc, InputError) and "--interval" in str(exc)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["exists", "one.npy"]


def test_thresholds_and_interval_are_parsed_at_the_command_line():
    """The two spellings give the grid the analysis gets; a bad spelling names itself."""
    from cascadesweep.cli.tracks import parse_interval, parse_thresholds

    assert parse_thresholds("0.1:0.3:5") == (0.1, 0.15, 0.2, 0.25, 0.3)
    assert parse_thresholds("0.3, 0.1,") == (0.3, 0.1)
    assert parse_thresholds("0:1:3") == tuple(float(v) for v in np.linspace(0, 1, 3))
    assert parse_interval("0.2,0.9") == (0.2, 0.9)
    for bad in ("0.1:0.3", "a,b", "0.1:0.3:x"):
        with pytest.raises(InputError, match=re.escape(repr(bad))):
            parse_thresholds(bad)
    with pytest.raises(InputError, match="--interval must be 'low,high'"):
        parse_interval("0.2")
