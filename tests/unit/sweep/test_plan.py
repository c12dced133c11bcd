"""Plan: content-addressed run keys, the grid's expansion, seeds added to reach a target."""

from __future__ import annotations

import hashlib
import json
import math

import pytest
from sweep_helpers import write_sweep

from cascadesweep.kernels import RESULTS_VERSION
from cascadesweep.params import SCHEMA_VERSION, SimulationParams
from cascadesweep.sweep.config import load_sweep
from cascadesweep.sweep.plan import cell_id, plan_runs, run_key, summarize_cells


def test_run_key_is_the_hash_of_the_canonical_parameters():
    p = SimulationParams(L=8, eta=0.1, seed=3)
    # independent recomputation of the documented rule: fields added after runs were
    # stored (position_update, warmup_auto) enter only when not their default
    dumped = p.model_dump(mode="json")
    assert dumped.pop("position_update") == "current" and dumped.pop("warmup_auto") is None
    canonical = {**dumped, "schema_version": SCHEMA_VERSION, "results_version": RESULTS_VERSION}
    text = json.dumps(canonical, sort_keys=True, separators=(",", ":"))
    assert run_key(p) == hashlib.sha256(text.encode()).hexdigest()[:24]


@pytest.mark.parametrize(
    "change",
    [
        {"L": 9},
        {"eta": 0.11},
        {"seed": 4},
        {"steps": 1001},
        {"warmup": 7},
        {"thresholds": (0.5,)},
        {"threshold_factors": (2.8,)},
        {"variant": "fixed_leader"},
        {"position_update": "new"},
        {"warmup_auto": {"cap": 100_000}},
        {"leader_weight": 2.0},
        {"perturb_every": 100},
        {"v0": 0.05},
        {"rho": 2.0},
        {"sample_every": 10},
        {"trace_frames": 5},
        {"perturb_amplitude": 1.0},
    ],
)
def test_run_key_changes_with_every_parameter(change):
    base = dict(L=8, eta=0.1, seed=3, steps=1000)
    assert run_key(SimulationParams(**base)) != run_key(SimulationParams(**{**base, **change}))


def test_plan_expands_the_grid_and_keys_do_not_depend_on_name_or_store(tmp_path):
    cfg = load_sweep(write_sweep(tmp_path))
    specs = plan_runs(cfg)
    assert len(specs) == 2 * 2 * 3
    assert len({s.key for s in specs}) == len(specs)
    assert {(s.cell["L"], s.cell["eta"], s.seed) for s in specs} == {
        (L, eta, seed) for L in (8, 12) for eta in (0.1, 0.2) for seed in (0, 1, 2)
    }
    other = load_sweep(write_sweep(tmp_path, name="renamed", store="/tmp/elsewhere.zarr"))
    assert [s.key for s in plan_runs(other)] == [s.key for s in specs]
    spec = specs[0]
    assert spec.cell["rules"] == {"c2.5": 2.5 * math.pi * spec.cell["eta"], "abs1.4": 1.4}


def _summary(spec, counts, since=None):
    """A stored-run summary with ``counts`` avalanches per rule (rule order of the sweep).

    ``since``: per rule (same order), the histogram of since_perturbation of its avalanches.
    """
    rules = spec.cell["rules"]
    order = sorted(rules, key=lambda label: rules[label])
    n = [counts[list(rules).index(label)] for label in order]
    hists = [[] for _ in order] if since is None else [since[list(rules).index(r)] for r in order]
    return {
        "key": spec.key,
        "L": spec.cell["L"],
        "eta": spec.cell["eta"],
        "seed": spec.seed,
        "variant": spec.cell["variant"],
        "perturb_every": spec.params.perturb_every,
        "thresholds": [rules[label] for label in order],
        "rules": order,
        "n_avalanches": n,
        "dropped": [1] * len(order),
        "since_hist": hists,
        "first_hist": hists,
        "kernel_seconds": 0.5,
        "particle_updates": 1000.0,
    }


def test_target_adds_seeds_until_every_rule_holds_the_target(tmp_path):
    cfg = load_sweep(
        write_sweep(tmp_path, grid={"L": [8], "eta": [0.1], "seeds": 2, "target_avalanches": 100})
    )
    first = plan_runs(cfg)
    assert [s.seed for s in first] == [0, 1]
    # two runs done with 10 avalanches under rule 1 and 30 under rule 2: the scarcer rule
    # decides; 80 more at 10 per run -> 8 more seeds, 10 in all
    summaries = {s.key: _summary(s, [10, 30]) for s in first}
    second = plan_runs(cfg, summaries)
    assert [s.seed for s in second] == list(range(10))
    summaries.update({s.key: _summary(s, [10, 30]) for s in second})
    assert [s.seed for s in plan_runs(cfg, summaries)] == list(range(10))  # target reached
    cells = summarize_cells(cfg, plan_runs(cfg, summaries), summaries)
    assert {c.cell_id: c.avalanches for c in cells} == {
        cell_id(8, 0.1, "c2.5"): 100,
        cell_id(8, 0.1, "abs1.4"): 300,
    }
    assert all(c.runs_done == c.runs_planned == 10 and c.dropped == 10 for c in cells)


