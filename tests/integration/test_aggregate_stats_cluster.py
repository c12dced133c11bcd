"""Aggregation from per-run statistics on Dask workers gives the catalogue path's numbers.

A small real sweep (3 sizes, 2 rules, 3 seeds, the model run by the runner on
a real 2-worker LocalCluster) is aggregated twice: with every avalanche in the
client (``method="catalogue"``) and from the statistics the workers compute
next to the runs (``method="stats"``, the default), under every selection.
Every number of the exponents table (exponents, statistical and systematic
errors, bootstrap-derived z-scores, collapse results, problems, windows) must
be equal, not close: the statistics path resamples the same runs with the
same weights and its sums are exact. Then the cache: a second aggregation
reads it (no run opened), an entry of another version or edited is ignored and
rewritten, and the run's own files are never touched.
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import pytest
from sweep_helpers import write_sweep

from cascadesweep.analysis.finite_size import Bootstrap
from cascadesweep.analysis.run_stats import STATS_VERSION
from cascadesweep.jobs.aggregate import run_aggregate
from cascadesweep.storage.backend import RUNS
from cascadesweep.storage.store import RunStore
from cascadesweep.sweep.cluster import Compute, open_client
from cascadesweep.sweep.config import load_sweep
from cascadesweep.sweep.runner import run_sweep
from cascadesweep.sweep.stats_cache import STATS, STATS_ATTR, entry_name

pytestmark = pytest.mark.integration

GRID = {
    "L": [6, 8, 12],
    "eta": [0.2],
    "thresholds": [{"factor": 2.5}, {"absolute": 1.4}],
    "seeds": 3,
}
MODEL = {"perturbations": 40, "warmup": 200, "trace_frames": 100, "sample_every": 50}


def _rows(report) -> list[dict]:
    return [c.row() for c in report.cells]


def _assert_same(a: list[dict], b: list[dict]) -> None:
    assert len(a) == len(b)
    for ra, rb in zip(a, b, strict=True):
        assert set(ra) == set(rb), (ra["rule"], set(ra) ^ set(rb))
        for k, va in ra.items():
            vb = rb[k]
            if isinstance(va, float) and math.isnan(va):
                assert isinstance(vb, float) and math.isnan(vb), (ra["rule"], k, va, vb)
            else:
                assert va == vb, (ra["rule"], ra["selection"], k, va, vb)


def _digests(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("aggstats")
    cfg = load_sweep(write_sweep(tmp, name="aggstats", grid=GRID, model=MODEL))
    cfg = cfg.with_overrides(track=False)
    with open_client(cfg, echo=lambda _m: None) as client:
        run_sweep(cfg, client, progress=False, echo=lambda _m: None)
        yield cfg, client


@pytest.mark.parametrize(
    "selection, window", [("all", None), ("induced", "auto"), ("first", "auto"), ("induced", 20)]
)
def test_stats_on_workers_equal_the_catalogue_path(swept, selection, window):
    cfg, client = swept
    cfg = cfg.with_overrides(selection=selection, window=window)
    kw = {"boot": Bootstrap(n_boot=60, collapse_boot=6, seed=3), "track": False}
    old = run_aggregate(cfg, method="catalogue", **kw)
    new = run_aggregate(cfg, method="stats", compute=Compute(client=client), **kw)
    rows_old, rows_new = _rows(old), _rows(new)
    _assert_same(rows_old, rows_new)
    assert old.n_runs == new.n_runs == 9
    fitted = [r for r in rows_new if r.get("D") is not None and math.isfinite(r["D"])]
    assert fitted, "no cell was fitted: the comparison would be empty"
    assert all(math.isfinite(r["D_err"]) and r["D_err"] > 0 for r in fitted)
    if selection != "all" and window == "auto":
        assert any(r.get("windows") for r in rows_new)
    # the bootstrap replicates themselves are the same draws
    for c_old, c_new in zip(old.cells, new.cells, strict=True):
        if c_old.sizes is not None:
            assert (c_old.sizes.replicates["slope"] == c_new.sizes.replicates["slope"]).all()
        if c_old.average is not None:
            a, b = c_old.average.replicates, c_new.average.replicates
            assert ((a == b) | (a != a) & (b != b)).all()


def test_cache_is_read_back_versioned_and_never_touches_runs(swept, monkeypatch):
    cfg, client = swept
    store = RunStore(cfg.store)
    runs_before = _digests(Path(cfg.store) / RUNS)
    kw = {"boot": Bootstrap(n_boot=20, collapse_boot=0), "track": False}
    first = _rows(run_aggregate(cfg, compute=Compute(client=client), **kw))
    key = sorted(store.complete_keys())[0]
    entry = Path(cfg.store) / STATS / key / entry_name("c2.5", "all", None) / "zarr.json"
    assert entry.is_file()
    doc = json.loads(entry.read_text())
    assert doc["node_type"] == "group"
    assert doc["attributes"][STATS_ATTR]["identity"]["version"] == STATS_VERSION

    # read back in this process: no run is opened
    def no_open(self, key):  # pragma: no cover - called only on a cache miss
        raise AssertionError(f"opened run {key} although its statistics are cached")

    monkeypatch.setattr(RunStore, "open_run", no_open)
    _assert_same(first, _rows(run_aggregate(cfg, **kw)))
    monkeypatch.undo()

    # another version's entry (or an edited one) is ignored and rewritten
    doc["attributes"][STATS_ATTR]["identity"]["version"] = STATS_VERSION + 100
    doc["attributes"][STATS_ATTR]["stats"]["n"] = 1
    entry.write_text(json.dumps(doc))
    opened = []
    real_open = RunStore.open_run

    def counting(self, k):
        opened.append(k)
        return real_open(self, k)

    monkeypatch.setattr(RunStore, "open_run", counting)
    _assert_same(first, _rows(run_aggregate(cfg, **kw)))
    assert opened == [key]
    fixed = json.loads(entry.read_text())["attributes"][STATS_ATTR]
    assert fixed["identity"]["version"] == STATS_VERSION and fixed["stats"]["n"] > 1
    assert _digests(Path(cfg.store) / RUNS) == runs_before
    assert all(store.verify_run(k) for k in store.complete_keys())
