"""Leadership probability of tracked individuals and its null model (paper, "Effective leadership").

For a threshold ``phi_th`` and the avalanches longer than ``min_duration``
frames (the paper: "duration larger than 5 frames"), the *leadership
probability* of individual ``i`` is

    chi_i = (avalanches in which i is active in the first frame)
            / (avalanches in which i is active in any frame).

Null model (individuals turning independently, ``q_i`` per frame): inside an
avalanche each frame is active, so individual ``i`` is active in it with
probability ``r_i = q_i / Q`` (``Q = 1 - prod_j (1 - q_j)``), independently
from frame to frame. Given that ``i`` takes part in an avalanche of duration
``t``, it leads it with probability

    p(t) = r_i / (1 - (1 - r_i)^t),

and the number of avalanches it leads among the ``N_a`` it takes part in is
Poisson-binomial with probabilities ``p(t_alpha)``. This module computes that
distribution exactly (:func:`poisson_binomial_pmf`), not only its mean and
variance, and from it the null mean of ``chi_i`` and its central interval
(99% by default). The paper writes ``p = q / (1 - (1 - q)^t)``, the limit of
the above when ``Q -> 1`` (many individuals); ``form="paper"`` uses it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import xarray as xr
from scipy.signal import convolve
from scipy.stats import binom

from cascadesweep.analysis.nullmodel import null_activity_probability, turn_probabilities
from cascadesweep.choices import NullForm, parse_choice
from cascadesweep.errors import InputError
from cascadesweep.kernels.poisson_binomial import poisson_binomial_dp

__all__ = [
    "FDR_ALTERNATIVES",
    "analyse_leadership",
    "avalanche_membership",
    "benjamini_hochberg",
    "benjamini_hochberg_adjusted",
    "fdr_flags",
    "leadership_null",
    "leadership_probability",
    "poisson_binomial_pmf",
]


def avalanche_membership(
    active: np.ndarray, start: np.ndarray, duration: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Initiators and participants of avalanches, vectorised.

    Parameters
    ----------
    active
        ``(T, N)`` boolean, individual active (``phi > phi_th``) in a frame.
    start, duration
        Each avalanche's first frame and duration, ``(n,)``.

    Returns
    -------
    initiators, participants
        ``(n, N)`` boolean: active in the first frame / in any frame.
    """
    active = np.asarray(active, dtype=bool)
    start = np.asarray(start, dtype=np.int64)
    stop = start + np.asarray(duration, dtype=np.int64)
    if start.size and (start.min() < 0 or stop.max() > active.shape[0]):
        raise InputError("avalanche frames fall outside the activity array")
    cum = np.zeros((active.shape[0] + 1, active.shape[1]), dtype=np.int32)
    np.cumsum(active, axis=0, out=cum[1:])
    participants = (cum[stop] - cum[start]) > 0
    initiators = active[start]
    return initiators, participants


