"""Leadership chi_i, the exact Poisson-binomial null, its calibration and a planted leader."""

from __future__ import annotations

import numpy as np
import pytest
from oracles import poisson_binomial_oracle
from scipy.stats import binom
from tracks_helpers import (
    independent_turners,
    planted_leader_turns,
    tracks_seeded_rng,  # noqa: F401 (rng: the tracked-data seed)
)

from cascadesweep.analysis.leadership import (
    analyse_leadership,
    avalanche_membership,
    leadership_null,
    leadership_probability,
    poisson_binomial_pmf,
)
from cascadesweep.analysis.tracks import detect_track_avalanches


def test_poisson_binomial_against_oracle(rng: np.random.Generator, monkeypatch):
    for n in (1, 7, 60, 300):
        p = rng.uniform(0, 1, n)
        np.testing.assert_allclose(
            poisson_binomial_pmf(p), poisson_binomial_oracle(list(p)), atol=1e-12
        )
    p = np.repeat(rng.uniform(0, 1, 5), 40)  # repeated probabilities take the grouped path
    np.testing.assert_allclose(
        poisson_binomial_pmf(p), poisson_binomial_oracle(list(p)), atol=1e-12
    )
    np.testing.assert_allclose(
        poisson_binomial_pmf(np.full(50, 0.3)), binom.pmf(np.arange(51), 50, 0.3), atol=1e-14
    )
    # the FFT path (taken for many trials) agrees with the oracle too
    from cascadesweep.analysis import leadership

    monkeypatch.setattr(leadership, "_DP_LIMIT", 50)
    big, counts = rng.uniform(0, 1, 12), rng.integers(10, 40, 12)
    fft = poisson_binomial_pmf(big, counts)
    np.testing.assert_allclose(
        fft, poisson_binomial_oracle(list(np.repeat(big, counts))), atol=1e-12
    )
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        poisson_binomial_pmf(np.array([0.5, 1.5]))


def test_membership_against_a_loop():
    rng = np.random.default_rng(3)
    active = rng.random((300, 6)) < 0.15
    counts = active.sum(axis=1)
    starts, durs = [], []
    t = 0
    while t < 300:  # pure-Python avalanche scan
        if counts[t] > 0 and (t == 0 or counts[t - 1] == 0):
            e = t
            while e < 300 and counts[e] > 0:
                e += 1
            if e < 300:
                starts.append(t)
                durs.append(e - t)
            t = e
        t += 1
    init, part = avalanche_membership(active, np.array(starts), np.array(durs))
    for a, (s, d) in enumerate(zip(starts, durs, strict=True)):
        assert set(np.flatnonzero(init[a])) == set(np.flatnonzero(active[s]))
        assert set(np.flatnonzero(part[a])) == set(np.flatnonzero(active[s : s + d].any(0)))


def test_chi_by_hand():
    # three avalanches of durations 6, 7, 3 (the last too short to count)
    init = np.array([[1, 0, 0], [0, 1, 0], [1, 0, 0]], bool)
    part = np.array([[1, 1, 0], [1, 1, 1], [1, 0, 0]], bool)
    chi, led, n = leadership_probability(init, part, np.array([6, 7, 3]), min_duration=5)
    np.testing.assert_array_equal(led, [1, 1, 0])
    np.testing.assert_array_equal(n, [2, 2, 1])
    np.testing.assert_allclose(chi, [0.5, 0.5, 0.0])
    chi, _, n = leadership_probability(init, part, np.array([6, 7, 3]), min_duration=7)
    assert np.isnan(chi).all() and not n.any()


def test_null_interval_is_a_quantile_interval():
    t = np.array([6, 6, 8, 10, 12] * 20)
    r = 0.2
    mean, lo, hi, pmf = leadership_null(t, r, level=0.99)
    p = r / (1 - (1 - r) ** t)
    assert mean == pytest.approx(p.mean())
    cdf = np.cumsum(pmf)
    n = t.size
    # lo: P(L < lo n) < 0.005 <= P(L <= lo n); hi likewise at 0.995
    assert cdf[round(lo * n)] >= 0.005 and (round(lo * n) == 0 or cdf[round(lo * n) - 1] < 0.005)
    assert cdf[round(hi * n)] >= 0.995 and cdf[round(hi * n) - 1] < 0.995


def test_calibration_independent_turners(rng: np.random.Generator):
    """Independent individuals: chi_i inside the 99% null interval for about 99% of them."""
    n_frames, n_ind = 30_000, 40
    phi = independent_turners(rng, n_frames, n_ind, scale=rng.uniform(0.06, 0.14, n_ind))
    thr = np.array([0.3, 0.4, 0.5])
    records, _, _, members = detect_track_avalanches(phi, thr)
    lead = analyse_leadership(
        phi,
        thr,
        [r[:, 2] for r in records],
        [r[:, 1] for r in records],
        min_duration=1,
        membership=members,
    )
    ok = np.isfinite(lead["chi"].values)
    n = int(ok.sum())
    assert n >= 110
    n_out = int(lead["outside"].values[ok].sum())
    # at most 1% are outside by construction (discreteness makes it less); allow the
    # binomial 99.9% quantile of n trials at p = 0.01
    assert n_out <= binom.ppf(0.999, n, 0.01)
    # and the null mean is unbiased: the mean of chi - chi0 within 4 standard errors of 0
    diff = (lead["chi"] - lead["chi_null_mean"]).values[ok]
    assert abs(diff.mean()) < 4 * diff.std() / np.sqrt(n)
    # the default restriction (t > 5) is calibrated too
    lead5 = analyse_leadership(
        phi, thr, [r[:, 2] for r in records], [r[:, 1] for r in records], membership=members
    )
    ok5 = np.isfinite(lead5["chi"].values)
    assert int(lead5["outside"].values[ok5].sum()) <= binom.ppf(0.999, int(ok5.sum()), 0.01)


def test_planted_leader_is_flagged(rng: np.random.Generator):
    phi = planted_leader_turns(rng, 20_000, 12)
    thr = np.array([0.6, 0.9])
    records, _, _, members = detect_track_avalanches(phi, thr)
    lead = analyse_leadership(
        phi, thr, [r[:, 2] for r in records], [r[:, 1] for r in records], membership=members
    )
    chi = lead["chi"].values
    assert (lead["outside"].values[:, 0]).all()
    assert (chi[:, 0] > lead["chi_null_high"].values[:, 0]).all()
    assert (np.argmax(chi, axis=1) == 0).all()
    assert (lead["p_value"].values[:, 0] < 1e-6).all()


def test_bad_arguments():
    phi = np.zeros((10, 2))
    with pytest.raises(ValueError, match="form must be one of 'exact', 'paper', got 'x'"):
        analyse_leadership(phi, np.array([0.1]), [np.zeros(0)], [np.zeros(0)], form="x")
    with pytest.raises(ValueError, match=r"level must lie in \(0, 1\), got 1.5"):
        analyse_leadership(phi, np.array([0.1]), [np.zeros(0)], [np.zeros(0)], level=1.5)
