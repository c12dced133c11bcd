"""Pointers in the package's docstrings and comments lead somewhere: every cited file exists.

A docstring that says "see ``docs/...``" or "tested in ``tests/...``" is documentation a
reader follows; a renamed page or test file leaves it pointing at nothing. The design notes
outside the repository are not a place to point at either: what the code relies on is in
``docs/concepts/`` (the model, the catalogue).
"""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "cascadesweep"

# A repository path under docs/ or tests/ (globs allowed), or a bare test module's name.
PATH = re.compile(r"(?<![\w/.])((?:docs|tests)/[\w./*-]*\w)")
TEST_NAME = re.compile(r"(?<![\w/.])(test_[\w*]+\.py)\b")

# Modules still allowed to cite DESIGN.md (none: its content is in docs/).
DESIGN_PENDING: set[str] = set()


def _sources() -> list[tuple[str, str]]:
    return [
        (path.relative_to(ROOT).as_posix(), path.read_text(encoding="utf-8"))
        for path in sorted(PACKAGE.rglob("*.py"))
    ]


def _exists(pointer: str) -> bool:
    target = pointer.split("#", 1)[0].rstrip(".")
    if "*" in target:
        return any(ROOT.glob(target))
    return (ROOT / target).exists()


def test_cited_docs_and_tests_paths_exist():
    cited = [(name, p) for name, text in _sources() for p in PATH.findall(text)]
    assert len(cited) >= 10, cited  # the scan finds the package's pointers at all
    missing = [f"{name}: {p}" for name, p in cited if not _exists(p)]
    assert missing == [], "cited paths that do not exist:\n" + "\n".join(missing)


def test_cited_test_modules_exist():
    names = {path.name for path in (ROOT / "tests").rglob("test_*.py")}
    cited = [(name, t) for name, text in _sources() for t in TEST_NAME.findall(text)]
    missing = [
        f"{name}: {t}"
        for name, t in cited
        if not any(Path(n).match(t) for n in names)  # a glob such as test_moments_coverage*.py
    ]
    assert missing == [], "cited test modules that do not exist:\n" + "\n".join(missing)


def test_no_docstring_cites_the_design_notes_outside_the_repository():
    citing = {name for name, text in _sources() if "DESIGN.md" in text or "DESIGN's" in text}
    assert citing <= DESIGN_PENDING, sorted(citing - DESIGN_PENDING)


def test_the_pointer_patterns_catch_a_stale_pointer():
    text = "see ``docs/concepts/no-such-page.md`` and tests/unit/test_gone.py, test_absent.py."
    assert PATH.findall(text) == ["docs/concepts/no-such-page.md", "tests/unit/test_gone.py"]
    assert not _exists("docs/concepts/no-such-page.md")
    assert _exists("docs/concepts/model.md#avalanches")
    assert _exists("tests/unit/analysis/test_moments_coverage*.py")
    assert TEST_NAME.findall(text) == ["test_absent.py"]
