"""Moment analysis of finite-size scaling: D and tau_s from sizes, z and tau_t from durations.

Method (paper, Methods, "Moments analysis technique", Eqs. 8-9): if
``P(s, L) = s**-tau F(s / L**D)`` then ``<s^q>_L ~ L**sigma(q)`` with
``sigma(q) = D (q + 1 - tau)`` for ``q > tau - 1``. The slopes ``sigma(q)`` of
``log <s^q>_L`` against ``log L`` are measured on a grid of ``q``; a straight
line ``sigma(q) = A q + B`` over a range of ``q`` above ``tau - 1`` gives
``D = A`` and ``tau = 1 - B / A``. The same for durations gives ``z`` and
``tau_t``.

Uncertainties come from a bootstrap over runs, stratified by system size
(every replicate keeps each size's number of runs). Per run the sums of
``s**q`` for every ``q`` are computed once, so a replicate costs
``O(runs x q)``, not a pass over the avalanches.

Two uncertainties per exponent (docs/concepts/scaling-analysis.md): *statistical*, the
bootstrap standard deviation, and *systematic*, the largest change of the
exponent over the sensitivity refits: the ``q`` range's lower end moved by
+-0.5 (never below ``tau - 1 + 0.5``), its upper end by +-1 (never beyond the
orders whose moments rest on at least 10 effective avalanches), the smallest
size dropped, the largest size dropped; and, in quadrature, the spread of the
exponent over windows of three successive sizes beyond their own errors (refit
``L_window``, :mod:`cascadesweep.analysis.effective`: slow cut-offs). Tables print
both; comparisons use their quadrature sum (:meth:`MomentScalingResult.total_errors`).
On synthetic families with known exponents (exponential, Gaussian and
stretched cut-offs; tau from 1.3 to 2.2) the truth lies within two total
errors (``tests/unit/analysis/test_moments_coverage*.py``); the statistical
error alone misses it where corrections to scaling are large.

Diagnostics: the ``sigma(q)`` table with errors, residuals of the line, a
curvature flag (the slope over the upper half of the ``q`` range differs
from the lower half by more than three bootstrap standard deviations and by
more than 5 %: corrections to scaling, or multiscaling; the two look alike
at finite sizes), the sensitivity refits, and a ``scale_free`` verdict (``D > 0`` and
``tau > 1`` each by three standard deviations, linear ``sigma(q)``). A pure
exponential distribution gives ``D = 0`` (fixed scale) or ``tau = 1`` (a scale
growing with ``L``): neither is reported as scale-free.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import xarray as xr

from cascadesweep.analysis.distributions import as_samples, bootstrap_weights, run_sums
from cascadesweep.analysis.effective import with_window_systematic
from cascadesweep.analysis.problems import (
    Problem,
    ProblemCode,
    is_reliable,
    problem_columns,
)
from cascadesweep.choices import Quantity, parse_choice
from cascadesweep.errors import AnalysisError, InputError

__all__ = [
    "DEFAULT_Q",
    "MomentFit",
    "MomentScalingResult",
    "fit_moment_scaling",
    "fit_moment_sums",
    "moment_analysis",
]

DEFAULT_Q = np.round(np.arange(0.0, 6.0001, 0.1), 10)
_MARGIN = 1.0  # auto q range starts this far above tau - 1 (corrections ~ s_c**-margin)
_MARGIN_MIN = 0.5  # ... or this far, when the well-sampled orders are few
_WIDTH = 2.5  # and spans this much q, capped where moments rest on < _MIN_NEFF avalanches
_MIN_WIDTH = 0.5  # narrowest q range fitted
_Z_FLAG = 3.0
_MIN_NEFF = 30  # effective avalanches behind the top moment: bias of log <s^q> ~ 1/(2 n_eff)
_MIN_NEFF_REFIT = 10  # ... and behind the top moment of a sensitivity refit
_SHIFT_LO, _SHIFT_HI = 0.5, 1.0  # sensitivity refits move the q range's ends by these
_MIN_EFFECT = 0.05  # smallest D or tau - 1 called scale-free, besides 3 standard deviations


@dataclass
class MomentScalingResult:
    """Result of :func:`fit_moment_scaling`.

    Attributes
    ----------
    quantity
        ``"size"`` (exponents ``D``, ``tau_s``) or ``"duration"`` (``z``, ``tau_t``).
    L, n_avalanches, n_runs
        The sizes used and, per size, the avalanche and run counts.
    q, log_moments
        The grid of orders and ``log <s^q>_L``, shape ``(len(L), len(q))``.
    sigma, sigma_err
        Slopes of ``log <s^q>_L`` against ``log L`` and their bootstrap errors.
    q_range
        The ``(q_min, q_max)`` of the linear fit.
    slope, slope_err, tau, tau_err, intercept, intercept_err
        ``sigma(q) = slope q + intercept``; ``slope`` is ``D`` (or ``z``),
        ``tau = 1 - intercept / slope``. Errors: bootstrap standard deviations
        (statistical).
    slope_sys, tau_sys
        Systematic errors: the largest change of the exponent over the
        refits, the L-window spread in quadrature (module docstring); NaN without refits.
    residuals
        ``sigma - (slope q + intercept)`` for the ``q`` in the fit range.
    linearity_z, sigma_curved
        z-score of the slope change between the halves of the q range, and
        the flag that ``sigma(q)`` is curved (corrections to scaling, or
        multiscaling).
    scale_free
        True when the data show finite-size scaling with a power-law regime.
    sensitivity
        The refits: each a dict with ``change`` (what was varied), ``q_range``,
        ``L`` (the sizes used), ``slope`` and ``tau``.
    reliable, problems
        False when a problem of severity ``unreliable`` was found; every
        :class:`~cascadesweep.analysis.problems.Problem` found.
    replicates
        Bootstrap replicates: ``slope``, ``tau``, ``sigma`` arrays.
    n_eff
        Per size, ``(sum s^q)**2 / sum s^(2q)`` at the top ``q`` of the fit:
        how many avalanches carry that moment (bias of its log ~ ``1/(2 n_eff)``).
    """

    quantity: str
    L: np.ndarray
    n_avalanches: np.ndarray
    n_runs: np.ndarray
    q: np.ndarray
    log_moments: np.ndarray
    sigma: np.ndarray
    sigma_err: np.ndarray
    q_range: tuple[float, float]
    slope: float
    slope_err: float
    tau: float
    tau_err: float
    intercept: float
    intercept_err: float
    residuals: np.ndarray
    linearity_z: float
    sigma_curved: bool
    scale_free: bool
    slope_sys: float = float("nan")
    tau_sys: float = float("nan")
    sensitivity: list[dict[str, Any]] = field(default_factory=list)
    reliable: bool = True
    problems: list[Problem] = field(default_factory=list)
    replicates: dict[str, np.ndarray] = field(default_factory=dict)
    n_eff: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def names(self) -> tuple[str, str]:
        """Names of (slope, tau): ``("D", "tau_s")`` or ``("z", "tau_t")``."""
        return ("D", "tau_s") if self.quantity == "size" else ("z", "tau_t")

    def total_errors(self) -> dict[str, float]:
        """Statistical and systematic errors in quadrature, by exponent name."""
        a, t = self.names
        return {
            a: _total(self.slope_err, self.slope_sys),
            t: _total(self.tau_err, self.tau_sys),
        }

    def summary(self) -> dict[str, Any]:
        """Flat dict of the exponents, errors and flags (for tables and MLflow).

        ``<name>_err`` is the statistical error, ``<name>_sys`` the systematic one.
        """
        a, t = self.names
        return {
            a: self.slope,
            f"{a}_err": self.slope_err,
            f"{a}_sys": self.slope_sys,
            t: self.tau,
            f"{t}_err": self.tau_err,
            f"{t}_sys": self.tau_sys,
            f"{self.quantity}_q_min": self.q_range[0],
            f"{self.quantity}_q_max": self.q_range[1],
            f"{self.quantity}_linearity_z": self.linearity_z,
            f"{self.quantity}_sigma_curved": self.sigma_curved,
            f"{self.quantity}_scale_free": self.scale_free,
            f"{self.quantity}_reliable": self.reliable,
            **problem_columns(self.problems, f"{self.quantity}_"),
        }

    def sigma_table(self) -> dict[str, np.ndarray]:
        """The ``sigma(q)`` table: ``q``, ``sigma``, ``sigma_err``, ``fit``, ``in_range``."""
        in_range = (self.q >= self.q_range[0] - 1e-9) & (self.q <= self.q_range[1] + 1e-9)
        return {
            "q": self.q,
            "sigma": self.sigma,
            "sigma_err": self.sigma_err,
            "fit": self.slope * self.q + self.intercept,
            "in_range": in_range,
        }


def _ols_slope(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Least-squares slope of ``y`` (last axis... rows along axis -2) against ``x``."""
    xc = x - x.mean()
    return np.tensordot(xc, y - y.mean(axis=-2, keepdims=True), axes=([0], [-2])) / (xc @ xc)


