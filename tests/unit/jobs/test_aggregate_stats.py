"""The statistics path of `aggregate` (in this process) against the catalogue path, and its cache.

Synthetic runs with known exponents placed after leader perturbations, with a
spontaneous background, are stored with RunStore.write_run; every selection
must give the same exponents table, bit for bit. The per-run statistics
round-trip through JSON exactly; a cache entry that is unreadable is ignored.
The real-model, real-cluster version is tests/integration/test_aggregate_stats_cluster.py.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from synthetic_sweep import rule_samples, store_synthetic_runs

from cascadesweep.analysis.finite_size import Bootstrap
from cascadesweep.analysis.run_stats import RunStats, compute_run_stats
from cascadesweep.analysis.synthetic import with_perturbations
from cascadesweep.choices import Selection
from cascadesweep.jobs.aggregate import run_aggregate
from cascadesweep.storage.store import RunStore
from cascadesweep.sweep.config import load_sweep
from cascadesweep.sweep.stats_cache import STATS, StatsCache, entry_name

ETA, RULES, PERIOD = 0.2, (2.5, 2.8), 100
TAUS_SEEDS = ((1.5, 1), (1.3, 2))  # (tau_s, seed) of each rule


@pytest.fixture(scope="module")
def sweep(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("aggstats")
    doc = {
        "name": "aggstats",
        "grid": {
            "L": [8, 16, 32],
            "eta": [ETA],
            "thresholds": [{"factor": c} for c in RULES],
            "seeds": 3,
        },
        "model": {"perturbations": 4, "warmup": 200, "trace_frames": 100, "sample_every": 50},
        "store": "data/s.zarr",
        "tracking": {"enabled": False},
    }
    path = tmp / "s.yaml"
    path.write_text(yaml.safe_dump(doc))
    bases = rule_samples([8, 16, 32], 3, 1500, TAUS_SEEDS)
    samples = [
        with_perturbations(base, period=PERIOD, background_per_frame=30.0, seed=seed)
        for base, (_, seed) in zip(bases, TAUS_SEEDS, strict=True)
    ]
    store_synthetic_runs(
        path, samples, key_prefix="st", rules=RULES, extra_attrs={"steps": PERIOD * 4000}
    )
    return path


def _same(a, b) -> None:
    for ra, rb in zip(a, b, strict=True):
        assert set(ra) == set(rb)
        for k, va in ra.items():
            vb = rb[k]
            assert va == vb or (va != va and vb != vb), (ra["rule"], ra["selection"], k, va, vb)


@pytest.mark.slow  # the default tier's heaviest (65 s of test time at load 8): in CI, not `pytest`
@pytest.mark.parametrize(
    "selection, window", [("all", None), ("induced", "auto"), ("first", "auto"), ("induced", 8)]
)
def test_statistics_path_equals_catalogue_path(sweep: Path, selection, window):
    cfg = load_sweep(sweep).with_overrides(selection=selection, window=window)
    kw = {"boot": Bootstrap(n_boot=30, collapse_boot=3, seed=1), "track": False}
    old = [c.row() for c in run_aggregate(cfg, method="catalogue", **kw).cells]
    new = [c.row() for c in run_aggregate(cfg, method="stats", **kw).cells]
    _same(old, new)
    assert all(math.isfinite(r["D"]) and r["D_err"] > 0 for r in new)
    if window == "auto":
        assert all(r["windows"] for r in new)
    again = [c.row() for c in run_aggregate(cfg, **kw).cells]  # from the cache
    _same(new, again)


def test_run_statistics_round_trip_and_bad_cache_entries(sweep: Path):
    store = RunStore(load_sweep(sweep).store)
    key = sorted(store.complete_keys())[0]
    (st,) = compute_run_stats(store.open_run(key), ["c2.5"], Selection.INDUCED, {"c2.5": 7})
    assert st.n > 0 and st.window == 7 and st.size.power.shape == (91,)
    back = RunStats.from_dict(st.to_dict())
    for name in ("power", "top", "hist", "values", "counts"):
        assert np.array_equal(getattr(back.size, name), getattr(st.size, name))
    assert np.array_equal(back.t_s2sum, st.t_s2sum) and back.compact().size.values is None
    cache = StatsCache(store)
    content = store.read_marker(key)["content_sha256"]
    path = Path(cache.write(st, content))
    assert path == Path(store.url) / STATS / key / entry_name("c2.5", "induced", 7) / "zarr.json"
    assert cache.read(key, "c2.5", "induced", 7, content) is not None
    assert cache.read(key, "c2.5", "induced", 7, "other digest") is None  # run recomputed
    assert cache.read(key, "c2.5", "induced", 9, content) is None  # another window
    path.write_text("{not json")
    assert cache.read(key, "c2.5", "induced", 7, content) is None


@pytest.mark.slow  # the whole report twice on the module's sweep: in CI, not in `pytest`
@pytest.mark.parametrize("selection", ["all", "induced"])
def test_report_numbers_equal_the_catalogue_path(sweep: Path, tmp_path: Path, selection):
    """The report draws its finite-size rows from per-run statistics: today's numbers."""
    from cascadesweep.jobs.report import build_report

    cfg = load_sweep(sweep).with_overrides(selection=selection, window="auto")
    kw = {"boot": Bootstrap(n_boot=30, collapse_boot=3, seed=1)}
    old = [c.row() for c in run_aggregate(cfg, method="catalogue", track=False, **kw).cells]
    keys = RunStore(cfg.store).complete_keys()
    res = build_report(cfg, tmp_path / "report", selections=[selection], keys=keys, **kw)
    new = res.numbers["finite_size_scaling"]
    assert len(new) == len(old) == len(RULES)
    from cascadesweep.analysis.selection import select

    av, _ = RunStore(cfg.store).load_catalogue()
    picked = select(av, selection, window="auto")
    for ro, rn in zip(old, new, strict=True):
        ro.pop("variant", None)
        _same([ro], [{k: rn[k] for k in ro}])
        # the 99th percentile of s from the log-binned histograms (bins 1.26 wide at most)
        # against the selected avalanches' own
        assert set(rn["s99_over_N"]) == {8, 16, 32}
        for L, got in rn["s99_over_N"].items():
            mask = (picked["L"].values == L) & (picked["rule"].values == rn["rule"])
            want = np.quantile(picked["size"].values[mask], 0.99) / L**2
            assert abs(math.log(got / want)) < math.log(1.26), (L, got, want)
    assert (tmp_path / "report" / f"fss_perturbed_leader_eta0.2_c2.5_{selection}.png").exists()


