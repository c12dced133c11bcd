"""Every figure draws what it is given: one line per curve, the data as given, the axes it claims.

The fits come from :mod:`cascadesweep.analysis` on synthetic catalogues with
known exponents; the plots are checked through the artists they create.
"""

from __future__ import annotations

import io

import numpy as np
import pytest
from matplotlib.container import ErrorbarContainer
from matplotlib.figure import Figure
from process_helpers import run_python
from tracks_helpers import planted_leader_group

from cascadesweep.analysis.collapse import collapse_ccdfs
from cascadesweep.analysis.distributions import ccdf
from cascadesweep.analysis.finite_size import analyse_cell
from cascadesweep.analysis.moments import fit_moment_scaling
from cascadesweep.analysis.scaling import fit_average_size
from cascadesweep.analysis.synthetic import truncated_power_law
from cascadesweep.analysis.tracks import TrackSettings, fit_track_exponents
from cascadesweep.jobs.track_pipeline import analyse_tracks
from cascadesweep.plots.distributions import plot_ccdf_groups, plot_ccdfs
from cascadesweep.plots.model import ActivityTrace, plot_activity_traces, plot_order_parameter
from cascadesweep.plots.scaling import (
    plot_average_size,
    plot_collapse,
    plot_finite_size_scaling,
    plot_sigma_q,
)
from cascadesweep.plots.tracks import (
    plot_distributions,
    plot_leadership,
    plot_leadership_vs_threshold,
    plot_threshold_scan,
)
from cascadesweep.plots.turning import TurningCurves, plot_turning_angles

LS = [8, 16, 32, 64]


@pytest.fixture(scope="module")
def sample():
    return truncated_power_law(
        LS, tau_s=1.5, D=2.0, n_runs=3, n_per_run=1500, seed=4, rounding="rint", duration_noise=0.2
    )


def _renders(fig: Figure) -> None:
    buf = io.BytesIO()
    fig.savefig(buf, format="png")  # no pyplot, no backend switch: the Figure renders itself
    assert buf.getvalue()[:8] == b"\x89PNG\r\n\x1a\n"


def test_ccdfs_one_line_per_control_with_the_data_given(sample):
    curves = [sample.size[sample.L == L] for L in LS]
    fig, ax = plot_ccdfs(curves, LS, xlabel="s")
    assert isinstance(fig, Figure) and fig.axes == [ax]
    assert len(ax.lines) == len(LS)
    for line, values, L in zip(ax.lines, curves, LS, strict=True):
        x, p = ccdf(values)
        np.testing.assert_array_equal(line.get_xdata(), x)
        np.testing.assert_array_equal(line.get_ydata(), p)
        assert line.get_label() == f"L={L}"
    assert (ax.get_xscale(), ax.get_yscale()) == ("log", "log")
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("s", "$P_c(s)$")
    _renders(fig)


def test_ccdfs_draw_into_a_given_axes():
    fig = Figure()
    given = fig.subplots(1, 2)[1]
    got_fig, got_ax = plot_ccdfs([np.arange(1, 50)], [3.0], label="eta", xlabel="t", ax=given)
    assert got_fig is fig and got_ax is given and len(fig.axes) == 2
    assert [ln.get_label() for ln in given.lines] == ["eta=3"]


def test_ccdf_groups_skip_empty_groups_and_set_the_scale(sample):
    groups = [
        ("a", sample.size[:500], sample.duration[:500]),
        ("empty", np.zeros(0), np.zeros(0)),
        ("b", sample.size[500:900], sample.duration[500:900]),
    ]
    fig, (ax_s, ax_t) = plot_ccdf_groups(groups, scale="semilogy", legend_fontsize=6)
    assert fig.axes == [ax_s, ax_t]
    for ax, col in ((ax_s, 1), (ax_t, 2)):
        assert [ln.get_label() for ln in ax.lines] == ["a", "b"]
        assert (ax.get_xscale(), ax.get_yscale()) == ("linear", "log")
        np.testing.assert_array_equal(ax.lines[1].get_xdata(), ccdf(groups[2][col])[0])
    assert ax_s.get_legend().get_texts()[0].get_fontsize() == 6
    assert (ax_s.get_xlabel(), ax_t.get_xlabel()) == ("s", "t")
    with pytest.raises(ValueError, match="scale"):
        plot_ccdf_groups(groups, scale="linear")


def test_ccdf_groups_draw_binned_points_as_given(sample):
    """Curves from per-run statistics come as (x, P_c) points: drawn as they are, marked."""
    x, p = np.array([1.0, 2.0, 5.0]), np.array([1.0, 0.4, 0.1])
    groups = [("binned", (x, p), (x[:2], p[:2])), ("raw", sample.size[:300], sample.duration[:300])]
    _, (ax_s, ax_t) = plot_ccdf_groups(groups)
    assert [ln.get_label() for ln in ax_s.lines] == ["binned", "raw"]
    np.testing.assert_array_equal(ax_s.lines[0].get_ydata(), p)
    np.testing.assert_array_equal(ax_t.lines[0].get_xdata(), x[:2])
    assert ax_s.lines[0].get_marker() == "." and ax_s.lines[1].get_marker() in ("None", None, "")


