"""Synthetic avalanche catalogues with known exponents, for validation and benchmarks.

Each generator returns a :class:`SyntheticSample`: flat NumPy arrays (one entry
per avalanche) of ``size``, ``duration``, the control ``L`` and a ``run`` label,
plus the exponents the sample was built with. :func:`to_catalogues` turns one
into per-run catalogues of the schema in :mod:`cascadesweep.catalogue`.

Laws
----
Truncated power law (:func:`truncated_power_law`): the continuous size
``x = max(1, min(P, s_c E))`` (``P`` Pareto with ``P(P > x) = x**(1 - tau_s)``,
``E`` standard exponential, ``s_c = a * L**D``) has the ccdf
``P(X >= x) = x**(1 - tau_s) * exp(-x / s_c)`` for ``x >= 1``: exactly the
finite-size scaling form ``x**(1-tau) F(x / L**D)`` with ``F(y) = exp(-y)``
and an L-independent normalisation, so ``<x^q> ~ L**(D (q + 1 - tau_s))`` up
to corrections ``~ s_c**-(q+1-tau_s)``. Sizes are ``s = floor(x)``, so
``P(S >= k) = k**(1 - tau_s) exp(-k / s_c)`` holds exactly at every integer
``k >= 1`` (an exact collapse). The duration partner is ``t = rint(x**(1/m))``
with ``m = D / z`` (rounding, unlike truncation, biases moments only at second
order in ``1/t_c``, which matters as ``t_c`` is small): then ``t_c ~ L**z``,
``tau_t = 1 + m (tau_s - 1)`` and ``<s>(t) ~ t**m``.

Critical branching process (:func:`branching_process`): Galton-Watson with
Poisson(``p``) offspring, ``1 - p = c L**(-D/2)``; size = total progeny,
duration = number of generations. Mean field: ``tau_s = 3/2``, ``tau_t = 2``,
``m = 2``, ``s_c ~ (1-p)**-2 ~ L**D`` and ``t_c ~ (1-p)**-1 ~ L**(D/2)``.

Exponential null (:func:`exponential_null`): geometric sizes with a scale
``a * L**D`` (``D = 0``: no size dependence); no power-law regime.

Multiscaling (:func:`multiscaling_cascade`): a binomial multiplicative
cascade with ``log2 L`` levels, ``sigma(q) = log2((a**q + b**q) / 2)``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import xarray as xr

from cascadesweep.errors import InputError
from cascadesweep.kernels.avalanches import (
    REC_DURATION,
    REC_NINIT,
    REC_SINCE,
    REC_SIZE,
    REC_START,
    RECORD_COLUMNS,
)

__all__ = [
    "SyntheticSample",
    "branching_process",
    "exponential_null",
    "multiscaling_cascade",
    "to_catalogues",
    "truncated_power_law",
    "with_perturbations",
]


@dataclass(frozen=True)
class SyntheticSample:
    """A synthetic catalogue as flat arrays, with the exponents it was built with.

    Attributes
    ----------
    size, duration
        int64, one per avalanche (``1 <= duration <= size``).
    L
        Control (system size) of each avalanche's run.
    run
        int64 run label, unique across the whole sample.
    truth
        Exponents of the generating law (``tau_s``, ``D``, ``tau_t``, ``z``, ``m``
        where defined).
    """

    size: np.ndarray
    duration: np.ndarray
    L: np.ndarray
    run: np.ndarray
    truth: dict[str, float] = field(default_factory=dict)
    start: np.ndarray | None = None
    since: np.ndarray | None = None
    spontaneous: np.ndarray | None = None
    period: int | None = None


def with_perturbations(
    sample: SyntheticSample,
    period: int = 250,
    delay_mean: float = 2.0,
    background_per_frame: float = 0.0,
    background_N_ref: float = 48_400.0,
    background_size_mean: float = 1.5,
    seed: int | None = 0,
) -> SyntheticSample:
    """Place a sample's avalanches after leader perturbations and mix in spontaneous ones.

    Each avalanche of ``sample`` is *induced*: it starts a random delay
    (geometric, mean ``delay_mean`` frames) after its own perturbation, one
    perturbation every ``period`` frames. Spontaneous avalanches (noise-driven,
    as in a large box) are added to every run at ``background_per_frame *
    L**2 / background_N_ref`` starts per frame (their number grows like N),
    uniform in time, with geometric sizes of mean ``background_size_mean``
    and duration 1. The result carries ``start``, ``since`` (frames since the
    last perturbation) and the truth ``spontaneous``.
    """
    if period < 2 or delay_mean <= 0 or background_per_frame < 0 or background_size_mean < 1:
        raise InputError(
            "with_perturbations: period >= 2, delay_mean > 0, background_per_frame >= 0 and "
            f"background_size_mean >= 1 needed (got {period}, {delay_mean}, "
            f"{background_per_frame}, {background_size_mean})"
        )
    rng = np.random.default_rng(seed)
    parts: list[tuple[np.ndarray, ...]] = []
    for r in np.unique(sample.run):
        sel = np.flatnonzero(sample.run == r)
        n = sel.size
        L = float(sample.L[sel[0]])
        delay = np.minimum(rng.geometric(1.0 / (1.0 + delay_mean), n) - 1, period - 1)
        start = np.arange(n) * period + delay
        rate = background_per_frame * L * L / background_N_ref
        n_bg = int(rng.poisson(rate * n * period))
        bg_start = rng.integers(0, n * period, n_bg)
        bg_size = rng.geometric(1.0 / background_size_mean, n_bg)
        parts.append(
            (
                np.concatenate([sample.size[sel], bg_size]),
                np.concatenate([sample.duration[sel], np.ones(n_bg, np.int64)]),
                np.full(n + n_bg, L),
                np.full(n + n_bg, r),
                np.concatenate([start, bg_start]),
                np.concatenate([np.zeros(n, bool), np.ones(n_bg, bool)]),
            )
        )
    size, dur, Lc, run, start, spont = (np.concatenate(c) for c in zip(*parts, strict=True))
    order = np.lexsort((start, run))
    return SyntheticSample(
        size=size[order].astype(np.int64),
        duration=dur[order].astype(np.int64),
        L=Lc[order],
        run=run[order].astype(np.int64),
        truth=dict(sample.truth),
        start=start[order].astype(np.int64),
        since=(start[order] % period).astype(np.int64),
        spontaneous=spont[order],
        period=period,
    )


def _check_grid(L_values: Sequence[float], n_runs: int, n_per_run: int) -> np.ndarray:
    Ls = np.asarray(L_values, dtype=np.float64)
    problems = []
    if Ls.size == 0 or np.any(Ls <= 0):
        problems.append(f"L_values must be non-empty and > 0, got {Ls.tolist()}")
    if n_runs < 1:
        problems.append(f"n_runs must be >= 1, got {n_runs}")
    if n_per_run < 1:
        problems.append(f"n_per_run must be >= 1, got {n_per_run}")
    if problems:
        raise InputError("; ".join(problems))
    return Ls


#: One size's draw: ``(rng, L, n) -> (size, duration)``, ``n`` avalanches at that size.
_Draw = Callable[[np.random.Generator, float, int], tuple[np.ndarray, np.ndarray]]


def _sample_per_size(
    grid: tuple[Sequence[float], int, int],
    problems: list[str],
    seed: int | None,
    draw: _Draw,
    truth: dict[str, float],
) -> SyntheticSample:
    """The families' scaffolding: check, draw ``n_runs * n_per_run`` avalanches per size, label.

    ``grid`` is ``(L_values, n_runs, n_per_run)``; the grid is checked first, then the
    family's own ``problems`` (all of them in one error). One generator from ``seed`` serves
    the sizes in order, so a family's numbers depend only on its arguments.
    """
    L_values, n_runs, n_per_run = grid
    Ls = _check_grid(L_values, n_runs, n_per_run)
    if problems:
        raise InputError("; ".join(problems))
    rng = np.random.default_rng(seed)
    parts = [draw(rng, float(L), n_runs * n_per_run) for L in Ls]
    size = np.concatenate([p[0] for p in parts]).astype(np.int64)
    duration = np.concatenate([p[1] for p in parts]).astype(np.int64)
    L = np.repeat(Ls, n_runs * n_per_run)
    run = np.repeat(np.arange(Ls.size * n_runs, dtype=np.int64), n_per_run)
    return SyntheticSample(size, duration, L, run, truth)


def _power_law_cont(
    rng: np.random.Generator, n: int, tau: float, s_c: float | np.ndarray, shape: float = 1.0
) -> np.ndarray:
    pareto = rng.random(n) ** (-1.0 / (tau - 1.0))
    cut = s_c * rng.standard_exponential(n) ** (1.0 / shape)
    return np.maximum(1.0, np.minimum(pareto, cut))


def truncated_power_law(
    L_values: Sequence[float],
    tau_s: float = 1.5,
    D: float = 2.0,
    z: float | None = 1.0,
    n_runs: int = 10,
    n_per_run: int = 1000,
    amplitude: float = 1.0,
    seed: int | None = 0,
    rounding: str = "floor",
    duration_noise: float = 0.0,
    cutoff_shape: float = 1.0,
) -> SyntheticSample:
    """Truncated power law with ``s_c = amplitude * L**D`` and a duration partner.

    Parameters
    ----------
    L_values
        System sizes.
    tau_s
        Size exponent, ``> 1``.
    D
        Cut-off exponent, ``s_c ~ L**D``.
    z
        Duration cut-off exponent (``0 < z <= D``); None: ``duration = 1``.
    n_runs, n_per_run
        Runs per size and avalanches per run.
    amplitude
        Prefactor of ``s_c``.
    seed
        Random seed.
    rounding
        ``"floor"``: sizes ``floor(x)``, whose ccdf is exactly the scaling form
        at every integer (for collapses); ``"rint"``: sizes ``rint(x)``, whose
        moments follow the continuous law to second order in ``1/s_c`` (for
        moment analyses at small ``s_c``).
    duration_noise
        Standard deviation of a log-normal factor on the duration,
        ``t = rint(x**(1/m) exp(duration_noise G))``: sizes then scatter at
        fixed duration, as in real avalanches (exponents unchanged).
    cutoff_shape
        beta of the cut-off ``F(y) = exp(-y**beta)``: 1 exponential, 2 Gaussian,
        below 1 stretched exponential (the cut-off factor is ``E**(1/beta)``
        with ``E`` standard exponential, so the ccdf is
        ``x**(1 - tau_s) exp(-(x / s_c)**beta)``).
    """
    problems = []
    if not tau_s > 1.0:
        problems.append(f"tau_s must be > 1, got {tau_s}")
    if not D > 0:
        problems.append(f"D must be > 0, got {D}")
    if z is not None and not 0 < z <= D:
        problems.append(f"z must lie in (0, D={D}], got {z}")
    if not duration_noise >= 0:
        problems.append(f"duration_noise must be >= 0, got {duration_noise}")
    if rounding not in ("floor", "rint"):
        problems.append(f"rounding must be 'floor' or 'rint', got {rounding!r}")
    if not cutoff_shape > 0:
        problems.append(f"cutoff_shape must be > 0, got {cutoff_shape}")

    def draw(rng: np.random.Generator, L: float, n: int) -> tuple[np.ndarray, np.ndarray]:
        s_cont = _power_law_cont(rng, n, tau_s, amplitude * L**D, cutoff_shape)
        size = np.floor(s_cont) if rounding == "floor" else np.maximum(1.0, np.rint(s_cont))
        if z is None:
            return size, np.ones_like(size)
        factor = np.exp(duration_noise * rng.standard_normal(s_cont.size))
        return size, np.clip(np.rint(s_cont ** (z / D) * factor), 1, size)

    truth = {"tau_s": tau_s, "D": D}
    if z is not None:
        truth.update(z=z, m=D / z, tau_t=1.0 + (D / z) * (tau_s - 1.0))
    return _sample_per_size((L_values, n_runs, n_per_run), problems, seed, draw, truth)


def branching_process(
    L_values: Sequence[float],
    D: float = 2.0,
    n_runs: int = 10,
    n_per_run: int = 1000,
    c: float = 1.0,
    seed: int | None = 0,
) -> SyntheticSample:
    """Near-critical Galton-Watson process (Poisson offspring, mean ``1 - c L**(-D/2)``).

    Returns total progeny as ``size`` and the number of generations as
    ``duration``. The mean-field exponents are in ``truth``.
    """
    problems = [] if D > 0 and c > 0 else [f"D and c must be > 0, got D={D}, c={c}"]

    def draw(rng: np.random.Generator, L: float, n: int) -> tuple[np.ndarray, np.ndarray]:
        p = 1.0 - c * L ** (-D / 2.0)
        if not 0 < p < 1:
            raise InputError(f"offspring mean 1 - c L^(-D/2) = {p} outside (0, 1) at L={L}")
        size = np.ones(n, np.int64)
        dur = np.ones(n, np.int64)
        active = np.arange(n)
        current = np.ones(n, np.int64)
        while active.size:
            nxt = rng.poisson(p * current)
            alive = nxt > 0
            active, current = active[alive], nxt[alive]
            size[active] += current
            dur[active] += 1
        return size, dur

    truth = {"tau_s": 1.5, "tau_t": 2.0, "m": 2.0, "D": D, "z": D / 2.0}
    return _sample_per_size((L_values, n_runs, n_per_run), problems, seed, draw, truth)


def exponential_null(
    L_values: Sequence[float],
    scale: float = 20.0,
    D: float = 0.0,
    n_runs: int = 10,
    n_per_run: int = 1000,
    seed: int | None = 0,
) -> SyntheticSample:
    """Exponential (geometric) sizes with mean about ``scale * L**D``; durations ``~ size/3``.

    The null model of the paper: uncorrelated turns give exponentially
    distributed avalanches, whose scale may still grow with the system.
    """
    problems = [] if scale > 0 else [f"scale must be > 0, got {scale}"]

    def draw(rng: np.random.Generator, L: float, n: int) -> tuple[np.ndarray, np.ndarray]:
        size = rng.geometric(1.0 / (1.0 + scale * L**D), n).astype(np.float64)
        return size, np.clip(np.ceil(size / 3.0), 1, size)

    return _sample_per_size((L_values, n_runs, n_per_run), problems, seed, draw, {"D": D})


def multiscaling_cascade(
    L_values: Sequence[float],
    a: float = 1.0,
    b: float = 4.0,
    n_runs: int = 10,
    n_per_run: int = 1000,
    seed: int | None = 0,
) -> SyntheticSample:
    """Sizes from a binomial multiplicative cascade: a multiscaling example.

    ``s = max(1, rint(E * prod_{k=1..n} W_k))`` with ``n = round(log2 L)``
    levels, ``W_k`` equal to ``a`` or ``b`` with probability 1/2 and ``E``
    standard exponential. Then ``<s^q>_L ~ L**sigma(q)`` with the strictly
    convex ``sigma(q) = log2((a**q + b**q) / 2)``: no single ``D`` describes
    the moments. Durations are 1.
    """
    problems = [] if 0 < a < b else [f"need 0 < a < b, got a={a}, b={b}"]

    def draw(rng: np.random.Generator, L: float, n: int) -> tuple[np.ndarray, np.ndarray]:
        levels = max(1, round(float(np.log2(L))))
        n_b = rng.binomial(levels, 0.5, n)
        weight = a ** (levels - n_b) * b**n_b
        s = np.maximum(1.0, np.rint(weight * rng.standard_exponential(n)))
        return s, np.ones_like(s)

    return _sample_per_size((L_values, n_runs, n_per_run), problems, seed, draw, {"a": a, "b": b})


def to_catalogues(
    sample: SyntheticSample | Sequence[SyntheticSample],
    eta: float = 0.2,
    thresholds: Sequence[float] = (1.0,),
    extra_attrs: dict[str, object] | None = None,
    key_prefix: str = "synthetic",
    rules: Sequence[str] | None = None,
) -> list[xr.Dataset]:
    """Split synthetic samples into one schema-valid catalogue per run.

    Parameters
    ----------
    sample
        One sample per threshold (a single sample serves every threshold);
        all must share their ``run`` and ``L`` structure.
    eta
        Noise recorded in the attrs.
    thresholds
        Thresholds in radians, ascending, one per sample.
    extra_attrs
        More attrs for every run (e.g. ``threshold_factors``).
    key_prefix
        Run keys are ``"<key_prefix>-<run>"``.
    rules
        The rule label of each threshold (default: absolute labels ``abs<value>``).

    Returns
    -------
    list of xarray.Dataset
        Attrs ``L``, ``eta``, ``seed`` (the run label), ``run_key`` and ``extra_attrs``.
    """
    from cascadesweep.catalogue import N_TURNING_BINS, build_catalogue

    thr = [float(x) for x in thresholds]
    samples = [sample] * len(thr) if isinstance(sample, SyntheticSample) else list(sample)
    if len(samples) != len(thr):
        raise InputError(f"{len(samples)} samples for {len(thr)} thresholds")
    ref = samples[0]
    out = []
    for r in np.unique(ref.run):
        records = []
        for smp in samples:
            sel = smp.run == r
            n = int(sel.sum())
            rec = np.zeros((n, RECORD_COLUMNS), np.int64)
            rec[:, REC_SIZE] = smp.size[sel]
            rec[:, REC_DURATION] = smp.duration[sel]
            if smp.start is None or smp.since is None:
                rec[:, REC_START] = np.cumsum(smp.duration[sel] + 1) - smp.duration[sel] - 1
                rec[:, REC_SINCE] = -1
            else:
                rec[:, REC_START] = smp.start[sel]
                rec[:, REC_SINCE] = smp.since[sel]
            rec[:, REC_NINIT] = 1
            records.append(rec)
        attrs: dict[str, object] = {
            "L": round(float(ref.L[ref.run == r][0])),
            **({"perturb_every": ref.period, "variant": "perturbed_leader"} if ref.period else {}),
            "eta": float(eta),
            "seed": int(r),
            "run_key": f"{key_prefix}-{int(r)}",
        }
        attrs.update(extra_attrs or {})
        out.append(
            build_catalogue(
                thresholds=np.array(thr),
                rules=None if rules is None else list(rules),
                records=records,
                dropped=np.zeros(len(thr), np.int64),
                turning_hist=np.zeros(N_TURNING_BINS, np.int64),
                attrs=attrs,
            )
        )
    return out
