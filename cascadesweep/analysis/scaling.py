"""Average size at fixed duration, ``<s>(t) ~ t**m``, and the scaling relations.

If ``P(s) ~ s**-tau_s`` and ``P(t) ~ t**-tau_t`` with ``s ~ t**m`` for the
avalanches below the cut-offs, then ``m = (tau_t - 1) / (tau_s - 1)``
(paper Eq. for ``bar s_t``), and the cut-offs ``s_c ~ L**D``, ``t_c ~ L**z``
give ``m = D / z``. :func:`fit_average_size` measures ``m``;
:func:`check_scaling_relations` compares it with both predictions as z-scores.

Errors are bootstrap standard deviations over runs. When the moment analyses
and the ``<s>(t)`` fit share their bootstrap weights (pass the same
``weights``), the z-scores use the replicate-wise differences, which keeps
the correlations between the estimates (they come from the same avalanches);
otherwise errors are combined in quadrature.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cascadesweep.analysis.distributions import as_runs, as_samples, bootstrap_weights
from cascadesweep.analysis.moments import MomentScalingResult
from cascadesweep.analysis.problems import Problem, ProblemCode, is_reliable
from cascadesweep.errors import AnalysisError, InputError

__all__ = [
    "AverageSizeResult",
    "ScalingRelations",
    "check_scaling_relations",
    "duration_bin_edges",
    "fit_average_size",
    "fit_binned_average_size",
]


@dataclass
class AverageSizeResult:
    """Result of :func:`fit_average_size`.

    Attributes
    ----------
    t, s_mean, s_err, count
        Per duration bin: mean duration, mean size, its standard error, avalanches.
    used
        Bins inside the fit range.
    t_range
        ``(t_min, t_max)`` of the fit.
    m, m_err, amplitude
        ``<s>(t) = amplitude * t**m`` and the bootstrap error of ``m`` (statistical).
    m_sys, sensitivity
        The systematic error of ``m``: its largest change over the refits
        (``t_min`` halved and doubled, ``t_max`` halved, and with ``control``
        given, the smallest and the largest system size left out); the refits.
    reliable, problems
        False when a problem of severity ``unreliable`` was found; every
        :class:`~cascadesweep.analysis.problems.Problem` found.
    replicates
        Bootstrap replicates of ``m``.
    """

    t: np.ndarray
    s_mean: np.ndarray
    s_err: np.ndarray
    count: np.ndarray
    used: np.ndarray
    t_range: tuple[float, float]
    m: float
    m_err: float
    amplitude: float
    m_sys: float = float("nan")
    sensitivity: list[dict[str, Any]] = field(default_factory=list)
    reliable: bool = True
    problems: list[Problem] = field(default_factory=list)
    replicates: np.ndarray = field(default_factory=lambda: np.zeros(0))


def _bin_edges(t_max: float, bins_per_decade: int) -> np.ndarray:
    edges = np.unique(
        np.floor(
            np.geomspace(
                1.0, t_max + 1.0, 2 + int(np.ceil(bins_per_decade * np.log10(t_max + 1.0)))
            )
        )
        + 0.5
    )
    return np.concatenate([[0.5], edges[edges > 0.5]])


def _wls(x: np.ndarray, y: np.ndarray, w: np.ndarray) -> tuple[float, float]:
    sw = w.sum()
    xm, ym = (w * x).sum() / sw, (w * y).sum() / sw
    slope = (w * (x - xm) * (y - ym)).sum() / (w * (x - xm) ** 2).sum()
    return float(slope), float(ym - slope * xm)


def fit_average_size(
    size: np.ndarray,
    duration: np.ndarray,
    runs: np.ndarray | None = None,
    *,
    t_min: float = 2.0,
    t_max: float | None = None,
    bins_per_decade: int = 10,
    min_count: int = 20,
    n_boot: int = 200,
    seed: int | None = 0,
    weights: np.ndarray | None = None,
    control: np.ndarray | None = None,
    sensitivity: bool = True,
) -> AverageSizeResult:
    """Fit ``<s>(t) ~ t**m`` over log-binned durations, with a bootstrap error over runs.

    Parameters
    ----------
    size, duration
        Per avalanche (same length).
    runs
        Run label per avalanche (None: avalanches independent).
    t_min, t_max
        Fit range in duration. ``t_max`` None: the last bin holding at least
        ``min_count`` avalanches.
    bins_per_decade
        Log bins of duration (small durations get one bin each).
    min_count
        Fewest avalanches in a bin used in the fit.
    n_boot, seed, weights
        Bootstrap replicates and seed, or precomputed weights ``(B, R)`` over
        the sorted unique run labels (shared with the moment analyses).
    control
        System size of each avalanche (for the refits without the smallest and
        the largest size); None: no such refits.
    sensitivity
        Make the refits behind the systematic error ``m_sys``.

    Notes
    -----
    The fit is a weighted least-squares line through ``log <s>`` against
    ``log <t>`` per bin, weighted by the inverse variance of ``log <s>``; the
    error is the bootstrap standard deviation of the slope.
    """
    s = as_samples(size, "size")
    t = as_samples(duration, "duration")
    if s.shape != t.shape:
        raise InputError(f"size has {s.size} entries, duration {t.size}")
    if s.size == 0:
        raise AnalysisError("no avalanches for <s>(t)")
    if not t_min >= 1 or (t_max is not None and not t_max > t_min):
        raise InputError(f"need 1 <= t_min < t_max, got t_min={t_min}, t_max={t_max}")
    idx, labels = as_runs(runs, s.size)
    edges = _bin_edges(float(t.max()), bins_per_decade)
    b = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, edges.size - 2)
    n_runs, n_bins = labels.size, edges.size - 1
    key = idx * n_bins + b

    def per_run(v: np.ndarray | None) -> np.ndarray:
        out = np.bincount(key, weights=v, minlength=n_runs * n_bins)
        return out.reshape(n_runs, n_bins).astype(np.float64)

    cnt, ssum, s2sum, tsum = per_run(None), per_run(s), per_run(s * s), per_run(t)
    res = fit_binned_average_size(
        cnt,
        ssum,
        s2sum,
        tsum,
        t_min=t_min,
        t_max=t_max,
        min_count=min_count,
        n_boot=n_boot,
        seed=seed,
        weights=weights,
        sensitivity=sensitivity,
    )
    if sensitivity and control is not None:
        ctrl = np.asarray(control, dtype=np.float64).ravel()
        if ctrl.shape != s.shape:
            raise InputError(f"control has {ctrl.size} entries for {s.size} avalanches")
        sizes = np.unique(ctrl)
        if sizes.size >= 3:
            for change, drop in (("drop_smallest_L", sizes[0]), ("drop_largest_L", sizes[-1])):
                keep = ctrl != drop
                try:
                    alt_fit = fit_average_size(
                        s[keep],
                        t[keep],
                        None,
                        t_min=t_min,
                        t_max=t_max,
                        bins_per_decade=bins_per_decade,
                        min_count=min_count,
                        n_boot=2,
                        seed=seed,
                        sensitivity=False,
                    )
                except AnalysisError:
                    continue
                res.sensitivity.append(
                    {"change": change, "t_range": alt_fit.t_range, "m": alt_fit.m}
                )
        res.m_sys = float(max((abs(d["m"] - res.m) for d in res.sensitivity), default=np.nan))
    return res


def duration_bin_edges(t_max: float, bins_per_decade: int = 10) -> np.ndarray:
    """The log bins of duration of :func:`fit_average_size` for a longest duration ``t_max``.

    Small durations get one bin each; a duration ``t`` falls in bin
    ``clip(searchsorted(edges, t, "right") - 1, 0, len(edges) - 2)``.
    """
    return _bin_edges(float(t_max), bins_per_decade)


def fit_binned_average_size(
    cnt: np.ndarray,
    ssum: np.ndarray,
    s2sum: np.ndarray,
    tsum: np.ndarray,
    *,
    t_min: float = 2.0,
    t_max: float | None = None,
    min_count: int = 20,
    n_boot: int = 200,
    seed: int | None = 0,
    weights: np.ndarray | None = None,
    sensitivity: bool = True,
) -> AverageSizeResult:
    """:func:`fit_average_size` from per-run sums in the duration bins.

    Parameters
    ----------
    cnt, ssum, s2sum, tsum
        ``(R, n_bins)``: per run (rows: sorted run labels) and duration bin
        (:func:`duration_bin_edges` of the longest duration), the number of
        avalanches and the sums of ``s``, ``s**2`` and ``t``.
    t_min, t_max, min_count, n_boot, seed, weights, sensitivity
        As in :func:`fit_average_size` (no refits over system sizes here).

    Notes
    -----
    With integer sizes and durations (sums exact below 2**53) this gives
    :func:`fit_average_size`'s numbers bit for bit.
    """
    cnt, ssum, s2sum, tsum = (np.asarray(a, dtype=np.float64) for a in (cnt, ssum, s2sum, tsum))
    n_runs = cnt.shape[0]
    if not t_min >= 1 or (t_max is not None and not t_max > t_min):
        raise InputError(f"need 1 <= t_min < t_max, got t_min={t_min}, t_max={t_max}")
    if cnt.sum() == 0:
        raise AnalysisError("no avalanches for <s>(t)")
    total, s_mean, t_mean, s_err = _bin_means(cnt, ssum, s2sum, tsum)
    filled = total >= min_count
    problems: list[Problem] = []
    t_hi, used = _fit_range(cnt, t_mean, filled, t_min, t_max, min_count, problems)
    w_fit = _fit_weights(s_mean, s_err, used)
    x, y = np.log(t_mean[used]), np.log(s_mean[used])
    m, logA = _wls(x, y, w_fit[used])

    if weights is None:
        run_strata = np.zeros(n_runs, np.int64)
        weights = bootstrap_weights(run_strata, n_boot, np.random.default_rng(seed))
    elif weights.ndim != 2 or weights.shape[1] != n_runs:
        raise InputError(f"weights must have shape (B, {n_runs}), got {weights.shape}")
    reps = _bootstrap_slopes(weights, cnt[:, used], ssum[:, used], tsum[:, used], w_fit[used])
    good = np.isfinite(reps)
    m_err = float(np.std(reps[good], ddof=1)) if good.sum() > 1 else float("nan")
    if not np.isfinite(m_err) or n_runs < 2:
        problems.append(
            Problem.of(ProblemCode.NO_BOOTSTRAP_ERROR, "no bootstrap error (fewer than 2 runs)")
        )
    sens = _range_refits(t_mean, s_mean, w_fit, filled, t_min, t_hi) if sensitivity else []
    m_sys = max((abs(d["m"] - m) for d in sens), default=float("nan"))
    reliable = is_reliable(problems)
    return AverageSizeResult(
        t=t_mean,
        s_mean=s_mean,
        s_err=s_err,
        count=total,
        used=used,
        t_range=(float(t_min), t_hi),
        m=m,
        m_err=m_err,
        amplitude=float(np.exp(logA)),
        m_sys=float(m_sys),
        sensitivity=sens,
        reliable=reliable,
        problems=problems,
        replicates=reps,
    )


def _bin_means(
    cnt: np.ndarray, ssum: np.ndarray, s2sum: np.ndarray, tsum: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Pooled over runs, per duration bin: the count, ``<s>``, ``<t>`` and the error of ``<s>``."""
    total = cnt.sum(axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        s_mean = ssum.sum(axis=0) / total
        t_mean = tsum.sum(axis=0) / total
        var = s2sum.sum(axis=0) / total - s_mean**2
        s_err = np.sqrt(np.maximum(var, 0.0) / total)
    return total, s_mean, t_mean, s_err


def _fit_range(
    cnt: np.ndarray,
    t_mean: np.ndarray,
    filled: np.ndarray,
    t_min: float,
    t_max: float | None,
    min_count: int,
    problems: list[Problem],
) -> tuple[float, np.ndarray]:
    """The fit's upper duration and its bins; a range shorter than a decade goes to ``problems``.

    Raises
    ------
    AnalysisError
        No bin is filled, or fewer than 3 filled bins lie in the range.
    """
    if t_max is None:
        t_hi = float(t_mean[filled].max()) if filled.any() else float(t_min)
    else:
        t_hi = float(t_max)
    used = filled & (t_mean >= t_min) & (t_mean <= t_hi)
    if not filled.any():
        raise AnalysisError(
            f"<s>(t) fit: no duration bin holds >= {min_count} avalanches ({int(cnt.sum())} in all)"
        )
    if used.sum() < 3:
        raise AnalysisError(
            f"<s>(t) fit needs at least 3 duration bins with >= {min_count} avalanches in "
            f"[{t_min}, {t_hi}], got {int(used.sum())}"
        )
    if t_hi / t_min < 10:
        problems.append(
            Problem.of(
                ProblemCode.SHORT_FIT_RANGE,
                f"fit range t in [{t_min:g}, {t_hi:g}] spans less than a decade",
            )
        )
    return t_hi, used


def _fit_weights(s_mean: np.ndarray, s_err: np.ndarray, used: np.ndarray) -> np.ndarray:
    """Per bin, the inverse variance of ``log <s>`` (bins without spread: the largest used)."""
    rel = np.where(s_err > 0, s_err / s_mean, np.nan)
    w_fit = np.where(np.isfinite(rel) & (rel > 0), 1.0 / np.maximum(rel, 1e-12) ** 2, 0.0)
    if not (w_fit[used] > 0).any():
        return used.astype(float)  # no spread within bins (deterministic s(t)): plain OLS
    return np.where(w_fit > 0, w_fit, np.max(w_fit[used]))


def _bootstrap_slopes(
    weights: np.ndarray, cnt: np.ndarray, ssum: np.ndarray, tsum: np.ndarray, w_fit: np.ndarray
) -> np.ndarray:
    """The slope of each bootstrap replicate over the fit's bins (NaN with fewer than 3)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        cb = weights @ cnt
        sb = (weights @ ssum) / cb
        tb = (weights @ tsum) / cb
    reps = np.full(weights.shape[0], np.nan)
    for k in range(weights.shape[0]):
        ok = (cb[k] > 0) & (sb[k] > 0)
        if ok.sum() >= 3:
            reps[k] = _wls(np.log(tb[k][ok]), np.log(sb[k][ok]), w_fit[ok])[0]
    return reps


def _range_refits(
    t_mean: np.ndarray,
    s_mean: np.ndarray,
    w_fit: np.ndarray,
    filled: np.ndarray,
    t_min: float,
    t_hi: float,
) -> list[dict[str, Any]]:
    """The slope refitted with the duration range moved both ways (behind ``m_sys``)."""
    sens: list[dict[str, Any]] = []
    for change, lo, hi in (
        ("t_min/2", t_min / 2.0, t_hi),
        ("t_min*2", t_min * 2.0, t_hi),
        ("t_max/2", t_min, t_hi / 2.0),
    ):
        if lo < 1.0 or hi <= lo:
            continue
        alt = filled & (t_mean >= lo) & (t_mean <= hi)
        if alt.sum() >= 3:
            m_alt = _wls(np.log(t_mean[alt]), np.log(s_mean[alt]), w_fit[alt])[0]
            sens.append({"change": change, "t_range": (lo, hi), "m": m_alt})
    return sens


@dataclass
class ScalingRelations:
    """Consistency of ``m`` with ``(tau_t - 1)/(tau_s - 1)`` and with ``D/z``.

    Attributes
    ----------
    m, m_err
        The measured exponent of ``<s>(t)``.
    m_tau, m_tau_err, z_tau
        ``(tau_t - 1) / (tau_s - 1)``, its error, and the z-score of ``m - m_tau``.
    m_Dz, m_Dz_err, z_Dz
        ``D / z``, its error, and the z-score of ``m - m_Dz``.
    paired
        True when the z-scores come from jointly resampled replicates.
    consistent
        Both ``|z| <= 3``.
    """

    m: float
    m_err: float
    m_tau: float
    m_tau_err: float
    z_tau: float
    m_Dz: float
    m_Dz_err: float
    z_Dz: float
    paired: bool
    consistent: bool
    m_sys: float = float("nan")
    m_tau_sys: float = float("nan")
    m_Dz_sys: float = float("nan")

    def summary(self) -> dict[str, Any]:
        """Flat dict for tables and MLflow."""
        return {
            "m": self.m,
            "m_err": self.m_err,
            "m_sys": self.m_sys,
            "m_tau": self.m_tau,
            "m_tau_err": self.m_tau_err,
            "m_tau_sys": self.m_tau_sys,
            "z_m_tau": self.z_tau,
            "m_Dz": self.m_Dz,
            "m_Dz_err": self.m_Dz_err,
            "m_Dz_sys": self.m_Dz_sys,
            "z_m_Dz": self.z_Dz,
            "relations_consistent": self.consistent,
        }


def _sd(x: np.ndarray) -> float:
    g = x[np.isfinite(x)]
    return float(np.std(g, ddof=1)) if g.size > 1 else float("nan")


def check_scaling_relations(
    sizes: MomentScalingResult,
    durations: MomentScalingResult,
    average: AverageSizeResult,
    paired: bool = False,
) -> ScalingRelations:
    """Compare ``m`` with ``(tau_t - 1)/(tau_s - 1)`` and ``D/z`` as z-scores.

    Parameters
    ----------
    sizes, durations
        Moment analyses of sizes (``D``, ``tau_s``) and durations (``z``, ``tau_t``).
    average
        The ``<s>(t)`` fit.
    paired
        The three fits used the same bootstrap draws (replicate ``b`` of each
        resampled the same runs, e.g. ``weights`` and a column subset of it):
        the z-scores then use replicate-wise differences.
    """
    if sizes.quantity != "size" or durations.quantity != "duration":
        raise InputError(
            f"expected a size and a duration analysis, got {sizes.quantity!r}, "
            f"{durations.quantity!r}"
        )
    with np.errstate(divide="ignore", invalid="ignore"):
        m_tau = (durations.tau - 1.0) / (sizes.tau - 1.0)
        m_dz = sizes.slope / durations.slope
        rep_tau = (durations.replicates["tau"] - 1.0) / (sizes.replicates["tau"] - 1.0)
        rep_dz = sizes.replicates["slope"] / durations.replicates["slope"]
    paired = bool(paired and rep_tau.shape == average.replicates.shape)
    m = average.m
    # systematic errors, propagated linearly from those of the exponents (0 where missing)
    ts, tt = _or0(sizes.tau_sys), _or0(durations.tau_sys)
    ds, dz = _or0(sizes.slope_sys), _or0(durations.slope_sys)
    with np.errstate(divide="ignore", invalid="ignore"):
        m_tau_sys = float(
            np.hypot(tt / (sizes.tau - 1.0), (durations.tau - 1.0) * ts / (sizes.tau - 1.0) ** 2)
        )
        m_dz_sys = float(np.hypot(ds / durations.slope, sizes.slope * dz / durations.slope**2))
    sys_tau = float(np.hypot(_or0(average.m_sys), m_tau_sys))
    sys_dz = float(np.hypot(_or0(average.m_sys), m_dz_sys))
    if paired:
        z_tau = (m - m_tau) / float(np.hypot(_sd(average.replicates - rep_tau), sys_tau))
        z_dz = (m - m_dz) / float(np.hypot(_sd(average.replicates - rep_dz), sys_dz))
    else:
        z_tau = (m - m_tau) / float(np.hypot(np.hypot(average.m_err, _sd(rep_tau)), sys_tau))
        z_dz = (m - m_dz) / float(np.hypot(np.hypot(average.m_err, _sd(rep_dz)), sys_dz))
    return ScalingRelations(
        m=m,
        m_err=average.m_err,
        m_tau=float(m_tau),
        m_tau_err=_sd(rep_tau),
        z_tau=float(z_tau),
        m_Dz=float(m_dz),
        m_Dz_err=_sd(rep_dz),
        z_Dz=float(z_dz),
        paired=bool(paired),
        consistent=bool(abs(z_tau) <= 3 and abs(z_dz) <= 3),
        m_sys=float(average.m_sys),
        m_tau_sys=m_tau_sys,
        m_Dz_sys=m_dz_sys,
    )


def _or0(x: float) -> float:
    return float(x) if np.isfinite(x) else 0.0
