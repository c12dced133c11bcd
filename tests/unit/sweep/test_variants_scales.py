"""Sweeps over several model variants, and named scales merged into a sweep file."""

from __future__ import annotations

import pytest
import yaml
from sweep_helpers import TINY_SWEEP, cli, write_sweep

from cascadesweep.storage.store import RunStore
from cascadesweep.sweep.config import load_sweep, parse_sweep
from cascadesweep.sweep.document import SweepConfigError
from cascadesweep.sweep.plan import plan_runs, summarize_cells


def test_variant_axis_multiplies_the_plan_with_distinct_keys_and_cells(tmp_path):
    single = load_sweep(write_sweep(tmp_path, "one"))
    multi = load_sweep(
        write_sweep(
            tmp_path,
            "two",
            grid={**TINY_SWEEP["grid"], "variant": ["perturbed_leader", "fixed_leader"]},
        )
    )
    one, two = plan_runs(single), plan_runs(multi)
    assert len(two) == 2 * len(one)
    assert len({s.key for s in two}) == len(two)
    # The perturbed half is the single-variant sweep itself (same parameters, same keys).
    assert {s.key for s in two if s.cell["variant"] == "perturbed_leader"} == {s.key for s in one}
    assert {s.params.variant.value for s in two} == {"perturbed_leader", "fixed_leader"}
    cells = summarize_cells(multi, two, {})
    ids = {c.cell_id for c in cells}
    assert len(ids) == 2 * len({c.cell_id for c in summarize_cells(single, one, {})})
    assert "variant=fixed_leader,L=8,eta=0.1,rule=c2.5" in ids
    assert all(not s.group.startswith("variant=") for s in one)


def test_variant_axis_is_validated_with_field_paths(tmp_path):
    bad = dict(TINY_SWEEP, grid={**TINY_SWEEP["grid"], "variant": ["fixed_leader", "nope"]})
    with pytest.raises(SweepConfigError, match=r"grid\.variant\.1"):
        parse_sweep(yaml.safe_dump(bad))
    dup = dict(TINY_SWEEP, grid={**TINY_SWEEP["grid"], "variant": ["standard", "standard"]})
    with pytest.raises(SweepConfigError, match="duplicate"):
        parse_sweep(yaml.safe_dump(dup))


SCALED = dict(
    TINY_SWEEP,
    scales={
        "paper": {"grid": {"L": [16, 24]}, "model": {"perturbations": 8}, "store": "big.zarr"},
        "other": {"retries": 5},
    },
)


def test_scale_merges_mappings_and_replaces_the_rest(tmp_path):
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(SCALED))
    plain = load_sweep(tmp_path / "s.yaml")
    paper = load_sweep(tmp_path / "s.yaml", "paper")
    assert plain.grid.L == [8, 12] and plain.scale is None
    assert paper.grid.L == [16, 24] and paper.scale == "paper"
    # merged key by key: the rest of grid and model stay as written
    assert paper.grid.eta == plain.grid.eta and paper.grid.thresholds == plain.grid.thresholds
    assert paper.model.perturbations == 8 and paper.model.warmup == plain.model.warmup
    assert paper.store == str((tmp_path / "big.zarr").resolve())
    assert {s.key for s in plan_runs(paper)}.isdisjoint({s.key for s in plan_runs(plain)})


def test_bad_scales_are_clear_errors(tmp_path):
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(SCALED))
    with pytest.raises(SweepConfigError, match=r"unknown scale 'cluster'.*\['other', 'paper'\]"):
        load_sweep(tmp_path / "s.yaml", "cluster")
    with pytest.raises(SweepConfigError, match="defines no scales"):
        parse_sweep(yaml.safe_dump(TINY_SWEEP), scale="paper")
    with pytest.raises(SweepConfigError, match=r"scales\.paper: expected a mapping"):
        parse_sweep(yaml.safe_dump(dict(TINY_SWEEP, scales={"paper": [1, 2]})))
    # a scale's content is validated like the file, with the field path
    broken = dict(TINY_SWEEP, scales={"paper": {"grid": {"eta": [2.0]}}})
    with pytest.raises(SweepConfigError, match=r"grid\.eta\.0"):
        parse_sweep(yaml.safe_dump(broken), scale="paper")


def test_every_paper_config_validates_at_both_scales():
    from pathlib import Path

    root = Path(__file__).resolve().parents[3] / "configs" / "paper"
    files = sorted(root.glob("*.yaml"))
    assert len(files) >= 6
    for f in files:
        for scale in (None, "paper"):
            cfg = load_sweep(f, scale)
            assert plan_runs(cfg), f
            assert ("paper-scale" in cfg.store) == (scale == "paper"), (f, scale)


@pytest.mark.integration
def test_multi_variant_sweep_end_to_end(tmp_path):
    grid = {
        **TINY_SWEEP["grid"],
        "L": [8],
        "eta": [0.2],
        "seeds": 1,
        "variant": ["perturbed_leader", "fixed_leader", "standard"],
    }
    path = write_sweep(tmp_path, "variants", grid=grid)
    proc = cli("submit", str(path), "--no-progress", "--workers", "2")
    assert proc.returncode == 0, proc.stderr
    cfg = load_sweep(path)
    store = RunStore(cfg.store)
    stored = {s["variant"] for s in store.summaries().values()}
    assert stored == {"perturbed_leader", "fixed_leader", "standard"}
    status = cli("status", str(path))
    assert status.returncode == 0, status.stderr
    assert "runs: 3/3 complete" in status.stdout
    rows = [line for line in status.stdout.splitlines() if line.split()[:1] == ["fixed_leader"]]
    assert len(rows) == 2  # one line per threshold rule