def test_target_respects_max_seeds_and_a_cell_without_avalanches(tmp_path):
    cfg = load_sweep(
        write_sweep(
            tmp_path,
            grid={"L": [8], "eta": [0.1], "seeds": 2, "target_avalanches": 10**6, "max_seeds": 5},
        )
    )
    first = plan_runs(cfg)
    summaries = {s.key: _summary(s, [0, 0]) for s in first}
    assert [s.seed for s in plan_runs(cfg, summaries)] == [0, 1, 2, 3]  # doubles when empty
    summaries = {s.key: _summary(s, [1, 1]) for s in first}
    assert len(plan_runs(cfg, summaries)) == 5  # capped


def test_summaries_of_other_sweeps_are_not_counted(tmp_path):
    cfg = load_sweep(
        write_sweep(tmp_path, grid={"L": [8], "eta": [0.1], "seeds": 1, "target_avalanches": 20})
    )
    spec = plan_runs(cfg)[0]
    alien = {**_summary(spec, [50, 50]), "key": "f" * 24}  # same L, eta, seed; another key
    assert [s.seed for s in plan_runs(cfg, {alien["key"]: alien})] == [0]


def test_target_rule_counts_only_that_rule(tmp_path):
    grid = {"L": [8], "eta": [0.1], "seeds": 2, "target_avalanches": 100, "target_rule": "abs1.4"}
    cfg = load_sweep(write_sweep(tmp_path, grid=grid))
    first = plan_runs(cfg)
    # 30 per run under abs1.4 (the target's rule): 40 more needed -> 2 more seeds (4 in all),
    # although c2.5 (10 per run) stays far below the target.
    summaries = {s.key: _summary(s, [10, 30]) for s in first}
    assert [s.seed for s in plan_runs(cfg, summaries)] == [0, 1, 2, 3]


def test_target_rule_must_name_a_rule(tmp_path):
    from cascadesweep.sweep.document import SweepConfigError

    grid = {"L": [8], "eta": [0.1], "target_avalanches": 100, "target_rule": "c9"}
    with pytest.raises(SweepConfigError, match="target_rule 'c9' is not one of the rules"):
        load_sweep(write_sweep(tmp_path, grid=grid))


def test_targets_per_rule_count_each_rule_against_its_own_target(tmp_path):
    grid = {"L": [8], "eta": [0.1], "seeds": 2, "target_avalanches": {"c2.5": 40, "abs1.4": 60}}
    cfg = load_sweep(write_sweep(tmp_path, grid=grid))
    first = plan_runs(cfg)
    # per run 10 under c2.5 (needs 2 more runs) and 10 under abs1.4 (needs 4 more): 6 in all
    summaries = {s.key: _summary(s, [10, 10]) for s in first}
    assert [s.seed for s in plan_runs(cfg, summaries)] == list(range(6))


def test_targets_count_the_selected_avalanches(tmp_path):
    """With selection induced, only the starts inside the data-chosen window count."""
    grid = {"L": [8], "eta": [0.1], "seeds": 2, "target_avalanches": {"c2.5": 200}}
    cfg = load_sweep(
        write_sweep(
            tmp_path, grid=grid, analysis={"selection": "induced"}, model={"perturb_every": 100}
        )
    )
    first = plan_runs(cfg)
    # a peak of 50 starts in the first 5 frames over a flat background of 1 per frame
    peak = [11, 11, 11, 11, 11] + [1] * 95
    summaries = {s.key: _summary(s, [sum(peak), sum(peak)], since=[peak, peak]) for s in first}
    cells = {c.rule: c for c in summarize_cells(cfg, first, summaries)}
    # the window keeps 90% of the excess of 50: 5 frames, 55 starts per run
    assert cells["c2.5"].window == 5
    assert cells["c2.5"].selected == 2 * 55
    # 200 - 110 = 90 more at 55 per run: 2 more runs
    assert [s.seed for s in plan_runs(cfg, summaries)] == [0, 1, 2, 3]
