"""Null models of avalanches in tracked data (paper, Methods: "A null model of fish avalanches").

Two null models, to put beside the data:

* **randomised**: :func:`randomise_turning_angles` shuffles each individual's
  sequence of turning angles in time (only among the frames where it has
  one, so its gaps stay where they were). Correlations between individuals
  and in time are destroyed; each individual's P(phi) is kept.
* **analytic**: individuals turn independently, individual ``i`` above the
  threshold with probability ``q_i`` per frame. A frame is active with
  probability ``Q = 1 - prod_i (1 - q_i)``, so durations are geometric,
  ``P_0(t) = (1 - Q) Q^(t-1)`` (mean ``1 / (1 - Q)``); the mean number active
  in an active frame is ``sum_i q_i / Q``, so ``<s>_t = t sum_i q_i / Q``; and
  the size distribution decays as ``exp(-s / s_c)`` with
  ``s_c = sum_i q_i / (Q ln(1/Q))``. With equal ``q_i = q`` these are the
  paper's ``<s>_t = N q t / Q`` and ``s_c = N q / (Q ln(1/Q))``.
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from cascadesweep.errors import InputError

__all__ = [
    "analytic_null_model",
    "null_activity_probability",
    "null_duration_ccdf",
    "null_duration_pmf",
    "null_mean_size",
    "null_size_ccdf",
    "null_size_cutoff",
    "randomise_turning_angles",
    "turn_probabilities",
]


def randomise_turning_angles(phi: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Shuffle each individual's turning angles in time (the randomised null).

    Parameters
    ----------
    phi
        ``(T, N)`` turning angles, NaN where undefined.
    rng
        Random generator (seed it for reproducible nulls).

    Returns
    -------
    A new ``(T, N)`` array: column ``i`` holds a random permutation of
    column ``i``'s finite values, placed on its finite positions; NaNs stay put.
    """
    phi = np.asarray(phi, dtype=np.float64)
    if phi.ndim != 2:
        raise InputError(f"phi must be 2-D (frames, individuals), got shape {phi.shape}")
    out = phi.copy()
    for i in range(phi.shape[1]):
        ok = np.flatnonzero(np.isfinite(phi[:, i]))
        out[ok, i] = phi[ok[rng.permutation(ok.size)], i]
    return out


def turn_probabilities(phi: np.ndarray, thresholds: np.ndarray, per: str = "frame") -> np.ndarray:
    """``q_i(phi_th)``: probability that individual ``i`` is active in a frame.

    Parameters
    ----------
    phi
        ``(T, N)`` turning angles, NaN where undefined.
    thresholds
        ``(K,)`` thresholds.
    per
        ``"frame"`` (default): active frames over all ``T`` frames, since the
        detector counts an undefined turning angle as inactive; ``"valid"``:
        over the individual's frames with a turning angle.

    Returns ``(K, N)``; an individual without valid frames has ``q = 0``.
    """
    if per not in ("frame", "valid"):
        raise InputError(f"per must be 'frame' or 'valid', got {per!r}")
    phi = np.asarray(phi, dtype=np.float64)
    thr = np.asarray(thresholds, dtype=np.float64)
    n_valid = np.isfinite(phi).sum(axis=0)
    q = np.zeros((thr.size, phi.shape[1]))
    for i in range(phi.shape[1]):
        col = np.sort(phi[np.isfinite(phi[:, i]), i])
        above = col.size - np.searchsorted(col, thr, side="right")
        denom = phi.shape[0] if per == "frame" else n_valid[i]
        q[:, i] = above / max(denom, 1)
    return q


def null_activity_probability(q: np.ndarray) -> np.ndarray:
    """``Q = 1 - prod_i (1 - q_i)`` along the last axis."""
    q = np.asarray(q, dtype=np.float64)
    return 1.0 - np.exp(np.sum(np.log1p(-np.clip(q, 0.0, 1.0 - 1e-300)), axis=-1))


def null_duration_pmf(t: np.ndarray, Q: float) -> np.ndarray:
    """``P_0(t) = (1 - Q) Q^(t - 1)``, t = 1, 2, ..."""
    t = np.asarray(t, dtype=np.float64)
    return np.where(t >= 1, (1.0 - Q) * Q ** (t - 1.0), 0.0)


def null_duration_ccdf(t: np.ndarray, Q: float) -> np.ndarray:
    """``P_0(T >= t) = Q^(t - 1)`` for t >= 1."""
    t = np.asarray(t, dtype=np.float64)
    return np.where(t >= 1, Q ** np.maximum(t - 1.0, 0.0), 1.0)


def null_mean_size(t: np.ndarray, q: np.ndarray) -> np.ndarray:
    """``<s>_t = t sum_i q_i / Q`` (``N q t / Q`` for equal ``q``)."""
    q = np.asarray(q, dtype=np.float64)
    return np.asarray(t, np.float64) * q.sum() / null_activity_probability(q)


def null_size_cutoff(q: np.ndarray) -> float:
    """``s_c = sum_i q_i / (Q ln(1/Q))``, the size scale of the exponential null."""
    q = np.asarray(q, dtype=np.float64)
    Q = float(null_activity_probability(q))
    if not 0.0 < Q < 1.0:
        return float("nan")
    return float(q.sum() / (Q * np.log(1.0 / Q)))


def null_size_ccdf(s: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Approximate size ccdf of the null, ``exp(-(s - 1) / s_c)`` (paper's exponential form)."""
    sc = null_size_cutoff(q)
    s = np.asarray(s, dtype=np.float64)
    return np.exp(-np.maximum(s - 1.0, 0.0) / sc)


def analytic_null_model(phi: np.ndarray, thresholds: np.ndarray) -> xr.Dataset:
    """The analytic null model's parameters per threshold.

    Returns a Dataset on ``threshold`` with ``q_mean`` (mean over
    individuals), ``Q``, ``mean_duration`` ``1/(1-Q)``, ``mean_active``
    ``sum q / Q`` (the slope of ``<s>_t``) and ``size_cutoff`` ``s_c``, and
    ``q`` on (``threshold``, ``individual``).
    """
    thr = np.asarray(thresholds, dtype=np.float64)
    q = turn_probabilities(phi, thr)
    Q = null_activity_probability(q)
    with np.errstate(divide="ignore", invalid="ignore"):
        mean_active = np.where(Q > 0, q.sum(axis=1) / Q, np.nan)
        mean_duration = np.where(Q < 1, 1.0 / (1.0 - Q), np.inf)
    cutoff = np.array([null_size_cutoff(q[k]) for k in range(thr.size)])
    return xr.Dataset(
        {
            "q": (("threshold", "individual"), q),
            "q_mean": ("threshold", q.mean(axis=1)),
            "Q": ("threshold", Q),
            "mean_duration": ("threshold", mean_duration),
            "mean_active": ("threshold", mean_active),
            "size_cutoff": ("threshold", cutoff),
        },
        coords={"threshold": thr, "individual": np.arange(q.shape[1])},
    )
