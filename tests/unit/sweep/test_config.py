"""Sweep files: validation reports every problem with its field path; nothing runs on bad input."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml
from sweep_helpers import TINY_SWEEP, cli, free_port, write_sweep

from cascadesweep.errors import InputError
from cascadesweep.sweep.config import load_sweep, parse_sweep
from cascadesweep.sweep.document import SweepConfigError
from cascadesweep.sweep.settings import ClusterKind

ROOT = Path(__file__).resolve().parents[3]


def _text(**changes):
    data = yaml.safe_load(yaml.safe_dump(TINY_SWEEP))
    for k, v in changes.items():
        data[k] = v
    return yaml.safe_dump(data)


def test_valid_file_resolves_paths_relative_to_the_file(tmp_path):
    path = write_sweep(tmp_path, cluster=None)  # the default cluster
    cfg = load_sweep(path)
    assert cfg.name == "tiny"
    assert cfg.store == str((tmp_path / "data" / "tiny.zarr").resolve())
    assert cfg.tracking_uri == f"sqlite:///{(tmp_path / 'data' / 'mlflow.db').resolve()}"
    assert cfg.grid.seed_list == [0, 1, 2]
    assert cfg.model.steps == 4 * 250
    assert cfg.cluster.kind is ClusterKind.LOCAL and cfg.cluster.workers == 2
    params = cfg.simulation_params(8, 0.2, 5)
    assert params.seed == 5 and params.steps == 1000 and params.warmup == 200
    assert math.isclose(params.threshold_values[-1], 2.5 * math.pi * 0.2)
    assert 1.4 in params.threshold_values


def test_url_store_and_explicit_tracking_are_kept(tmp_path):
    path = write_sweep(tmp_path, store="s3://bucket/x", tracking={"uri": "http://127.0.0.1:1"})
    cfg = load_sweep(path)
    assert cfg.store == "s3://bucket/x"
    assert cfg.tracking_uri == "http://127.0.0.1:1"


def test_every_problem_reported_at_once_with_field_paths():
    text = _text(
        grid={
            "L": ["big", 12],
            "eta": [0.1, 1.7],
            "thresholds": [{"factor": 2.5, "absolute": 0.3}],
            "seeds": 0,
        },
        model={"perturbations": -1, "colour": "red"},
        retries="often",
        cluster={"kind": "address", "address": "localhost"},
    )
    with pytest.raises(SweepConfigError) as info:
        parse_sweep(text)
    msg = str(info.value)
    for needle in (
        "grid.L.0",
        "'big'",
        "grid.eta.1: Input should be less than or equal to 1",
        "grid.thresholds.0",
        "exactly one of",
        "grid.seeds",
        "model.perturbations",
        "model.colour: unknown key",
        "retries",
        "cluster.address",
        "tcp://HOST:PORT",
    ):
        assert needle in msg, (needle, msg)
    assert isinstance(info.value, InputError)


def test_values_out_of_range_for_the_model_name_the_grid_point():
    # eta = 0.5 is a valid noise but not with c = 2.5: c*pi*eta >= pi
    with pytest.raises(SweepConfigError) as info:
        parse_sweep(_text(grid={"L": [8], "eta": [0.5], "thresholds": [{"factor": 2.5}]}))
    msg = str(info.value)
    assert "eta=0.5" in msg and "c*pi*eta" in msg
    with pytest.raises(SweepConfigError, match=r"R=1.0 must be at most L/3"):
        parse_sweep(_text(grid={"L": [2], "eta": [0.1], "thresholds": [{"factor": 2.5}]}))


@pytest.mark.parametrize(
    "grid, needle",
    [
        ({"L": [], "eta": [0.1], "thresholds": [{"factor": 2.5}]}, "grid.L"),
        ({"L": [8], "eta": [], "thresholds": [{"factor": 2.5}]}, "grid.eta"),
        ({"L": [8], "eta": [0.1], "thresholds": []}, "grid.thresholds"),
        ({"L": [8], "eta": [0.1], "thresholds": [{"factor": 2.5}], "seeds": []}, "grid.seeds"),
        ({"L": [8, 8], "eta": [0.1], "thresholds": [{"factor": 2.5}]}, "duplicate"),
    ],
)
def test_empty_or_duplicate_grids_are_rejected(grid, needle):
    with pytest.raises(SweepConfigError) as info:
        parse_sweep(_text(grid=grid))
    assert needle in str(info.value)


def test_unknown_top_level_key_and_missing_fields():
    data = yaml.safe_load(_text())
    data["stroe"] = data.pop("store")
    with pytest.raises(SweepConfigError) as info:
        parse_sweep(yaml.safe_dump(data))
    assert "stroe: unknown key" in str(info.value)
    assert "store: Field required" in str(info.value)
    with pytest.raises(SweepConfigError, match="mapping at the top level"):
        parse_sweep("- 1\n- 2\n")
    with pytest.raises(SweepConfigError, match="not valid YAML"):
        parse_sweep("grid: [unclosed\n")


def test_overrides_are_validated(tmp_path):
    cfg = load_sweep(write_sweep(tmp_path))
    new = cfg.with_overrides(scheduler="tcp://127.0.0.1:8786", workers=3, track=False)
    assert new.cluster.kind is ClusterKind.ADDRESS and new.cluster.address.endswith(":8786")
    assert new.cluster.workers == 3 and not new.tracking.enabled
    assert new.source_text == cfg.source_text
    with pytest.raises(SweepConfigError, match=r"cluster\.address"):
        cfg.with_overrides(scheduler="not-an-address")


def test_cli_validate_reports_and_touches_nothing(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(_text(grid={"L": [8], "eta": ["x"], "thresholds": [{"factor": 2.5}]}))
    proc = cli("validate", str(bad))
    assert proc.returncode == 2
    assert "grid.eta.0" in proc.stderr
    proc = cli("submit", str(bad), "--no-progress")
    assert proc.returncode == 2 and "grid.eta.0" in proc.stderr
    assert not (tmp_path / "data").exists()
    good = write_sweep(tmp_path)
    proc = cli("validate", str(good))
    assert proc.returncode == 0, proc.stderr
    assert "12 runs planned" in proc.stdout
    assert not (tmp_path / "data").exists()


def test_unreachable_scheduler_fails_before_anything_is_written(tmp_path):
    path = write_sweep(tmp_path)
    port = free_port()  # bound then released: nothing listens there
    proc = cli("submit", str(path), "--scheduler", f"tcp://127.0.0.1:{port}", "--no-progress")
    assert proc.returncode == 2
    assert f"scheduler tcp://127.0.0.1:{port} is unreachable" in proc.stderr
    assert not (tmp_path / "data").exists()
    proc = cli(
        "validate",
        str(
            write_sweep(tmp_path, cluster={"kind": "address", "address": f"tcp://127.0.0.1:{port}"})
        ),
    )
    assert proc.returncode == 2 and "unreachable" in proc.stderr


def test_quickstart_config_is_valid():
    cfg = load_sweep(ROOT / "configs" / "quickstart.yaml")
    assert cfg.cluster.workers == 2
    assert cfg.tracking.enabled
