"""The Poisson-binomial dynamic programme against scipy.stats.poisson_binom and a plain loop."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from oracles import poisson_binomial_oracle
from scipy.stats import binom, poisson_binom  # poisson_binom: SciPy >= 1.15 (the test extra)

from cascadesweep.kernels.poisson_binomial import poisson_binomial_dp


def _dp(values: np.ndarray, counts: np.ndarray) -> np.ndarray:
    out = np.full(int(counts.sum()) + 1, np.nan)  # every entry is overwritten
    poisson_binomial_dp(values, counts, out)
    return out


@settings(max_examples=100, deadline=None)
@given(trials=st.lists(st.tuples(st.floats(0.0, 1.0), st.integers(1, 12)), min_size=1, max_size=12))
def test_dp_matches_scipy_poisson_binom(trials):
    values = np.array([v for v, _ in trials])
    counts = np.array([c for _, c in trials], np.int64)
    got = _dp(values, counts)
    p = np.repeat(values, counts)
    want = poisson_binom.pmf(np.arange(p.size + 1), p)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-14)
    np.testing.assert_allclose(got, poisson_binomial_oracle(p.tolist()), rtol=0, atol=1e-14)
    assert got.sum() == pytest.approx(1.0, abs=1e-12)


def test_dp_edge_cases():
    np.testing.assert_array_equal(_dp(np.array([0.3]), np.array([0])), [1.0])  # no trial
    np.testing.assert_array_equal(_dp(np.array([0.0, 1.0]), np.array([2, 3])), [0, 0, 0, 1, 0, 0])
    np.testing.assert_allclose(
        _dp(np.array([0.25]), np.array([4])),
        binom.pmf(np.arange(5), 4, 0.25),
        rtol=0,
        atol=1e-15,
    )
