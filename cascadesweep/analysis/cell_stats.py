"""Per-run statistics pooled into a cell: the statistics side of the finite-size analysis.

The finite-size analysis (:mod:`cascadesweep.analysis.finite_size`) reads only
:class:`~cascadesweep.analysis.run_stats.RunStats`; this module holds what it
computes from them:

1. :func:`selection_windows` chooses every cell's window from the runs'
   ``since_perturbation`` histograms (the markers' summaries), exactly as
   :func:`cascadesweep.analysis.selection.select` does on the pooled catalogue
   (the runs are then reduced under their windows,
   :func:`~cascadesweep.analysis.run_stats.compute_run_stats`);
2. :func:`cell_queries` chooses a cell's collapse points and duration bins from
   the pooled compact statistics: one
   :class:`~cascadesweep.analysis.run_stats.RunQuery` per run, answered where
   the run's full statistics are;
3. :class:`StatsFits` makes the cell's fits from the compact statistics and the
   answers.

Runs are ordered by key and resampled with the same bootstrap weights whether
their statistics were computed next to a store's runs or from a catalogue in
memory, so exponents, errors, replicates and problems are the same bit for bit.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cascadesweep.analysis.collapse import (
    CollapseFit,
    CollapseResult,
    collapse_counts,
    collapse_points,
)
from cascadesweep.analysis.moments import DEFAULT_Q, MomentFit, MomentScalingResult, fit_moment_sums
from cascadesweep.analysis.run_stats import HIST_POINTS, RunAnswer, RunQuery, RunStats
from cascadesweep.analysis.scaling import (
    AverageSizeResult,
    duration_bin_edges,
    fit_binned_average_size,
)
from cascadesweep.analysis.selection import COVERAGE, SelectionError, choose_window
from cascadesweep.choices import Quantity, Selection
from cascadesweep.errors import AnalysisError

__all__ = [
    "NoSummaryHistograms",
    "StatsFits",
    "ccdf_by_L",
    "ccdf_points",
    "cell_queries",
    "pooled_quantile",
    "selection_windows",
]

_N_POINTS, _MIN_TAIL = 40, 10  # the collapses' defaults in analyse_cell


class NoSummaryHistograms(SelectionError):
    """The summaries lack full ``since_perturbation`` histograms (use the avalanche path)."""


def _keep(s: Mapping[str, Any], L_values: Any, eta_values: Any, variant: str | None) -> bool:
    if L_values is not None and float(s["L"]) not in {float(x) for x in L_values}:
        return False
    if eta_values is not None and float(s["eta"]) not in {float(x) for x in eta_values}:
        return False
    return variant is None or str(s.get("variant", "")) == variant


def selection_windows(
    summaries: Mapping[str, Mapping[str, Any]],
    rules: Sequence[str],
    selection: Selection,
    window: int | str | None,
    *,
    L_values: Sequence[float] | None = None,
    eta_values: Sequence[float] | None = None,
    variant: str | None = None,
) -> tuple[dict[tuple[str, str], int | None], list[dict[str, Any]]]:
    """Every (run, rule)'s window and the cells' window records, from the runs' summaries.

    Parameters
    ----------
    summaries
        Run key -> marker summary (:class:`cascadesweep.summary.RunSummary`).
    rules, selection, window, L_values, eta_values, variant
        As in :func:`~cascadesweep.analysis.finite_size.aggregate_catalogue`.

    Returns
    -------
    windows, described
        ``windows[(key, rule)]``: W in frames (None: the cell has no induced
        response); ``described``: what :func:`~cascadesweep.analysis.selection.select`
        writes to ``selection_windows`` (empty for ``all``).

    Raises
    ------
    SelectionError
        As :func:`~cascadesweep.analysis.selection.select` raises (unperturbed
        variant, no perturbation, window outside the period);
        :class:`NoSummaryHistograms` when the summaries cannot give the windows.
    """
    chosen = _chosen(summaries, rules, L_values, eta_values, variant)
    if selection is Selection.ALL or not chosen:
        return {k: None for k in chosen}, []
    _check_perturbed(chosen, selection)
    periods = [int(s["perturb_every"]) for s, _ in chosen.values()]
    if window is not None and not (isinstance(window, str) and window == "auto"):
        if isinstance(window, bool) or not isinstance(window, int | np.integer):
            raise SelectionError(
                f"window: must be a whole number of frames or 'auto', got {window!r}"
            )
        if not 1 <= int(window) <= max(min(periods), 1):
            raise SelectionError(
                f"window: {window} frames must lie in [1, {min(periods)}] (the perturbation period)"
            )
        return {k: int(window) for k in chosen}, [{"window": int(window)}]
    return _auto_windows(chosen)


#: (run key, rule) -> (the run's summary, the index of the rule in it)
_Chosen = dict[tuple[str, str], tuple[Mapping[str, Any], int]]


def _chosen(
    summaries: Mapping[str, Mapping[str, Any]],
    rules: Sequence[str],
    L_values: Sequence[float] | None,
    eta_values: Sequence[float] | None,
    variant: str | None,
) -> _Chosen:
    """The (run, rule) pairs on the grid, of the variant, with avalanches."""
    chosen: _Chosen = {}
    for key in sorted(summaries):
        s = summaries[key]
        if not _keep(s, L_values, eta_values, variant):
            continue
        for i, rule in enumerate(s.get("rules", [])):
            if rule in rules and int(s["n_avalanches"][i]) > 0:
                chosen[(key, rule)] = (s, i)
    return chosen


def _check_perturbed(chosen: _Chosen, sel: Selection) -> None:
    """An induced selection needs perturbed runs whose summaries hold full histograms."""
    from cascadesweep.params import Variant

    known = {v.value for v in Variant}
    variants = {str(s.get("variant", "")) for s, _ in chosen.values()}
    unperturbed = sorted(v for v in variants if v in known and not Variant(v).perturbed)
    if unperturbed:
        raise SelectionError(
            f"selection {sel.value!r} needs leader perturbations, but variant "
            f"{', '.join(unperturbed)} has none: only selection 'all' applies"
        )
    if not any(sum(s["since_hist"][i]) for s, i in chosen.values()):
        raise SelectionError(
            f"selection {sel.value!r} needs leader perturbations, but no avalanche of "
            "this catalogue follows one (since_perturbation is -1 throughout): only "
            "selection 'all' applies"
        )
    if any(len(s["since_hist"][i]) != int(s["perturb_every"]) for s, i in chosen.values()):
        raise NoSummaryHistograms(
            "the runs' summaries hold no full since_perturbation histograms (a period above "
            "their bins, or runs without a recorded step count)"
        )


def _auto_windows(
    chosen: _Chosen,
) -> tuple[dict[tuple[str, str], int | None], list[dict[str, Any]]]:
    """Each cell's automatic window from its runs' pooled ``since_perturbation`` histograms."""
    cells: dict[tuple[Any, ...], list[tuple[str, str]]] = {}
    with_variant = any(s.get("variant") for s, _ in chosen.values())
    for key, rule in chosen:
        s = chosen[(key, rule)][0]
        cell = (str(s.get("variant", "")),) if with_variant else ()
        cells.setdefault((*cell, int(s["L"]), float(s["eta"]), rule), []).append((key, rule))
    names = (["variant"] if with_variant else []) + ["L", "eta", "rule"]
    out: dict[tuple[str, str], int | None] = {}
    described = []
    for cell_key in sorted(cells):
        members = cells[cell_key]
        period = max(int(chosen[m][0]["perturb_every"]) for m in members)
        hist = np.zeros(period, np.int64)
        for m in members:
            s, i = chosen[m]
            h = np.asarray(s["since_hist"][i], np.int64)
            hist[: h.size] += h
        coords = dict(zip(names, cell_key, strict=True))
        what = ", ".join(f"{k}={v}" for k, v in coords.items())
        try:
            choice = choose_window(hist, COVERAGE, what)
        except SelectionError as exc:
            described.append({**coords, "window": None, "problem": str(exc)})
            out.update({m: None for m in members})
            continue
        described.append({**coords, **choice.as_dict()})
        out.update({m: choice.window for m in members})
    return out, json.loads(json.dumps(described, sort_keys=True, default=float))


def _pooled_tail(tops: Sequence[np.ndarray], k: int) -> float:
    """The ``k``-th largest of the pooled values, from each run's largest ``TOP``."""
    pool = np.sort(np.concatenate(list(tops)))[::-1]
    return float(pool[k - 1])


