"""Per-run sufficient statistics of the finite-size analysis: what a worker computes next to a run.

The moment analysis, ``<s>(t)`` and the collapses of a cell
(:mod:`cascadesweep.analysis.finite_size`) resample whole runs, and every
statistic they resample is a sum over a run's avalanches. So one run's
selected avalanches under one threshold rule reduce to a :class:`RunStats`:

- the avalanche count, and per quantity (sizes, durations) the power sums
  ``sum s**q`` on :data:`Q_GRID` (the moment grid and its doubles, for the
  effective counts), the smallest value, the :data:`TOP` largest values (the
  pooled tail point of a collapse curve is among the runs' tops), a log-binned
  histogram on the fixed integer edges :data:`HIST_POINTS` (figures), and the
  exact histogram of distinct values (kept with the run: the collapse counts
  at points chosen from the pooled runs);
- per distinct duration: the count and the sums of ``s`` and ``s**2`` (the
  joint (s, t) statistics behind ``<s>(t)``).

:meth:`RunStats.compact` is what the client gathers (no exact histograms: its
size does not grow with the run); :func:`answer_query` is the second step a
worker answers from the full statistics: per-run counts at a cell's collapse
points and the sums in the cell's duration bins (:class:`RunQuery`,
:class:`RunAnswer`). Power sums are computed exactly as
:func:`~cascadesweep.analysis.distributions.run_sums` computes them for the
run inside a pooled catalogue, so the cell's numbers are bit for bit those of
the avalanche path (:mod:`cascadesweep.analysis.cell_stats`). Pure
computation: reading runs and caching statistics are the jobs' and the store's.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import xarray as xr

from cascadesweep.analysis.definitions import AvalancheDefinition, redefine_avalanches
from cascadesweep.analysis.distributions import as_samples, run_sums
from cascadesweep.analysis.moments import DEFAULT_Q
from cascadesweep.analysis.selection import select
from cascadesweep.choices import Selection
from cascadesweep.errors import InputError

__all__ = [
    "HIST_POINTS",
    "Q_GRID",
    "STATS_VERSION",
    "TOP",
    "QuantityStats",
    "RunAnswer",
    "RunQuery",
    "RunStats",
    "answer_query",
    "compute_run_stats",
    "samples_run_stats",
]

#: Version of the statistics: a cached entry of another version is recomputed.
STATS_VERSION = 1
#: Orders of the power sums: the moment grid and its doubles.
Q_GRID = np.unique(np.concatenate([DEFAULT_Q, 2.0 * DEFAULT_Q]))
#: The largest values kept per run (the collapses' ``min_tail``).
TOP = 10
#: Integer points of the log-binned histograms (10 per decade, 1 to 10**12): bin k holds
#: the values in [HIST_POINTS[k], HIST_POINTS[k + 1]), the last bin everything above.
HIST_POINTS = np.unique(np.round(np.geomspace(1.0, 1e12, 121)))


@dataclass
class QuantityStats:
    """Sufficient statistics of one quantity (sizes or durations) of a run's avalanches."""

    power: np.ndarray  # (len(Q_GRID),) sums of x**q
    min: float
    top: np.ndarray  # the TOP largest values, descending (with repeats)
    hist: np.ndarray  # (len(HIST_POINTS),) counts in the log bins
    values: np.ndarray | None = None  # distinct values (None in a compact copy)
    counts: np.ndarray | None = None  # how often each occurs

    def sums(self, q: np.ndarray) -> np.ndarray:
        """The power sums at the orders ``q`` (a subset of :data:`Q_GRID`)."""
        q = np.asarray(q, dtype=np.float64)
        cols = np.minimum(np.searchsorted(Q_GRID, q), Q_GRID.size - 1)
        if not np.array_equal(Q_GRID[cols], q):
            raise InputError(f"orders {np.asarray(q).tolist()} are not all on the statistics' grid")
        return self.power[cols]