def test_collapse_draws_the_rescaled_curves(sample):
    curves = [sample.size[sample.L == L] for L in LS]
    runs = [sample.run[sample.L == L] for L in LS]
    res = collapse_ccdfs(curves, LS, runs, convention="size", n_boot=4, seed=0)
    fig, ax = plot_collapse(res, xlabel="s")
    assert len(ax.lines) == len(LS)
    for line, (X, Y) in zip(ax.lines, res.rescaled(), strict=True):
        np.testing.assert_allclose(line.get_xdata(), X)
        np.testing.assert_allclose(line.get_ydata(), Y)
    assert len(ax.patches) == 1  # the shaded overlap
    assert f"{res.tau:.3f}" in ax.get_title() and ax.get_ylabel() == r"$L^{D(\tau_s-1)} P_c(s)$"
    assert ax.get_xlabel() == "$s / L^{D}$" and "collapse quality" in ax.get_title()
    assert "Q=" not in ax.get_title()
    colors = [line.get_color() for line in ax.lines]
    assert len({str(c) for c in colors}) == len(colors)  # no colour twice in a panel
    _renders(fig)


def test_sigma_q_two_panels_fit_and_flag(sample):
    res = fit_moment_scaling(sample.size, sample.L, sample.run, n_boot=20, seed=0)
    fig = plot_sigma_q(res)
    top, bottom = fig.axes
    bars = [c for c in top.containers if isinstance(c, ErrorbarContainer)]
    assert len(bars) == 1
    np.testing.assert_allclose(bars[0].lines[0].get_ydata(), res.sigma)
    fit = [ln for ln in top.lines if ln.get_linestyle() == "--"]
    np.testing.assert_allclose(fit[0].get_ydata(), res.slope * res.q + res.intercept)
    assert ("curved" in top.get_title()) == bool(res.sigma_curved)
    assert f"$D$ = {res.slope:.3f} ± {res.slope_err:.3f} ± {res.slope_sys:.3f}" in top.get_title()
    assert bottom.get_xlabel() == "q" and bottom.get_ylabel() == "residual"
    in_range = res.sigma_table()["in_range"]
    assert len(bottom.containers[0].lines[0].get_xdata()) == int(in_range.sum())
    _renders(fig)


def test_average_size_points_and_power_law(sample):
    res = fit_average_size(sample.size, sample.duration, sample.run, n_boot=10)
    fig, ax = plot_average_size(res)
    assert fig.axes == [ax]
    shown = np.isfinite(res.s_mean) & (res.count > 0)
    assert len(ax.containers[0].lines[0].get_xdata()) == int(shown.sum())
    (law,) = [ln for ln in ax.lines if ln.get_linestyle() == "--"]
    t = res.t[res.used]
    np.testing.assert_allclose(law.get_ydata(), res.amplitude * t**res.m)
    assert (ax.get_xscale(), ax.get_yscale()) == ("log", "log")
    assert ax.get_title() == f"$m$ = {res.m:.3f} ± {res.m_err:.3f} ± {res.m_sys:.3f}"


def test_finite_size_scaling_panels_and_the_reason_a_collapse_is_missing(sample):
    cell = analyse_cell(sample.size, sample.duration, sample.L, sample.run, n_boot=10,
                        collapse_boot=2)  # fmt: skip
    fig = plot_finite_size_scaling(cell)
    assert len(fig.axes) == 4
    top_s, top_t, coll_s, coll_t = fig.axes
    assert len(top_s.lines) == len(top_t.lines) == len(LS)
    assert [ln.get_label() for ln in top_s.lines] == [f"L={L}" for L in LS]
    assert len(coll_s.lines) == len(coll_t.lines) == len(LS)
    assert coll_s.get_title().startswith(r"$\tau_s$ = ") and coll_t.get_xlabel().startswith(
        "$t / L^"
    )
    assert coll_s.get_ylabel() == r"$L^{D(\tau_s - 1)} P_c(s)$"
    assert "collapse quality" in coll_s.get_title() and "Q=" not in coll_s.get_title()
    # one size only: no collapse is attempted, the panels say so
    one = sample.L == LS[0]
    bad = analyse_cell(sample.size[one], sample.duration[one], sample.L[one], sample.run[one],
                       n_boot=10, collapse_boot=0)  # fmt: skip
    fig = plot_finite_size_scaling(bad)
    for ax in fig.axes[2:]:
        assert not ax.axison and ax.texts[0].get_text() == "no collapse"
    # a curve of 5 avalanches: the collapses fail, their panels give the fit_failed reason
    keep = (sample.L == LS[1]) | (np.arange(sample.size.size) < 5)
    bad = analyse_cell(sample.size[keep], sample.duration[keep], sample.L[keep],
                       sample.run[keep], n_boot=10, collapse_boot=0)  # fmt: skip
    reason = next(p for p in bad.problems if p.source == "collapse_size")
    assert reason.code == "fit_failed"
    fig = plot_finite_size_scaling(bad)
    text = fig.axes[2].texts[0].get_text()
    assert text.startswith("no collapse:\n") and text.split("\n", 1)[1].replace("\n", " ") == (
        reason.message
    )
    _renders(fig)


