"""Aggregation as Dask jobs: per-run statistics computed next to the runs, combined on the client.

:func:`collect_run_stats` submits one task per run (:func:`run_stats_task`,
Dask key ``cascadesweep-stats-<run_key>-<token>``): on a worker it reads the
run's cached :class:`~cascadesweep.analysis.run_stats.RunStats` from the store
(:class:`~cascadesweep.sweep.stats_cache.StatsCache`), or opens the run
(checksums checked), reduces it under the selection's windows and caches the
result. The full statistics stay in the workers' memory; the client gathers
only their compact copies (a few kB per run and rule, whatever the number of
avalanches) and, per cell, the answers to its queries
(:func:`~cascadesweep.analysis.run_stats.answer_query`, run where the
statistics are). Without a Dask client the same tasks run in this process,
one run at a time (the full statistics are read back from the cache to answer).
"""

from __future__ import annotations

import uuid
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

from cascadesweep.analysis.definitions import AvalancheDefinition
from cascadesweep.analysis.finite_size import (
    Bootstrap,
    CellAnalysis,
    CellPlan,
    finish_cells,
    plan_queries,
)
from cascadesweep.analysis.run_stats import (
    RunAnswer,
    RunQuery,
    RunStats,
    answer_query,
    compute_run_stats,
)
from cascadesweep.choices import Selection
from cascadesweep.messages import progress_bar, with_progress

if TYPE_CHECKING:
    from distributed import Client

    from cascadesweep.storage.store import RunStore

__all__ = [
    "StatsCollection",
    "collect_run_stats",
    "finish_planned",
    "prune_cache",
    "run_stats_task",
]


def run_stats_task(
    url: str,
    storage_options: Mapping[str, Any],
    key: str,
    rules: Sequence[str],
    selection: Selection,
    windows: Mapping[str, int | None],
    definition: AvalancheDefinition | None = None,
) -> dict[str, RunStats]:
    """One run's statistics per rule: from the cache beside the run, else computed and cached.

    Returns rule -> full :class:`RunStats`. A run that is not complete or
    fails its checksums raises :class:`~cascadesweep.errors.StoreError`.
    """
    from cascadesweep.storage.store import RunStore
    from cascadesweep.sweep.stats_cache import StatsCache

    store = RunStore(url, storage_options)
    marker = store.read_marker(key)
    content = None if marker is None else marker.get("content_sha256")
    cache = StatsCache(store)
    win = {r: (None if selection is Selection.ALL else windows.get(r)) for r in rules}
    out: dict[str, RunStats] = {}
    for rule in rules:
        hit = cache.read(key, rule, selection, win[rule], content, definition)
        if hit is not None:
            out[rule] = hit
    missing = [r for r in rules if r not in out]
    if missing:
        ds = store.open_run(key)
        wins = {r: win[r] for r in missing}
        for st in compute_run_stats(ds, missing, selection, wins, definition):
            cache.write(st, content)
            out[st.rule] = st
    return out


def prune_cache(store: RunStore, complete: set[str], say: Callable[[str], None]) -> int:
    """Delete the cached statistics of runs not in ``complete``, of other versions, and
    those whose digest does not match (they are recomputed, and it says so).

    ``complete`` is the store's complete run keys, as the caller read them
    (:meth:`~cascadesweep.sweep.stats_cache.StatsCache.prune`); says how many
    entries went, if any.
    """
    from cascadesweep.messages import name_some
    from cascadesweep.sweep.stats_cache import StatsCache

    cache = StatsCache(store)
    pruned = cache.prune(complete)
    if pruned:
        say(f"deleted {pruned} cached statistics of runs no longer complete or of other versions")
    bad = cache.check(complete)
    if bad:
        cache.drop(bad)
        say(
            f"{len(bad)} cached statistics do not match their digests (edited, torn or written "
            f"by an older version): deleted and recomputed from the runs "
            f"({name_some(sorted({k for k, _ in bad}))})"
        )
    return pruned + len(bad)


def _compact(stats: dict[str, RunStats]) -> dict[str, RunStats]:
    return {rule: st.compact() for rule, st in stats.items()}


def _answer(stats: dict[str, RunStats], queries: Mapping[str, RunQuery]) -> dict[str, RunAnswer]:
    return {rule: answer_query(stats[rule], q) for rule, q in queries.items()}


