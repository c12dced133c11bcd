"""Definitions through the per-run statistics and their cache names."""

from __future__ import annotations

import numpy as np

from cascadesweep.analysis.definitions import AvalancheDefinition, redefine_avalanches
from cascadesweep.analysis.run_stats import RunStats, compute_run_stats
from cascadesweep.analysis.selection import select
from cascadesweep.choices import Selection
from cascadesweep.sweep.stats_cache import entry_name
from tests.unit.analysis.test_definitions import SERIES, _run


def test_run_stats_count_the_redefined_avalanches():
    counts = list(SERIES["random"])
    ds = _run([counts], period=40)
    rule = str(ds["threshold_rule"].values[0])
    d = AvalancheDefinition(2, 3)
    (st,) = compute_run_stats(ds, [rule], Selection.INDUCED, {rule: 10}, d)
    want = select(redefine_avalanches(ds, d), "induced", 10)
    assert st.n == want.sizes["avalanche"] > 0
    assert st.size.power[0] == st.n  # q = 0: the count
    assert (st.min_active, st.merge_gap) == (2, 3)
    assert np.isclose(st.size.top[0], want["size"].values.max())
    (plain,) = compute_run_stats(ds, [rule], Selection.INDUCED, {rule: 10})
    assert (plain.min_active, plain.merge_gap) == (1, 0) and plain.n != st.n
    (resp,) = compute_run_stats(ds, [rule], Selection.RESPONSE, {rule: 10}, d)
    assert resp.n == select(redefine_avalanches(ds, d), "response", 10).sizes["avalanche"]
    back = RunStats.from_dict(st.to_dict())
    assert (back.min_active, back.merge_gap) == (2, 3)


def test_cache_entry_names_keep_the_default_and_spell_the_others():
    assert entry_name("c2.5", "induced", 12) == "v1-induced-w12-c2.5"
    assert entry_name("c2.5", "induced", 12, definition=AvalancheDefinition()) == (
        "v1-induced-w12-c2.5"
    )
    assert entry_name("c2.5", "response", 12, definition=AvalancheDefinition(2, 5)) == (
        "v1-response-k2g5-w12-c2.5"
    )
