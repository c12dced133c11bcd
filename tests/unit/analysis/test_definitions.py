"""Avalanche definitions (min_active, merge_gap, response) against a plain-Python reference."""

from __future__ import annotations

import numpy as np
import pytest

from cascadesweep.analysis.definitions import (
    AvalancheDefinition,
    DefinitionError,
    activity_records,
    make_definition,
    merge_bursts,
    redefine_avalanches,
)
from cascadesweep.analysis.selection import select
from cascadesweep.catalogue import N_TURNING_BINS, build_catalogue
from cascadesweep.kernels.avalanches import RECORD_COLUMNS, RECORD_FIELDS


def reference(counts, k=1, g=0, period=None):
    """Frame by frame, by hand: a list of (size, duration, start, since, initiators)."""
    out = []
    n = len(counts)
    cur = None  # [start, size, last_active, initiators]
    quiet = 0
    for t, c in enumerate(counts):
        if c >= k:
            if cur is None:
                cur = [t, 0, t, c]
            cur[1] += c
            cur[2] = t
            quiet = 0
        elif cur is not None:
            quiet += 1
            if quiet > g:
                start, size, last, init = cur
                since = start % period if period else -1
                out.append((size, last - start + 1, start, since, init))
                cur, quiet = None, 0
    del n  # an avalanche still open at the end is dropped
    return out


def as_tuples(rec):
    return list(zip(*(rec[f].tolist() for f in RECORD_FIELDS), strict=True))


SERIES = {
    # gaps of exactly g and g + 1 quiet frames (g = 2)
    "gaps": [0, 1, 2, 0, 0, 3, 0, 0, 0, 1, 0, 0, 0],
    # counts exactly at k = 2, below it and above it
    "threshold": [0, 2, 1, 2, 0, 1, 1, 0, 3, 2, 0, 1, 0],
    "ends_open": [1, 0, 1, 1, 0, 0, 2],
    "random": list(np.random.default_rng(5).poisson(0.6, 400)),
}


@pytest.mark.parametrize("name", sorted(SERIES))
@pytest.mark.parametrize("k", [1, 2, 3])
@pytest.mark.parametrize("g", [0, 1, 2, 5])
def test_activity_records_match_the_reference(name, k, g):
    counts = SERIES[name]
    got = activity_records(np.array(counts), k, g, period=7)
    assert as_tuples(got) == reference(counts, k, g, period=7)


def test_gap_exactly_g_merges_and_g_plus_one_does_not():
    counts = SERIES["gaps"]  # bursts at 1-2, 5, 9 separated by 2 and then 3 quiet frames
    got = as_tuples(activity_records(np.array(counts), 1, 2))
    assert got == [(6, 5, 1, -1, 1), (1, 1, 9, -1, 1)]
    assert len(activity_records(np.array(counts), 1, 1)["size"]) == 3


def test_min_active_exactly_at_the_threshold_is_active():
    got = as_tuples(activity_records(np.array(SERIES["threshold"]), 2, 0))
    # frame 1 (2 active) alone; frame 3 (2); frames 8-9 (3, 2); frame 2 (1) is quiet
    assert got == [(2, 1, 1, -1, 2), (2, 1, 3, -1, 2), (5, 2, 8, -1, 3)]


@pytest.mark.parametrize("g", [0, 1, 3])
def test_merge_bursts_from_records_equals_the_activity_path(g):
    counts = np.array(SERIES["random"])
    kernel = activity_records(counts, 1, 0, period=50)
    merged = merge_bursts(kernel, g, counts.size)
    assert as_tuples(merged) == reference(counts.tolist(), 1, g, period=50)


def _run(counts_per_rule, period=10, steps=None, drop_activity=False):
    """A stored-run catalogue whose records are the kernel's (k = 1, g = 0) from the counts."""
    records = []
    for counts in counts_per_rule:
        rec = activity_records(np.array(counts), 1, 0, period=period)
        arr = np.zeros((rec["size"].size, RECORD_COLUMNS), np.int64)
        for j, f in enumerate(RECORD_FIELDS):
            arr[:, j] = rec[f]
        records.append(arr)
    n = len(counts_per_rule[0])
    act = None if drop_activity else np.array(counts_per_rule, np.int64)
    return build_catalogue(
        thresholds=np.array([1.0, 1.2][: len(counts_per_rule)]),
        records=records,
        dropped=np.zeros(len(counts_per_rule), np.int64),
        turning_hist=np.zeros(N_TURNING_BINS, np.int64),
        activity=act,
        attrs={
            "L": 8, "eta": 0.2, "seed": 0, "run_key": "run-a", "steps": steps or n,
            "perturb_every": period, "variant": "perturbed_leader",
        },
    )  # fmt: skip


def test_redefine_a_stored_run_per_rule():
    a = SERIES["random"][:200]
    b = SERIES["threshold"] * 15 + [0] * 5
    ds = _run([a, b], period=10)
    out = redefine_avalanches(ds, min_active=2, merge_gap=1)
    for rule, counts in zip(ds["threshold_rule"].values, (a, b), strict=True):
        mine = out.isel(avalanche=np.flatnonzero(out["rule"].values == rule))
        got = list(zip(*(mine[f].values.tolist() for f in RECORD_FIELDS), strict=True))
        assert got == reference(list(counts), 2, 1, period=10)
    assert out.attrs["min_active"] == 2 and out.attrs["merge_gap"] == 1
    assert out["n_avalanches"].values.tolist() == [
        (out["rule"].values == r).sum() for r in ds["threshold_rule"].values
    ]
    assert redefine_avalanches(ds) is ds  # the kernel's definition: unchanged