class StatsCollection:
    """The compact statistics of a sweep's runs and the means to query the full ones."""

    def __init__(self, compact: list[RunStats], held: dict[str, Any], client: Client | None = None):
        self.compact = compact
        # run key -> the future of its full statistics (client), or the arguments that read
        # them back from the cache (in process: one run's full statistics at a time)
        self._held = held
        self._client = client

    def answer(
        self, queries: Mapping[tuple[str, str], RunQuery]
    ) -> dict[tuple[str, str], RunAnswer]:
        """Answer ``(run key, rule) -> query`` from the full statistics, where they are.

        The queries are those of
        :func:`~cascadesweep.analysis.finite_size.plan_queries`; one task per run
        answers all of its rules (on the workers, or here reading the run's
        full statistics back from the cache).
        """
        by_key: dict[str, dict[str, RunQuery]] = {}
        for (key, rule), query in queries.items():
            by_key.setdefault(key, {})[rule] = query
        keys = sorted(by_key)
        if self._client is None:
            found = [_answer(run_stats_task(*self._held[k]), by_key[k]) for k in keys]
        else:
            futs = [self._client.submit(_answer, self._held[k], by_key[k]) for k in keys]
            found = self._client.gather(futs)
        return {
            (k, rule): a
            for k, answers in zip(keys, found, strict=True)
            for rule, a in answers.items()
        }

    def release(self) -> None:
        """Drop the full statistics (on the workers)."""
        self._held.clear()


def collect_run_stats(
    url: str,
    storage_options: Mapping[str, Any],
    keys_rules: Mapping[str, Sequence[str]],
    selection: Selection,
    windows: Mapping[tuple[str, str], int | None],
    client: Client | None = None,
    definition: AvalancheDefinition | None = None,
) -> StatsCollection:
    """Compute (or read back) every run's statistics, one task per run.

    Parameters
    ----------
    url, storage_options
        The store.
    keys_rules
        Run key -> the rules to reduce.
    selection, windows
        The selection and each (run, rule)'s window
        (:func:`~cascadesweep.analysis.cell_stats.selection_windows`).
    client
        A :class:`distributed.Client`: tasks run on its workers; None: here.
    definition
        What counts as one avalanche (default: the kernel's).
    """
    keys = sorted(keys_rules)
    args = {k: (list(keys_rules[k]), {r: windows.get((k, r)) for r in keys_rules[k]}) for k in keys}
    if client is None:
        held: dict[str, Any] = {}
        compact: list[RunStats] = []
        for k in with_progress(keys, "run statistics"):
            held[k] = (url, storage_options, k, args[k][0], selection, args[k][1], definition)
            compact.extend(_compact(run_stats_task(*held[k])).values())
        return StatsCollection(compact, held)
    token = uuid.uuid4().hex[:8]
    futures = {}
    for k in keys:
        rules, wins = args[k]
        task_args = (url, dict(storage_options), k, rules, selection, wins, definition)
        futures[k] = client.submit(
            run_stats_task, *task_args, key=f"cascadesweep-stats-{k}-{token}", pure=False
        )
    from distributed import as_completed

    pending = {client.submit(_compact, futures[k]): k for k in keys}
    done: dict[str, dict[str, RunStats]] = {}
    with progress_bar(len(keys), "run statistics") as bar:
        for fut in as_completed(pending):
            done[pending[fut]] = fut.result()
            bar.update(1)
    compact = [st for k in keys for st in done[k].values()]
    return StatsCollection(compact, futures, client)


def finish_planned(
    collection: StatsCollection,
    plans: Sequence[CellPlan],
    desc: str,
    variant: str | None,
    selection: Selection,
    windows: Sequence[Mapping[str, Any]],
    boot: Bootstrap,
    definition: AvalancheDefinition | None,
) -> list[CellAnalysis]:
    """The planned cells analysed: their queries answered where the full statistics are
    (which are then released), each cell finished from its answers (progress bar ``desc``).

    ``variant``, ``selection``, ``windows``, ``boot`` and ``definition`` are those of
    :func:`~cascadesweep.analysis.finite_size.finish_cells`.
    """
    answers = collection.answer(plan_queries(plans))
    collection.release()
    return [
        cell
        for plan in with_progress(plans, desc, unit="cell")
        for cell in finish_cells(
            [plan],
            answers,
            variant=variant,
            selection=selection,
            windows=windows,
            boot=boot,
            definition=definition,
        )
    ]
