"""Shared fixtures."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture
def rng() -> np.random.Generator:
    """A seeded NumPy generator: tests that draw random data are reproducible."""
    return np.random.default_rng(20240611)