@dataclass
class RunStats:
    """Sufficient statistics of one run's selected avalanches under one threshold rule.

    Attributes
    ----------
    key, L, eta, variant, rule, threshold
        The run and the rule.
    selection, window
        The selection and its window (frames; None for ``all``).
    min_active, merge_gap
        The avalanche definition (:mod:`cascadesweep.analysis.definitions`).
    n
        Avalanches selected.
    size, duration
        :class:`QuantityStats` of sizes and durations.
    t_values, t_count, t_ssum, t_s2sum
        Per distinct duration: avalanches, and the sums of their sizes and
        squared sizes (None in a compact copy).
    """

    key: str
    L: float
    eta: float
    variant: str
    rule: str
    threshold: float
    selection: str
    window: int | None
    n: int
    size: QuantityStats
    duration: QuantityStats
    t_values: np.ndarray | None = None
    t_count: np.ndarray | None = None
    t_ssum: np.ndarray | None = None
    t_s2sum: np.ndarray | None = None
    version: int = STATS_VERSION
    min_active: int = 1
    merge_gap: int = 0

    def compact(self) -> RunStats:
        """The statistics the client combines: sizes independent of the avalanches."""
        return replace(
            self,
            size=replace(self.size, values=None, counts=None),
            duration=replace(self.duration, values=None, counts=None),
            t_values=None,
            t_count=None,
            t_ssum=None,
            t_s2sum=None,
        )

    def to_dict(self) -> dict[str, Any]:
        """Plain lists and numbers (JSON): floats round-trip exactly."""
        out: dict[str, Any] = {}
        for name, value in vars(self).items():
            if isinstance(value, QuantityStats):
                out[name] = {k: _plain(v) for k, v in vars(value).items()}
            else:
                out[name] = _plain(value)
        return out

    @classmethod
    def from_dict(cls, doc: dict[str, Any]) -> RunStats:
        """Inverse of :meth:`to_dict`."""
        fields = dict(doc)
        for name in ("size", "duration"):
            q = dict(fields[name])
            fields[name] = QuantityStats(
                power=np.asarray(q["power"], np.float64),
                min=float(q["min"]),
                top=np.asarray(q["top"], np.float64),
                hist=np.asarray(q["hist"], np.int64),
                values=None if q.get("values") is None else np.asarray(q["values"], np.float64),
                counts=None if q.get("counts") is None else np.asarray(q["counts"], np.int64),
            )
        for name in ("t_values", "t_count", "t_ssum", "t_s2sum"):
            if fields.get(name) is not None:
                fields[name] = np.asarray(fields[name], np.float64)
        return cls(**fields)


