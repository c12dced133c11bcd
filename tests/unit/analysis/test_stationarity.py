"""Stationarity: block statistics of a run against a plain-Python recount, and the drift test.

The drift test's false-alarm and detection rates are checked on synthetic series
whose truth is known: white noise around a constant (stationary) and the same
noise on a ramp (drifting).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cascadesweep.analysis.stationarity import (
    block_statistics,
    block_values,
    cell_drifts,
    drift_label,
    drifting,
)
from cascadesweep.drift import REL_DRIFT, Z_DRIFT, drift
from cascadesweep.model import make_params, simulate


@pytest.fixture(scope="module")
def run():
    params = make_params(
        L=12, eta=0.2, position_update="new", warmup=200, steps=5000, perturb_every=100,
        sample_every=20, threshold_factors=(2.5, 2.8), seed=4, trace_frames=0,
    )  # fmt: skip
    return simulate(params, chunk_steps=1234)


def test_block_statistics_agree_with_a_plain_recount(run):
    n_blocks = 5
    got = block_statistics(run, n_blocks)
    frames, period = 5000, 100
    edges = [round(k * frames / n_blocks) for k in range(n_blocks + 1)]
    early = round(0.3 * period)
    assert got["early"] == early and got["frames"] == frames
    sf = run["sample_frame"].values
    for name in ("neighbours", "polarization"):
        values = run[name].values
        for b in range(n_blocks):
            inside = [v for f, v in zip(sf, values, strict=True) if edges[b] <= f < edges[b + 1]]
            assert got[name][b] == pytest.approx(sum(inside) / len(inside), rel=1e-12)
    assert got["periods"] == [sum(edges[b] <= t < edges[b + 1] for t in range(0, frames, period))
                              for b in range(n_blocks)]  # fmt: skip
    table = list(zip(*(run[v].values for v in ("rule", "start", "since_perturbation",
                                               "duration", "size")), strict=True))  # fmt: skip
    assert len(table) > 20  # the run has avalanches to count
    for rule, per in got["rules"].items():
        for b in range(n_blocks):
            mine = [r for r in table if str(r[0]) == rule and edges[b] <= r[1] < edges[b + 1]]
            early_ones = [r for r in mine if 0 <= r[2] < early]
            assert per["n"][b] == len(mine)
            assert per["n_early"][b] == len(early_ones)
            assert per["duration_early"][b] == sum(int(r[3]) for r in early_ones)
            assert per["size_early"][b] == sum(int(r[4]) for r in early_ones)


def test_pooling_two_runs_is_the_pooled_recount(run):
    b1 = block_statistics(run, 5)
    b2 = block_statistics(run, 5)
    rate = block_values([b1, b2], "rate_early", "c2.5")
    n = np.array(b1["rules"]["c2.5"]["n_early"])
    assert np.allclose(rate, n / np.array(b1["periods"]))
    dur = block_values([b1, b2], "duration_early", "c2.5")
    d = np.array(b1["rules"]["c2.5"]["duration_early"], float)
    assert np.allclose(dur[n > 0], d[n > 0] / n[n > 0])
    assert set(cell_drifts([b1], "c2.5")) == {
        "neighbours", "polarization", "rate", "rate_early", "duration_early", "size_early"
    }  # fmt: skip


def test_drift_fits_the_change_from_first_to_last_block():
    d = drift([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    assert d.delta == pytest.approx(5.0)
    assert d.err == pytest.approx(0.0, abs=1e-12)
    assert d.z == math.inf and d.drifts
    assert math.isnan(drift([1.0, math.nan, 2.0]).delta)  # two finite blocks: no error


def _series(rng, n, slope):
    return 10.0 + slope * np.arange(n) + rng.normal(0.0, 1.0, n)


def test_stationary_series_are_rarely_flagged_and_ramps_always():
    """|z| > 3 on white noise: the t distribution with B - 2 = 8 degrees of freedom gives
    P(|t| > 3) = 1.7%; over 2000 series the count is binomial (mean 34, sd 5.8), so more
    than 34 + 5 sd = 63 would mean the error is too small. A ramp of 1 sd per block has
    delta = 9 sd (60% of the mean) against an error of 9 / sqrt(82.5) = 0.99 sd: z ~ 9, and
    z < 3 would need the residual scatter 3x its true value (P(chi2_8 / 8 > 9) ~ 1e-12)."""
    rng = np.random.default_rng(20261221)
    flat = sum(drift(_series(rng, 10, 0.0)).drifts for _ in range(2000))
    assert flat <= 63
    ramps = [drift(_series(rng, 10, 1.0)) for _ in range(200)]
    assert all(d.drifts for d in ramps)
    # the fitted change is unbiased: mean 9, sd 0.99 / sqrt(200) = 0.07
    assert np.mean([d.delta for d in ramps]) == pytest.approx(9.0, abs=0.35)
    assert np.mean([d.err for d in ramps]) == pytest.approx(0.99 * 0.97, rel=0.1)


def test_a_significant_but_tiny_change_is_not_a_drift():
    """1% over the recording with a tiny error: significant, but below REL_DRIFT."""
    values = 100.0 * (1.0 + 0.01 * np.arange(10) / 9) + np.tile([1e-4, -1e-4], 5)
    d = drift(values)
    assert abs(d.z) > Z_DRIFT and abs(d.relative) < REL_DRIFT and not d.drifts


def test_labels_name_the_worst_drifting_quantity():
    steady = {"neighbours": drift([4.0, 4.1, 3.9, 4.0, 4.05])}
    assert drift_label(steady) == "steady" and drifting(steady) == []
    growing = {"neighbours": drift([4.0, 5.0, 6.01, 7.0, 8.0]), "rate": drift([1, 1, 1, 1.01, 1])}
    assert drift_label(growing).startswith("nb+") and drifting(growing) == ["neighbours"]
    assert drift_label({}) == "-"


def test_block_counts_that_do_not_fit_are_refused(run):
    with pytest.raises(ValueError, match="n_blocks"):
        block_statistics(run, 1)
    with pytest.raises(ValueError, match="cannot be cut"):
        block_statistics(run, 6000)
