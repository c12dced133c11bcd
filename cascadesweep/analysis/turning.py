"""Turning-angle distributions of the model and the cut-off phi_c(eta) (paper Fig. 4a).

With a fixed leader the followers' turning angles stay below a noise-set edge;
a perturbed leader adds a tail of large turns beyond a cut-off ``phi_c(eta)``,
which the paper places at ``phi_c ~= 2.4 pi eta``. Here the cut-off is the
smallest turning angle at which the perturbed density exceeds the fixed-leader
density by a factor ``ratio`` (default 2) and stays above it, measured on the
runs' turning-angle histograms (``turning_hist`` of the catalogue), with a
bootstrap over runs for its uncertainty.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cascadesweep.errors import AnalysisError

__all__ = [
    "CutoffEstimate",
    "estimate_turning_cutoff",
    "merge_bins",
    "order_parameter_table",
    "turning_angle_density",
]


def merge_bins(hist: np.ndarray, factor: int) -> np.ndarray:
    """Sum groups of ``factor`` neighbouring bins along the last axis (drops a ragged end)."""
    hist = np.asarray(hist)
    if factor < 1:
        raise AnalysisError(f"merge factor must be >= 1, got {factor}")
    n = (hist.shape[-1] // factor) * factor
    return hist[..., :n].reshape(*hist.shape[:-1], n // factor, factor).sum(axis=-1)


def turning_angle_density(hist: np.ndarray, factor: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Probability density of the turning angle on [0, pi] from histogram counts.

    Parameters
    ----------
    hist
        Counts in equal bins on [0, pi] (one run, or summed over runs).
    factor
        Merge this many bins first.

    Returns
    -------
    centres, density
        Bin centres (radians) and the normalised density (integrates to 1).
    """
    counts = merge_bins(np.asarray(hist, dtype=np.float64), factor)
    total = counts.sum()
    if total <= 0:
        raise AnalysisError("turning-angle histogram is empty")
    width = np.pi / counts.shape[-1]
    centres = (np.arange(counts.shape[-1]) + 0.5) * width
    return centres, counts / (total * width)


def _cutoff(pert: np.ndarray, fixed: np.ndarray, ratio: float, min_count: int) -> float:
    """Smallest angle from which the perturbed tail stays ``ratio`` times the fixed tail.

    Tails are ``P(phi' > phi)`` (cumulative from the right): monotone and robust in
    sparse bins. Angles with fewer than ``min_count`` perturbed turns beyond them
    are not judged.
    """
    n_p, n_f = pert.sum(), fixed.sum()
    if n_p <= 0 or n_f <= 0:
        return float("nan")
    tail_counts = np.cumsum(pert[::-1])[::-1]
    tail_p = tail_counts / n_p
    tail_f = np.cumsum(fixed[::-1])[::-1] / n_f
    enough = tail_counts >= min_count
    bad = np.flatnonzero(enough & ~(tail_p > ratio * tail_f))
    first = 0 if bad.size == 0 else int(bad[-1]) + 1
    if first >= pert.shape[0] or not enough[first]:
        return float("nan")
    return float(first * np.pi / pert.shape[0])


@dataclass(frozen=True)
class CutoffEstimate:
    """The turning-angle cut-off with its bootstrap error and definition sensitivity.

    ``phi_c_sys`` is half the spread of the cut-off when the tail ratio that
    defines it is divided or multiplied by 1.5 (a systematic, not a statistical,
    uncertainty: how much the number depends on what "departure" means).
    """

    phi_c: float
    phi_c_err: float
    eta: float
    n_boot: int
    phi_c_sys: float = float("nan")

    @property
    def in_units_of_pi_eta(self) -> float:
        """phi_c / (pi eta), to compare with the paper's 2.4."""
        return self.phi_c / (np.pi * self.eta) if self.eta > 0 else float("nan")

    @property
    def err_in_units_of_pi_eta(self) -> float:
        return self.phi_c_err / (np.pi * self.eta) if self.eta > 0 else float("nan")

    @property
    def sys_in_units_of_pi_eta(self) -> float:
        return self.phi_c_sys / (np.pi * self.eta) if self.eta > 0 else float("nan")


