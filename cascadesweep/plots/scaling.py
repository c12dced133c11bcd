"""Figures of the scaling analysis: collapses, ``sigma(q)``, ``<s>(t)``, a cell across L.

Each function takes a fit's result (nothing is fitted here) and an optional
``ax``, draws with matplotlib's object-oriented API and returns ``(fig, ax)``
(or the figure, for multi-panel plots).
"""

from __future__ import annotations

import textwrap
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.ticker import NullFormatter

from cascadesweep.analysis.collapse import CollapseResult
from cascadesweep.analysis.convergence import ConvergencePoint
from cascadesweep.analysis.distributions import ccdf
from cascadesweep.analysis.finite_size import CellAnalysis
from cascadesweep.analysis.moments import MomentScalingResult
from cascadesweep.analysis.scaling import AverageSizeResult
from cascadesweep.plots._figure import (
    axes_grid,
    distinct_colors,
    figure_and_axes,
    no_minor_labels,
)

__all__ = ["plot_average_size", "plot_collapse", "plot_finite_size_scaling", "plot_sigma_q"]


_TEX = {"D": "$D$", "z": "$z$", "tau_s": r"$\tau_s$", "tau_t": r"$\tau_t$", "m": "$m$"}


def _tex(name: str) -> str:
    """An exponent's name in math text."""
    return _TEX.get(name, name)


def _pm(value: float, stat: float, sys: float) -> str:
    """``value ± stat ± sys`` (statistical, then systematic), or without a missing sys."""
    text = f"{value:.3f} ± {stat:.3f}"
    return text + (f" ± {sys:.3f}" if np.isfinite(sys) else "")


def plot_collapse(
    result: CollapseResult, xlabel: str = "s", ax: Axes | None = None
) -> tuple[Figure, Axes]:
    """The rescaled ccdfs at the fitted exponents, the overlap shaded, the fit in the title."""
    fig, ax = figure_and_axes(ax)
    name = result.exponent_name
    sym = {"D": "L", "sigma": r"\varphi_{th}", "c": r"\lambda"}[name]
    colors = distinct_colors(len(result.control))
    for (X, Y), lam, color in zip(result.rescaled(), result.control, colors, strict=True):
        ax.loglog(X, Y, "o-", ms=2.5, lw=0.8, label=f"{lam:g}", color=color)
    lo, hi = result.overlap
    ax.axvspan(10**lo, 10**hi, color="0.9", zorder=0)
    # the exponent of the scale: D for sizes and z for durations (Eq. 6), sigma for thresholds
    e = {"D": "z" if xlabel == "t" else "D", "sigma": r"\sigma", "c": "c"}[name]
    tau = rf"\tau_{xlabel}"
    if name == "sigma":  # s_c ~ phi_th^(-sigma): x = s phi_th^sigma (Eq. 4)
        ax.set_xlabel(f"${xlabel}\\,{sym}^{{{e}}}$")
        ax.set_ylabel(f"${sym}^{{{e}(1-{tau})}} P_c({xlabel})$")
    else:
        ax.set_xlabel(f"${xlabel} / {sym}^{{{e}}}$")
        ax.set_ylabel(f"${sym}^{{{e}({tau}-1)}} P_c({xlabel})$")
    ax.set_title(
        rf"${tau}$={result.tau:.3f}$\pm${result.tau_err:.3f}, ${e}$={result.exponent:.3f}"
        rf"$\pm${result.exponent_err:.3f}, collapse quality {result.quality:.2f}",
        fontsize=8,
    )
    no_minor_labels(ax)
    ax.legend(fontsize=7, title=f"${sym}$")
    return fig, ax


def plot_sigma_q(result: MomentScalingResult, fig: Figure | None = None) -> Figure:
    """``sigma(q)`` with bootstrap errors and the linear fit over its range, residuals below.

    Draws two panels (``sigma(q)`` above, residuals in the fit range below) on
    ``fig`` (default: a new figure) and returns it.
    """
    if fig is None:
        fig = Figure(figsize=(4.5, 4.5), layout="constrained")
    ax, ax_r = fig.subplots(2, 1, sharex=True, height_ratios=(3, 1))
    tab = result.sigma_table()
    ax.errorbar(tab["q"], tab["sigma"], yerr=tab["sigma_err"], fmt="o", ms=2.5, lw=0.8)
    ax.plot(tab["q"], tab["fit"], "k--", lw=0.8)
    ax.axvspan(*result.q_range, color="0.92", zorder=0)
    a, t = result.names
    flag = "\n" + r"$\sigma(q)$ curved" if result.sigma_curved else ""
    ax.set_title(
        f"{_tex(a)} = {_pm(result.slope, result.slope_err, result.slope_sys)}, "
        f"{_tex(t)} = {_pm(result.tau, result.tau_err, result.tau_sys)}{flag}",
        fontsize=8,
    )
    ax.set_ylabel(r"$\sigma(q)$")
    inr = tab["in_range"]
    ax_r.errorbar(
        tab["q"][inr], (tab["sigma"] - tab["fit"])[inr], yerr=tab["sigma_err"][inr], fmt="o", ms=2.5
    )
    ax_r.axhline(0, color="k", lw=0.6)
    ax_r.set_xlabel("q")
    ax_r.set_ylabel("residual")
    return fig


def plot_average_size(result: AverageSizeResult, ax: Axes | None = None) -> tuple[Figure, Axes]:
    """``<s>(t)`` per duration bin (bins holding avalanches) with the fitted power law."""
    fig, ax = figure_and_axes(ax)
    ok = np.isfinite(result.s_mean) & (result.count > 0)
    ax.errorbar(result.t[ok], result.s_mean[ok], yerr=result.s_err[ok], fmt="o", ms=2.5, lw=0.8)
    tt = result.t[result.used]
    ax.loglog(tt, result.amplitude * tt**result.m, "k--", lw=0.8)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("t")
    ax.set_ylabel(r"$\langle s \rangle (t)$")
    ax.set_title(f"$m$ = {_pm(result.m, result.m_err, result.m_sys)}", fontsize=8)
    no_minor_labels(ax)
    return fig, ax


