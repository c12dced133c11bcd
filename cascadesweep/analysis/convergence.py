"""Convergence of the finite-size exponents with the range of system sizes.

One number per exponent hides how it depends on the sizes fitted. For a cell
(one eta, rule and selection), :func:`exponent_convergence` refits the moment
analysis of sizes (``D``, ``tau_s``) and durations (``z``, ``tau_t``) on
windows of system sizes: the smallest size rising with the largest fixed
(``kind="L_min"``), and the largest size rising with the smallest fixed
(``kind="L_max"``), each window holding at least ``min_sizes`` sizes. Every
point carries its statistical and systematic errors
(:func:`cascadesweep.analysis.moments.fit_moment_scaling`). A drift with
``L_min`` is a correction to scaling at small sizes; a drift with ``L_max``
says where the exponents are heading as ``L`` grows.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from cascadesweep.analysis.distributions import bootstrap_weights
from cascadesweep.analysis.moments import DEFAULT_Q, MomentFit, fit_moment_scaling, fit_moment_sums
from cascadesweep.analysis.run_stats import RunStats
from cascadesweep.choices import Quantity
from cascadesweep.errors import CascadesweepError

__all__ = ["ConvergencePoint", "exponent_convergence", "exponent_convergence_stats"]

EXPONENTS = ("D", "tau_s", "z", "tau_t")


@dataclass(frozen=True)
class ConvergencePoint:
    """The exponents fitted on one window of system sizes."""

    kind: str  # "L_min" (smallest size varies) or "L_max" (largest size varies)
    L_min: float
    L_max: float
    n_sizes: int
    values: dict[str, float]  # exponent -> value, and <name>_err, <name>_sys
    problems: str = ""

    def row(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "L_min": self.L_min,
            "L_max": self.L_max,
            "n_sizes": self.n_sizes,
            **self.values,
            "problems": self.problems,
        }


#: Fits one quantity on the runs of a window: (quantity, run mask, weights) -> result.
WindowFit = Callable[[Quantity, np.ndarray, np.ndarray], Any]


def exponent_convergence(
    size: np.ndarray,
    duration: np.ndarray,
    L: np.ndarray,
    runs: np.ndarray,
    *,
    min_sizes: int = 3,
    n_boot: int = 100,
    seed: int = 0,
) -> list[ConvergencePoint]:
    """The moment-analysis exponents on rising windows of system sizes (module docstring).

    Parameters
    ----------
    size, duration, L, runs
        Per avalanche of one cell: size, duration, system size, run label.
    min_sizes
        Fewest sizes in a window.
    n_boot, seed
        Bootstrap replicates and seed of each fit.

    Returns
    -------
    list of ConvergencePoint
        ``L_min`` windows first (ascending smallest size), then ``L_max``
        windows (ascending largest size). A window whose fit fails keeps NaN
        values and the reason in ``problems``.
    """
    data = {"size": np.asarray(size), "duration": np.asarray(duration)}
    Lv = np.asarray(L, dtype=np.float64)
    runs = np.asarray(runs)
    _, first, inverse = np.unique(runs, return_index=True, return_inverse=True)

    def fit(quantity: Quantity, keep_runs: np.ndarray, weights: np.ndarray) -> Any:
        keep = keep_runs[inverse]
        return fit_moment_scaling(
            data[quantity][keep], Lv[keep], runs[keep], weights=weights, quantity=quantity
        )

    return _convergence(Lv[first], fit, min_sizes, n_boot, seed)


def exponent_convergence_stats(
    stats: Sequence[RunStats], *, min_sizes: int = 3, n_boot: int = 100, seed: int = 0
) -> list[ConvergencePoint]:
    """:func:`exponent_convergence` from per-run statistics (one cell's runs, any order).

    The same bootstrap weights and power sums as the avalanche path, so the
    same points (:mod:`cascadesweep.analysis.run_stats`).
    """
    runs = sorted((st for st in stats if st.n > 0), key=lambda st: st.key)
    run_L = np.array([st.L for st in runs], np.float64)
    counts = np.array([st.n for st in runs], np.float64)

    def fit(quantity: Quantity, keep: np.ndarray, weights: np.ndarray) -> Any:
        q = [getattr(st, quantity) for st, k in zip(runs, keep, strict=True) if k]
        return fit_moment_sums(
            np.array([x.sums(DEFAULT_Q) for x in q]),
            np.array([x.sums(2.0 * DEFAULT_Q) for x in q]),
            counts[keep],
            run_L[keep],
            MomentFit(quantity=quantity),
            weights=weights,
        )

    return _convergence(run_L, fit, min_sizes, n_boot, seed)


def _convergence(
    run_L: np.ndarray, fit: WindowFit, min_sizes: int, n_boot: int, seed: int
) -> list[ConvergencePoint]:
    """The windows of sizes, each fitted by ``fit`` (runs in label order, ``run_L`` each)."""
    Ls = np.unique(run_L)
    windows: list[tuple[str, float, float]] = []
    for i in range(Ls.size - min_sizes + 1):
        windows.append(("L_min", float(Ls[i]), float(Ls[-1])))
    for j in range(min_sizes - 1, Ls.size):
        windows.append(("L_max", float(Ls[0]), float(Ls[j])))
    out = []
    for kind, lo, hi in windows:
        keep = (run_L >= lo) & (run_L <= hi)
        values: dict[str, float] = {}
        problems: list[str] = []
        weights = bootstrap_weights(run_L[keep], n_boot, np.random.default_rng(seed))
        for quantity in Quantity:
            try:
                res = fit(quantity, keep, weights)
            except CascadesweepError as exc:
                problems.append(f"{quantity}: {exc}")
                names = ("D", "tau_s") if quantity == "size" else ("z", "tau_t")
                for name in names:
                    values.update({name: np.nan, f"{name}_err": np.nan, f"{name}_sys": np.nan})
                continue
            summary = res.summary()
            for name in res.names:
                values[name] = float(summary[name])
                values[f"{name}_err"] = float(summary[f"{name}_err"])
                values[f"{name}_sys"] = float(summary[f"{name}_sys"])
            problems.extend(f"{quantity}: {p.code}" for p in res.problems)
        n_sizes = int(np.unique(run_L[keep]).size)
        out.append(ConvergencePoint(kind, lo, hi, n_sizes, values, "; ".join(problems)))
    return out


def convergence_rows(points: Sequence[ConvergencePoint]) -> list[dict[str, Any]]:
    """The points as table rows."""
    return [p.row() for p in points]
