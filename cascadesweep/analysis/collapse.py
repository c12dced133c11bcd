"""Data collapse of complementary cumulative distributions, for thresholds and system sizes.

One engine, two uses. Curves ``P_c(x; lambda)`` measured at several values of
a control ``lambda`` are assumed to obey ``P_c(x) = x**(1 - tau) F(x / s_c)``
with a cut-off ``s_c ~ lambda**c``. Then

    ``Y = lambda**(c (tau - 1)) P_c``  against  ``X = x lambda**(-c)``

collapses onto ``X**(1 - tau) F(X)``. The engine fits ``(tau, c)``.

Sign conventions (``convention``):

``"size"`` (finite-size scaling, paper Eq. 6, control ``L``)
    ``s_c = L**D``: ``c = D``; rescaled ``L**(D (tau-1)) P_c`` against
    ``s / L**D``. (The paper prints ``s L^D``; with ``s_c ~ L^D`` the
    argument of the scaling function is ``s / L^D``.)
``"threshold"`` (tracked data, paper Eq. 4, control ``phi_th``)
    ``s_c = phi**(-sigma)``: ``c = -sigma``; rescaled
    ``phi**(sigma (1 - tau)) P_c`` against ``s phi**sigma``.
``"generic"``
    reports ``c`` itself.

Quality measures
----------------
``objective`` (the paper's, Methods "Numerical data collapse analysis"): in
the interval of ``log10 X`` common to all curves, each curve's ``log10 Y`` is
interpolated by a spline of order 2 at 10 equispaced points; the objective is
the sum over the points of the variance across curves. It is minimised.
Its value has no absolute meaning (it scales with the data).

``quality`` (normalised, in the spirit of Houdayer & Hartmann, PRB 70, 014418):
the mean over all points of ``(y_ij - ybar_ij)**2 / (dy_ij**2 + dybar_ij**2)``
where ``ybar_ij`` is the mean of the other curves interpolated (linearly in
log-log) at ``X_ij`` and ``dy`` the binomial error of ``log10 P_c``. It is
about 1 when the curves agree within their statistical errors and grows as
the square of the misfit in units of the errors: ``quality <= 3`` is reported
as a good collapse.

Errors come from a bootstrap over runs (the independent units); runs that
feed several curves (several thresholds of one recording) are resampled
jointly, so curves keep their correlations.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.interpolate import make_interp_spline
from scipy.optimize import minimize

from cascadesweep.analysis.distributions import (
    as_samples,
    bootstrap_weights,
    log_spaced_points,
    log_spaced_points_between,
    run_counts_above,
)
from cascadesweep.analysis.problems import (
    Problem,
    ProblemCode,
    is_reliable,
    problem_columns,
)
from cascadesweep.choices import Convention, parse_choice
from cascadesweep.errors import AnalysisError, InputError

__all__ = [
    "CollapseFit",
    "CollapseResult",
    "collapse_ccdfs",
    "collapse_counts",
    "collapse_objective",
    "collapse_points",
    "collapse_quality",
]

GOOD_QUALITY = 3.0
_CONVENTIONS = {
    Convention.SIZE: ("D", 1.0),
    Convention.THRESHOLD: ("sigma", -1.0),
    Convention.GENERIC: ("c", 1.0),
}
_PENALTY = 1e6


@dataclass
class CollapseResult:
    """Result of :func:`collapse_ccdfs`.

    Attributes
    ----------
    convention, exponent_name
        ``"size"`` (``D``), ``"threshold"`` (``sigma``) or ``"generic"`` (``c``).
    control
        The control value of each curve.
    tau, tau_err, exponent, exponent_err, c, c_err
        Fitted exponents (``c`` is the cut-off exponent, ``s_c ~ lambda**c``;
        ``exponent`` is ``D = c`` or ``sigma = -c``) and bootstrap errors
        (statistical).
    tau_sys, exponent_sys
        Systematic errors: the largest change of the exponents when the
        curve of the smallest, or of the largest, control value is left out
        (NaN with fewer than 3 curves).
    objective
        The paper's objective at the optimum.
    quality
        The normalised quality at the optimum (about 1: collapse within errors).
    quality_fit
        ``(tau, c)`` minimising the normalised quality (a second estimate).
    good
        ``quality <= GOOD_QUALITY``.
    overlap
        The common ``log10 X`` interval at the optimum.
    starts
        Every start of the multistart and the optimum it reached.
    curves
        Per curve: ``x``, ``p`` (the ccdf points used), ``dlogp`` (errors of
        ``log10 p``).
    reliable, problems
        False when a problem of severity ``unreliable`` was found; every
        :class:`~cascadesweep.analysis.problems.Problem` found.
    replicates
        Bootstrap replicates of ``tau`` and ``c``.
    """

    convention: str
    exponent_name: str
    control: np.ndarray
    tau: float
    tau_err: float
    c: float
    c_err: float
    exponent: float
    exponent_err: float
    objective: float
    quality: float
    quality_fit: tuple[float, float]
    good: bool
    overlap: tuple[float, float]
    tau_sys: float = float("nan")
    exponent_sys: float = float("nan")
    starts: list[dict[str, float]] = field(default_factory=list)
    curves: list[dict[str, np.ndarray]] = field(default_factory=list)
    reliable: bool = True
    problems: list[Problem] = field(default_factory=list)
    replicates: dict[str, np.ndarray] = field(default_factory=dict)

    def rescaled(
        self, tau: float | None = None, c: float | None = None
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        """Rescaled curves ``(X, Y)`` at the fitted (or given) exponents."""
        tau = self.tau if tau is None else tau
        c = self.c if c is None else c
        return [
            (cur["x"] * lam ** (-c), cur["p"] * lam ** (c * (tau - 1.0)))
            for cur, lam in zip(self.curves, self.control, strict=True)
        ]

    def summary(self, prefix: str = "") -> dict[str, Any]:
        """Flat dict of exponents, errors and quality (for tables and MLflow)."""
        e = self.exponent_name
        return {
            f"{prefix}tau": self.tau,
            f"{prefix}tau_err": self.tau_err,
            f"{prefix}tau_sys": self.tau_sys,
            f"{prefix}{e}": self.exponent,
            f"{prefix}{e}_err": self.exponent_err,
            f"{prefix}{e}_sys": self.exponent_sys,
            f"{prefix}objective": self.objective,
            f"{prefix}quality": self.quality,
            f"{prefix}good": self.good,
            f"{prefix}reliable": self.reliable,
            **problem_columns(self.problems, prefix),
        }


@dataclass
class _Curves:
    loglam: np.ndarray  # (K,)
    logx: list[np.ndarray]
    logp: list[np.ndarray]
    dlogp: list[np.ndarray]
    _splines: dict[int, list[Any]] = field(default_factory=dict)

    def splines(self, order: int) -> list[Any]:
        """Interpolating splines of ``log10 P_c`` against ``log10 x``, one per curve (cached).

        Rescaling only translates a curve in both axes, and an interpolating
        spline of translated data is the translated spline, so these serve
        every trial exponent.
        """
        if order not in self._splines:
            self._splines[order] = [
                make_interp_spline(x, y, k=min(order, x.size - 1))
                for x, y in zip(self.logx, self.logp, strict=True)
            ]
        return self._splines[order]


def _rescale(cv: _Curves, tau: float, c: float) -> tuple[list[np.ndarray], list[np.ndarray]]:
    X = [lx - c * ll for lx, ll in zip(cv.logx, cv.loglam, strict=True)]
    Y = [lp + c * (tau - 1.0) * ll for lp, ll in zip(cv.logp, cv.loglam, strict=True)]
    return X, Y


def _overlap(X: list[np.ndarray]) -> tuple[float, float]:
    return max(float(x[0]) for x in X), min(float(x[-1]) for x in X)


def collapse_objective(
    cv: _Curves, tau: float, c: float, spline_order: int = 2, n_interp: int = 10
) -> float:
    """The paper's collapse objective: summed variance of spline-interpolated curves.

    Returns a large penalty growing with the gap when the rescaled curves
    share no interval of ``log10 X``.
    """
    shift_x = c * cv.loglam
    shift_y = c * (tau - 1.0) * cv.loglam
    lo = max(float(x[0] - sx) for x, sx in zip(cv.logx, shift_x, strict=True))
    hi = min(float(x[-1] - sx) for x, sx in zip(cv.logx, shift_x, strict=True))
    if not hi > lo:
        return _PENALTY * (1.0 + lo - hi)
    grid = np.linspace(lo, hi, n_interp)
    vals = np.empty((cv.loglam.size, n_interp))
    for i, spl in enumerate(cv.splines(spline_order)):
        # the spline of the rescaled curve, evaluated through the original one
        vals[i] = spl(np.clip(grid + shift_x[i], cv.logx[i][0], cv.logx[i][-1])) + shift_y[i]
    return float(vals.var(axis=0).sum())


def collapse_quality(cv: _Curves, tau: float, c: float) -> float:
    """Normalised collapse quality: mean squared misfit to the other curves in error units."""
    X, Y = _rescale(cv, tau, c)
    num = 0.0
    n = 0
    for i in range(len(X)):
        others = [k for k in range(len(X)) if k != i]
        xi, yi, di = X[i], Y[i], cv.dlogp[i]
        ysum = np.zeros(xi.size)
        vsum = np.zeros(xi.size)
        cnt = np.zeros(xi.size)
        for k in others:
            inside = (xi >= X[k][0]) & (xi <= X[k][-1])
            if not inside.any():
                continue
            ysum[inside] += np.interp(xi[inside], X[k], Y[k])
            vsum[inside] += np.interp(xi[inside], X[k], cv.dlogp[k] ** 2)
            cnt[inside] += 1
        use = (cnt > 0) & (di > 0)
        if not use.any():
            continue
        ybar = ysum[use] / cnt[use]
        var = di[use] ** 2 + vsum[use] / cnt[use] ** 2
        num += float(np.sum((yi[use] - ybar) ** 2 / var))
        n += int(use.sum())
    return num / n if n else float("inf")


def _prepare(
    curves: Sequence[np.ndarray],
    control: np.ndarray,
    runs: Sequence[np.ndarray] | None,
    n_points: int,
    min_tail: int,
    x_min: float | None,
) -> tuple[np.ndarray, list[dict[str, Any]], np.ndarray, np.ndarray]:
    """Points, ccdfs and per-run tail counts per curve; run signatures for the bootstrap."""
    lam = np.asarray(control, dtype=np.float64).ravel()
    problems = []
    if len(curves) != lam.size:
        problems.append(f"{len(curves)} curves for {lam.size} control values")
    if len(curves) < 2:
        problems.append(f"a collapse needs at least 2 curves, got {len(curves)}")
    if lam.size and (np.any(~np.isfinite(lam)) or np.any(lam <= 0)):
        problems.append(f"control values must be finite and > 0, got {lam.tolist()}")
    if lam.size != np.unique(lam).size:
        problems.append(f"control values must be distinct, got {lam.tolist()}")
    if runs is not None and len(runs) != len(curves):
        problems.append(f"{len(runs)} run arrays for {len(curves)} curves")
    if problems:
        raise InputError("; ".join(problems))
    data = []
    for i, smp in enumerate(curves):
        s_all = as_samples(smp, f"curve {i} (L or φ_th = {lam[i]:g})")
        keep = np.ones(s_all.size, bool) if x_min is None else s_all >= x_min
        s = s_all[keep]
        if s.size < 2 * min_tail:
            raise AnalysisError(
                f"curve {i} (L or φ_th = {lam[i]:g}) has {s.size} samples"
                f"{'' if x_min is None else f' >= x_min={x_min:g}'}; need at least {2 * min_tail}"
            )
        if runs is None:  # independent samples: each its own unit, distinct across curves
            r = np.arange(s.size, dtype=np.int64) + np.int64(i) * np.int64(2**40)
        else:
            r_all = np.asarray(runs[i]).ravel()
            if r_all.size != s_all.size:
                raise InputError(f"curve {i}: {r_all.size} run labels for {s_all.size} samples")
            r = r_all[keep]
        x = log_spaced_points(s, n_points=n_points, min_tail=min_tail)
        _check_points(x, i, lam[i])
        above, counts, labels = run_counts_above(s, r, x)
        data.append({"x": x, "above": above, "counts": counts, "labels": labels})
    uniq, sig = _strata(data)
    return lam, data, uniq, sig


def _check_points(x: np.ndarray, i: int, lam: float) -> None:
    if x.size < 4:
        raise AnalysisError(
            f"curve {i} (L or φ_th = {lam:g}) spans too narrow a range ({x.tolist()}) "
            "for a collapse: a degenerate distribution"
        )


def collapse_points(
    n: int, lo: float, hi: float, i: int, lam: float, n_points: int = 40, min_tail: int = 10
) -> np.ndarray:
    """The points where :func:`collapse_ccdfs` evaluates curve ``i`` (``x_min`` None).

    From the curve's number of samples ``n``, its smallest ``lo`` and its
    ``min_tail``-th largest ``hi``; the same errors as :func:`collapse_ccdfs`.
    """
    if n < 2 * min_tail:
        raise AnalysisError(
            f"curve {i} (L or φ_th = {lam:g}) has {n} samples; need at least {2 * min_tail}"
        )
    x = log_spaced_points_between(lo, hi, n_points)
    _check_points(x, i, lam)
    return x


def _strata(data: Sequence[dict[str, Any]]) -> tuple[np.ndarray, np.ndarray]:
    """All run labels, and each run's bootstrap stratum: the set of curves it feeds."""
    all_labels = [d["labels"] for d in data]
    uniq = np.unique(np.concatenate(all_labels))
    # signature of each run: the set of curves it feeds -> bootstrap strata
    members: list[list[int]] = [[] for _ in range(uniq.size)]
    for i, labels in enumerate(all_labels):
        for j in np.searchsorted(uniq, labels):
            members[j].append(i)
    codes: dict[tuple[int, ...], int] = {}
    sig = np.array([codes.setdefault(tuple(m), len(codes)) for m in members], dtype=np.int64)
    return uniq, sig


