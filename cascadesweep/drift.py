"""The drift test of a series of block values: is a recording a steady state?

A straight line is fitted to a quantity's block values; the change from the
first to the last block, ``delta``, is given in units of its standard error
from the residual scatter of the blocks (``z``). Blocks much longer than the
series' correlation time are close to independent, so the residual scatter is
an honest error. A quantity *drifts* when ``|z| > Z_DRIFT`` and ``|delta|``
exceeds ``REL_DRIFT`` of its mean (a 1% change in a huge sample is
significant and irrelevant). Used by the run's warm-up
(:mod:`cascadesweep.model`) and the block statistics
(:mod:`cascadesweep.analysis.stationarity`); NumPy only.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

__all__ = ["REL_DRIFT", "Z_DRIFT", "Drift", "drift"]

Z_DRIFT = 3.0
REL_DRIFT = 0.05


class Drift(NamedTuple):
    """The fitted change of a block series from its first to its last block."""

    delta: float  # fitted last-block minus first-block value
    err: float  # its standard error (residual scatter of the blocks)
    mean: float  # mean of the block values

    @property
    def z(self) -> float:
        """``delta / err`` (0 when both are 0; inf when only the error is)."""
        if self.err > 0:
            return self.delta / self.err
        return 0.0 if self.delta == 0 else math.copysign(math.inf, self.delta)

    @property
    def relative(self) -> float:
        return self.delta / self.mean if self.mean else math.nan

    @property
    def drifts(self) -> bool:
        """``|z| > Z_DRIFT`` and ``|delta| > REL_DRIFT |mean|``."""
        return (
            math.isfinite(self.delta)
            and abs(self.z) > Z_DRIFT
            and abs(self.delta) > REL_DRIFT * abs(self.mean)
        )


def drift(values: Sequence[float] | np.ndarray) -> Drift:
    """Least-squares line through the block values; NaN blocks left out.

    Fewer than three finite blocks give NaN (no residual, no error).
    """
    y = np.asarray(values, np.float64)
    x = np.arange(y.shape[0], dtype=np.float64)
    ok = np.isfinite(y)
    if ok.sum() < 3:
        return Drift(math.nan, math.nan, float(np.nanmean(y)) if ok.any() else math.nan)
    x, y = x[ok], y[ok]
    span = float(np.asarray(values).shape[0] - 1)
    xc = x - x.mean()
    sxx = float(xc @ xc)
    slope = float(xc @ (y - y.mean())) / sxx
    resid = y - y.mean() - slope * xc
    sigma2 = float(resid @ resid) / (y.shape[0] - 2)
    return Drift(slope * span, math.sqrt(sigma2 / sxx) * span, float(y.mean()))