def test_merge_gap_from_records_when_the_trace_is_short():
    counts = SERIES["random"][:300]
    ds = _run([counts], period=10, drop_activity=True)
    out = redefine_avalanches(ds, merge_gap=2)
    got = list(zip(*(out[f].values.tolist() for f in RECORD_FIELDS), strict=True))
    assert got == reference(list(counts), 1, 2, period=10)


def test_min_active_without_the_full_trace_names_the_option_and_the_run():
    ds = _run([SERIES["random"][:100]], drop_activity=True)
    with pytest.raises(DefinitionError, match=r"min_active: 2 .* run run-a keeps 0 of its 100"):
        redefine_avalanches(ds, min_active=2)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"merge_gap": -1}, "merge_gap: must be at least 0, got -1"),
        ({"merge_gap": 1.5}, "merge_gap: must be a whole number >= 0, got 1.5"),
        ({"min_active": 0}, "min_active: must be at least 1, got 0"),
        ({"min_active": "2"}, "min_active: must be a whole number >= 1"),
        ({"min_active": True}, "min_active: must be a whole number"),
    ],
)
def test_bad_options_are_named(kwargs, match):
    with pytest.raises(DefinitionError, match=match):
        make_definition(**kwargs)


def test_labels_keep_the_default_keys():
    assert AvalancheDefinition().key_suffix() == "" and AvalancheDefinition().file_suffix() == ""
    d = AvalancheDefinition(2, 5)
    assert d.key_suffix() == ",min_active=2,merge_gap=5" and d.file_suffix() == "_k2g5"


def _reference_responses(counts, period, window):
    """Per perturbation: the kernel's avalanches starting inside its window, as one event."""
    events = {}
    for size, dur, start, since, init in reference(counts, 1, 0, period):
        if 0 <= since < window:
            p = start - since
            if p in events:
                s0, e0, st0, si0, in0 = events[p]
                events[p] = (s0 + size, max(e0, start + dur), st0, si0, in0)
            else:
                events[p] = (size, start + dur, start, since, init)
    return [(s, e - st, st, si, i) for p, (s, e, st, si, i) in sorted(events.items())]


def test_response_selection_against_the_reference():
    period, window = 10, 4
    counts = [0] * 60
    # perturbation 0: two avalanches inside the window (frames 0-1, 3) and one after it (6)
    for t, c in ((0, 2), (1, 1), (3, 1), (6, 1)):
        counts[t] = c
    # perturbation 10: no response at all
    # perturbation 20: an avalanche that starts in its window and runs on past frame 30,
    # so that perturbation 30's own response (starting at 33) overlaps it in time
    for t in range(22, 32):
        counts[t] = 1
    counts[33] = 2
    # perturbation 40: one avalanche
    counts[41] = 3
    ds = _run([counts], period=period)
    got = select(ds, "response", window)
    rows = list(zip(*(got[f].values.tolist() for f in RECORD_FIELDS), strict=True))
    want = _reference_responses(counts, period, window)
    assert rows == want
    assert rows == [(4, 4, 0, 0, 2), (10, 10, 22, 2, 1), (2, 1, 33, 3, 2), (3, 1, 41, 1, 3)]
    assert got.attrs["selection"] == "response"


def test_response_needs_a_perturbed_leader():
    ds = _run([SERIES["gaps"]])
    ds.attrs["variant"] = "standard"
    with pytest.raises(ValueError, match="selection 'response' needs leader perturbations"):
        select(ds, "response", 3)


def test_a_simulated_run_reads_back_its_own_records_from_a_full_trace():
    """k = 1, g = 0 from the stored activity equals the kernel's records (censoring, since)."""
    from cascadesweep.model import simulate
    from cascadesweep.params import make_params

    p = make_params(
        L=8, eta=0.3, steps=3000, warmup=300, trace_frames=3000, perturb_every=50,
        threshold_factors=(2.1, 2.5), seed=3,
    )  # fmt: skip
    ds = simulate(p)
    assert ds.sizes["avalanche"] > 50
    for i, rule in enumerate(ds["threshold_rule"].values):
        mine = ds.isel(avalanche=np.flatnonzero(ds["rule"].values == rule))
        counts = ds["activity"].values[i]
        censored = counts[0] > 0 and not (mine["start"].values == 0).any()
        got = activity_records(counts, 1, 0, period=50, censored_start=censored)
        for f in RECORD_FIELDS:
            assert got[f].tolist() == mine[f].values.tolist(), f
    merged = redefine_avalanches(ds, merge_gap=3)
    ds.attrs["steps"] = 10**9  # pretend the trace is short: the records' path
    from_records = redefine_avalanches(ds.drop_vars("activity"), merge_gap=3)
    for f in RECORD_FIELDS:
        a, b = merged[f].values, from_records[f].values
        # the records cannot close the avalanche open at the end: at most one per rule differs
        assert (
            abs(a.size - b.size) <= 2
            and a[: min(a.size, b.size) - 2].tolist() == b[: min(a.size, b.size) - 2].tolist()
        )
