"""`submit --dry-run` lists exactly the runs `submit` then computes (a real 2-worker
LocalCluster), with a time estimate once the store has measured a rate; `--set` overrides
reach the sweep's MLflow config artifacts."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from sweep_helpers import stored_keys, write_sweep
from typer.testing import CliRunner

from cascadesweep.cli import app

pytestmark = pytest.mark.integration

_KEY = re.compile(r"^([0-9a-f]{24}) ")


def _dry_run(path: Path, *sets: str) -> tuple[list[str], str]:
    args = ["submit", str(path), "--dry-run", *[a for s in sets for a in ("--set", s)]]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    keys = [m.group(1) for line in res.output.splitlines() if (m := _KEY.match(line))]
    return keys, res.output


def _submit(path: Path, *sets: str) -> str:
    args = ["submit", str(path), "--no-progress", "--workers", "2"]
    res = CliRunner().invoke(app, [*args, *[a for s in sets for a in ("--set", s)]])
    assert res.exit_code == 0, res.output
    return res.output


def _config_artifacts(tmp_path: Path, into: str) -> Path:
    from mlflow import MlflowClient

    client = MlflowClient(f"sqlite:///{tmp_path / 'data' / 'mlflow.db'}")
    exp = client.get_experiment_by_name("tiny")
    (parent,) = client.search_runs([exp.experiment_id], "tags.`cascadesweep.role` = 'sweep'")
    return Path(client.download_artifacts(parent.info.run_id, "config", str(tmp_path / into)))


def test_dry_run_lists_what_submit_computes_and_overrides_reach_the_config(tmp_path):
    path = write_sweep(tmp_path)
    store = tmp_path / "data" / "tiny.zarr"
    first, out = _dry_run(path, "grid.L=[8]", "description=L 8 only")
    assert len(first) == 6 and len(set(first)) == 6  # 1 L x 2 eta x 3 seeds
    assert "no rate measured yet" in out and "nothing was written" in out
    assert not store.exists() and not (tmp_path / "data").exists()  # a dry run creates nothing
    _submit(path, "grid.L=[8]", "description=L 8 only")
    assert stored_keys(store) == sorted(first)
    local = _config_artifacts(tmp_path, "a1")
    overrides = (local / "overrides.txt").read_text().splitlines()
    assert overrides == ["# merged into tiny.yaml, in order", "--set grid.L=[8]",
                         "--set description=L 8 only"]  # fmt: skip
    resolved = json.loads((local / "resolved.json").read_text())
    assert resolved["grid"]["L"] == [8] and resolved["description"] == "L 8 only"
    assert (local / "tiny.yaml").read_text() == path.read_text()  # the file as written

    # the full grid: only the L = 12 runs are left, now with a time at the measured rate
    rest, out = _dry_run(path, "cluster.workers=2")  # the wall time is shared by 2 workers
    assert len(rest) == 6 and not set(rest) & set(first)
    assert "(6 of 12 planned already stored)" in out
    assert re.search(r"estimated \d+ s of kernel time, about \d+ s on 2 workers", out), out
    assert "particle updates/s (the last 6 runs stored)" in out
    n_updates = 12 * 12 * (200 + 4 * 250)  # N (warm-up + recorded steps) per L = 12 run
    assert f"{n_updates:>17.3g}" in out and f"{6 * n_updates:.3g} particle updates" in out
    _submit(path)
    assert stored_keys(store) == sorted(first + rest)
    again, out = _dry_run(path)
    assert again == [] and "0 runs to compute (12 of 12 planned already stored)" in out
    local = _config_artifacts(tmp_path, "a2")  # the last submit had no override: it says so
    assert (local / "overrides.txt").read_text() == "# no --set overrides: tiny.yaml as written\n"
    assert json.loads((local / "resolved.json").read_text())["grid"]["L"] == [8, 12]