def cell_queries(stats: Sequence[RunStats]) -> tuple[dict[str, RunQuery], dict[str, Exception]]:
    """Each run's query for its cell (collapse points and duration bins of its ``L``).

    Returns the queries and, per quantity, the error a collapse of the cell
    raises (its first curve without enough samples or range), if any.
    """
    Ls = np.unique([st.L for st in stats])
    points: dict[tuple[str, float], np.ndarray | None] = {}
    errors: dict[str, Exception] = {}
    edges: dict[float, np.ndarray] = {}
    for L in Ls:
        mine = [st for st in stats if st.L == L]
        t_max = max(float(st.duration.top[0]) for st in mine)
        edges[float(L)] = duration_bin_edges(t_max)
    for quantity in ("size", "duration"):
        for i, L in enumerate(Ls):
            per_run = [getattr(st, quantity) for st in stats if st.L == L]
            n = sum(st.n for st in stats if st.L == L)
            points[(quantity, float(L))] = None
            if quantity in errors or Ls.size < 2:
                continue
            try:
                if n < 2 * _MIN_TAIL:  # collapse_points raises the collapse's error
                    hi = float("nan")
                else:
                    hi = _pooled_tail([q.top for q in per_run], _MIN_TAIL)
                lo = min(q.min for q in per_run)
                points[(quantity, float(L))] = collapse_points(
                    n, lo, hi, i, float(L), _N_POINTS, _MIN_TAIL
                )
            except AnalysisError as exc:
                errors[quantity] = exc
    queries = {
        st.key: RunQuery(points[("size", st.L)], points[("duration", st.L)], edges[st.L])
        for st in stats
    }
    return queries, errors