def leadership_probability(
    initiators: np.ndarray,
    participants: np.ndarray,
    duration: np.ndarray,
    min_duration: int = 5,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``chi_i`` over the avalanches longer than ``min_duration`` frames.

    Returns
    -------
    chi, n_led, n_participated
        Per individual; ``chi`` is NaN where the individual took part in none.
    """
    long = np.asarray(duration) > min_duration
    n_led = initiators[long].sum(axis=0).astype(np.int64)
    n_part = participants[long].sum(axis=0).astype(np.int64)
    with np.errstate(divide="ignore", invalid="ignore"):
        chi = np.where(n_part > 0, n_led / np.maximum(n_part, 1), np.nan)
    return chi, n_led, n_part


_DP_LIMIT = 3000  # trials; above, binomials of the distinct probabilities are FFT-convolved


def poisson_binomial_pmf(p: np.ndarray, counts: np.ndarray | None = None) -> np.ndarray:
    """Exact distribution of a sum of independent Bernoulli trials.

    Parameters
    ----------
    p
        Success probabilities.
    counts
        Optional multiplicity of each probability.

    Returns
    -------
    pmf
        ``P(L = l)`` for ``l = 0..n`` (``n`` trials in all), summing to 1.

    Notes
    -----
    Up to a few thousand trials, a dynamic programme adds one trial at a
    time (exact up to round-off, O(n^2),
    :func:`cascadesweep.kernels.poisson_binomial.poisson_binomial_dp`); beyond, trials sharing a
    probability are combined into binomials that are convolved pairwise
    (FFT), O(n log^2 n), with negative round-off clipped.
    """
    p = np.asarray(p, dtype=np.float64).ravel()
    if counts is None:
        values, counts = np.unique(p, return_counts=True)
    else:
        values, counts = p, np.asarray(counts, dtype=np.int64).ravel()
        if counts.shape != values.shape:
            raise InputError(f"counts has shape {counts.shape}, p has {values.shape}")
    if np.any((values < 0) | (values > 1)) or not np.isfinite(values).all():
        raise InputError("probabilities must lie in [0, 1]")
    n = int(counts.sum())
    if n <= _DP_LIMIT:
        out = np.empty(n + 1)
        poisson_binomial_dp(values, counts.astype(np.int64), out)
        return out
    factors = [binom.pmf(np.arange(c + 1), c, v) for v, c in zip(values, counts, strict=True)]
    while len(factors) > 1:
        merged = [
            np.clip(convolve(factors[j], factors[j + 1]), 0.0, None)
            for j in range(0, len(factors) - 1, 2)
        ]
        if len(factors) % 2:
            merged.append(factors[-1])
        factors = merged
    pmf = factors[0]
    return pmf / pmf.sum()


def leadership_null(
    durations: np.ndarray, r: float, level: float = 0.99, form: str = "exact"
) -> tuple[float, float, float, np.ndarray]:
    """Null distribution of ``chi`` for one individual.

    Parameters
    ----------
    durations
        Durations of the avalanches it takes part in (already restricted to
        the long ones).
    r
        Its per-frame activity probability inside an avalanche: ``q_i / Q``
        (``form="exact"``) or ``q_i`` (``form="paper"``); the caller picks.
    level
        Coverage of the central interval.
    form
        Only used in messages; the probability is ``r / (1 - (1-r)^t)``.

    Returns
    -------
    mean, low, high, pmf
        Null mean of ``chi``, the interval ``[low, high]`` of ``chi`` holding
        at least ``level`` of the null probability (smallest ``l`` with
        ``CDF >= (1-level)/2`` and smallest with ``CDF >= (1+level)/2``,
        divided by ``N_a``), and the pmf of the number led.
    """
    t = np.asarray(durations, dtype=np.int64)
    n = t.size
    if n == 0:
        return float("nan"), float("nan"), float("nan"), np.ones(1)
    if not 0.0 < r <= 1.0:
        raise InputError(f"activity probability ({form}) must lie in (0, 1], got {r}")
    ts, counts = np.unique(t, return_counts=True)
    p = r / -np.expm1(ts * np.log1p(-r)) if r < 1.0 else np.ones(ts.size)
    p = np.clip(p, 0.0, 1.0)
    pmf = poisson_binomial_pmf(p, counts)
    cdf = np.cumsum(pmf)
    alpha = 1.0 - level
    lo = int(np.searchsorted(cdf, alpha / 2.0 - 1e-12))
    hi = int(np.searchsorted(cdf, 1.0 - alpha / 2.0 - 1e-12))
    mean = float(np.sum(p * counts) / n)
    return mean, lo / n, min(hi, n) / n, pmf


def _check_rate(q: object) -> float:
    if isinstance(q, bool) or not isinstance(q, float | int) or not 0.0 < float(q) < 1.0:
        raise InputError(f"fdr: the false discovery rate must lie in (0, 1), got {q!r}")
    return float(q)


def benjamini_hochberg_adjusted(p_values: np.ndarray) -> np.ndarray:
    """Benjamini-Hochberg adjusted p-values: the smallest FDR at which each is rejected.

    With the ``m`` finite p-values sorted, ``p_adj(i) = min_{j >= i} min(1, m p_(j) / j)``;
    NaN (an untested hypothesis) stays NaN and is not counted in ``m``.
    """
    p = np.asarray(p_values, dtype=np.float64)
    flat = p.ravel()
    out = np.full(flat.shape, np.nan)
    finite = np.flatnonzero(np.isfinite(flat))
    m = finite.size
    if m:
        order = finite[np.argsort(flat[finite], kind="stable")]
        scaled = flat[order] * m / np.arange(1, m + 1)
        out[order] = np.minimum(np.minimum.accumulate(scaled[::-1])[::-1], 1.0)
    return out.reshape(p.shape)


def benjamini_hochberg(p_values: np.ndarray, q: float) -> np.ndarray:
    """Benjamini-Hochberg step-up procedure at false discovery rate ``q``.

    Parameters
    ----------
    p_values
        p-values of any shape; NaN marks an untested hypothesis (not counted
        among the ``m`` tests, never rejected).
    q
        Target false discovery rate, in (0, 1).

    Returns
    -------
    reject
        Boolean array of the same shape: with the ``m`` finite p-values sorted,
        ``p_(1) <= ... <= p_(m)``, the hypotheses ``1..k`` are rejected for the
        largest ``k`` with ``p_(k) <= k q / m``.

    Notes
    -----
    Controls the expected fraction of false rejections among all rejections
    at ``q m_0 / m <= q`` for independent or positively dependent
    (PRDS) tests (Benjamini and Hochberg 1995; Benjamini and Yekutieli 2001).
    When every hypothesis is true, that is also the probability of at least
    one rejection.
    """
    rate = _check_rate(q)
    adjusted = benjamini_hochberg_adjusted(p_values)
    with np.errstate(invalid="ignore"):
        return np.asarray(adjusted <= rate, dtype=bool) & np.isfinite(adjusted)


#: p-value variables of :func:`analyse_leadership` per alternative.
FDR_ALTERNATIVES = {"two-sided": "p_value", "greater": "p_value_high", "less": "p_value_low"}


def fdr_flags(leadership: xr.Dataset, q: float, alternative: str = "two-sided") -> xr.DataArray:
    """Which ``(threshold, individual)`` chi values differ from the null, at FDR ``q``.

    The Benjamini-Hochberg procedure (:func:`benjamini_hochberg`) runs over
    every threshold and individual with a p-value at once: one family, so
    ``q`` bounds the expected fraction of false flags among all of them.

    Parameters
    ----------
    leadership
        The output of :func:`analyse_leadership`.
    q
        False discovery rate.
    alternative
        ``"two-sided"`` (chi unusually high or low, ``p_value``),
        ``"greater"`` (effective leaders: chi above the null, ``p_value_high``)
        or ``"less"`` (``p_value_low``).

    Returns
    -------
    xarray.DataArray
        Boolean on (``threshold``, ``individual``); an individual is flagged
        when any of its thresholds is (``flags.any("threshold")``).
    """
    if alternative not in FDR_ALTERNATIVES:
        raise InputError(
            f"alternative must be one of {sorted(FDR_ALTERNATIVES)}, got {alternative!r}"
        )
    p = leadership[FDR_ALTERNATIVES[alternative]]
    out = xr.DataArray(benjamini_hochberg(p.values, q), coords=p.coords, dims=p.dims)
    out.attrs = {"fdr": float(q), "alternative": alternative}
    return out


def analyse_leadership(
    phi: np.ndarray,
    thresholds: np.ndarray,
    starts: Sequence[np.ndarray],
    durations: Sequence[np.ndarray],
    *,
    min_duration: int = 5,
    level: float = 0.99,
    form: NullForm | str = NullForm.EXACT,
    membership: Sequence[tuple[np.ndarray, np.ndarray]] | None = None,
    fdr: float | None = None,
) -> xr.Dataset:
    """``chi_i`` with its null mean and interval, for every threshold.

    Parameters
    ----------
    phi
        ``(T, N)`` turning angles.
    thresholds
        ``(K,)`` thresholds (radians).
    starts, durations
        Per threshold, the avalanches' first frames and durations.
    min_duration
        Only avalanches strictly longer than this count (paper: 5).
    level
        Coverage of the null interval (paper: 0.99).
    form
        ``"exact"`` (``r_i = q_i / Q``) or ``"paper"`` (``r_i = q_i``).
    membership
        Optional precomputed :func:`avalanche_membership` per threshold.
    fdr
        If given, also flag chi values at this false discovery rate across
        every threshold and individual (:func:`fdr_flags`, two-sided).

    Returns
    -------
    Dataset on (``threshold``, ``individual``): ``chi``, ``n_led``,
    ``n_participated``, ``chi_null_mean``, ``chi_null_low``,
    ``chi_null_high``, ``outside`` (chi outside the interval),
    ``p_value`` (two-sided, from the exact null), ``p_value_high`` and
    ``p_value_low`` (one-sided: leading as many avalanches or more / or
    fewer) and, with ``fdr``, ``fdr_flag``; ``n_long_avalanches`` on
    ``threshold``.
    """
    form = parse_choice(NullForm, form, "form")
    if not 0.0 < level < 1.0:
        raise InputError(f"level must lie in (0, 1), got {level}")
    if min_duration < 0:
        raise InputError(f"min_duration must be >= 0, got {min_duration}")
    if fdr is not None:
        _check_rate(fdr)
    phi = np.asarray(phi, dtype=np.float64)
    thr = np.asarray(thresholds, dtype=np.float64)
    k_n, n_ind = thr.size, phi.shape[1]
    q = turn_probabilities(phi, thr)
    Q = null_activity_probability(q)
    shape = (k_n, n_ind)
    chi = np.full(shape, np.nan)
    n_led = np.zeros(shape, np.int64)
    n_part = np.zeros(shape, np.int64)
    mean, low, high, pval, p_high, p_low = (np.full(shape, np.nan) for _ in range(6))
    n_long = np.zeros(k_n, np.int64)
    for k in range(k_n):
        dur = np.asarray(durations[k], np.int64)
        if membership is not None:
            init, part = membership[k]
        else:
            init, part = avalanche_membership(phi > thr[k], starts[k], dur)
        chi[k], n_led[k], n_part[k] = leadership_probability(init, part, dur, min_duration)
        long = dur > min_duration
        n_long[k] = int(long.sum())
        part_long = part[long]
        for i in range(n_ind):
            if n_part[k, i] == 0 or q[k, i] <= 0:
                continue
            r = q[k, i] / Q[k] if form is NullForm.EXACT else q[k, i]
            m, lo, hi, pmf = leadership_null(dur[long][part_long[:, i]], min(r, 1.0), level, form)
            mean[k, i], low[k, i], high[k, i] = m, lo, hi
            cdf = np.cumsum(pmf)
            led = n_led[k, i]
            left = cdf[led]
            right = 1.0 - (cdf[led - 1] if led > 0 else 0.0)
            pval[k, i] = min(1.0, 2.0 * min(left, right))
            p_low[k, i] = min(1.0, left)
            p_high[k, i] = min(1.0, max(right, 0.0))
    outside = (chi < low) | (chi > high)
    out = xr.Dataset(
        {
            "chi": (("threshold", "individual"), chi),
            "n_led": (("threshold", "individual"), n_led),
            "n_participated": (("threshold", "individual"), n_part),
            "chi_null_mean": (("threshold", "individual"), mean),
            "chi_null_low": (("threshold", "individual"), low),
            "chi_null_high": (("threshold", "individual"), high),
            "outside": (("threshold", "individual"), outside),
            "p_value": (("threshold", "individual"), pval),
            "p_value_high": (("threshold", "individual"), p_high),
            "p_value_low": (("threshold", "individual"), p_low),
            "n_long_avalanches": ("threshold", n_long),
        },
        coords={"threshold": thr, "individual": np.arange(n_ind)},
        attrs={"min_duration": int(min_duration), "level": float(level), "form": str(form)},
    )
    if fdr is not None:
        out["fdr_flag"] = fdr_flags(out, fdr)
        out.attrs["fdr"] = float(fdr)
    return out