def _plain(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def _quantity(x: np.ndarray) -> QuantityStats:
    if x.size == 0:
        return QuantityStats(
            np.zeros(Q_GRID.size),
            float("nan"),
            np.zeros(0),
            np.zeros(HIST_POINTS.size, np.int64),
            np.zeros(0),
            np.zeros(0, np.int64),
        )
    power, _, _ = run_sums(x, np.zeros(x.size, np.int64), Q_GRID)
    values, counts = np.unique(x, return_counts=True)
    top = np.sort(x)[::-1][:TOP]
    pos = np.clip(np.searchsorted(HIST_POINTS, values, side="right") - 1, 0, None)
    hist = np.bincount(pos, weights=counts, minlength=HIST_POINTS.size).astype(np.int64)
    return QuantityStats(power[0], float(values[0]), top, hist, values, counts.astype(np.int64))


def samples_run_stats(
    size: np.ndarray,
    duration: np.ndarray,
    *,
    key: str,
    L: float,
    eta: float,
    variant: str,
    rule: str,
    threshold: float,
    selection: Selection,
    window: int | None,
    definition: AvalancheDefinition,
) -> RunStats:
    """The full :class:`RunStats` of one run's selected avalanches under one rule.

    ``size`` and ``duration`` are the avalanches already selected (and
    redefined); the other fields label them. Shared by :func:`compute_run_stats`
    (one stored run) and the catalogue path
    (:func:`cascadesweep.analysis.finite_size.aggregate_catalogue`).
    """
    s = as_samples(size, "size")
    t = as_samples(duration, "duration")
    t_values, t_idx = np.unique(t, return_inverse=True)
    return RunStats(
        key=key,
        L=float(L),
        eta=float(eta),
        variant=variant,
        rule=rule,
        threshold=float(threshold),
        selection=selection.value,
        window=None if window is None else int(window),
        n=int(s.size),
        size=_quantity(s),
        duration=_quantity(t),
        t_values=t_values,
        t_count=np.bincount(t_idx, minlength=t_values.size).astype(np.float64),
        t_ssum=np.bincount(t_idx, weights=s, minlength=t_values.size),
        t_s2sum=np.bincount(t_idx, weights=s * s, minlength=t_values.size),
        min_active=definition.min_active,
        merge_gap=definition.merge_gap,
    )


def compute_run_stats(
    ds: xr.Dataset,
    rules: list[str] | tuple[str, ...],
    selection: Selection = Selection.ALL,
    windows: dict[str, int | None] | None = None,
    definition: AvalancheDefinition | None = None,
) -> list[RunStats]:
    """The statistics of one run, one :class:`RunStats` per threshold rule.

    Parameters
    ----------
    ds
        One run's catalogue (as stored: per-avalanche ``rule``, ``size``,
        ``duration``, ``since_perturbation``, ``start``).
    rules
        The rule labels to reduce (absent rules give empty statistics).
    selection
        :class:`~cascadesweep.choices.Selection`: ``all``, ``induced``, ``first``
        or ``response`` (:func:`cascadesweep.analysis.selection.select`).
    windows
        Per rule, the window W in frames (chosen for the rule's cell across runs);
        None for a rule whose cell has no induced response (nothing selected).
        Ignored for ``all``.
    definition
        What counts as one avalanche (default: the kernel's, k = 1, g = 0):
        the run's avalanches are redefined before the selection
        (:func:`~cascadesweep.analysis.definitions.redefine_avalanches`).
    """
    sel = selection
    d = definition or AvalancheDefinition()
    ds = redefine_avalanches(ds, d)
    windows = windows or {}
    attrs = ds.attrs
    rule_of = np.asarray(ds["rule"].values).astype(str)
    labels = np.asarray(ds["threshold_rule"].values).astype(str)
    values = dict(zip(labels, np.asarray(ds["threshold_value"].values, np.float64), strict=True))
    out = []
    for rule in rules:
        mine = ds.isel(avalanche=np.flatnonzero(rule_of == rule))
        window = None if sel is Selection.ALL else windows.get(rule)
        if sel is not Selection.ALL:
            if window is None or mine.sizes["avalanche"] == 0:
                mine = mine.isel(avalanche=slice(0, 0))
            else:
                mine = select(mine, sel, int(window))
        out.append(
            samples_run_stats(
                mine["size"].values,
                mine["duration"].values,
                key=str(attrs["run_key"]),
                L=float(attrs["L"]),
                eta=float(attrs["eta"]),
                variant=str(attrs.get("variant", "")),
                rule=rule,
                threshold=float(values.get(rule, np.nan)),
                selection=sel,
                window=window,
                definition=d,
            )
        )
    return out


@dataclass(frozen=True)
class RunQuery:
    """What a cell asks of one run: counts at its collapse points, sums in its duration bins."""

    size_points: np.ndarray | None
    duration_points: np.ndarray | None
    t_edges: np.ndarray | None


@dataclass
class RunAnswer:
    """A run's answer to a :class:`RunQuery`.

    ``size_above``/``duration_above``: avalanches at or above each point;
    ``cnt``, ``ssum``, ``s2sum``, ``tsum``: per duration bin, the avalanches and
    the sums of ``s``, ``s**2`` and ``t``.
    """

    size_above: np.ndarray | None = None
    duration_above: np.ndarray | None = None
    cnt: np.ndarray | None = None
    ssum: np.ndarray | None = None
    s2sum: np.ndarray | None = None
    tsum: np.ndarray | None = None
    extra: dict[str, Any] = field(default_factory=dict)


def _above(q: QuantityStats, points: np.ndarray) -> np.ndarray:
    if q.values is None or q.counts is None:
        raise InputError("compact statistics hold no exact histogram: answer on the full ones")
    tail = np.concatenate([np.cumsum(q.counts[::-1])[::-1], [0]])
    return tail[np.searchsorted(q.values, points, side="left")].astype(np.float64)


def answer_query(stats: RunStats, query: RunQuery) -> RunAnswer:
    """Answer a cell's :class:`RunQuery` from a run's full statistics."""
    out = RunAnswer()
    if query.size_points is not None:
        out.size_above = _above(stats.size, query.size_points)
    if query.duration_points is not None:
        out.duration_above = _above(stats.duration, query.duration_points)
    if query.t_edges is not None:
        if stats.t_values is None or stats.t_count is None:
            raise InputError("compact statistics hold no duration table: answer on the full ones")
        edges = query.t_edges
        n_bins = edges.size - 1
        b = np.clip(np.searchsorted(edges, stats.t_values, side="right") - 1, 0, n_bins - 1)
        out.cnt = np.bincount(b, weights=stats.t_count, minlength=n_bins)
        out.ssum = np.bincount(b, weights=stats.t_ssum, minlength=n_bins)
        out.s2sum = np.bincount(b, weights=stats.t_s2sum, minlength=n_bins)
        out.tsum = np.bincount(b, weights=stats.t_values * stats.t_count, minlength=n_bins)
    return out
