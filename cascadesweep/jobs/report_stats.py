"""The report's avalanche data from per-run statistics: no catalogue in the client.

:func:`gather` gives, per avalanche selection, the finite-size cells
(:func:`~cascadesweep.analysis.cell_stats.aggregate_stats`) and every run's
compact :class:`~cascadesweep.analysis.run_stats.RunStats`, computed next to
the runs and cached in the store exactly as ``cascadesweep aggregate`` does
(:mod:`cascadesweep.jobs.run_stats`). The report's sections draw from these
(curves and quantiles: :func:`~cascadesweep.analysis.cell_stats.ccdf_points`,
:func:`~cascadesweep.analysis.cell_stats.pooled_quantile`):
the client holds a few kB per run and rule whatever the number of avalanches.
:func:`load_runs` stacks the per-run variables one run at a time.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import xarray as xr

from cascadesweep.analysis.cell_stats import selection_windows
from cascadesweep.analysis.definitions import AvalancheDefinition
from cascadesweep.analysis.finite_size import Bootstrap, CellAnalysis, plan_cells
from cascadesweep.analysis.run_stats import RunStats
from cascadesweep.catalogue import stack_runs
from cascadesweep.choices import Selection
from cascadesweep.jobs.run_stats import StatsCollection, collect_run_stats, finish_planned
from cascadesweep.jobs.views import RunsView

if TYPE_CHECKING:
    from distributed import Client

__all__ = ["MIN_SIZES_FSS", "SelectionData", "StatsRequest", "gather", "load_runs"]

#: A cell is analysed across sizes when it holds at least this many.
MIN_SIZES_FSS = 3
_PER_RUN = ("turning_hist", "polarization_mean", "n_avalanches", "dropped")
_PER_RUN_COORDS = ("threshold_value", "threshold_rule")


@dataclass
class SelectionData:
    """One selection's cells (>= 3 sizes), compact statistics and window records."""

    selection: str
    cells: list[CellAnalysis] = field(default_factory=list)
    stats: list[RunStats] = field(default_factory=list)
    windows: list[dict[str, Any]] = field(default_factory=list)

    def of(self, variant: str, eta: float | None = None, rule: str | None = None) -> list[RunStats]:
        """The statistics of a variant (and eta, rule), in run-key order."""
        return [
            st
            for st in self.stats
            if st.variant == variant
            and (eta is None or st.eta == eta)
            and (rule is None or st.rule == rule)
        ]


@dataclass(frozen=True)
class StatsRequest:
    """What a report draws from the runs' statistics.

    Attributes
    ----------
    wanted
        Selection -> the variants it is computed for.
    fss_variants
        Variants whose (eta, rule) cells with >= :data:`MIN_SIZES_FSS` sizes are
        analysed across sizes.
    window
        The selections' window.
    boot
        Bootstrap sizes and seed of the cells.
    definition
        What counts as one avalanche (default: the kernel's).
    """

    wanted: Mapping[Selection, Sequence[str]]
    fss_variants: Sequence[str]
    window: int | str | None
    boot: Bootstrap
    definition: AvalancheDefinition | None = None


def load_runs(store: RunsView, keys: Iterable[str]) -> xr.Dataset:
    """The stacked per-run variables (:func:`~cascadesweep.catalogue.stack_runs`), one run at
    a time in memory and only its per-run variables kept."""
    slim = []
    for key in keys:
        ds = store.open_run(key)
        slim.append(ds[[v for v in (*_PER_RUN, *_PER_RUN_COORDS) if v in ds.variables]])
    return stack_runs(slim)


def _fss_cells(
    collection: StatsCollection,
    rules: Sequence[str],
    variant: str,
    sel: Selection,
    described: Sequence[Mapping[str, Any]],
    boot: Bootstrap,
    definition: AvalancheDefinition | None,
    say: Callable[[str], None],
) -> list[CellAnalysis]:
    """The (eta, rule) cells of one variant with >= :data:`MIN_SIZES_FSS` sizes, analysed
    (:func:`~cascadesweep.jobs.run_stats.finish_planned`: the full statistics released after)."""
    plans = []
    for rule in rules:
        of_rule = [st for st in collection.compact if st.rule == rule and st.n > 0]
        for eta in sorted({st.eta for st in of_rule}):
            sizes = {st.L for st in of_rule if st.eta == eta}
            if len(sizes) < MIN_SIZES_FSS:
                continue
            say(
                f"finite-size scaling: {variant} η={eta:g} {rule} {sel.value} over "
                f"L={sorted(int(x) for x in sizes)}"
            )
            plans.extend(plan_cells(of_rule, [rule], [eta]))
    windows = [w for w in described if w.get("variant") == variant]
    desc = f"cells {variant} {sel.value}"
    return finish_planned(collection, plans, desc, variant, sel, windows, boot, definition)


def gather(
    store: RunsView,
    summaries: Mapping[str, Mapping[str, Any]],
    rules: Sequence[str],
    request: StatsRequest,
    *,
    client: Client | None,
    say: Callable[[str], None],
) -> dict[str, SelectionData]:
    """Per selection, the statistics of the variants it is wanted for, and their cells.

    Parameters
    ----------
    store, summaries
        The :class:`~cascadesweep.storage.store.RunStore` and the summaries of
        the runs to report (run key -> marker summary).
    rules
        Threshold-rule labels.
    request
        The selections and variants wanted, and how their cells are analysed.
    client
        The Dask client whose workers compute the statistics (None: this
        process, one run at a time).
    say
        Progress notes.
    """
    window, boot, definition = request.window, request.boot, request.definition
    out: dict[str, SelectionData] = {}
    for sel, variants in request.wanted.items():
        data = out.setdefault(sel.value, SelectionData(sel.value))
        for variant in variants:
            mine = {k: s for k, s in summaries.items() if str(s.get("variant", "")) == variant}
            if not mine:
                continue
            windows, described = selection_windows(mine, rules, sel, window, variant=variant)
            for w in described:
                w.setdefault("variant", variant)
                if w.get("problem"):
                    say(f"{sel.value}: {w['problem']}")
                elif w.get("L") is not None:
                    say(
                        f"{sel.value}: L={w['L']} η={w['eta']:g} {w['rule']}: window "
                        f"{w['window']} frames, ~{100 * w['spontaneous_fraction']:.0f}% "
                        "spontaneous left inside"
                    )
            data.windows.extend(described)
            keys_rules: dict[str, list[str]] = {}
            for (key, rule), win in windows.items():
                if win is not None or sel is Selection.ALL:
                    keys_rules.setdefault(key, []).append(rule)
            if not keys_rules:
                continue
            collection = collect_run_stats(
                store.url, store.storage_options, keys_rules, sel, windows, client, definition
            )
            data.stats.extend(collection.compact)
            if variant in request.fss_variants:
                data.cells.extend(
                    _fss_cells(collection, rules, variant, sel, described, boot, definition, say)
                )
            collection.release()
        data.stats.sort(key=lambda st: (st.key, st.rule))
    return out
