"""The models a run's metadata must satisfy (``cascadesweep/storage/run_meta.py``), issue 20."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import pytest
from hostile_zips import base_export, keys_of, marker_of, read_members, run_files, store_run

from cascadesweep.storage.run_meta import (
    array_meta_problems,
    group_problems,
    marker_problems,
    summary_digest,
)

ARRAY = {
    "zarr_format": 3,
    "node_type": "array",
    "shape": [10],
    "data_type": "int64",
    "chunk_grid": {"name": "regular", "configuration": {"chunk_shape": [10]}},
    "chunk_key_encoding": {"name": "default", "configuration": {"separator": "/"}},
    "fill_value": 0,
    "codecs": [{"name": "bytes", "configuration": {"endian": "little"}}],
    "attributes": {},
}


@pytest.mark.parametrize(
    ("change", "chunks", "message"),
    [
        ({}, {"c/0": 80}, None),
        ({}, {"c/0": 8}, "8 bytes, but an uncompressed chunk of [10] int64 holds 80"),
        ({"shape": [10**12]}, {"c/0": 80}, "is not backed by its 80 bytes"),
        ({}, {"c/5": 80}, "outside the chunk grid [1]"),
        ({}, {"c/0/0": 80}, "not a chunk of a 1-d array"),
        ({"data_type": "object"}, {}, "data_type 'object' is not one a catalogue uses"),
        ({"codecs": [{"name": "pickle"}]}, {}, "codecs ['pickle']"),
        ({"shape": [-1]}, {}, "shape.0"),
        ({"node_type": "group"}, {}, "node_type"),
    ],
)
def test_array_metadata(change: dict[str, Any], chunks: dict[str, int], message: str | None):
    problems = array_meta_problems("x", {**ARRAY, **change}, chunks)
    if message is None:
        assert problems == []
    else:
        assert any(message in p for p in problems), problems


def _real_marker() -> tuple[str, dict[str, Any]]:
    members = read_members(base_export())
    key = keys_of(members)[0]
    return key, marker_of(members, key)


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("eta", float("inf"), "summary.eta: Input should be a finite number"),
        ("n_avalanches", [2**64], "less than or equal to 9223372036854775807"),
        ("L", 8.0, "summary.L: Input should be a valid integer"),
        ("rules", ["c2.5", "c2.8"], "one entry per rule (2)"),
        ("since_hist", [[1] * 5000], "at most 4096 items"),
    ],
)
def test_marker_summary_types_and_ranges(field: str, value: Any, message: str) -> None:
    key, marker = _real_marker()
    marker["summary"][field] = value
    marker["summary_sha256"] = summary_digest(marker["summary"])
    problems = marker_problems(key, marker)
    assert any(message in p for p in problems), problems


def test_the_real_marker_is_valid_and_its_key_and_digest_are_checked() -> None:
    key, marker = _real_marker()
    assert marker_problems(key, marker) == []
    assert "not a run key" in marker_problems("../x", marker)[0]
    other = copy.deepcopy(marker)
    other["summary"]["seed"] += 1  # the digest not recomputed
    assert marker_problems(key, other) == ["marker.summary_sha256: does not match the summary"]


def test_the_real_group_is_valid() -> None:
    members = read_members(base_export())
    key = keys_of(members)[0]
    files = run_files(members, key)
    assert group_problems(files) == []
    files["ghost/c/0"] = b"1"
    assert group_problems(files) == ["ghost: chunks without the array's zarr.json"]


def test_a_poisoned_marker_in_a_store_makes_its_run_invisible(tmp_path: Path) -> None:
    """A store imported by an older version keeps working: the run is recomputed on submit."""
    from cascadesweep.storage.store import RunStore

    members = read_members(base_export())
    key = keys_of(members)[0]
    store = RunStore(tmp_path / "s.zarr")
    store_run(store, members, key)
    assert store.complete_keys() == {key}
    path = Path(store.url) / "complete" / key / "zarr.json"
    meta = json.loads(path.read_text())
    summary = meta["attributes"]["cascadesweep_complete"]["summary"]
    summary["n_avalanches"] = [10**30]
    meta["attributes"]["cascadesweep_complete"]["summary_sha256"] = summary_digest(summary)
    path.write_text(json.dumps(meta))
    assert store.complete_keys() == set() and store.torn_keys() == {key}