@dataclass
class StatsFits:
    """:class:`~cascadesweep.analysis.finite_size.CellFits` from the runs' statistics."""

    stats: list[RunStats]  # sorted by key, every one with avalanches
    answers: Mapping[str, RunAnswer]
    queries: Mapping[str, RunQuery]
    errors: dict[str, Exception] = field(default_factory=dict)

    @property
    def run_L(self) -> np.ndarray:
        return np.array([st.L for st in self.stats], np.float64)

    def moments(self, quantity: Quantity, weights: np.ndarray) -> MomentScalingResult:
        q = [getattr(st, quantity) for st in self.stats]
        sums = np.array([x.sums(DEFAULT_Q) for x in q])
        sums_2q = np.array([x.sums(2.0 * DEFAULT_Q) for x in q])
        counts = np.array([st.n for st in self.stats], np.float64)
        return fit_moment_sums(
            sums, sums_2q, counts, self.run_L, MomentFit(quantity=quantity), weights=weights
        )

    def average(self, L: float, weights: np.ndarray | None) -> AverageSizeResult:
        mine = [self.answers[st.key] for st in self.stats if st.L == L]
        arrays = [np.array([getattr(a, k) for a in mine]) for k in ("cnt", "ssum", "s2sum", "tsum")]
        if weights is None:  # the avalanche path's refit: avalanches as units, no error used
            return fit_binned_average_size(
                *(a.sum(axis=0, keepdims=True) for a in arrays), n_boot=2, sensitivity=False
            )
        return fit_binned_average_size(*arrays, weights=weights)

    def collapse(
        self, quantity: Quantity, start: tuple[float, float] | None, n_boot: int, seed: int
    ) -> CollapseResult:
        if quantity in self.errors:
            raise self.errors[quantity]
        Ls = np.unique(self.run_L)
        curves = []
        for L in Ls:
            mine = [st for st in self.stats if st.L == L]
            above = np.array([getattr(self.answers[st.key], f"{quantity}_above") for st in mine])
            curves.append(
                {
                    "x": getattr(self.queries[mine[0].key], f"{quantity}_points"),
                    "above": above,
                    "counts": np.array([st.n for st in mine], np.float64),
                    "labels": np.array([st.key for st in mine]),
                }
            )
        return collapse_counts(curves, Ls, CollapseFit(start=start, n_boot=n_boot, seed=seed))


def pooled_hist(stats: Sequence[RunStats], quantity: str) -> np.ndarray:
    """The runs' log-binned histograms of ``quantity`` added up."""
    hists = [getattr(st, quantity).hist for st in stats]
    return np.sum(hists, axis=0) if hists else np.zeros(HIST_POINTS.size, np.int64)


def ccdf_points(stats: Sequence[RunStats], quantity: str) -> tuple[np.ndarray, np.ndarray]:
    """``P_c(x)`` = P(X >= x) at the histogram points, pooled over the runs."""
    hist = pooled_hist(stats, quantity)
    above = np.cumsum(hist[::-1])[::-1]
    keep = above > 0
    if not keep.any():
        return np.zeros(0), np.zeros(0)
    return HIST_POINTS[keep], above[keep] / above[0]


def pooled_quantile(stats: Sequence[RunStats], quantity: str, q: float) -> float:
    """The ``q`` quantile of ``quantity`` over the runs, from the log-binned histograms.

    Exact to the bin: inside the bin that holds it (10 bins per decade, at most
    26% wide), the value is interpolated linearly in log x. NaN without
    avalanches.
    """
    hist = pooled_hist(stats, quantity).astype(np.float64)
    n = hist.sum()
    if n <= 0:
        return float("nan")
    cum = np.cumsum(hist)
    k = int(np.searchsorted(cum, q * n, side="left"))
    k = min(k, hist.size - 1)
    lo = float(HIST_POINTS[k])
    if k + 1 >= HIST_POINTS.size or hist[k] == 0:
        return lo
    hi = float(HIST_POINTS[k + 1])
    if hi - lo <= 1.0:  # the bin holds one integer
        return lo
    below = cum[k] - hist[k]
    frac = min(max((q * n - below) / hist[k], 0.0), 1.0)
    return float(np.exp(np.log(lo) + frac * (np.log(hi) - np.log(lo))))


def ccdf_by_L(stats: Sequence[RunStats], quantity: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per L, ``P_c`` at the histogram points (from the log-binned histograms)."""
    Ls = np.unique([st.L for st in stats])
    return [ccdf_points([st for st in stats if st.L == L], quantity) for L in Ls]
