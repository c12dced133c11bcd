"""Per-run analysis statistics cached beside the runs: ``<store>/stats/<run_key>/<entry>``.

An entry is one Zarr v3 group (a single ``zarr.json``) whose attribute
``cascadesweep_stats`` holds one
:class:`~cascadesweep.analysis.run_stats.RunStats` (JSON; floats round-trip
exactly) together with what it was computed from: the run key, the statistics
version (:data:`~cascadesweep.analysis.run_stats.STATS_VERSION`), the
selection, the avalanche definition (:mod:`cascadesweep.analysis.definitions`;
spelled only when it is not the kernel's k = 1, g = 0), the window, the
threshold rule, the run's ``content_sha256`` from its marker and a digest of
the statistics' grids (orders, histogram points). The entry's name spells the
first six, so other versions or selections sit beside it untouched; an entry
whose recorded identity or run digest does not match (the run was recomputed,
the file was edited, another version wrote it) is ignored and rewritten.
Entries are written whole: locally to a temporary sibling renamed into place,
on object stores as one object, so a reader never sees half an entry, and
nothing under ``runs/`` or ``complete/`` is ever touched (the cache can be
deleted at any time). Every node is a Zarr group, so the store stays a valid
Zarr hierarchy. :meth:`StatsCache.prune` (run by ``aggregate`` and ``report``)
deletes the entries of runs no longer complete and of other statistics
versions.

Each entry also carries ``sha256``, the digest of its own identity and
statistics (canonical JSON). :meth:`StatsCache.read` ignores an entry whose
digest does not match (an edited power sum, a torn write) so the statistics
are recomputed from the run; :meth:`StatsCache.check` lists such entries,
which ``aggregate`` and ``report`` delete and say so, and ``status --verify``
reports. The digest catches an edit or a torn write, not a forger who
recomputes it: the run's own digests and re-simulation cover that.
"""

from __future__ import annotations

import hashlib
import json
import re
from typing import Any, NamedTuple

from cascadesweep.analysis.definitions import AvalancheDefinition
from cascadesweep.analysis.run_stats import HIST_POINTS, Q_GRID, STATS_VERSION, TOP, RunStats
from cascadesweep.storage.store import RunStore

__all__ = ["STATS", "STATS_ATTR", "StatsCache", "entry_digest", "entry_name"]

STATS = "stats"
STATS_ATTR = "cascadesweep_stats"
_GROUP = {"zarr_format": 3, "node_type": "group", "attributes": {}}
#: Digest of the statistics' grids: an entry made with other orders or bins is stale.
_LAYOUT = hashlib.sha256(Q_GRID.tobytes() + HIST_POINTS.tobytes() + str(TOP).encode()).hexdigest()[
    :16
]


def entry_name(
    rule: str,
    selection: str,
    window: int | None,
    version: int = STATS_VERSION,
    definition: AvalancheDefinition | None = None,
) -> str:
    """The entry's folder name: ``v<version>-<selection>[-k<k>g<g>]-w<window|none>-<rule>``.

    The avalanche definition is spelled only when it is not the kernel's own
    (k = 1, g = 0), so entries written before definitions existed stay valid.
    """
    safe = re.sub(r"[^A-Za-z0-9._-]", "_", rule)
    d = "" if definition is None or definition.is_default else f"-{definition.label}"
    return f"v{version}-{selection}{d}-w{'none' if window is None else int(window)}-{safe}"