def test_prune_deletes_entries_of_gone_runs_and_other_versions_only(sweep: Path, tmp_path: Path):
    import shutil

    src = RunStore(load_sweep(sweep).store)
    store = RunStore(str(tmp_path / "copy.zarr"))
    shutil.copytree(src.url, store.url)
    keys = sorted(store.complete_keys())
    cache = StatsCache(store)
    content = {k: store.read_marker(k)["content_sha256"] for k in keys[:2]}
    kept = []
    for k in keys[:2]:
        (st,) = compute_run_stats(store.open_run(k), ["c2.5"], Selection.ALL)
        kept.append(Path(cache.write(st, content[k])))
    old_version = cache.path(keys[0], "c2.5", "all", None).replace("/v1-", "/v0-")
    gone = cache.path("no-such-run", "c2.5", "all", None)
    for path in (old_version, gone):
        Path(path).parent.mkdir(parents=True)
        Path(path).write_text("{}")
    before = {p.name for p in (Path(store.url) / STATS).iterdir()}
    assert "no-such-run" in before
    assert cache.prune(store.complete_keys()) == 2
    assert not Path(old_version).exists() and not Path(gone).parent.parent.exists()
    assert all(p.exists() for p in kept)
    assert cache.read(keys[0], "c2.5", "all", None, content[keys[0]]) is not None
    assert sorted(store.complete_keys()) == keys  # the runs are untouched
    assert cache.prune(store.complete_keys()) == 0