def _line(q: np.ndarray, sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """OLS ``sigma = A q + B`` along the last axis; returns (A, B) (NaN below 2 orders)."""
    if q.size < 2:
        nan = np.full(sigma.shape[:-1], np.nan)
        return nan, nan.copy()
    qc = q - q.mean()
    a = (sigma - sigma.mean(axis=-1, keepdims=True)) @ qc / (qc @ qc)
    b = sigma.mean(axis=-1) - a * q.mean()
    return a, b


def _total(stat: float, sys: float) -> float:
    """Quadrature sum; a missing systematic error counts as zero."""
    return float(np.hypot(stat, sys if np.isfinite(sys) else 0.0))


def _std(x: np.ndarray) -> float:
    good = x[np.isfinite(x)]
    return float(np.std(good, ddof=1)) if good.size > 1 else float("nan")


@dataclass
class _Core:
    """Everything that depends only on the data and the weights, not on the q range."""

    q: np.ndarray
    logL: np.ndarray
    log_m: np.ndarray  # (nL, Q)
    sigma: np.ndarray  # (Q,)
    sigma_reps: np.ndarray  # (B, Q)
    log_m_reps: np.ndarray  # (B, nL, Q)


def _core(
    sums: np.ndarray,
    counts: np.ndarray,
    run_L: np.ndarray,
    Ls: np.ndarray,
    weights: np.ndarray,
    q: np.ndarray,
) -> _Core:
    n_boot = weights.shape[0]
    log_m = np.empty((Ls.size, q.size))
    log_m_reps = np.empty((n_boot, Ls.size, q.size))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for i, L in enumerate(Ls):
            sel = run_L == L
            s_l, n_l, w_l = sums[sel], counts[sel], weights[:, sel]
            log_m[i] = np.log(s_l.sum(axis=0) / n_l.sum())
            log_m_reps[:, i] = np.log((w_l @ s_l) / (w_l @ n_l)[:, None])
    if not np.all(np.isfinite(log_m)):
        raise AnalysisError(
            f"moments overflow or vanish for q up to {q.max()}: use a smaller q grid"
        )
    logL = np.log(Ls)
    sigma = _ols_slope(logL, log_m)
    sigma_reps = _ols_slope(logL, np.moveaxis(log_m_reps, 0, 1).reshape(Ls.size, -1))
    sigma_reps = sigma_reps.reshape(n_boot, q.size)
    return _Core(q, logL, log_m, sigma, sigma_reps, log_m_reps)


def _curvature(core: _Core, q_range: tuple[float, float]) -> tuple[float, float]:
    """Slope change between the halves of ``q_range``: (z-score, change relative to the slope)."""
    q = core.q
    mask = (q >= q_range[0] - 1e-9) & (q <= q_range[1] + 1e-9)
    qs = q[mask]
    half = qs.size // 2
    if half < 2:
        return float("nan"), float("nan")
    lo, hi = slice(0, half + 1), slice(half, qs.size)
    a, _ = _line(qs, core.sigma[mask])
    a_lo, _ = _line(qs[lo], core.sigma[mask][lo])
    a_hi, _ = _line(qs[hi], core.sigma[mask][hi])
    d_r = _line(qs[hi], core.sigma_reps[:, mask][:, hi])[0]
    d_r = d_r - _line(qs[lo], core.sigma_reps[:, mask][:, lo])[0]
    delta = float(a_hi - a_lo)
    err = _std(d_r)
    lin_z = delta / err if err > 0 else float("inf") if delta != 0 else 0.0
    return float(lin_z), abs(delta) / max(abs(float(a)), 1e-12)


def _fit_range(
    core: _Core, q_range: tuple[float, float], curvature_range: tuple[float, float] | None = None
) -> dict[str, Any]:
    """The line ``sigma = A q + B`` over ``q_range``; curvature over ``curvature_range``."""
    q = core.q
    mask = (q >= q_range[0] - 1e-9) & (q <= q_range[1] + 1e-9)
    qs = q[mask]
    a, b = _line(qs, core.sigma[mask])
    a_r, b_r = _line(qs, core.sigma_reps[:, mask])
    with np.errstate(divide="ignore", invalid="ignore"):
        tau = 1.0 - b / a
        tau_r = 1.0 - b_r / a_r
    lin_z, rel = _curvature(core, curvature_range or q_range)
    return {
        "mask": mask,
        "slope": float(a),
        "intercept": float(b),
        "tau": float(tau),
        "slope_reps": a_r,
        "intercept_reps": b_r,
        "tau_reps": tau_r,
        "residuals": core.sigma[mask] - (a * qs + b),
        "linearity_z": float(lin_z),
        "sigma_curved": bool(np.isfinite(lin_z) and abs(lin_z) > _Z_FLAG and rel > 0.05),
        "n_q": int(mask.sum()),
    }


def _auto_range(
    core: _Core, q_floor: float, q_cap: float, q_cap_hard: float
) -> tuple[float, float]:
    """The automatic q range (see :func:`fit_moment_scaling`).

    Margin above ``tau - 1`` comes first (corrections to scaling fall like
    ``s_c**-(q + 1 - tau)``): when the well-sampled orders (``q_cap``) leave
    less than the narrowest width, the range reaches up to ``q_cap_hard``
    before it gives up margin.
    """
    q_max_grid = float(core.q.max())
    lo = max(q_floor, 1.0)
    hi = max(min(lo + _WIDTH, q_cap, q_max_grid), lo + _MIN_WIDTH)
    for _ in range(6):
        fit = _fit_range(core, (lo, hi))
        tau = fit["tau"]
        if not np.isfinite(tau) or fit["slope"] <= 0:
            break
        new_lo = max(q_floor, round(tau - 1.0 + _MARGIN, 1))
        new_hi = min(new_lo + _WIDTH, q_cap, q_max_grid)
        if new_hi - new_lo < _MIN_WIDTH:  # few well-sampled orders: reach further up first
            new_hi = min(new_lo + _MIN_WIDTH, q_cap_hard, q_max_grid)
        if new_hi - new_lo < _MIN_WIDTH:  # still too few: trade margin for width
            new_lo = max(q_floor, round(tau - 1.0 + _MARGIN_MIN, 1))
            new_hi = max(
                min(new_lo + _WIDTH, q_cap, q_max_grid),
                min(new_lo + _MIN_WIDTH, q_cap_hard, q_max_grid),
            )
        if abs(new_lo - lo) < 0.05 and abs(new_hi - hi) < 0.05:
            break
        lo, hi = new_lo, new_hi
    return float(lo), float(hi)


@dataclass(frozen=True)
class MomentFit:
    """The options of a moment analysis (:func:`fit_moment_scaling`), parsed once.

    Attributes
    ----------
    q
        Grid of orders (None: :data:`DEFAULT_Q`, 0 to 6 in steps of 0.1).
    q_range
        ``(q_min, q_max)`` of the linear fit of ``sigma(q)``, or ``"auto"``.
    n_boot, seed
        Bootstrap replicates (when no weights are given) and their seed.
    quantity
        :class:`~cascadesweep.choices.Quantity`: names the exponents.
    min_sizes, min_avalanches
        Fewest distinct ``L`` allowed; fewest avalanches per size before the
        result is marked unreliable.
    sensitivity
        Also refit on shifted q ranges and without the smallest or largest size.
    """

    q: Sequence[float] | np.ndarray | None = None
    q_range: tuple[float, float] | str = "auto"
    n_boot: int = 200
    seed: int | None = 0
    quantity: Quantity = Quantity.SIZE
    min_sizes: int = 3
    min_avalanches: int = 10
    sensitivity: bool = True

    @property
    def grid(self) -> np.ndarray:
        """The sorted grid of orders."""
        return DEFAULT_Q if self.q is None else np.unique(np.asarray(self.q, dtype=np.float64))


def fit_moment_scaling(
    samples: np.ndarray,
    L: np.ndarray,
    runs: np.ndarray | None = None,
    *,
    q: Sequence[float] | np.ndarray | None = None,
    q_range: tuple[float, float] | str = "auto",
    n_boot: int = 200,
    seed: int | None = 0,
    weights: np.ndarray | None = None,
    quantity: Quantity | str = Quantity.SIZE,
    min_sizes: int = 3,
    min_avalanches: int = 10,
    sensitivity: bool = True,
) -> MomentScalingResult:
    """Finite-size scaling exponents from the moments of sizes (or durations) across ``L``.

    Parameters
    ----------
    samples
        Avalanche sizes (or durations), one per avalanche, ``> 0``.
    L
        System size of each avalanche's run (same length).
    runs
        Run label of each avalanche; runs are the bootstrap units. None:
        every avalanche is its own run (only for independent samples).
    q
        Grid of orders (default 0 to 6 in steps of 0.1).
    q_range
        ``(q_min, q_max)`` of the linear fit of ``sigma(q)``, or ``"auto"``:
        iterate ``q_min = tau - 1 + 1``, ``q_max = q_min + 2.5`` from a first fit
        on ``[1, 3.5]``, with ``q_max`` capped at the largest order whose
        moment rests on at least 100 effective avalanches at every size (if
        that leaves less than 0.5 of ``q``, ``q_min = tau - 1 + 0.5``).
    n_boot
        Bootstrap replicates (ignored when ``weights`` is given).
    seed
        Seed of the bootstrap.
    weights
        Precomputed bootstrap weights ``(B, R)`` over the sorted unique run
        labels (share them between size, duration and ``<s>(t)`` fits so their
        errors are jointly resampled).
    quantity
        ``"size"`` or ``"duration"``: only names the exponents.
    min_sizes
        Fewest distinct ``L`` allowed.
    min_avalanches
        Fewest avalanches per size before the result is marked unreliable.
    sensitivity
        Also refit on shifted q ranges and without the smallest size.

    Returns
    -------
    MomentScalingResult

    Raises
    ------
    InputError
        Mismatched arrays, bad ``q`` or ``q_range``, unknown ``quantity``.
    AnalysisError
        Fewer than ``min_sizes`` system sizes, or an empty sample.
    """
    qty = parse_choice(Quantity, quantity, "quantity")
    opts = MomentFit(q, q_range, n_boot, seed, qty, min_sizes, min_avalanches, sensitivity)
    s = as_samples(samples)
    Lv = np.asarray(L, dtype=np.float64).ravel()
    if Lv.shape != s.shape:
        raise InputError(f"L has {Lv.size} entries for {s.size} samples")
    if s.size == 0:
        raise AnalysisError(f"no avalanches for the {opts.quantity} moment analysis")
    if np.any(~np.isfinite(Lv) | (Lv <= 0)):
        raise InputError(f"L must be finite and > 0, found {np.unique(Lv[Lv <= 0])[:3].tolist()}")
    qs = opts.grid
    run_labels = np.arange(s.size) if runs is None else np.asarray(runs).ravel()
    if run_labels.shape != s.shape:
        raise InputError(f"runs has {run_labels.size} labels for {s.size} samples")
    sums, counts, _ = run_sums(s, run_labels, qs)
    uniq_runs, run_idx = np.unique(run_labels, return_inverse=True)
    run_L = np.full(uniq_runs.size, np.nan)
    run_L[run_idx] = Lv
    if np.any(np.bincount(run_idx, weights=(Lv != run_L[run_idx]).astype(float)) > 0):
        raise InputError("a run label appears with more than one L")
    per_L, _, _ = run_sums(s, Lv, np.concatenate([qs, 2.0 * qs]))
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        n_eff_table = per_L[:, : qs.size] ** 2 / per_L[:, qs.size :]
    return fit_moment_sums(sums, None, counts, run_L, opts, weights=weights, n_eff=n_eff_table)


def fit_moment_sums(
    sums: np.ndarray,
    sums_2q: np.ndarray | None,
    counts: np.ndarray,
    run_L: np.ndarray,
    options: MomentFit = MomentFit(),
    *,
    weights: np.ndarray | None = None,
    n_eff: np.ndarray | None = None,
) -> MomentScalingResult:
    """:func:`fit_moment_scaling` from per-run sufficient statistics instead of avalanches.

    Parameters
    ----------
    sums, sums_2q, counts, run_L
        Per run (rows: sorted run labels): sums of ``s**q`` and ``s**(2q)``, ``(R, Q)``
        (:func:`~cascadesweep.analysis.distributions.run_sums`), avalanches, system size.
    options
        The analysis's :class:`MomentFit` (``q``: the grid of the columns).
    weights
        As in :func:`fit_moment_scaling`.
    n_eff
        ``(len(L), Q)`` ``(sum s^q)**2 / sum s^2q`` per size, in place of ``sums_2q``.

    Same runs, seed and per-run sums give :func:`fit_moment_scaling`'s numbers bit for
    bit; only ``n_eff`` (the top of the auto q range) adds per-run sums, to rounding.
    """
    qs = options.grid
    sums = np.asarray(sums, dtype=np.float64)
    counts = np.asarray(counts, dtype=np.float64).ravel()
    run_L = np.asarray(run_L, dtype=np.float64).ravel()
    Ls = _check_sums(sums, counts, run_L, qs, options, n_eff is None and sums_2q is None)
    n_eff_table = np.asarray(
        _n_eff(sums, sums_2q, run_L, Ls, qs) if n_eff is None else n_eff, dtype=np.float64
    )
    n_av = np.array([int(counts[run_L == x].sum()) for x in Ls])
    n_runs = np.array([int((run_L == x).sum()) for x in Ls])
    problems = _sample_problems(Ls, n_av, n_runs, options.min_avalanches)
    rng = np.random.default_rng(options.seed)
    if weights is None:
        weights = bootstrap_weights(run_L, options.n_boot, rng)
    elif weights.ndim != 2 or weights.shape[1] != counts.size:
        raise InputError(f"weights must have shape (B, {counts.size}), got {weights.shape}")
    core = _core(sums, counts, run_L, Ls, weights, qs)
    n_eff_min = np.where(np.isfinite(n_eff_table), n_eff_table, 0.0).min(axis=0)
    qr, fit = _fit_q_range(core, qs, options.q_range, n_eff_min)
    j_top = int(np.flatnonzero(fit["mask"]).max())
    top_n_eff = n_eff_table[:, j_top]
    problems += _fit_problems(fit, qr, float(qs[j_top]), top_n_eff, Ls)
    sens: list[dict[str, Any]] = []
    slope_sys = tau_sys = float("nan")
    if options.sensitivity:
        refits = _Refits(sums, counts, run_L, Ls, weights, qs, options.min_sizes)
        sens, slope_sys, tau_sys, more = refits.run(core, fit, qr, n_eff_min)
        problems += more
    finite = np.isfinite([fit["slope"], fit["tau"], _std(fit["slope_reps"]), _std(fit["tau_reps"])])
    if not np.all(finite):
        problems.append(Problem.of(ProblemCode.NON_FINITE, "non-finite exponent or error"))
    res = _result(options, core, fit, qr, Ls, n_av, n_runs, problems, top_n_eff)
    res.slope_sys, res.tau_sys, res.sensitivity = float(slope_sys), float(tau_sys), sens
    return with_window_systematic(res) if options.sensitivity else res  # analysis/effective.py


def _check_sums(
    sums: np.ndarray,
    counts: np.ndarray,
    run_L: np.ndarray,
    qs: np.ndarray,
    options: MomentFit,
    no_second_sums: bool,
) -> np.ndarray:
    """The shapes and sizes a moment analysis needs; returns the distinct sizes."""
    if sums.shape != (counts.size, qs.size) or no_second_sums:
        raise InputError(f"sums must have shape ({counts.size}, {qs.size}), got {sums.shape}")
    if run_L.shape != counts.shape:
        raise InputError(f"run_L has {run_L.size} entries for {counts.size} runs")
    if counts.sum() == 0:
        raise AnalysisError(f"no avalanches for the {options.quantity} moment analysis")
    if qs.size < 3 or np.any(~np.isfinite(qs)):
        raise InputError(
            f"q grid needs at least 3 finite orders, got {np.asarray(options.q).tolist()}"
        )
    Ls = np.unique(run_L)
    if Ls.size < options.min_sizes:
        raise AnalysisError(
            f"moment analysis needs at least {options.min_sizes} system sizes, got {Ls.size}: "
            f"{Ls.tolist()}"
        )
    return Ls


def _n_eff(
    sums: np.ndarray, sums_2q: np.ndarray | None, run_L: np.ndarray, Ls: np.ndarray, qs: np.ndarray
) -> np.ndarray:
    """Effective avalanches behind each moment, per size: ``(sum s^q)**2 / sum s^2q``."""
    if sums_2q is None:
        raise InputError("the moment analysis needs sums_2q or n_eff")
    both = np.hstack([sums, np.asarray(sums_2q, dtype=np.float64)])
    per_L = np.array([both[run_L == x].sum(axis=0) for x in Ls])
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        return per_L[:, : qs.size] ** 2 / per_L[:, qs.size :]


def _sample_problems(
    Ls: np.ndarray, n_av: np.ndarray, n_runs: np.ndarray, min_avalanches: int
) -> list[Problem]:
    """Too few avalanches, or a single run, at some size."""
    problems = []
    if np.any(n_av < min_avalanches):
        problems.append(
            Problem.of(
                ProblemCode.FEW_AVALANCHES,
                f"fewer than {min_avalanches} avalanches at L={Ls[n_av < min_avalanches]}",
            )
        )
    if np.any(n_runs < 2):
        problems.append(
            Problem.of(
                ProblemCode.SINGLE_RUN,
                f"a single run at L={Ls[n_runs < 2].tolist()}: no bootstrap error",
            )
        )
    return problems


def _fit_q_range(
    core: Any, qs: np.ndarray, q_range: tuple[float, float] | str, n_eff_min: np.ndarray
) -> tuple[tuple[float, float], dict[str, Any]]:
    """The fitted q range (given, or automatic under the n_eff caps) and the fit on it."""
    ok = n_eff_min >= _MIN_NEFF
    q_cap = float(qs[ok].max()) if ok.any() else float(qs.min())
    ok_hard = n_eff_min >= _MIN_NEFF_REFIT
    q_cap_hard = float(qs[ok_hard].max()) if ok_hard.any() else float(qs.min())
    if isinstance(q_range, str):
        if q_range != "auto":
            raise InputError(f"q_range must be (q_min, q_max) or 'auto', got {q_range!r}")
        qr = _auto_range(core, float(qs.min()), q_cap, q_cap_hard)
    else:
        qr = (float(q_range[0]), float(q_range[1]))
        if not qr[0] < qr[1]:
            raise InputError(f"q_range must have q_min < q_max, got {qr}")
    # curvature is judged over the usable orders above q_min, a wider lever than a narrow fit
    curvature_range = (qr[0], max(qr[1], min(qr[0] + _WIDTH, q_cap_hard, float(qs.max()))))
    fit = _fit_range(core, qr, curvature_range)
    if fit["n_q"] < 3:
        raise InputError(f"q_range {qr} holds {fit['n_q']} grid orders; at least 3 needed")
    return qr, fit


def _fit_problems(
    fit: dict[str, Any], qr: tuple[float, float], q_top: float, n_eff: np.ndarray, Ls: np.ndarray
) -> list[Problem]:
    """What the fit on ``qr`` says is wrong: sparse top moment, no slope, near tau, curvature."""
    problems = []
    if np.any(~(n_eff >= _MIN_NEFF_REFIT)):
        problems.append(
            Problem.of(
                ProblemCode.SPARSE_TOP_MOMENT,
                f"<s^{q_top:g}> rests on fewer than {_MIN_NEFF_REFIT} effective avalanches at "
                f"L={Ls[~(n_eff >= _MIN_NEFF_REFIT)].tolist()} "
                f"(n_eff={np.round(np.nanmin(n_eff), 1)}): too few events near the cut-off, "
                "moments biased",
            )
        )
    slope, tau = fit["slope"], fit["tau"]
    if not slope > 0:
        problems.append(
            Problem.of(
                ProblemCode.NO_SIZE_DEPENDENCE,
                f"sigma(q) does not grow with q (slope {slope:.3g}): no size dependence",
            )
        )
    elif np.isfinite(tau) and qr[0] < tau - 1.0 + 0.5 - 1e-9:
        problems.append(
            Problem.of(
                ProblemCode.FIT_NEAR_TAU,
                f"fit range starts at q={qr[0]:.2f}, close to tau-1={tau - 1:.2f}: "
                "corrections large",
            )
        )
    if qr[1] - qr[0] < _MIN_WIDTH - 1e-9:
        problems.append(
            Problem.of(ProblemCode.NARROW_Q_RANGE, f"q range {qr} narrower than {_MIN_WIDTH}")
        )
    if fit["sigma_curved"]:
        problems.append(
            Problem.of(
                ProblemCode.SIGMA_CURVED,
                f"sigma(q) is curved (slope change between the halves of the q range "
                f"z={fit['linearity_z']:.1f}): corrections to scaling, or multiscaling",
            )
        )
    return problems


@dataclass(frozen=True)
class _Refits:
    """The sensitivity refits of a moment analysis: shifted q ranges, one size left out."""

    sums: np.ndarray
    counts: np.ndarray
    run_L: np.ndarray
    Ls: np.ndarray
    weights: np.ndarray
    qs: np.ndarray
    min_sizes: int

    def run(
        self, core: Any, fit: dict[str, Any], qr: tuple[float, float], n_eff_min: np.ndarray
    ) -> tuple[list[dict[str, Any]], float, float, list[Problem]]:
        """The refits, the systematic errors of slope and tau, and the problem they may raise."""
        slope, tau = fit["slope"], fit["tau"]
        sens = self._shifted(core, qr, tau, n_eff_min) + self._dropped(qr)
        slope_sys = tau_sys = float("nan")
        finite_sens = [d for d in sens if np.isfinite(d["slope"]) and np.isfinite(d["tau"])]
        if finite_sens:
            slope_sys = max(abs(d["slope"] - slope) for d in finite_sens)
            tau_sys = max(abs(d["tau"] - tau) for d in finite_sens)
        slope_err, tau_err = _std(fit["slope_reps"]), _std(fit["tau_reps"])
        problems = []
        if np.isfinite(slope_sys) and np.isfinite(slope_err) and np.isfinite(tau_err):
            if slope_sys > 3 * max(slope_err, 1e-12) or tau_sys > 3 * max(tau_err, 1e-12):
                problems.append(
                    Problem.of(
                        ProblemCode.SYSTEMATIC_EXCEEDS_STATISTICAL,
                        f"exponents move by up to {slope_sys:.3g} (slope) / {tau_sys:.3g} (tau) "
                        "with the q range or the smallest or largest L: the systematic errors "
                        "exceed three statistical ones",
                    )
                )
        return sens, slope_sys, tau_sys, problems

    def _shifted(
        self, core: Any, qr: tuple[float, float], tau: float, n_eff_min: np.ndarray
    ) -> list[dict[str, Any]]:
        qs = self.qs
        ok_refit = n_eff_min >= _MIN_NEFF_REFIT
        q_top_refit = float(qs[ok_refit].max()) if ok_refit.any() else float(qs.max())
        floor = max(float(qs.min()), tau - 1.0 + 0.5 if np.isfinite(tau) else float(qs.min()))
        sens = []
        for change, dlo, dhi in (
            ("q_min-", -_SHIFT_LO, 0.0),
            ("q_min+", _SHIFT_LO, 0.0),
            ("q_max-", 0.0, -_SHIFT_HI),
            ("q_max+", 0.0, _SHIFT_HI),
        ):
            alt = (max(floor, qr[0] + dlo), min(float(qs.max()), q_top_refit, qr[1] + dhi))
            if abs(alt[0] - qr[0]) < 1e-9 and abs(alt[1] - qr[1]) < 1e-9:
                continue
            if alt[1] - alt[0] < _MIN_WIDTH - 1e-9:
                continue
            f2 = _fit_range(core, alt)
            if f2["n_q"] >= 3:
                d = {"change": change, "q_range": alt, "L": self.Ls.tolist()}
                sens.append(d | {"slope": f2["slope"], "tau": f2["tau"]})
        return sens

    def _dropped(self, qr: tuple[float, float]) -> list[dict[str, Any]]:
        Ls, sens = self.Ls, []
        if Ls.size > self.min_sizes:
            for change, drop in (("drop_smallest_L", Ls[0]), ("drop_largest_L", Ls[-1])):
                keep = self.run_L != drop
                kept = Ls[Ls != drop]
                core2 = _core(
                    self.sums[keep],
                    self.counts[keep],
                    self.run_L[keep],
                    kept,
                    self.weights[:, keep],
                    self.qs,
                )
                f2 = _fit_range(core2, qr)
                sens.append(
                    {
                        "change": change,
                        "q_range": qr,
                        "L": kept.tolist(),
                        "slope": f2["slope"],
                        "tau": f2["tau"],
                    }
                )
        return sens


def _result(
    options: MomentFit,
    core: Any,
    fit: dict[str, Any],
    qr: tuple[float, float],
    Ls: np.ndarray,
    n_av: np.ndarray,
    n_runs: np.ndarray,
    problems: list[Problem],
    n_eff: np.ndarray,
) -> MomentScalingResult:
    """The result of the fit on ``qr`` (no refits yet: ``*_sys`` NaN, no sensitivity)."""
    slope, tau = fit["slope"], fit["tau"]
    slope_err, tau_err = _std(fit["slope_reps"]), _std(fit["tau_reps"])
    finite = np.isfinite([slope, tau, slope_err, tau_err])
    scale_free = bool(
        np.all(finite)
        and slope > max(_Z_FLAG * slope_err, _MIN_EFFECT)
        and tau - 1.0 > max(_Z_FLAG * tau_err, _MIN_EFFECT)
        and not fit["sigma_curved"]
    )
    return MomentScalingResult(
        quantity=options.quantity.value,
        L=Ls,
        n_avalanches=n_av,
        n_runs=n_runs,
        q=options.grid,
        log_moments=core.log_m,
        sigma=core.sigma,
        sigma_err=np.array([_std(core.sigma_reps[:, j]) for j in range(options.grid.size)]),
        q_range=qr,
        slope=slope,
        slope_err=slope_err,
        tau=tau,
        tau_err=tau_err,
        intercept=fit["intercept"],
        intercept_err=_std(fit["intercept_reps"]),
        residuals=fit["residuals"],
        linearity_z=fit["linearity_z"],
        sigma_curved=fit["sigma_curved"],
        scale_free=scale_free,
        slope_sys=float("nan"),
        tau_sys=float("nan"),
        sensitivity=[],
        reliable=is_reliable(problems),
        problems=problems,
        replicates={
            "slope": fit["slope_reps"],
            "tau": fit["tau_reps"],
            "sigma": core.sigma_reps,
            "log_moments": core.log_m_reps,
        },
        n_eff=n_eff,
    )


def moment_analysis(
    ds: xr.Dataset,
    variable: str = "size",
    control: str = "L",
    run: str = "run_key",
    **kwargs: Any,
) -> MomentScalingResult:
    """:func:`fit_moment_scaling` on a concatenated catalogue (one cell: one eta, threshold).

    ``variable`` is ``"size"`` or ``"duration"``; ``control`` and ``run`` name
    the per-avalanche coordinates holding the system size and the run label.
    """
    missing = [n for n in (variable, control, run) if n not in ds.variables]
    if missing:
        raise InputError(f"catalogue lacks per-avalanche variables {missing}")
    return fit_moment_scaling(
        ds[variable].values,
        ds[control].values,
        ds[run].values,
        quantity=variable,
        **kwargs,
    )