def test_turning_angles_solid_and_dashed_per_curve_with_cutoffs():
    phi = np.linspace(0.01, np.pi, 50)
    dens = np.exp(-phi)
    curves = [
        TurningCurves("η=0.1", phi, dens, dens * 0.5, phi_c=1.0),
        TurningCurves("η=0.2", phi, np.where(phi > 2, 0.0, dens), dens, phi_c=float("nan")),
    ]
    fig, ax = plot_turning_angles(curves)
    assert fig.axes == [ax]
    data = [ln for ln in ax.lines if len(ln.get_xdata()) == phi.size]
    assert [ln.get_linestyle() for ln in data] == ["-", "--", "-", "--"]
    np.testing.assert_allclose(data[0].get_xdata(), phi / np.pi)
    assert np.isnan(data[2].get_ydata()[phi > 2]).all()  # empty bins are not drawn at 0
    cutoffs = [ln for ln in ax.lines if ln.get_linestyle() == ":"]
    assert len(cutoffs) == 1 and cutoffs[0].get_xdata()[0] == pytest.approx(1.0 / np.pi)
    assert ax.get_yscale() == "log"


def test_activity_traces_one_panel_each_and_order_parameter():
    traces = [ActivityTrace(f"η={e}", "L=8", np.arange(10) * e) for e in (1, 2, 3)]
    fig = plot_activity_traces(traces)
    assert len(fig.axes) == 3
    for ax, tr in zip(fig.axes, traces, strict=True):
        np.testing.assert_array_equal(ax.lines[0].get_ydata(), tr.activity)
        assert ax.get_ylabel() == "active followers"  # Fig. 4b's axis
        assert ax.texts[0].get_text() == f"{tr.ylabel}, L=8"
    assert fig.axes[-1].get_xlabel().startswith("t ")
    rows = [{"eta": e, "phi": 1 - e, "phi_err": 0.01} for e in (0.1, 0.2, 0.3)]
    fig, ax = plot_order_parameter({("standard", 8): rows, ("fixed_leader", 8): rows[:2]})
    lengths = sorted(len(c.lines[0].get_xdata()) for c in ax.containers)
    assert lengths == [2, 3] and ax.get_ylim() == (0, 1.02)
    assert "φ" not in ax.get_ylabel() and "polarization" in ax.get_ylabel()  # φ: turning angle


@pytest.fixture(scope="module")
def track_result():
    settings = TrackSettings(thresholds=(0.2, 0.3, 0.4, 0.6), min_avalanches=20, trace_frames=50)
    res = analyse_tracks(planted_leader_group(n_frames=3000, n_ind=8), settings)
    res.exponents = fit_track_exponents(res.catalogue, (0.2, 0.6), n_boot=2)
    return res


def test_track_figures(track_result):
    scan = plot_threshold_scan(track_result)
    assert len(scan.axes) == 4
    n_av = scan.axes[2].lines[0]
    np.testing.assert_array_equal(n_av.get_xdata(), track_result.scan["threshold"].values)
    assert scan.axes[2].get_yscale() == "log"
    dist = plot_distributions(track_result)
    assert len(dist.axes) == 6 and dist.axes[0].get_xscale() == "log"
    summary = dist.axes[2]  # the exponents as a small table, not raw `key = value` text
    assert not any(" = " in t.get_text() for t in summary.texts)
    assert summary.tables or "no exponents" in summary.texts[0].get_text()
    lead = plot_leadership(track_result, thresholds=[0.3, 0.6])
    panels = [ax for ax in lead.axes if ax.get_ylabel() == r"$\chi_i$"]
    assert len(panels) == 2  # (and a colour bar beside each)
    assert len(panels[0].get_xticklabels()) == len(track_result.individuals)
    vs = plot_leadership_vs_threshold(track_result)
    assert len(vs.axes[0].lines) == len(track_result.individuals)  # one line per individual
    for fig in (scan, dist, lead, vs):
        _renders(fig)


@pytest.mark.integration  # real processes (the thing tested): not the default tier
def test_plotting_never_imports_pyplot():
    code = (
        "import sys, numpy as np\n"
        "from cascadesweep.plots.distributions import plot_ccdfs\n"
        "import cascadesweep.plots.scaling, cascadesweep.plots.tracks, cascadesweep.plots.model\n"
        "import cascadesweep.plots.turning, cascadesweep.jobs.report, cascadesweep.jobs.tracks\n"
        "fig, ax = plot_ccdfs([np.arange(1, 9)], [8])\n"
        "import io; fig.savefig(io.BytesIO(), format='png')\n"
        "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot was imported'\n"
    )
    run_python(code)
