"""Top-ups stop for a rule whose runs show no induced response (issue 21's L = 220, eta = 0.3)."""

from __future__ import annotations

from sweep_helpers import write_sweep

from cascadesweep.sweep.config import load_sweep
from cascadesweep.sweep.plan import plan_runs
from tests.unit.sweep.test_plan import _summary

GRID = {"L": [8], "eta": [0.1], "seeds": 2, "target_avalanches": {"c2.5": 200, "abs1.4": 200}}
PEAK = [11, 11, 11, 11, 11] + [1] * 95  # 50 starts above a flat background in 5 frames
FLAT = [3] * 100  # a background without a response to the perturbations


def _cfg(tmp_path):
    return load_sweep(
        write_sweep(
            tmp_path, grid=GRID, analysis={"selection": "induced"}, model={"perturb_every": 100}
        )
    )


def test_a_rule_without_response_plans_no_more_seeds_for_itself(tmp_path):
    cfg = _cfg(tmp_path)
    first = plan_runs(cfg)
    # both rules flat: avalanches but nothing to select, under either rule -> no top-up
    flat = {s.key: _summary(s, [300, 300], since=[FLAT, FLAT]) for s in first}
    assert [s.seed for s in plan_runs(cfg, flat)] == [0, 1]


def test_the_other_rule_still_decides(tmp_path):
    cfg = _cfg(tmp_path)
    first = plan_runs(cfg)
    # c2.5 responds (window 5 frames, 55 selected per run: 90 more need 2 runs), abs1.4 is
    # flat: c2.5's target alone decides (the flat rule would have doubled to 4 as well, so
    # check with a target that needs more than a doubling)
    mixed = {s.key: _summary(s, [sum(PEAK), 300], since=[PEAK, FLAT]) for s in first}
    assert [s.seed for s in plan_runs(cfg, mixed)] == [0, 1, 2, 3]
    cfg.grid.target_avalanches["c2.5"] = 600  # 490 more at 55 per run: 9 more runs
    assert [s.seed for s in plan_runs(cfg, mixed)] == list(range(11))


def test_a_rule_without_any_avalanche_still_doubles(tmp_path):
    cfg = _cfg(tmp_path)
    first = plan_runs(cfg)
    empty = {s.key: _summary(s, [0, 0], since=[[0] * 100, [0] * 100]) for s in first}
    assert [s.seed for s in plan_runs(cfg, empty)] == [0, 1, 2, 3]
