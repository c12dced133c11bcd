"""Moment analysis: recovery of known exponents, honest error bars, negative controls, bad input.

Tolerances: the statistical part is 4 reported bootstrap standard deviations
(the bootstrap error itself scales as 1/sqrt(avalanches)); the systematic
allowance ``SYST`` covers finite-size and discreteness corrections of the
synthetic laws, of relative order s_c**-1 or t_c**-1 at the smallest L
(measured on population moments: below 0.01 for these grids).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cascadesweep.analysis.moments import fit_moment_scaling, moment_analysis
from cascadesweep.analysis.problems import ProblemCode
from cascadesweep.analysis.synthetic import (
    branching_process,
    exponential_null,
    multiscaling_cascade,
    to_catalogues,
    truncated_power_law,
)
from cascadesweep.catalogue import concat_catalogues
from cascadesweep.errors import AnalysisError, InputError

SYST = 0.015


def _close(value: float, err: float, truth: float, syst: float = SYST) -> bool:
    return abs(value - truth) <= 4 * err + syst


@pytest.mark.parametrize(
    ("tau", "D", "z", "Ls", "n_per_run"),
    [
        (1.25, 2.0, 1.0, [8, 16, 32, 64, 128], 5000),
        (1.5, 2.0, 1.0, [8, 16, 32, 64, 128], 10000),
        (1.75, 1.5, 0.75, [16, 32, 64, 128, 256], 10000),
    ],
)
def test_truncated_power_law_exponents_recovered(tau, D, z, Ls, n_per_run):
    smp = truncated_power_law(
        Ls, tau_s=tau, D=D, z=z, n_runs=10, n_per_run=n_per_run, seed=7, rounding="rint"
    )
    rs = fit_moment_scaling(smp.size, smp.L, smp.run, n_boot=100)
    rt = fit_moment_scaling(smp.duration, smp.L, smp.run, n_boot=100, quantity="duration")
    assert _close(rs.slope, rs.slope_err, D), (rs.slope, rs.slope_err)
    assert _close(rs.tau, rs.tau_err, tau), (rs.tau, rs.tau_err)
    assert _close(rt.slope, rt.slope_err, z), (rt.slope, rt.slope_err)
    # durations are rounded to small integers (t_c = L**z): twice the allowance
    assert _close(rt.tau, rt.tau_err, smp.truth["tau_t"], 2 * SYST), (rt.tau, rt.tau_err)
    for res in (rs, rt):
        assert res.scale_free and not res.sigma_curved
        assert 0 < res.slope_err < 0.1 and 0 < res.tau_err < 0.1
        # sigma(q) table: flat (~0) well below tau-1, linear above it
        assert abs(res.sigma[res.q == 0.0][0]) < 1e-12
        assert res.residuals.size >= 5 and np.all(np.abs(res.residuals) < 5 * res.sigma_err.max())
    assert rs.names == ("D", "tau_s") and rt.names == ("z", "tau_t")
    changes = {d["change"] for d in rs.sensitivity}
    assert {"drop_smallest_L", "drop_largest_L"} <= changes
    assert changes & {"q_min-", "q_min+"} and changes & {"q_max-", "q_max+"}
    # the systematic error is the largest move over those refits and, in quadrature, the
    # spread over windows of successive sizes (entry L_window, analysis/effective.py)
    for res in (rs, rt):
        refits = [d for d in res.sensitivity if d["change"] != "L_window"]
        (window,) = [d for d in res.sensitivity if d["change"] == "L_window"]
        for name, value, sys in (
            ("slope", res.slope, res.slope_sys),
            ("tau", res.tau, res.tau_sys),
        ):
            largest = max(abs(d[name] - value) for d in refits)
            assert sys == pytest.approx(math.hypot(largest, window[name] - value))


def test_branching_process_mean_field_exponents():
    # Poisson(1 - 1/L) offspring: tau_s = 3/2, D = 2, tau_t = 2, z = 1; corrections O(1/L)
    # to the scaling forms (t_c ~ L is short) get an allowance of 0.05 (sizes) / 0.1
    smp = branching_process([16, 32, 64, 128], D=2.0, n_runs=10, n_per_run=20000, seed=11)
    rs = fit_moment_scaling(smp.size, smp.L, smp.run, n_boot=100)
    rt = fit_moment_scaling(smp.duration, smp.L, smp.run, n_boot=100, quantity="duration")
    assert _close(rs.tau, rs.tau_err, 1.5, 0.05), (rs.tau, rs.tau_err)
    assert _close(rs.slope, rs.slope_err, 2.0, 0.1), (rs.slope, rs.slope_err)
    assert _close(rt.tau, rt.tau_err, 2.0, 0.1), (rt.tau, rt.tau_err)
    assert _close(rt.slope, rt.slope_err, 1.0, 0.1), (rt.slope, rt.slope_err)


@pytest.mark.slow
def test_error_bars_cover_truth_at_advertised_rate():
    # 40 independent catalogues; |est - truth| < err should hold ~68% of the time and
    # < 2 err ~95%. Binomial(40) bounds, about 3 sd wide: [18, 37] and >= 33.
    Ls = [8, 16, 32, 64, 128]
    hits1 = {"D": 0, "tau": 0}
    hits2 = {"D": 0, "tau": 0}
    for seed in range(40):
        smp = truncated_power_law(
            Ls,
            tau_s=1.25,
            D=2.0,
            z=None,
            n_runs=10,
            n_per_run=5000,
            seed=100 + seed,
            rounding="rint",
        )
        r = fit_moment_scaling(smp.size, smp.L, smp.run, n_boot=100, sensitivity=False, seed=seed)
        for name, v, e, t in (("D", r.slope, r.slope_err, 2.0), ("tau", r.tau, r.tau_err, 1.25)):
            hits1[name] += abs(v - t) < e
            hits2[name] += abs(v - t) < 2 * e
    for name in ("D", "tau"):
        assert 18 <= hits1[name] <= 37, (name, hits1, hits2)
        assert hits2[name] >= 33, (name, hits1, hits2)


def test_exponential_null_is_not_scale_free():
    Ls = [16, 32, 64, 128, 256]
    fixed = exponential_null(Ls, scale=20.0, D=0.0, n_runs=10, n_per_run=2000, seed=3)
    r = fit_moment_scaling(fixed.size, fixed.L, fixed.run, n_boot=100)
    assert not r.scale_free
    assert abs(r.slope) < 4 * r.slope_err + 0.02  # no size dependence: D ~ 0
    # a scale growing like L^2 (the paper's null model, s_c ~ N): sigma(q) = 2q, tau = 1
    growing = exponential_null(Ls, scale=0.05, D=2.0, n_runs=10, n_per_run=2000, seed=4)
    r2 = fit_moment_scaling(growing.size, growing.L, growing.run, n_boot=100)
    assert not r2.scale_free
    assert abs(r2.tau - 1.0) < 0.05
    assert abs(r2.slope - 2.0) < 4 * r2.slope_err + 0.02


def test_multiscaling_is_flagged_and_sigma_matches_cascade():
    smp = multiscaling_cascade([8, 16, 32, 64, 128, 256], a=1.0, b=4.0, n_runs=10, n_per_run=2000)
    r = fit_moment_scaling(smp.size, smp.L, smp.run, n_boot=100)
    assert r.sigma_curved and not r.scale_free and not r.reliable
    assert ProblemCode.SIGMA_CURVED in {p.code for p in r.problems}
    assert any("or multiscaling" in p.message for p in r.problems)
    expected = np.log2((1.0 + 4.0**r.q) / 2.0)
    low = (r.q >= 0.5) & (r.q <= 2.5)
    assert np.all(np.abs(r.sigma[low] - expected[low]) < 4 * r.sigma_err[low] + 0.05)


def test_simple_scaling_is_not_flagged_as_multiscaling():
    smp = truncated_power_law(
        [8, 16, 32, 64, 128],
        tau_s=1.25,
        D=2.0,
        z=None,
        n_runs=10,
        n_per_run=5000,
        seed=21,
        rounding="rint",
    )
    r = fit_moment_scaling(smp.size, smp.L, smp.run, n_boot=100)
    assert not r.sigma_curved and abs(r.linearity_z) < 3


def test_dataset_wrapper_equals_array_core():
    smp = truncated_power_law([8, 16, 32], n_runs=3, n_per_run=300, seed=5)
    ds = concat_catalogues(to_catalogues(smp))
    a = moment_analysis(ds, "size", n_boot=20, seed=3)
    keys = np.array([f"synthetic-{r}" for r in smp.run])
    b = fit_moment_scaling(smp.size, smp.L, keys, n_boot=20, seed=3)
    assert a.slope == b.slope and a.tau == b.tau and a.tau_err == b.tau_err


def test_too_few_sizes_empty_and_degenerate_inputs():
    smp = truncated_power_law([8, 16], n_runs=3, n_per_run=100, seed=1)
    with pytest.raises(AnalysisError, match="at least 3 system sizes, got 2"):
        fit_moment_scaling(smp.size, smp.L, smp.run)
    with pytest.raises(AnalysisError, match="no avalanches"):
        fit_moment_scaling(np.array([]), np.array([]), np.array([]))
    with pytest.raises(InputError, match="L has 3 entries"):
        fit_moment_scaling(np.ones(4), np.ones(3))
    with pytest.raises(InputError, match="q_range"):
        fit_moment_scaling(smp.size, smp.L, smp.run, q_range="wide", min_sizes=2)
    # every avalanche of size 3: no size dependence, no tau -> marked, not a number
    L = np.repeat([8.0, 16.0, 32.0], 200)
    flat = fit_moment_scaling(np.full(600, 3), L, np.arange(600) // 50, n_boot=20)
    assert not flat.reliable and not flat.scale_free
    assert ProblemCode.NO_SIZE_DEPENDENCE in {p.code for p in flat.problems}
    # one run per size: no bootstrap error, marked unreliable
    smp3 = truncated_power_law([8, 16, 32], n_runs=1, n_per_run=2000, seed=2)
    one = fit_moment_scaling(smp3.size, smp3.L, smp3.run, n_boot=20)
    assert not one.reliable and ProblemCode.SINGLE_RUN in {p.code for p in one.problems}


def test_few_events_near_cutoff_are_reported():
    # tau = 2 with s_c up to 512^1.5: a handful of avalanches carry the high moments
    smp = truncated_power_law(
        [16, 32, 64, 128, 256, 512], tau_s=2.0, D=1.5, z=None, n_runs=5, n_per_run=400, seed=9
    )
    r = fit_moment_scaling(smp.size, smp.L, smp.run, n_boot=50, q_range=(1.5, 4.0))
    assert not r.reliable
    sparse = [p for p in r.problems if p.code == ProblemCode.SPARSE_TOP_MOMENT]
    assert sparse and sparse[0].unreliable and "effective avalanches" in sparse[0].message
