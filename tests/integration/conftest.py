"""Fixtures of the sweep-service unit tests; shared helpers live in tests/sweep_helpers.py."""

from __future__ import annotations

import sys
from pathlib import Path

_TESTS = str(Path(__file__).resolve().parents[1])
if _TESTS not in sys.path:  # tests/ has no package marker: make sweep_helpers importable
    sys.path.insert(0, _TESTS)
