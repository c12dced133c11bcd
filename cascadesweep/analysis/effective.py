"""Effective exponents: the moment exponents between successive sizes, and their drift.

One number per exponent hides what the moment analysis
(:mod:`cascadesweep.analysis.moments`) sees across sizes. If
``<s^q>_L ~ L**sigma(q)`` holds only asymptotically (corrections to scaling,
a slow cut-off, a crossover), the slopes of ``log <s^q>_L`` against
``log L`` change with ``L``. :func:`effective_exponents` measures them

``pairs``
    between successive sizes L_i, L_i+1: ``sigma_i(q) = (log <s^q>_L_i+1 -
    log <s^q>_L_i) / (log L_i+1 - log L_i)``, and the line
    ``sigma_i(q) = A_i q + B_i`` over the fit's q range gives ``D_eff`` (or
    ``z_eff``) ``= A_i`` and ``tau_eff = 1 - B_i / A_i`` at the pair;
``windows``
    the same from a least-squares slope over ``width`` successive sizes
    (3 by default): less noisy, one value per window;

each with the bootstrap error of the fit (the same replicates, so the
errors and the drift are jointly resampled). The *drift* is the
least-squares slope of the pairs' exponent against ``log L`` (at the pairs'
geometric mid-points), with its bootstrap error; ``|drift / error| > 3``
(:data:`DRIFT_Z`, :attr:`EffectiveExponents.drifts`) says that one exponent
does not describe the sizes measured.

The window spread as a systematic error
---------------------------------------
:func:`window_systematic` is the largest distance of a window's exponent
from the global fit, shrunk by the window's own statistical error (the
part of the spread that noise alone explains does not count). The moment
analysis adds it to the systematic error (``sensitivity`` entry
``L_window``), because its other refits (q range moved, the smallest or the
largest size dropped) keep at least all but one size: under a slow
(stretched-exponential) cut-off every size is still in the crossover and
dropping one barely moves the fit, while the exponent measured over the
smaller and the larger sizes apart differs by much more than the
statistical error. For a clean family the windows agree within their errors
and the ingredient adds nothing.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol, TypeVar

import numpy as np


class MomentFit(Protocol):
    """What this module reads of a :class:`~cascadesweep.analysis.moments.MomentScalingResult`."""

    quantity: str
    L: np.ndarray
    q: np.ndarray
    q_range: tuple[float, float]
    log_moments: np.ndarray
    replicates: dict[str, np.ndarray]
    slope: float
    tau: float
    slope_sys: float
    tau_sys: float
    sensitivity: list[dict[str, Any]]

    @property
    def names(self) -> tuple[str, str]: ...


_Fit = TypeVar("_Fit", bound=MomentFit)

__all__ = [
    "DRIFT_Z",
    "EffectiveExponents",
    "MomentFit",
    "effective_exponents",
    "effective_summary",
    "window_systematic",
    "with_window_systematic",
]

#: |drift| above this many bootstrap errors flags an effective exponent that drifts with L.
DRIFT_Z = 3.0


@dataclass
class EffectiveExponents:
    """Local exponents of one moment analysis (module docstring).

    Attributes
    ----------
    quantity, names
        ``"size"`` (``D``, ``tau_s``) or ``"duration"`` (``z``, ``tau_t``).
    L_lo, L_hi
        Per entry, the smallest and largest size it uses.
    kind
        Per entry, ``"pair"`` or ``"window"``.
    slope, slope_err, tau, tau_err
        The local exponents and their bootstrap errors.
    drift, drift_err, drift_z
        Slope of the pairs' exponent against log L, its error and ratio.
    q_range
        The q range of the fits (the global fit's).
    """

    quantity: str
    names: tuple[str, str]
    L_lo: np.ndarray
    L_hi: np.ndarray
    kind: np.ndarray
    slope: np.ndarray
    slope_err: np.ndarray
    tau: np.ndarray
    tau_err: np.ndarray
    drift: float
    drift_err: float
    drift_z: float
    q_range: tuple[float, float]
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def drifts(self) -> bool:
        """True when the pairs' exponent changes with L by more than :data:`DRIFT_Z` errors."""
        return bool(np.isfinite(self.drift_z) and abs(self.drift_z) > DRIFT_Z)

    def rows(self) -> list[dict[str, Any]]:
        """One dict per entry (tables)."""
        a, t = self.names
        return [
            {
                "kind": str(k),
                "L_lo": float(lo),
                "L_hi": float(hi),
                a: float(s),
                f"{a}_err": float(se),
                t: float(ta),
                f"{t}_err": float(te),
            }
            for k, lo, hi, s, se, ta, te in zip(
                self.kind,
                self.L_lo,
                self.L_hi,
                self.slope,
                self.slope_err,
                self.tau,
                self.tau_err,
                strict=True,
            )
        ]


def _line(q: np.ndarray, sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    qc = q - q.mean()
    a = (sigma - sigma.mean(axis=-1, keepdims=True)) @ qc / (qc @ qc)
    return a, sigma.mean(axis=-1) - a * q.mean()


def _std(x: np.ndarray) -> np.ndarray:
    """Standard deviation over replicates (axis 0) of the finite values; NaN below two."""
    x = np.asarray(x, np.float64)
    ok = np.isfinite(x)
    n = ok.sum(axis=0)
    filled = np.where(ok, x, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = filled.sum(axis=0) / n
        var = (np.where(ok, x - mean, 0.0) ** 2).sum(axis=0) / (n - 1)
    return np.where(n >= 2, np.sqrt(var), np.nan)


def _slopes(logL: np.ndarray, log_m: np.ndarray, groups: list[np.ndarray]) -> np.ndarray:
    """sigma(q) of each group of sizes: OLS slope along the sizes axis (-2)."""
    out = []
    for g in groups:
        x = logL[g] - logL[g].mean()
        y = log_m[..., g, :]
        out.append(np.tensordot(y - y.mean(axis=-2, keepdims=True), x, axes=([-2], [0])) / (x @ x))
    return np.stack(out, axis=-2)  # (..., groups, Q)


def effective_exponents(res: MomentFit, width: int = 3) -> EffectiveExponents:
    """The local exponents between successive sizes and over windows of ``width`` sizes.

    Parameters
    ----------
    res
        A moment analysis (:func:`~cascadesweep.analysis.moments.fit_moment_scaling`),
        with its bootstrap replicates of the log moments.
    width
        Sizes per window (>= 2; windows only when there are more sizes than that).
    """
    Ls = np.asarray(res.L, np.float64)
    logL = np.log(Ls)
    q = np.asarray(res.q, np.float64)
    mask = (q >= res.q_range[0] - 1e-9) & (q <= res.q_range[1] + 1e-9)
    qs = q[mask]
    log_m = np.asarray(res.log_moments)[:, mask]
    reps = res.replicates.get("log_moments")
    reps = np.zeros((0, Ls.size, qs.size)) if reps is None else np.asarray(reps)[:, :, mask]
    groups = [np.arange(i, i + 2) for i in range(Ls.size - 1)]
    kinds = ["pair"] * len(groups)
    if Ls.size > width >= 2:
        groups += [np.arange(i, i + width) for i in range(Ls.size - width + 1)]
        kinds += ["window"] * (Ls.size - width + 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        a, b = _line(qs, _slopes(logL, log_m, groups))
        tau = 1.0 - b / a
        a_r, b_r = _line(qs, _slopes(logL, reps, groups))
        tau_r = 1.0 - b_r / a_r
    n_pairs = Ls.size - 1
    mid = np.array([logL[g].mean() for g in groups[:n_pairs]])
    drift, drift_err = float("nan"), float("nan")
    if n_pairs >= 3:
        xc = mid - mid.mean()
        drift = float(a[:n_pairs] @ xc / (xc @ xc))
        if a_r.shape[0] > 1:
            drift_err = float(_std((a_r[:, :n_pairs] @ xc / (xc @ xc))[:, None])[0])
    drift_z = drift / drift_err if drift_err > 0 and np.isfinite(drift) else float("nan")
    return EffectiveExponents(
        quantity=res.quantity,
        names=res.names,
        L_lo=np.array([Ls[g[0]] for g in groups]),
        L_hi=np.array([Ls[g[-1]] for g in groups]),
        kind=np.array(kinds),
        slope=np.asarray(a, np.float64),
        slope_err=_std(a_r),
        tau=np.asarray(tau, np.float64),
        tau_err=_std(tau_r),
        drift=drift,
        drift_err=drift_err,
        drift_z=float(drift_z),
        q_range=res.q_range,
    )


def window_systematic(res: MomentFit, width: int = 3) -> tuple[float, float]:
    """The window spread (module docstring) of (slope, tau); NaN without two windows."""
    eff = effective_exponents(res, width)
    win = eff.kind == "window"
    if win.sum() < 2:
        return float("nan"), float("nan")
    out = []
    for value, err, glob in (
        (eff.slope[win], eff.slope_err[win], res.slope),
        (eff.tau[win], eff.tau_err[win], res.tau),
    ):
        e = np.where(np.isfinite(err), err, 0.0)
        excess = np.maximum(np.abs(value - glob) - e, 0.0)
        finite = excess[np.isfinite(excess)]
        out.append(float(finite.max()) if finite.size else float("nan"))
    return out[0], out[1]


def _pm(x: float, e: float) -> str:
    return f"{x:.3f}±{e:.3f}" if np.isfinite(x) else "-"


def effective_summary(res: MomentFit | None) -> dict[str, Any]:
    """Table columns: ``<D>_eff`` (pairs, ``L_lo-L_hi:value±err``), ``<D>_drift``, ``_drift_z``.

    ``<D>_window_sys`` and ``<tau>_window_sys``: the L-window spread inside ``_sys``
    (:func:`with_window_systematic`), so that the refits' part can be told from it.
    """
    if res is None or np.asarray(res.L).size < 2:
        return {}
    eff = effective_exponents(res)
    a = eff.names[0]
    pairs = eff.kind == "pair"
    text = " ".join(
        f"{lo:g}-{hi:g}:{_pm(s, e)}"
        for lo, hi, s, e in zip(
            eff.L_lo[pairs], eff.L_hi[pairs], eff.slope[pairs], eff.slope_err[pairs], strict=True
        )
    )
    t = eff.names[1]
    window = [d for d in res.sensitivity if d.get("change") == "L_window"]
    spread = {
        f"{a}_window_sys": abs(window[0]["slope"] - res.slope) if window else float("nan"),
        f"{t}_window_sys": abs(window[0]["tau"] - res.tau) if window else float("nan"),
    }
    return {
        f"{a}_eff": text,
        f"{a}_drift": eff.drift,
        f"{a}_drift_err": eff.drift_err,
        f"{a}_drift_z": eff.drift_z,
        **spread,
    }


def with_window_systematic(res: _Fit) -> _Fit:
    """``res`` with the window spread added in quadrature to its systematic errors.

    The spread enters the ``sensitivity`` list as the entry ``L_window`` (its
    ``slope`` and ``tau`` are the global values moved by the spread), so the
    sensitivity table shows where the systematic error came from.
    """
    d_slope, d_tau = window_systematic(res)
    if not (np.isfinite(d_slope) and np.isfinite(d_tau)):
        return res
    res.sensitivity.append(
        {
            "change": "L_window",
            "q_range": res.q_range,
            "L": np.asarray(res.L).tolist(),
            "slope": res.slope + d_slope,
            "tau": res.tau + d_tau,
        }
    )
    res.slope_sys = float(np.hypot(np.nan_to_num(res.slope_sys), d_slope))
    res.tau_sys = float(np.hypot(np.nan_to_num(res.tau_sys), d_tau))
    return res