def _curves_from(
    lam: np.ndarray, data: list[dict[str, Any]], w: list[np.ndarray] | None
) -> _Curves:
    logx, logp, dlogp = [], [], []
    for i, d in enumerate(data):
        if w is None:
            above, n = d["above"].sum(axis=0), d["counts"].sum()
        else:
            above, n = w[i] @ d["above"], w[i] @ d["counts"]
        keep = above > 0
        p = above[keep] / n
        logx.append(np.log10(d["x"][keep]))
        logp.append(np.log10(p))
        dlogp.append(np.sqrt(np.maximum(1.0 - p, 0.0) / (n * p)) / np.log(10.0))
    return _Curves(np.log10(lam), logx, logp, dlogp)


def _minimise(
    fun: Any, x0: tuple[float, float], bounds: tuple[tuple[float, float], ...]
) -> tuple[np.ndarray, float]:
    def wrapped(v: np.ndarray) -> float:
        if not (bounds[0][0] <= v[0] <= bounds[0][1] and bounds[1][0] <= v[1] <= bounds[1][1]):
            return _PENALTY * 10
        return float(fun(v[0], v[1]))

    res = minimize(
        wrapped,
        np.asarray(x0, dtype=np.float64),
        method="Nelder-Mead",
        options={"xatol": 1e-4, "fatol": 1e-14, "maxiter": 600},
    )
    return res.x, float(res.fun)


