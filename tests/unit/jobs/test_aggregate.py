"""`cascadesweep aggregate FILE` end to end: a real RunStore, real MLflow (SQLite), the CLI.

The store holds synthetic catalogues with known exponents written by
RunStore.write_run, plus a run off the grid and a run whose completion
marker is missing: neither may enter the table.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from synthetic_sweep import ETA, write_synthetic_sweep
from typer.testing import CliRunner

from cascadesweep.analysis.problems import ProblemCode
from cascadesweep.cli import app
from cascadesweep.jobs.aggregate import ROLE_AGGREGATE, exponents_paths
from cascadesweep.storage.backend import COMPLETE
from cascadesweep.sweep.config import load_sweep


@pytest.fixture
def sweep(tmp_path: Path) -> Path:
    # rule c2.5: tau_s = 1.5, D = 2; rule c2.8: tau_s = 1.25, D = 2 (same runs, two thresholds);
    # eta 0.3 has no runs: its cells are reported empty
    path = write_synthetic_sweep(tmp_path)
    # run agg-0 (L=8) loses its marker: incomplete, must be ignored; L=128 is off the grid
    shutil.rmtree(Path(load_sweep(path).store) / COMPLETE / "agg-0")
    return path


def _children(cfg):
    from cascadesweep.sweep.tracking import get_sweep_run_id
    from cascadesweep.tracking import client as tr

    client = tr.tracking_client(cfg.tracking_uri)
    exp = client.get_experiment_by_name(cfg.name)
    parent = get_sweep_run_id(client, cfg, create=False)
    return client, tr.child_runs(client, exp.experiment_id, parent, ROLE_AGGREGATE)


@pytest.mark.integration
def test_aggregate_cli_end_to_end_and_rerun_replaces(sweep: Path):
    runner = CliRunner()
    args = ["aggregate", str(sweep), "--n-boot", "40", "--collapse-boot", "4"]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    cfg = load_sweep(sweep)
    csv_path, json_path = exponents_paths(cfg.store)
    assert Path(csv_path).parent == Path(cfg.store).parent
    doc = json.loads(Path(json_path).read_text())
    rows = {(r["eta"], r["rule"]): r for r in doc["rows"]}
    assert set(rows) == {(ETA, "c2.5"), (ETA, "c2.8"), (0.3, "c2.5"), (0.3, "c2.8")}
    first = rows[(ETA, "c2.5")]
    assert first["n_runs"] == 15  # 16 on the grid, one incomplete
    assert first["L_values"] == "8 16 32 64"
    assert first["D"] == pytest.approx(2.0, abs=4 * first["D_err"] + 0.03)
    assert first["tau_s"] == pytest.approx(1.5, abs=4 * first["tau_s_err"] + 0.03)
    second = rows[(ETA, "c2.8")]
    assert second["tau_s"] == pytest.approx(1.25, abs=4 * second["tau_s_err"] + 0.03)
    for key in ("z", "tau_t", "m", "collapse_s_tau", "collapse_s_D", "z_m_Dz"):
        assert first[key] is not None, key
    assert rows[(0.3, "c2.5")]["status"].startswith("empty")
    assert rows[(0.3, "c2.5")].get("D") is None
    header = Path(csv_path).read_text().splitlines()[0].split(",")
    assert {
        "eta", "rule", "selection", "D", "D_err", "D_sys", "tau_s", "tau_s_sys", "m_sys",
        "status", "problems", "problem_codes",
    } <= set(header)  # fmt: skip
    assert first["D_sys"] >= 0 and first["selection"] == "all"
    # problems travel as codes (source:code) beside their messages
    for row in doc["rows"]:
        codes = [c for c in row["problem_codes"].split("; ") if c]
        assert bool(codes) == bool(row["problems"])
        for entry in codes:
            source, code = entry.rsplit(":", 1)
            assert source and ProblemCode(code)

    client, kids = _children(cfg)
    assert set(kids) == {
        "eta=0.2,rule=c2.5,selection=all",
        "eta=0.2,rule=c2.8,selection=all",
        "eta=0.3,rule=c2.5,selection=all",
        "eta=0.3,rule=c2.8,selection=all",
    }
    run = client.get_run(kids["eta=0.2,rule=c2.5,selection=all"].info.run_id)
    assert run.data.params["selection"] == "all" and run.data.params["L_values"] == "8 16 32 64"
    assert run.data.tags["cascadesweep.selection"] == "all"
    assert run.data.metrics["D"] == pytest.approx(first["D"])
    assert run.data.metrics["D_err"] == pytest.approx(first["D_err"])
    # what a reader needs without opening files: params, the description, provenance
    assert {"variant", "L_values", "selection", "size_q_range", "duration_q_range"} <= set(
        run.data.params
    )
    note = run.data.tags["mlflow.note.content"]
    assert "| exponent | value ± stat ± sys |" in note and f"{first['tau_s']:.3f}" in note
    import cascadesweep

    assert run.data.tags["cascadesweep.version"] == cascadesweep.__version__
    from cascadesweep.provenance import source_commit

    assert run.data.tags.get("mlflow.source.git.commit") == source_commit()  # None: no checkout
    sweep_run = client.get_run(run.data.tags["mlflow.parentRunId"])
    assert f"{first['D']:.3f}" in sweep_run.data.tags["mlflow.note.content"]
    exp = client.get_experiment_by_name(cfg.name)
    assert "mlflow.sharedViewState.cascadesweep-runs" in exp.tags
    figs = {Path(f.path).name for f in client.list_artifacts(run.info.run_id, "figures")}
    assert {"ccdf_size.png", "collapse_size.png", "sigma_q_size.png", "average_size.png"} <= figs

    # a second aggregation updates the same child runs, adds none
    ids = {k: v.info.run_id for k, v in kids.items()}
    res2 = runner.invoke(app, [*args[:2], "--n-boot", "30", "--collapse-boot", "3"])
    assert res2.exit_code == 0, res2.output
    _, kids2 = _children(cfg)
    assert {k: v.info.run_id for k, v in kids2.items()} == ids
    from cascadesweep.tracking import client as tr

    exp = client.get_experiment_by_name(cfg.name)
    allruns = client.search_runs(
        [exp.experiment_id], filter_string=f"tags.`{tr.TAG_ROLE}` = '{ROLE_AGGREGATE}'"
    )
    assert len(allruns) == 4


def test_aggregate_without_tracking_and_bad_file(sweep: Path, tmp_path: Path):
    import os

    runner = CliRunner()
    old = os.umask(0o022)
    try:
        res = runner.invoke(
            app, ["aggregate", str(sweep), "--no-track", "--n-boot", "20", "--collapse-boot", "0"]
        )
    finally:
        os.umask(old)
    assert res.exit_code == 0, res.output
    for path in exponents_paths(load_sweep(sweep).store):  # files a lab can share
        assert Path(path).stat().st_mode & 0o777 == 0o644, path
    assert "tracked: False" in res.output
    assert not (Path(load_sweep(sweep).store).parent / "mlflow.db").exists()
    res = runner.invoke(app, ["aggregate", str(sweep), "--n-boot", "1"])
    assert res.exit_code != 0
