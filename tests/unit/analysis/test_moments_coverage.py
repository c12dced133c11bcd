"""Coverage of the moment analysis's total errors on synthetic families with known exponents.

Each family: sizes and durations, 10 runs per L, 2e5 avalanches per L. The
truth must lie within two *total* errors (statistical bootstrap over runs and
systematic spread of the sensitivity refits, in quadrature), and the total
error must stay below 0.15 where the data allow it: 1e5+ avalanches per L and
a cut-off that spans a decade, (L_max / L_min)**exponent >= 10 (the sizes of
every family here; the durations' cut-offs L**z span 4-8 only).

The hard family (tau = 2.2, D = 1, exponential cut-off, L = 16-256) failed
under the former rules (q range capped where moments rest on 100 effective
avalanches, bootstrap errors only): D = 0.92 +- 0.03, tau_s = 2.075 +- 0.008,
15 errors from the truth. The q range now keeps its margin above tau - 1
first, reaching up to orders carried by 10 effective avalanches.
"""

from __future__ import annotations

import math

import pytest

from cascadesweep.analysis.moments import fit_moment_scaling
from cascadesweep.analysis.selection import select
from cascadesweep.analysis.synthetic import to_catalogues, truncated_power_law, with_perturbations
from cascadesweep.catalogue import concat_catalogues

pytestmark = pytest.mark.slow

# name: (L values, tau_s, D, z, cut-off shape beta)
FAMILIES = {
    "hard_exponential": ([16, 32, 64, 128, 256], 2.2, 1.0, 0.5, 1.0),
    "compact_exponential": ([16, 32, 64, 128], 1.5, 1.8, 0.9, 1.0),
    "gaussian": ([16, 32, 64, 128, 256], 1.7, 1.5, 0.75, 2.0),
    "stretched": ([16, 32, 64, 128, 256], 1.5, 1.2, 0.6, 0.5),
}


def _z(value: float, truth: float, err: float) -> float:
    return (value - truth) / err


def _check(res, truth_slope: float, truth_tau: float, spans_decade: bool) -> None:
    for value, stat, sys, truth, name in (
        (res.slope, res.slope_err, res.slope_sys, truth_slope, res.names[0]),
        (res.tau, res.tau_err, res.tau_sys, truth_tau, res.names[1]),
    ):
        total = math.hypot(stat, sys)
        assert total == pytest.approx(res.total_errors()[name], rel=1e-12)
        assert abs(_z(value, truth, total)) <= 2.0, (
            f"{name} = {value:.3f} +- {stat:.3f} (stat) +- {sys:.3f} (sys): truth {truth} "
            f"is {abs(_z(value, truth, total)):.1f} total errors away"
        )
        if spans_decade:
            assert total < 0.15, f"{name}: total error {total:.3f} above 0.15"


@pytest.mark.parametrize("name", sorted(FAMILIES))
def test_truth_within_two_total_errors(name):
    Ls, tau, D, z, beta = FAMILIES[name]
    sample = truncated_power_law(
        Ls,
        tau_s=tau,
        D=D,
        z=z,
        n_runs=10,
        n_per_run=20_000,
        seed=11,
        rounding="rint",
        cutoff_shape=beta,
    )
    span = max(Ls) / min(Ls)
    sizes = fit_moment_scaling(sample.size, sample.L, sample.run, n_boot=100, seed=1)
    _check(sizes, D, tau, span**D >= 10)
    durations = fit_moment_scaling(
        sample.duration, sample.L, sample.run, n_boot=100, seed=1, quantity="duration"
    )
    _check(durations, z, sample.truth["tau_t"], span**z >= 10)


def test_induced_selection_removes_a_spontaneous_background():
    """Small spontaneous avalanches whose number grows like N bias 'all'; 'induced' does not."""
    base = truncated_power_law(
        [16, 32, 64, 128, 256],
        tau_s=1.5,
        D=1.8,
        z=0.9,
        n_runs=10,
        n_per_run=10_000,
        seed=3,
        rounding="rint",
    )
    mixed = with_perturbations(base, period=250, delay_mean=2.0, background_per_frame=0.01, seed=4)
    ds = concat_catalogues(to_catalogues(mixed, thresholds=(1.0,)))
    fits = {}
    for sel in ("all", "induced"):
        d = select(ds, sel)
        fits[sel] = fit_moment_scaling(
            d["size"].values, d["L"].values, d["run_key"].values, n_boot=100, seed=1
        )
    everything, induced = fits["all"], fits["induced"]
    # the background biases 'all' far beyond its statistical error; the L-window spread
    # (analysis/effective.py) sees the bias and widens its systematic error accordingly
    assert abs(_z(everything.tau, 1.5, everything.tau_err)) > 5.0
    assert everything.tau_sys > 2 * induced.tau_sys
    _check(induced, 1.8, 1.5, spans_decade=True)