class StatsCache:
    """Read and write :class:`RunStats` entries beside the runs of a :class:`RunStore`."""

    def __init__(self, store: RunStore):
        self.store = store
        self.backend = store.backend

    def _path(self, *parts: str) -> str:
        return self.backend.path(STATS, *parts)

    def path(
        self,
        key: str,
        rule: str,
        selection: str,
        window: int | None,
        definition: AvalancheDefinition | None = None,
    ) -> str:
        """Where an entry lives."""
        name = entry_name(rule, selection, window, definition=definition)
        return self._path(key, name, "zarr.json")

    def read(
        self,
        key: str,
        rule: str,
        selection: str,
        window: int | None,
        content: str | None,
        definition: AvalancheDefinition | None = None,
    ) -> RunStats | None:
        """The cached statistics, or None when absent, unreadable or not of this identity."""
        cell = _Entry(key, rule, selection, window, definition)
        try:
            doc = json.loads(self._read(self.path(*cell)))
            entry = doc["attributes"][STATS_ATTR]
            ident = entry["identity"]
        except (OSError, ValueError, KeyError, TypeError):
            return None
        if ident != _identity(cell, content) or entry.get("sha256") != entry_digest(entry):
            return None
        try:
            stats = RunStats.from_dict(entry["stats"])
        except (KeyError, TypeError, ValueError):
            return None
        if (stats.key, stats.rule, stats.selection, stats.window) != (key, rule, selection, window):
            return None
        if (stats.min_active, stats.merge_gap) != _kg(definition):
            return None
        return stats

    def write(self, stats: RunStats, content: str | None) -> str:
        """Write (or replace) the entry of ``stats``; returns its path."""
        key = stats.key
        d = AvalancheDefinition(stats.min_active, stats.merge_gap)
        cell = _Entry(key, stats.rule, stats.selection, stats.window, d)
        entry: dict[str, Any] = {"identity": _identity(cell, content), "stats": stats.to_dict()}
        entry["sha256"] = entry_digest(entry)
        doc = {**_GROUP, "attributes": {STATS_ATTR: entry}}
        target = self.path(*cell)
        for parts in ((), (key,)):  # the groups above the entry
            meta = self._path(*parts, "zarr.json")
            if not self._exists(meta):
                self._put(meta, json.dumps(_GROUP, indent=2))
        self._put(target, json.dumps(doc, allow_nan=True))
        return target

    def prune(self, complete: set[str] | frozenset[str]) -> int:
        """Delete the entries of runs that are no longer complete and of other versions.

        ``complete`` is the set of complete run keys
        (:meth:`~cascadesweep.storage.store.RunStore.complete_keys`). An entry of
        a recomputed run is replaced when next read, so only these two kinds
        outlive their use. Returns the number of entries deleted; the runs are
        never touched.
        """
        version = f"v{STATS_VERSION}-"
        n = 0
        for key in self.store.children(STATS):  # the store's own listing
            gone = key not in complete
            for entry in self.store.children(STATS, key):
                if gone or not entry.startswith(version):
                    self._remove(self._path(key, entry))
                    n += 1
            if gone:
                self._remove(self._path(key))
        return n

    def check(self, keys: set[str] | frozenset[str] | None = None) -> list[tuple[str, str]]:
        """(run key, entry name) of every entry of this version whose digest does not match.

        ``keys``: only these runs' entries (default: all). An entry that is not readable
        JSON, or has no digest (an older version wrote it), counts as not matching.
        """
        bad = []
        version = f"v{STATS_VERSION}-"
        for key in self.store.children(STATS):
            if keys is not None and key not in keys:
                continue
            for name in self.store.children(STATS, key):
                if not name.startswith(version):
                    continue
                try:
                    doc = json.loads(self._read(self._path(key, name, "zarr.json")))
                    entry = doc["attributes"][STATS_ATTR]
                    ok = entry.get("sha256") == entry_digest(entry)
                except (OSError, ValueError, KeyError, TypeError, AttributeError, RecursionError):
                    ok = False
                if not ok:
                    bad.append((key, name))
        return bad

    def drop(self, entries: list[tuple[str, str]]) -> None:
        """Delete the given (run key, entry name) entries (recomputed when next needed)."""
        for key, name in entries:
            self._remove(self._path(key, name))

    def _remove(self, path: str) -> None:
        self.backend.remove_tree(path)

    # -- raw files (the store's backend) ---------------------------------------------------
    def _read(self, path: str) -> bytes:
        return self.backend.read_bytes(path)

    def _exists(self, path: str) -> bool:
        return self.backend.exists(path)

    def _put(self, path: str, text: str) -> None:
        self.backend.write_durable(path, text)


def _kg(definition: AvalancheDefinition | None) -> tuple[int, int]:
    d = definition or AvalancheDefinition()
    return d.min_active, d.merge_gap


class _Entry(NamedTuple):
    """What names an entry: the arguments of :meth:`StatsCache.path`, in its order."""

    key: str
    rule: str
    selection: str
    window: int | None
    definition: AvalancheDefinition | None


def _identity(cell: _Entry, content: str | None) -> dict[str, Any]:
    d = cell.definition
    extra = {} if d is None or d.is_default else d.as_dict()
    return extra | {
        "key": cell.key,
        "version": STATS_VERSION,
        "selection": cell.selection,
        "window": cell.window,
        "rule": cell.rule,
        "content_sha256": content,
        "layout": _LAYOUT,
    }


def entry_digest(entry: dict[str, Any]) -> str:
    """SHA-256 of an entry's identity and statistics (canonical JSON), kept beside them."""
    text = json.dumps(
        {"identity": entry["identity"], "stats": entry["stats"]},
        sort_keys=True,
        separators=(",", ":"),
        allow_nan=True,
    )
    return hashlib.sha256(text.encode()).hexdigest()
