"""The effective-exponent figure: pairs and windows with error bars, the global fit as a line."""

from __future__ import annotations

import numpy as np

from cascadesweep.analysis.effective import effective_exponents
from cascadesweep.analysis.moments import fit_moment_scaling
from cascadesweep.analysis.synthetic import truncated_power_law
from cascadesweep.plots.effective import plot_effective_exponents


def test_pairs_windows_and_the_global_fit_are_drawn():
    smp = truncated_power_law(
        [16, 32, 64, 128], tau_s=1.5, D=1.8, n_runs=5, n_per_run=2000, seed=1, rounding="rint"
    )
    res = fit_moment_scaling(smp.size, smp.L, smp.run, n_boot=20)
    eff = effective_exponents(res)
    _fig, ax = plot_effective_exponents(eff, res.slope)
    assert len(ax.containers) == 2  # pairs, windows
    pairs = ax.containers[0].lines[0].get_xydata()
    assert np.allclose(pairs[:, 0], np.sqrt([16 * 32, 32 * 64, 64 * 128]))
    assert np.allclose(pairs[:, 1], eff.slope[eff.kind == "pair"])
    assert ax.lines[-1].get_ydata()[0] == res.slope
    assert ax.get_xscale() == "log" and "D" in ax.get_ylabel()