def plot_finite_size_scaling(cell: CellAnalysis) -> Figure:
    """A cell across system sizes: ``P_c(s)``, ``P_c(t)`` per L (top), their collapses (bottom).

    A collapse that could not be made leaves its panel blank but for the
    reason (the cell's ``fit_failed`` problem of that collapse). Returns the
    2 x 2 figure; its axes are ``fig.axes`` in reading order.
    """
    fig, axes = axes_grid(2, 2)
    d = cell.data
    for ax, var in ((axes[0, 0], "size"), (axes[0, 1], "duration")):
        if f"ccdf_{var}" in d:  # from per-run statistics: points of the log-binned histograms
            curves = list(d[f"ccdf_{var}"])
            style: dict[str, Any] = {"marker": ".", "ms": 2}
        else:
            Lf = np.asarray(d["L"], dtype=np.float64)
            curves = [ccdf(np.asarray(d[var])[Lf == L]) for L in cell.L]
            style = {}
        colors = distinct_colors(len(cell.L))
        for (x, p), L, color in zip(curves, cell.L, colors, strict=True):
            ax.loglog(x, p, lw=1, label=f"L={L:g}", color=color, **style)
        ax.set_xlabel("s" if var == "size" else "t")
        ax.set_ylabel("$P_c(s)$" if var == "size" else "$P_c(t)$")
        ax.legend(fontsize=7)
    for ax, cres, xl, source in (
        (axes[1, 0], cell.collapse_size, "s", "collapse_size"),
        (axes[1, 1], cell.collapse_duration, "t", "collapse_duration"),
    ):
        if cres is None:
            why = [p.message for p in cell.problems if p.source == source]
            text = "no collapse" + (":\n" + textwrap.fill(why[0], 40) if why else "")
            ax.text(0.5, 0.5, text, ha="center", va="center", fontsize=8, transform=ax.transAxes)
            ax.set_axis_off()
            continue
        colors = distinct_colors(len(cres.control))
        for (X, Y), lam, color in zip(cres.rescaled(), cres.control, colors, strict=True):
            ax.loglog(X, Y, "o-", ms=2, lw=0.7, label=f"L={lam:g}", color=color)
        # less than a decade of X: unlabelled minor ticks, or their labels overlap
        ax.xaxis.set_minor_formatter(NullFormatter())
        # Eq. 6: P_c(x, L) = x^(1 - tau) F(x / L^c), so L^(c (tau - 1)) P_c collapses on x / L^c
        c = "D" if xl == "s" else "z"
        ax.set_xlabel(f"${xl} / L^{{{c}}}$, ${c}$ = {cres.exponent:.2f}")
        ax.set_ylabel(f"$L^{{{c}(\\tau_{xl} - 1)}} P_c({xl})$")
        ax.set_title(
            f"$\\tau_{xl}$ = {_pm(cres.tau, cres.tau_err, cres.tau_sys)}, "
            f"${c}$ = {_pm(cres.exponent, cres.exponent_err, cres.exponent_sys)}\n"
            f"collapse quality {cres.quality:.2f} (1: within errors)",
            fontsize=8,
        )
    what = f"η = {cell.eta:g}, rule {cell.rule}, selection {cell.selection}"
    fig.suptitle(f"{cell.variant + ', ' if cell.variant else ''}{what}", fontsize=9)
    for ax in fig.axes:
        no_minor_labels(ax)
    return fig


def plot_convergence(
    points: Sequence[ConvergencePoint],
    paper: Mapping[str, tuple[float, float]] | None = None,
    title: str = "",
) -> Figure:
    """Each exponent against the smallest and against the largest size fitted.

    ``points`` come from :func:`cascadesweep.analysis.convergence.exponent_convergence`;
    error bars are the total errors (statistical and systematic in quadrature);
    ``paper`` (exponent -> (value, error)) is drawn as a grey band. Panels in
    reading order: ``D``, ``tau_s``, ``z``, ``tau_t``.
    """
    fig, axes = axes_grid(2, 2, size=(3.6, 2.8))
    styles = {
        "L_min": ("o-", "smallest L varies ($L_{max}$ fixed)"),
        "L_max": ("s--", "largest L varies ($L_{min}$ fixed)"),
    }
    for ax, name in zip(axes.ravel(), ("D", "tau_s", "z", "tau_t"), strict=True):
        for kind, (fmt, label) in styles.items():
            pts = [p for p in points if p.kind == kind]
            if not pts:
                continue
            x = np.array([p.L_min if kind == "L_min" else p.L_max for p in pts])
            y = np.array([p.values.get(name, np.nan) for p in pts])
            err = np.array(
                [
                    np.hypot(
                        p.values.get(f"{name}_err", np.nan),
                        np.nan_to_num(p.values.get(f"{name}_sys", 0.0)),
                    )
                    for p in pts
                ]
            )
            ax.errorbar(x, y, yerr=err, fmt=fmt, ms=3, lw=0.9, capsize=2, label=label)
        if paper and name in paper:
            v, e = paper[name]
            ax.axhspan(v - e, v + e, color="0.85", zorder=0, label="paper")
        ax.set_xscale("log")
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel("L")
        ax.set_ylabel(_tex(name))
    axes[0, 0].legend(fontsize=6)
    if title:
        fig.suptitle(title, fontsize=9)
    return fig
