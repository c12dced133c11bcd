"""Stationarity figure: block statistics of a sweep's runs against time, one line per size."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from cascadesweep.analysis.stationarity import DEFAULT_BLOCKS, block_values
from cascadesweep.plots._figure import axes_grid, distinct_colors

__all__ = ["stationarity_figure"]


def stationarity_figure(
    groups: Mapping[tuple[float, int], list[str]],
    blocks: Mapping[str, Mapping[str, Any]],
    rule: str,
) -> Any:
    """Neighbours (or polarization) and early avalanches per period against time, per L.

    ``groups``: (eta, L) -> run keys; ``blocks``: run key -> block statistics.
    """
    etas = sorted({eta for eta, _ in groups})
    # runs stored before the probe have no neighbours: their polarization instead
    probe = any(np.isfinite(block_values([blocks[k]], "neighbours")).any() for k in blocks)
    top = "neighbours" if probe else "polarization"
    fig, axes = axes_grid(2, len(etas), size=(4.2, 3.0))
    for col, eta in enumerate(etas):
        sizes = sorted(L for e, L in groups if e == eta)
        colours = distinct_colors(len(sizes))
        for L, colour in zip(sizes, colours, strict=True):
            mine = [blocks[k] for k in groups[(eta, L)]]
            t = (np.arange(DEFAULT_BLOCKS) + 0.5) / DEFAULT_BLOCKS
            axes[0, col].plot(t, block_values(mine, top), "o-", color=colour, label=L)
            if all(rule in b["rules"] for b in mine):
                axes[1, col].plot(t, block_values(mine, "rate_early", rule), "o-", color=colour)
        axes[0, col].set_title(f"eta = {eta:g}")
        axes[0, col].set_ylabel("neighbours within R" if probe else "polarization")
        axes[1, col].set_ylabel(f"early avalanches per period ({rule})")
        axes[1, col].set_xlabel("time (fraction of the recording)")
        axes[0, col].legend(title="L", fontsize=7, ncol=2)
    return fig
