"""`aggregate` under another avalanche definition: its own table, keys, cache entries."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml
from synthetic_sweep import store_synthetic_runs
from typer.testing import CliRunner

from cascadesweep.analysis.synthetic import truncated_power_law, with_perturbations
from cascadesweep.cli import app
from cascadesweep.jobs.aggregate import ROLE_AGGREGATE, exponents_paths
from cascadesweep.sweep.config import load_sweep
from cascadesweep.sweep.stats_cache import STATS
from tests.fixtures.bad_input import invoke

ETA, RULES, PERIOD = 0.2, (2.5,), 50


@pytest.fixture(scope="module")
def sweep(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("aggdefs")
    doc = {
        "name": "aggdefs",
        "grid": {"L": [8, 16, 32], "eta": [ETA], "thresholds": [{"factor": 2.5}], "seeds": 3},
        "model": {"perturbations": 4, "warmup": 200, "trace_frames": 100, "perturb_every": PERIOD},
        "store": "data/d.zarr",
    }
    path = tmp / "d.yaml"
    path.write_text(yaml.safe_dump(doc))
    base = truncated_power_law(
        [8, 16, 32], tau_s=1.5, D=2.0, z=1.0, n_runs=3, n_per_run=1500, seed=4, rounding="rint",
    )  # fmt: skip
    # short delays: an avalanche's successors often start within 2 quiet frames
    smp = with_perturbations(base, period=PERIOD, delay_mean=1.0, background_per_frame=20.0, seed=5)
    store_synthetic_runs(
        path, [smp], key_prefix="d", rules=RULES, extra_attrs={"steps": PERIOD * 1500}
    )
    return path


def _rows(path: str) -> list[dict]:
    return json.loads(Path(path).read_text())["rows"]


@pytest.mark.integration  # MLflow (SQLite file)
def test_a_definition_has_its_own_table_keys_and_cache(sweep: Path):
    runner = CliRunner()
    common = ["aggregate", str(sweep), "--n-boot", "20", "--collapse-boot", "2"]
    plain = runner.invoke(app, [*common, "--selection", "response"])
    assert plain.exit_code == 0, plain.output
    merged = runner.invoke(app, [*common, "--selection", "response", "--merge-gap", "2"])
    assert merged.exit_code == 0, merged.output
    assert "selection=response min_active=1 merge_gap=2: " in merged.output
    cfg = load_sweep(sweep)
    a = _rows(exponents_paths(cfg.store, "response")[1])
    b = _rows(exponents_paths(cfg.store, "response", "_k1g2")[1])
    assert a[0]["merge_gap"] == 0 and b[0]["merge_gap"] == 2 and b[0]["min_active"] == 1
    assert b[0]["n_avalanches"] <= a[0]["n_avalanches"]  # merging never adds events
    assert b[0]["D"] != a[0]["D"]
    # the cache keeps both, the default under its old name
    entries = {p.name for p in (Path(cfg.store) / STATS).glob("*/*")}
    assert any("-response-w" in e for e in entries)
    assert any("-response-k1g2-w" in e for e in entries)
    # MLflow: two child runs, keyed apart, the definition as params
    from cascadesweep.sweep.tracking import get_sweep_run_id
    from cascadesweep.tracking import client as tr

    client = tr.tracking_client(cfg.tracking_uri)
    exp = client.get_experiment_by_name(cfg.name)
    parent = get_sweep_run_id(client, cfg, create=False)
    children = tr.child_runs(client, exp.experiment_id, parent, ROLE_AGGREGATE)
    keys = set(children)
    assert f"eta={ETA:g},rule=c2.5,selection=response" in keys
    assert f"eta={ETA:g},rule=c2.5,selection=response,min_active=1,merge_gap=2" in keys
    run = children[f"eta={ETA:g},rule=c2.5,selection=response,min_active=1,merge_gap=2"]
    assert run.data.params["merge_gap"] == "2" and run.data.params["min_active"] == "1"


def test_the_catalogue_path_refuses_a_definition(sweep: Path, tmp_path: Path):
    code, out, tb = invoke(
        ["aggregate", str(sweep), "--no-track", "--catalogue", "--merge-gap", "1"], tmp_path
    )
    assert code == 2 and tb is None, out
    assert "merge_gap=1" in out and "--catalogue" in out


def test_min_active_on_runs_without_the_trace_is_refused(sweep: Path, tmp_path: Path):
    """The file asks for the whole trace; the stored runs lack it: the error names the run."""
    doc = yaml.safe_load(sweep.read_text())
    doc["model"]["trace_frames"] = doc["model"]["perturbations"] * PERIOD
    doc["store"] = str(load_sweep(sweep).store)
    path = tmp_path / "k2.yaml"
    path.write_text(yaml.safe_dump(doc))
    before = sorted(p.name for p in Path(doc["store"]).parent.iterdir())
    code, out, tb = invoke(["aggregate", str(path), "--no-track", "--min-active", "2"], tmp_path)
    assert code == 2 and tb is None, out
    assert "min_active: 2" in out and "run d-" in out
    assert sorted(p.name for p in Path(doc["store"]).parent.iterdir()) == before
