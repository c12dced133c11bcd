"""The catalogue path and the statistics path are one finite-size path on per-run statistics.

``cascadesweep aggregate --catalogue`` loads every avalanche and reduces it to
each run's :class:`~cascadesweep.analysis.run_stats.RunStats` in process; the
default path reduces every stored run next to it. Both then go through
``plan_cells`` -> answers -> ``finish_cells``, so on the same store the two
exponents tables are the same bytes (the slow, selection-by-selection version is
tests/unit/jobs/test_aggregate_stats.py).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from synthetic_sweep import write_synthetic_sweep

from cascadesweep.analysis.finite_size import (
    Bootstrap,
    _catalogue_stats,
    analyse_run_stats,
    finish_cells,
    plan_cells,
    plan_queries,
)
from cascadesweep.analysis.run_stats import answer_query, compute_run_stats
from cascadesweep.analysis.selection import Selection
from cascadesweep.jobs.aggregate import run_aggregate
from cascadesweep.storage.store import RunStore
from cascadesweep.sweep.config import load_sweep

RULES = ["c2.5", "c2.8"]


@pytest.fixture(scope="module")
def sweep(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_synthetic_sweep(tmp_path_factory.mktemp("paths"))


def test_catalogue_and_statistics_paths_write_the_same_table(sweep: Path):
    cfg = load_sweep(sweep)
    kw = {"boot": Bootstrap(n_boot=20, collapse_boot=2, seed=3), "track": False}
    cat = run_aggregate(cfg, method="catalogue", **kw)
    cat_csv = Path(cat.csv_path).read_bytes()
    cat_json = Path(cat.json_path).read_bytes()
    stats = run_aggregate(cfg, method="stats", **kw)
    assert (cat.csv_path, cat.json_path) == (stats.csv_path, stats.json_path)
    assert Path(stats.csv_path).read_bytes() == cat_csv
    assert Path(stats.json_path).read_bytes() == cat_json
    # the table is not empty: eta = 0.2 fitted under both rules, eta = 0.3 has no runs
    rows = {(c.eta, c.rule): c.row() for c in stats.cells}
    assert len(rows) == 4 and stats.n_runs == 20  # L = 128 is stored, off the grid
    for rule in RULES:
        r = rows[(0.2, rule)]
        assert r["n_runs"] == 16 and math.isfinite(r["D"]) and r["D_err"] > 0
        assert math.isfinite(r["collapse_s_tau"])
        assert rows[(0.3, rule)]["status"].startswith("empty")


def test_catalogue_statistics_equal_the_stored_runs_statistics(sweep: Path):
    """The in-process reduction of the pooled catalogue gives each stored run's statistics."""
    store = RunStore(load_sweep(sweep).store)
    avalanches, _ = store.load_catalogue()
    from_catalogue = {
        (st.key, st.rule): st.to_dict()
        for st in _catalogue_stats(avalanches, Selection.ALL, windows=[])
    }
    from_runs = {
        (st.key, st.rule): st.to_dict()
        for key in sorted(store.complete_keys())
        for st in compute_run_stats(store.open_run(key), RULES)
    }
    assert len(from_runs) == 40  # 20 runs (L = 8-128), 2 rules
    assert from_catalogue == from_runs


def test_two_pure_steps_equal_the_in_process_analysis(sweep: Path):
    """plan -> answer the queries (here, from the full statistics) -> finish."""
    store = RunStore(load_sweep(sweep).store)
    full = [
        st
        for key in sorted(store.complete_keys())
        for st in compute_run_stats(store.open_run(key), RULES)
    ]
    boot = Bootstrap(n_boot=10, collapse_boot=2, seed=5)
    plans = plan_cells([st.compact() for st in full], RULES, [0.2])
    queries = plan_queries(plans)
    assert sorted({rule for _, rule in queries}) == RULES and len(queries) == 40
    by_key = {(st.key, st.rule): st for st in full}
    answers = {k: answer_query(by_key[k], q) for k, q in queries.items()}
    two_steps = [c.row() for c in finish_cells(plans, answers, boot=boot)]
    in_process = [c.row() for c in analyse_run_stats(full, RULES, [0.2], boot=boot)]
    assert repr(two_steps) == repr(in_process)  # NaN fields compare as text
    with pytest.raises(KeyError):  # a cell cannot finish without its runs' answers
        finish_cells(plans, {k: a for k, a in answers.items() if k[1] != "c2.8"}, boot=boot)
    assert all(np.isfinite(r["tau_s"]) for r in two_steps)