def _guess(cv: _Curves, data: list[dict[str, Any]]) -> tuple[float, float]:
    """Starting point: c from how the tail point moves with lambda, tau from a ccdf slope."""
    tails = np.array([lx[-1] for lx in cv.logx])
    xc = cv.loglam - cv.loglam.mean()
    c0 = float(xc @ (tails - tails.mean()) / (xc @ xc))
    i = int(np.argmax(tails))
    lx, lp = cv.logx[i], cv.logp[i]
    m = max(3, lx.size // 3)
    slope = np.polyfit(lx[:m], lp[:m], 1)[0] if lx[m - 1] > lx[0] else -0.5
    return float(min(max(1.0 - slope, 1.05), 4.0)), c0


@dataclass(frozen=True)
class CollapseFit:
    """The options of a collapse fit, parsed once (:func:`collapse_ccdfs`, :func:`collapse_counts`).

    Attributes
    ----------
    convention
        :class:`~cascadesweep.choices.Convention` of the cut-off's sign.
    start
        ``(tau, exponent)`` to add to the multistart (in the convention's sign).
    tau_bounds
        Range searched for ``tau``.
    spline_order, n_interp
        The paper's objective: spline order and number of interpolation points.
    n_boot, seed
        Bootstrap replicates (0: no errors) and their seed.
    min_overlap
        Fewest decades of common ``X`` range for a trusted collapse.
    """

    convention: Convention = Convention.SIZE
    start: tuple[float, float] | None = None
    tau_bounds: tuple[float, float] = (0.0, 5.0)
    spline_order: int = 2
    n_interp: int = 10
    n_boot: int = 100
    seed: int | None = 0
    min_overlap: float = 0.5

    def __post_init__(self) -> None:
        if self.spline_order < 1 or self.n_interp < 2:
            raise InputError(
                f"need spline_order >= 1 and n_interp >= 2, got {self.spline_order}, "
                f"{self.n_interp}"
            )


def collapse_ccdfs(
    curves: Sequence[np.ndarray],
    control: Sequence[float] | np.ndarray,
    runs: Sequence[np.ndarray] | None = None,
    *,
    convention: Convention | str = Convention.SIZE,
    start: tuple[float, float] | None = None,
    tau_bounds: tuple[float, float] = (0.0, 5.0),
    n_points: int = 40,
    min_tail: int = 10,
    x_min: float | None = None,
    spline_order: int = 2,
    n_interp: int = 10,
    n_boot: int = 100,
    seed: int | None = 0,
    min_overlap: float = 0.5,
) -> CollapseResult:
    """Fit the exponents that collapse ccdfs measured at several values of a control.

    Parameters
    ----------
    curves
        Per control value, the samples (sizes or durations) whose ccdf is collapsed.
    control
        The control value of each curve (``L`` or ``phi_th``), distinct, ``> 0``.
    runs
        Per curve, a run label per sample; a label shared between curves
        (one recording at several thresholds) is resampled jointly. None:
        samples are independent (bootstrap over samples).
    convention
        ``"size"`` (``s_c = L**D``, Eq. 6), ``"threshold"`` (``s_c = phi**-sigma``,
        Eq. 4) or ``"generic"`` (``s_c = lambda**c``); see the module docstring.
    n_points, min_tail, x_min
        Each ccdf is evaluated at ``n_points`` log-spaced points from
        ``max(min, x_min)`` to the last value with ``min_tail`` samples above.
    start, tau_bounds, spline_order, n_interp, n_boot, seed, min_overlap
        The fit's options, as in :class:`CollapseFit` (which holds them).

    Returns
    -------
    CollapseResult

    Raises
    ------
    InputError
        Bad control values, mismatched runs, unknown convention.
    AnalysisError
        Fewer than 2 usable curves, or a curve too small or degenerate.
    """
    conv = parse_choice(Convention, convention, "convention")
    fit = CollapseFit(conv, start, tau_bounds, spline_order, n_interp, n_boot, seed, min_overlap)
    lam, data, labels, sig = _prepare(curves, np.asarray(control), runs, n_points, min_tail, x_min)
    return _collapse(lam, data, labels, sig, fit)


def collapse_counts(
    curves: Sequence[dict[str, Any]],
    control: Sequence[float] | np.ndarray,
    fit: CollapseFit = CollapseFit(),
) -> CollapseResult:
    """:func:`collapse_ccdfs` from per-run counts at each curve's points.

    Parameters
    ----------
    curves
        Per control value: ``x`` (the points, :func:`collapse_points`),
        ``above`` ``(R_i, X_i)`` per run the samples ``>= x``, ``counts``
        ``(R_i,)`` per run the samples, ``labels`` ``(R_i,)`` the run labels, sorted.
    control
        As in :func:`collapse_ccdfs`.
    fit
        The fit's options (:class:`CollapseFit`: those of :func:`collapse_ccdfs`).

    Notes
    -----
    The same counts give :func:`collapse_ccdfs`'s numbers bit for bit (same
    strata, same bootstrap draws).
    """
    lam = np.asarray(control, dtype=np.float64).ravel()
    if len(curves) != lam.size or len(curves) < 2:
        raise InputError(f"a collapse needs at least 2 curves, one per control value: {lam}")
    data = [dict(c) for c in curves]
    labels, sig = _strata(data)
    return _collapse(lam, data, labels, sig, fit)


Objective = Callable[..., float]


def _collapse(
    lam: np.ndarray,
    data: list[dict[str, Any]],
    labels: np.ndarray,
    sig: np.ndarray,
    fit: CollapseFit,
) -> CollapseResult:
    """The collapse of the curves ``data`` at the control values ``lam`` (runs: ``labels``,
    strata ``sig``): multistart, problems, bootstrap errors, leave-one-curve-out systematics."""
    name, sign = _CONVENTIONS[fit.convention]
    cv = _curves_from(lam, data, None)
    bounds = ((fit.tau_bounds[0], fit.tau_bounds[1]), (-20.0, 20.0))

    def obj(t: float, c: float, cvs: _Curves = cv) -> float:
        return collapse_objective(cvs, t, c, fit.spline_order, fit.n_interp)

    starts, (tau, c), fbest = _multistart(cv, data, fit, obj, bounds, sign)
    quality = collapse_quality(cv, tau, c)
    qx, _ = _minimise(lambda t, cc: collapse_quality(cv, t, cc), (tau, c), bounds)
    X, _ = _rescale(cv, tau, c)
    lo, hi = _overlap(X)
    good = bool(quality <= GOOD_QUALITY)
    problems = _optimum_problems(starts, (tau, c), fbest, hi - lo, quality, fit.min_overlap)
    reps_tau, reps_c, more = _bootstrap(lam, data, labels, sig, fit, obj, bounds, (tau, c))
    problems += more
    tau_err = float(np.nanstd(reps_tau, ddof=1)) if np.isfinite(reps_tau).sum() > 1 else np.nan
    c_err = float(np.nanstd(reps_c, ddof=1)) if np.isfinite(reps_c).sum() > 1 else np.nan
    tau_sys, c_sys = _leave_one_out(lam, data, obj, bounds, (tau, c))
    if not np.isfinite(tau_err):
        problems.append(Problem.of(ProblemCode.NO_BOOTSTRAP_ERROR, "no bootstrap errors"))
    reliable = is_reliable(problems)  # a poor collapse (not good) is unreliable too
    out_curves = [
        {"x": 10.0**lx, "p": 10.0**lp, "dlogp": dl}
        for lx, lp, dl in zip(cv.logx, cv.logp, cv.dlogp, strict=True)
    ]
    return CollapseResult(
        convention=fit.convention.value,
        exponent_name=name,
        control=lam,
        tau=tau,
        tau_err=tau_err,
        c=c,
        c_err=c_err,
        exponent=sign * c,
        exponent_err=c_err,
        objective=fbest,
        quality=quality,
        quality_fit=(float(qx[0]), float(sign * qx[1])),
        good=good,
        overlap=(lo, hi),
        tau_sys=tau_sys,
        exponent_sys=c_sys,
        starts=starts,
        curves=out_curves,
        reliable=reliable,
        problems=problems,
        replicates={"tau": reps_tau, "c": reps_c},
    )


def _multistart(
    cv: _Curves,
    data: list[dict[str, Any]],
    fit: CollapseFit,
    obj: Objective,
    bounds: tuple[tuple[float, float], ...],
    sign: float,
) -> tuple[list[dict[str, float]], tuple[float, float], float]:
    """Every start's optimum, the best ``(tau, c)`` and its objective."""
    tspan = bounds[0]
    tau0, c0 = _guess(cv, data)
    starts_in = [(tau0 + dt, c0 * f) for dt in (-0.3, 0.0, 0.3) for f in (0.7, 1.0, 1.4)]
    if fit.start is not None:
        starts_in.insert(0, (float(fit.start[0]), sign * float(fit.start[1])))
    starts = []
    best: tuple[np.ndarray, float] | None = None
    for s0 in starts_in:
        if not tspan[0] <= s0[0] <= tspan[1]:
            continue
        x, f = _minimise(obj, s0, bounds)
        starts.append(
            {"tau0": s0[0], "c0": s0[1], "tau": float(x[0]), "c": float(x[1]), "objective": f}
        )
        if best is None or f < best[1]:
            best = (x, f)
    if best is None:
        raise InputError(f"no start inside tau_bounds {fit.tau_bounds}")
    return starts, (float(best[0][0]), float(best[0][1])), best[1]


def _optimum_problems(
    starts: list[dict[str, float]],
    optimum: tuple[float, float],
    fbest: float,
    overlap: float,
    quality: float,
    min_overlap: float,
) -> list[Problem]:
    """No or small overlap, an ambiguous optimum, a poor collapse."""
    tau, c = optimum
    problems: list[Problem] = []
    if fbest >= _PENALTY:
        problems.append(
            Problem.of(ProblemCode.NO_OVERLAP, "no exponents give overlapping rescaled curves")
        )
    if overlap < min_overlap:
        problems.append(
            Problem.of(
                ProblemCode.SMALL_OVERLAP,
                f"common X range {overlap:.2f} decades < min_overlap={min_overlap}",
            )
        )
    near = [
        d
        for d in starts
        if d["objective"] <= fbest * 1.05 + 1e-15
        and (abs(d["tau"] - tau) > 0.05 or abs(d["c"] - c) > 0.05 * max(1.0, abs(c)))
    ]
    if near:
        problems.append(
            Problem.of(
                ProblemCode.AMBIGUOUS_OPTIMUM,
                f"{len(near)} other starts reach an equally good collapse elsewhere",
            )
        )
    if not quality <= GOOD_QUALITY:
        problems.append(
            Problem.of(
                ProblemCode.POOR_COLLAPSE,
                f"normalised quality {quality:.2f} > {GOOD_QUALITY}: curves do not collapse",
            )
        )
    return problems


def _bootstrap(
    lam: np.ndarray,
    data: list[dict[str, Any]],
    labels: np.ndarray,
    sig: np.ndarray,
    fit: CollapseFit,
    obj: Objective,
    bounds: tuple[tuple[float, float], ...],
    optimum: tuple[float, float],
) -> tuple[np.ndarray, np.ndarray, list[Problem]]:
    """Replicates of ``(tau, c)`` over runs (stratified by ``sig``) and their problems."""
    n_boot = fit.n_boot
    reps_tau, reps_c = np.full(0, np.nan), np.full(0, np.nan)
    problems: list[Problem] = []
    if n_boot <= 0:
        return reps_tau, reps_c, problems
    rng = np.random.default_rng(fit.seed)
    w_all = bootstrap_weights(sig, n_boot, rng)
    reps_tau, reps_c = np.full(n_boot, np.nan), np.full(n_boot, np.nan)
    pos = [np.searchsorted(labels, d["labels"]) for d in data]
    for b in range(n_boot):
        cvb = _curves_from(lam, data, [w_all[b, p] for p in pos])
        if any(lx.size < 3 for lx in cvb.logx):
            continue
        xb, fb = _minimise(lambda t, cc, cvs=cvb: obj(t, cc, cvs), optimum, bounds)
        if fb < _PENALTY:
            reps_tau[b], reps_c[b] = xb
    n_ok = int(np.isfinite(reps_tau).sum())
    if n_ok < 0.9 * n_boot:
        problems.append(
            Problem.of(
                ProblemCode.FEW_BOOTSTRAP_FITS,
                f"only {n_ok} of {n_boot} bootstrap fits succeeded",
            )
        )
    if labels.size < 2 * len(np.unique(sig)):
        problems.append(
            Problem.of(
                ProblemCode.FEW_RUNS_PER_CURVE,
                "fewer than 2 runs per curve: bootstrap errors unreliable",
            )
        )
    return reps_tau, reps_c, problems


def _leave_one_out(
    lam: np.ndarray,
    data: list[dict[str, Any]],
    obj: Objective,
    bounds: tuple[tuple[float, float], ...],
    optimum: tuple[float, float],
) -> tuple[float, float]:
    """Systematic errors: refits without the curve of the smallest / the largest control value."""
    tau, c = optimum
    tau_sys = c_sys = float("nan")
    if lam.size >= 3:
        order = np.argsort(lam)
        moves = []
        for keep in (order[1:], order[:-1]):
            cvk = _curves_from(lam[keep], [data[i] for i in keep], None)
            xk, fk = _minimise(lambda t, cc, cvs=cvk: obj(t, cc, cvs), optimum, bounds)
            if fk < _PENALTY:
                moves.append((abs(float(xk[0]) - tau), abs(float(xk[1]) - c)))
        if moves:
            tau_sys = max(m[0] for m in moves)
            c_sys = max(m[1] for m in moves)
    return tau_sys, c_sys
