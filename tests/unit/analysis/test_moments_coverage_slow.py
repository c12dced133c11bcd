"""Coverage of the total errors on slow cut-offs and shallow tau (issue 22).

Two families on which the statistical error and the former refits (q range
moved, smallest or largest size dropped) missed the truth, 10 runs per L and
2e5 avalanches per L as in ``test_moments_coverage.py``:

- ``stretched``: ccdf ``s**(1 - tau) exp(-2 sqrt(s / L**D))`` (G(x) = exp(-2 sqrt x):
  ``cutoff_shape`` 0.5, ``amplitude`` 1/4), tau_s = 2, D = 1, five sizes up to 256:
  tau_s came out 1.85 +- 0.03 (stat) +- 0.055 (sys), 2.4 total errors low; tau_t
  2.2 low;
- ``shallow_gaussian``: Gaussian cut-off, tau_s = 1.3, D = 1, seven sizes up to 128:
  tau_t came out 1.51 +- 0.003 +- 0.037, 2.4 total errors low.

The ingredient that covers them is the spread of the exponent over windows of
three successive sizes (:func:`cascadesweep.analysis.effective.window_systematic`),
added in quadrature to the systematic error: under a slow cut-off every size is
still in the crossover, so dropping one size moves the fit little while the
small and the large sizes measured apart disagree. The families of
``test_moments_coverage.py`` keep their total errors below 0.15.
"""

from __future__ import annotations

import math

import pytest

from cascadesweep.analysis.moments import fit_moment_scaling
from cascadesweep.analysis.synthetic import truncated_power_law

pytestmark = pytest.mark.slow

# name: (L values, tau_s, D, z, cut-off shape beta, amplitude)
FAMILIES = {
    "stretched": ([16, 32, 64, 128, 256], 2.0, 1.0, 0.5, 0.5, 0.25),
    "shallow_gaussian": ([16, 20, 25, 32, 45, 64, 128], 1.3, 1.0, 0.5, 2.0, 1.0),
}


@pytest.mark.parametrize("name", sorted(FAMILIES))
def test_truth_within_two_total_errors(name):
    Ls, tau, D, z, beta, amplitude = FAMILIES[name]
    smp = truncated_power_law(
        Ls, tau_s=tau, D=D, z=z, n_runs=10, n_per_run=20_000, seed=11, rounding="rint",
        cutoff_shape=beta, amplitude=amplitude,
    )  # fmt: skip
    span = max(Ls) / min(Ls)
    for quantity, values, truth, exponent in (
        ("size", smp.size, (D, tau), D),
        ("duration", smp.duration, (z, smp.truth["tau_t"]), z),
    ):
        res = fit_moment_scaling(values, smp.L, smp.run, n_boot=100, seed=1, quantity=quantity)
        assert any(d["change"] == "L_window" for d in res.sensitivity)
        for value, stat, sys, want, label in (
            (res.slope, res.slope_err, res.slope_sys, truth[0], res.names[0]),
            (res.tau, res.tau_err, res.tau_sys, truth[1], res.names[1]),
        ):
            total = math.hypot(stat, sys)
            assert abs(value - want) <= 2.0 * total, (
                f"{name} {label} = {value:.3f} +- {stat:.3f} +- {sys:.3f}: truth {want}"
            )
            if span**exponent >= 10:
                assert total < 0.15, f"{name} {label}: total error {total:.3f}"
