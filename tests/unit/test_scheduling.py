"""The longest test files run first (tests/fixtures/scheduling.py, docs/testing.md)."""

from __future__ import annotations

import shlex
import tomllib
from pathlib import Path

from scheduling import LONGEST_FIRST, TIER_ORDER, file_rank, longest_first
from tiers import TIERS

TESTS = Path(__file__).resolve().parents[1]
ROOT = TESTS.parent


def test_every_listed_file_exists_once():
    assert len(set(LONGEST_FIRST)) == len(LONGEST_FIRST)
    missing = [f for f in LONGEST_FIRST if not (TESTS / f).is_file()]
    assert not missing, f"tests/fixtures/scheduling.py lists files that do not exist: {missing}"


def test_every_tier_has_a_place():
    assert sorted(TIER_ORDER) == sorted(TIERS)


def test_listed_files_first_in_their_order_then_by_tier():
    ranks = [
        file_rank("unit/sweep/test_store.py", "default"),
        file_rank(LONGEST_FIRST[1], "distributed"),
        file_rank("integration/test_new.py", "integration"),
        file_rank("unit/test_untiered.py", None),
        file_rank(LONGEST_FIRST[0], "distributed"),
        file_rank("quality/test_new.py", "quality"),
        file_rank("integration/test_other.py", "distributed"),
    ]
    assert sorted(range(len(ranks)), key=ranks.__getitem__) == [4, 1, 6, 2, 5, 0, 3]


def test_the_sort_keeps_the_order_of_equal_ranks():
    items = [("a", (1, 4)), ("b", (0, 2)), ("c", (1, 4)), ("d", (0, 2)), ("e", (0, 0))]
    assert [n for n, _ in longest_first(items, key=lambda it: it[1])] == ["e", "b", "d", "a", "c"]


def test_xdist_keeps_the_collection_order():
    """Without ``--no-loadscope-reorder`` xdist sorts files by their number of tests instead."""
    pytest_ini = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["pytest"]
    addopts = shlex.split(pytest_ini["ini_options"]["addopts"])
    assert "--dist" in addopts and addopts[addopts.index("--dist") + 1] == "loadfile"
    assert "--no-loadscope-reorder" in addopts
