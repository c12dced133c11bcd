"""Effective exponents: local slopes between successive sizes show corrections to scaling."""

from __future__ import annotations

import numpy as np
import pytest

from cascadesweep.analysis.effective import DRIFT_Z, effective_exponents, effective_summary
from cascadesweep.analysis.moments import fit_moment_scaling
from cascadesweep.analysis.synthetic import truncated_power_law

LS = [16, 32, 64, 128, 256]


def _clean():
    return truncated_power_law(
        LS, tau_s=1.5, D=1.8, z=0.9, n_runs=10, n_per_run=10_000, seed=7, rounding="rint"
    )


def test_a_clean_family_has_no_drift():
    smp = _clean()
    res = fit_moment_scaling(smp.size, smp.L, smp.run, n_boot=100, seed=1)
    eff = effective_exponents(res)
    pairs = eff.kind == "pair"
    assert pairs.sum() == 4 and (eff.kind == "window").sum() == 3
    assert not eff.drifts, f"drift z = {eff.drift_z:.1f}"
    # every pair agrees with the truth within 3 of its own errors
    assert np.all(np.abs(eff.slope[pairs] - 1.8) < 3 * eff.slope_err[pairs])
    assert np.all(eff.slope_err > 0)


def test_corrections_to_scaling_show_as_a_drift():
    """Half the avalanches from an L-independent law: <s^q> = a L^sigma(q) + c drifts up."""
    smp = _clean()
    rng = np.random.default_rng(3)
    fixed = truncated_power_law(
        [2000.0], tau_s=1.5, D=1.0, z=None, n_runs=1, n_per_run=smp.size.size, seed=9,
        rounding="rint",
    ).size  # fmt: skip
    swap = rng.random(smp.size.size) < 0.5
    size = np.where(swap, fixed, smp.size)
    res = fit_moment_scaling(size, smp.L, smp.run, n_boot=100, seed=1)
    eff = effective_exponents(res)
    pairs = eff.kind == "pair"
    assert eff.drifts and eff.drift > 0, f"drift {eff.drift:.3f} z = {eff.drift_z:.1f}"
    assert eff.drift_z > DRIFT_Z
    # the local D rises towards the truth: the smallest pair lies below the largest
    assert eff.slope[pairs][0] < eff.slope[pairs][-1]
    # and the window spread enters the systematic error of the global fit
    assert any(d["change"] == "L_window" for d in res.sensitivity)


def test_summary_columns():
    smp = _clean()
    res = fit_moment_scaling(smp.size, smp.L, smp.run, n_boot=50, seed=1)
    row = effective_summary(res)
    assert row["D_eff"].startswith("16-32:") and row["D_eff"].count(":") == 4
    assert np.isfinite(row["D_drift_z"]) and row["D_drift_err"] > 0
    assert 0 <= row["D_window_sys"] <= res.slope_sys and 0 <= row["tau_s_window_sys"] <= res.tau_sys
    assert effective_summary(None) == {}


@pytest.mark.parametrize("width", [2, 3, 4])
def test_windows_of_every_width(width):
    smp = _clean()
    res = fit_moment_scaling(smp.size, smp.L, smp.run, n_boot=20, seed=1)
    eff = effective_exponents(res, width)
    n_win = (eff.kind == "window").sum()
    assert n_win == (len(LS) - width + 1 if len(LS) > width else 0)
