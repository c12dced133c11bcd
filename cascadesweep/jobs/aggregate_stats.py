"""The aggregation job's default path: a sweep's cells from per-run statistics.

:func:`aggregate_store` reads the markers' summaries (no catalogue), chooses
the selection windows from them
(:func:`~cascadesweep.analysis.cell_stats.selection_windows`), has every run of
the grid reduced next to it (:func:`~cascadesweep.jobs.run_stats.collect_run_stats`:
one Dask task per run, cached beside the run), and analyses the cells in the
analysis's two steps: :func:`~cascadesweep.analysis.finite_size.plan_cells` on
the compact statistics gives each run's queries, the workers answer them
(:meth:`~cascadesweep.jobs.run_stats.StatsCollection.answer`), and
:func:`~cascadesweep.analysis.finite_size.finish_cells` fits. The numbers are
those of the catalogue path (``run_aggregate(..., method="catalogue")``), which
goes through the same steps.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from cascadesweep.analysis.cell_stats import selection_windows
from cascadesweep.analysis.definitions import AvalancheDefinition
from cascadesweep.analysis.finite_size import Bootstrap, CellAnalysis, plan_cells
from cascadesweep.choices import Selection
from cascadesweep.credentials import redact
from cascadesweep.errors import StoreError
from cascadesweep.jobs.run_stats import collect_run_stats, finish_planned, prune_cache
from cascadesweep.jobs.views import SweepView

if TYPE_CHECKING:
    from distributed import Client

    from cascadesweep.storage.store import RunStore

__all__ = ["aggregate_store"]


def aggregate_store(
    cfg: SweepView,
    store: RunStore,
    rules: list[str],
    sel: Selection,
    win: int | str | None,
    client: Client | None,
    say: Callable[[str], None],
    *,
    boot: Bootstrap = Bootstrap(),
    definition: AvalancheDefinition | None = None,
) -> tuple[list[tuple[str | None, list[CellAnalysis]]], int]:
    """Every variant's cells of a sweep from its runs' statistics, and the complete runs.

    Parameters
    ----------
    cfg, store
        The sweep config and its :class:`~cascadesweep.storage.store.RunStore`.
    rules, sel, win
        Rule labels, selection and window.
    client
        A :class:`distributed.Client` (None: compute in this process).
    say
        Progress notes.
    boot
        Bootstrap sizes and seed.
    definition
        What counts as one avalanche (default: the kernel's); the windows are
        chosen on the kernel's avalanches (:mod:`cascadesweep.analysis.definitions`).
    """
    summaries = store.summaries()
    if not summaries:
        raise StoreError(f"no complete runs in {store.url}")
    where = "this process" if client is None else "the Dask workers"
    say(
        f"aggregate {cfg.name}: {len(summaries)} complete runs from {redact(cfg.store)} "
        f"(per-run statistics on {where})"
    )
    prune_cache(store, set(summaries), say)
    variants: list[str | None] = [v.value for v in cfg.variants] if cfg.multi_variant else [None]
    if not cfg.multi_variant and any(s.get("variant") for s in summaries.values()):
        variants = [cfg.variants[0].value]  # a shared store may hold other sweeps' runs
    out = []
    for variant in variants:
        windows, described = selection_windows(
            summaries,
            rules,
            sel,
            win,
            L_values=cfg.grid.L,
            eta_values=cfg.grid.eta,
            variant=variant,
        )
        keys_rules: dict[str, list[str]] = {}
        for key, rule in windows:
            keys_rules.setdefault(key, []).append(rule)
        collection = collect_run_stats(
            store.url, store.storage_options, keys_rules, sel, windows, client, definition
        )
        plans = plan_cells(collection.compact, rules, cfg.grid.eta)
        desc = f"cells {variant or sel.value}"
        cells = finish_planned(collection, plans, desc, variant, sel, described, boot, definition)
        out.append((variant, cells))
    return out, len(summaries)
