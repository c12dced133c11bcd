"""A statistics cache that cannot lie: each entry's digest is checked on read (issue 20).

An edited power sum under ``<store>/stats/`` used to change the published exponents
silently. Now the entry is ignored and recomputed from the run, ``aggregate``'s pruning
deletes it and says so, and ``status --verify`` reports it (exit 1).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from bad_input import invoke
from hostile_zips import base_export, write_sweep

from cascadesweep.choices import Selection


@pytest.fixture
def imported(tmp_path: Path) -> Path:
    """A sweep file whose store holds the tiny export's two runs."""
    from cascadesweep.storage.store import RunStore
    from cascadesweep.sweep.config import load_sweep
    from cascadesweep.sweep.portable import import_runs

    sweep = write_sweep(tmp_path)
    report = import_runs(base_export(), RunStore(load_sweep(sweep).store))
    assert len(report.added) == 2 and not report.refused
    return sweep


def _edit_power(path: Path, factor: float) -> None:
    doc = json.loads(path.read_text())
    stats = doc["attributes"]["cascadesweep_stats"]["stats"]
    stats["size"]["power"] = [v * factor for v in stats["size"]["power"]]
    path.write_text(json.dumps(doc, allow_nan=True))


def test_an_edited_entry_is_recomputed_and_said_so(imported: Path) -> None:
    from cascadesweep.jobs.run_stats import prune_cache, run_stats_task
    from cascadesweep.storage.store import RunStore
    from cascadesweep.sweep.config import load_sweep
    from cascadesweep.sweep.stats_cache import StatsCache

    store = RunStore(load_sweep(imported).store)
    key = sorted(store.complete_keys())[0]
    # computes, caches
    first = run_stats_task(store.url, {}, key, ["c2.5"], Selection.ALL, {})["c2.5"]
    cache = StatsCache(store)
    path = Path(cache.path(key, "c2.5", "all", None))
    assert path.exists() and cache.check() == []
    _edit_power(path, 1.5)
    assert cache.check() == [(key, path.parent.name)]
    content = store.read_marker(key)["content_sha256"]
    assert cache.read(key, "c2.5", "all", None, content) is None  # refused on read
    again = run_stats_task(store.url, {}, key, ["c2.5"], Selection.ALL, {})["c2.5"]
    # recomputed from the run, not the edit
    assert json.dumps(again.to_dict(), sort_keys=True) == json.dumps(
        first.to_dict(), sort_keys=True
    )
    _edit_power(path, 1.5)
    said: list[str] = []
    prune_cache(store, store.complete_keys(), said.append)
    assert any("1 cached statistics do not match their digests" in m and key in m for m in said)
    assert not path.exists() and cache.check() == []


def test_status_verify_checks_the_cache(imported: Path) -> None:
    from cascadesweep.jobs.run_stats import run_stats_task
    from cascadesweep.storage.store import RunStore
    from cascadesweep.sweep.config import load_sweep
    from cascadesweep.sweep.stats_cache import StatsCache

    store = RunStore(load_sweep(imported).store)
    key = sorted(store.complete_keys())[0]
    run_stats_task(store.url, {}, key, ["c2.5"], Selection.ALL, {})
    code, output, tb = invoke(["status", str(imported), "--verify"], imported.parent)
    assert tb is None and code == 0, output
    assert "statistics cache: 0 entries do not match" in output
    _edit_power(Path(StatsCache(store).path(key, "c2.5", "all", None)), 0.5)
    code, output, tb = invoke(["status", str(imported), "--verify"], imported.parent)
    assert tb is None and code == 1, output
    assert "statistics cache: 1 entries do not match their digests" in output and key in output