def estimate_turning_cutoff(
    perturbed: np.ndarray,
    fixed: np.ndarray,
    eta: float,
    *,
    ratio: float = 2.0,
    min_count: int = 50,
    n_boot: int = 200,
    seed: int = 0,
) -> CutoffEstimate:
    """Cut-off phi_c where perturbed- and fixed-leader turning-angle tails separate.

    Parameters
    ----------
    perturbed, fixed
        Turning-angle histograms per run, shape ``(runs, bins)`` (equal bins on
        [0, pi]); runs are the independent units of the bootstrap.
    eta
        Noise of the runs (for :attr:`CutoffEstimate.in_units_of_pi_eta`).
    ratio
        Tail ratio that defines the departure.
    min_count
        Perturbed turns needed beyond an angle for it to be judged.
    n_boot
        Bootstrap resamples over runs (0: no error).

    Raises
    ------
    AnalysisError
        Histograms of different binning, or no departure found.
    """
    pert = np.atleast_2d(np.asarray(perturbed, dtype=np.float64))
    fix = np.atleast_2d(np.asarray(fixed, dtype=np.float64))
    if pert.shape[1] != fix.shape[1]:
        raise AnalysisError(f"histograms have {pert.shape[1]} and {fix.shape[1]} bins")
    value = _cutoff(pert.sum(0), fix.sum(0), ratio, min_count)
    if not np.isfinite(value):
        raise AnalysisError(
            f"no departure of the perturbed from the fixed-leader distribution at eta={eta:g} "
            f"(tail ratio {ratio:g} never reached with {min_count} turns beyond)"
        )
    rng = np.random.default_rng(seed)
    boots = []
    for _ in range(n_boot):
        ip = rng.integers(0, pert.shape[0], pert.shape[0])
        jf = rng.integers(0, fix.shape[0], fix.shape[0])
        boots.append(_cutoff(pert[ip].sum(0), fix[jf].sum(0), ratio, min_count))
    finite = np.asarray([b for b in boots if np.isfinite(b)])
    err = float(np.std(finite, ddof=1)) if finite.size > 1 else float("nan")
    # Bin width is a floor on the resolution.
    err = float(np.hypot(err if np.isfinite(err) else 0.0, np.pi / pert.shape[1] / np.sqrt(12)))
    lo = _cutoff(pert.sum(0), fix.sum(0), ratio / 1.5, min_count)
    hi = _cutoff(pert.sum(0), fix.sum(0), ratio * 1.5, min_count)
    sys = 0.5 * abs(hi - lo) if np.isfinite(lo) and np.isfinite(hi) else float("nan")
    return CutoffEstimate(phi_c=value, phi_c_err=err, eta=eta, n_boot=n_boot, phi_c_sys=sys)


def order_parameter_table(
    variant: np.ndarray, L: np.ndarray, eta: np.ndarray, polarization: np.ndarray
) -> list[dict[str, float | str | int]]:
    """Mean polarization and its standard error over runs per (variant, L, eta) (paper SF2)."""
    variant = np.asarray(variant).astype(str)
    L = np.asarray(L)
    eta = np.asarray(eta, dtype=np.float64)
    pol = np.asarray(polarization, dtype=np.float64)
    rows: list[dict[str, float | str | int]] = []
    for v in sorted(set(variant.tolist())):
        for size in sorted(set(L[variant == v].tolist())):
            for e in sorted(set(eta[(variant == v) & (L == size)].tolist())):
                sel = (variant == v) & (L == size) & (eta == e)
                x = pol[sel]
                sem = float(x.std(ddof=1) / np.sqrt(x.size)) if x.size > 1 else float("nan")
                rows.append(
                    {
                        "variant": v,
                        "L": int(size),
                        "eta": float(e),
                        "phi": float(x.mean()),
                        "phi_err": sem,
                        "n_runs": int(x.size),
                    }
                )
    return rows
