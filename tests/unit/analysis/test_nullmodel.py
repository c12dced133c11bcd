"""Null models: the randomised null and the analytic null against independent random turners."""

from __future__ import annotations

import numpy as np
import pytest
from tracks_helpers import (
    independent_turners,
    tracks_seeded_rng,  # noqa: F401 (rng: the tracked-data seed)
)

from cascadesweep.analysis.nullmodel import (
    analytic_null_model,
    null_activity_probability,
    null_duration_ccdf,
    null_duration_pmf,
    null_mean_size,
    null_size_cutoff,
    randomise_turning_angles,
    turn_probabilities,
)
from cascadesweep.analysis.tracks import detect_track_avalanches


def test_randomise_keeps_each_individuals_values_and_gaps(rng: np.random.Generator):
    phi = rng.uniform(0, np.pi, (200, 5))
    phi[rng.random((200, 5)) < 0.1] = np.nan
    out = randomise_turning_angles(phi, np.random.default_rng(1))
    assert np.array_equal(np.isnan(out), np.isnan(phi))
    for i in range(5):
        ok = np.isfinite(phi[:, i])
        np.testing.assert_array_equal(np.sort(out[ok, i]), np.sort(phi[ok, i]))
        assert not np.array_equal(out[ok, i], phi[ok, i])
    again = randomise_turning_angles(phi, np.random.default_rng(1))
    np.testing.assert_array_equal(out, again)  # seeded: reproducible


def test_turn_probabilities_by_hand():
    phi = np.array([[0.1, np.nan], [0.5, 0.6], [0.9, np.nan], [0.2, 0.7]])
    q = turn_probabilities(phi, np.array([0.3, 0.65]))
    np.testing.assert_allclose(q, [[2 / 4, 2 / 4], [1 / 4, 1 / 4]])  # NaN frames are inactive
    qv = turn_probabilities(phi, np.array([0.3, 0.65]), per="valid")
    np.testing.assert_allclose(qv, [[2 / 4, 2 / 2], [1 / 4, 1 / 2]])


def test_analytic_formulas_reduce_to_the_papers_for_equal_q():
    q, n = 0.02, 40
    Q = 1 - (1 - q) ** n
    qs = np.full(n, q)
    assert null_activity_probability(qs) == pytest.approx(Q)
    np.testing.assert_allclose(null_mean_size(np.array([1, 5]), qs), n * q * np.array([1, 5]) / Q)
    assert null_size_cutoff(qs) == pytest.approx(n * q / (Q * np.log(1 / Q)))
    t = np.arange(1, 400)
    pmf = null_duration_pmf(t, Q)
    assert pmf.sum() == pytest.approx(1.0, abs=1e-12)
    assert (t * pmf).sum() == pytest.approx(1 / (1 - Q))
    np.testing.assert_allclose(null_duration_ccdf(t[:10], Q), Q ** (t[:10] - 1.0))


def test_independent_turners_match_the_analytic_null(rng: np.random.Generator):
    """Durations are geometric with Q from the data's q_i, and <s>_t = t sum(q)/Q."""
    n_frames, n_ind = 20_000, 20
    phi = independent_turners(rng, n_frames, n_ind, scale=rng.uniform(0.05, 0.12, n_ind))
    thr = np.array([0.25, 0.35])
    records, _, _, _ = detect_track_avalanches(phi, thr, membership=False)
    null = analytic_null_model(phi, thr)
    for k in range(thr.size):
        size, dur = records[k][:, 0], records[k][:, 1]
        n = dur.size
        Q = float(null["Q"][k])
        assert n > 1000
        # ccdf P(t >= j) = Q^(j-1); binomial standard error sqrt(p(1-p)/n), 4 sigma
        for j in range(2, 6):
            p = Q ** (j - 1)
            assert np.mean(dur >= j) == pytest.approx(p, abs=4 * np.sqrt(p * (1 - p) / n))
        # mean duration 1/(1-Q); geometric sd sqrt(Q)/(1-Q), 4 standard errors
        sd = np.sqrt(Q) / (1 - Q)
        assert dur.mean() == pytest.approx(1 / (1 - Q), abs=4 * sd / np.sqrt(n))
        # active individuals per avalanche frame: mean sum(q)/Q, 4 standard errors
        per_frame = size.sum() / dur.sum()
        slope = float(null["mean_active"][k])
        sd_frame = np.std(size / dur)
        assert per_frame == pytest.approx(slope, abs=4 * sd_frame / np.sqrt(n))


def test_randomised_null_destroys_correlations(rng: np.random.Generator):
    # a group that turns together: the data have long avalanches, the shuffled data do not
    n_frames, n_ind = 5000, 10
    phi = independent_turners(rng, n_frames, n_ind, scale=0.05)
    events = np.flatnonzero(rng.random(n_frames - 10) < 0.01)
    for e in events:
        phi[e : e + 8, :] = 1.0
    thr = np.array([0.5])
    data, _, _, _ = detect_track_avalanches(phi, thr, membership=False)
    null, _, _, _ = detect_track_avalanches(
        randomise_turning_angles(phi, rng), thr, membership=False
    )
    Q = float(analytic_null_model(phi, thr)["Q"][0])
    assert data[0][:, 1].mean() > 5
    # the shuffled durations follow the analytic null: mean 1/(1-Q) within 4 standard errors
    dur = null[0][:, 1]
    assert dur.mean() == pytest.approx(
        1 / (1 - Q), abs=4 * np.sqrt(Q) / (1 - Q) / np.sqrt(dur.size)
    )
