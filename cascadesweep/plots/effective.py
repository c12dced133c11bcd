"""Effective exponents of a moment analysis against L (:mod:`cascadesweep.analysis.effective`)."""

from __future__ import annotations

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from cascadesweep.analysis.effective import EffectiveExponents
from cascadesweep.plots._figure import figure_and_axes, no_minor_labels

__all__ = ["plot_effective_exponents"]


def plot_effective_exponents(
    eff: EffectiveExponents, glob: float | None = None, ax: Axes | None = None
) -> tuple[Figure, Axes]:
    """The local exponent of each pair (and window) of sizes against L, with its error.

    Points sit at the geometric mid-point of the sizes they use; ``glob`` (the
    global fit) is drawn as a horizontal line.
    """
    fig, ax = figure_and_axes(ax)
    name = eff.names[0]
    for kind, marker in (("pair", "o"), ("window", "s")):
        m = eff.kind == kind
        if not m.any():
            continue
        mid = np.sqrt(eff.L_lo[m] * eff.L_hi[m])
        ax.errorbar(
            mid,
            eff.slope[m],
            yerr=eff.slope_err[m],
            marker=marker,
            ls="none",
            capsize=2,
            label=f"{name}_eff ({kind}s)",
        )
    if glob is not None and np.isfinite(glob):
        ax.axhline(glob, color="0.5", lw=1, label=f"{name} (all sizes)")
    ax.set_xscale("log")
    no_minor_labels(ax)
    ax.set_xlabel("L")
    ax.set_ylabel(f"effective {name}")
    ax.set_title(f"drift {eff.drift:.3g} ± {eff.drift_err:.2g} per ln L", fontsize=9)
    ax.legend(fontsize=7)
    return fig, ax
