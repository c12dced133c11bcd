"""What both backends of the run store share: the layout's names, the marker, the reads.

A :class:`Backend` is the file system under a :class:`~cascadesweep.storage.store.RunStore`:
:class:`~cascadesweep.storage.local.LocalBackend` for a directory (atomic renames,
exclusive leases) and :class:`~cascadesweep.storage.remote.FsspecBackend` for any
fsspec URL (the marker, one object written last, is the commit). Each implements
the raw operations (paths, bytes, listings, the atomic write of a run group, deletes,
leases); the reading of markers, which both need while they commit, is written here
once on top of them.
"""

from __future__ import annotations

import hashlib
import json
import time
from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import Any

import xarray as xr

from cascadesweep.catalogue import without_implicit_indexes
from cascadesweep.storage.files import content_digest, json_scalar
from cascadesweep.storage.lease import Lease
from cascadesweep.storage.run_meta import marker_problems, summary_digest

__all__ = [
    "COMPLETE",
    "GROUP_META",
    "MARKER_ATTR",
    "MARKER_FORMAT",
    "ROOT_ATTR",
    "RUNS",
    "TMP",
    "Backend",
    "marker_document",
    "write_zarr",
]

MARKER_ATTR = "cascadesweep_complete"
MARKER_FORMAT = 2
RUNS = "runs"
COMPLETE = "complete"
TMP = ".tmp"  # inside the store: older versions' temporaries
ROOT_ATTR = "cascadesweep"
#: The metadata of an empty Zarr v3 group (``runs/``, ``complete/``).
GROUP_META = json.dumps({"zarr_format": 3, "node_type": "group", "attributes": {}}, indent=2)


def write_zarr(ds: xr.Dataset, target: Any) -> None:
    """Write a stable catalogue as a new Zarr v3 group at ``target`` (no encodings kept)."""
    ds = without_implicit_indexes(ds).copy()
    for var in ds.variables.values():
        var.encoding = {}
    ds.to_zarr(target, mode="w-", zarr_format=3, consolidated=False)


def marker_document(
    key: str,
    summary: Mapping[str, Any],
    provenance: Mapping[str, Any],
    files: Mapping[str, bytes],
) -> dict[str, Any]:
    """The ``zarr.json`` of a run's completion marker: digests of ``files``, the summary."""
    marker = {
        "format": MARKER_FORMAT,
        "key": key,
        "files": {
            rel: {"size": len(data), "sha256": hashlib.sha256(data).hexdigest()}
            for rel, data in sorted(files.items())
        },
        "content_sha256": content_digest(files),
        "summary": dict(summary),
        "summary_sha256": summary_digest(summary),
        "provenance": {k: json_scalar(v) for k, v in provenance.items()},
        "written_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    return {"zarr_format": 3, "node_type": "group", "attributes": {MARKER_ATTR: marker}}


class Backend(ABC):
    """The file system of a run store: raw operations, and markers read on top of them."""

    #: Whether the store is a local directory (it then has a work folder beside it).
    is_local: bool

    # -- raw operations ------------------------------------------------------------------
    @abstractmethod
    def path(self, *parts: str) -> str:
        """The path of a node of the store."""

    @abstractmethod
    def read_bytes(self, path: str) -> bytes:
        """The bytes of one file (raises ``OSError`` when it cannot be read)."""

    @abstractmethod
    def exists(self, path: str) -> bool:
        """Whether a file or folder exists."""

    @abstractmethod
    def list_files(self, key: str) -> dict[str, int]:
        """Relative path -> size of every file of a run group."""

    @abstractmethod
    def children(self, *parts: str) -> list[str]:
        """The names of the folders under a node, sorted (fresh: never a cached listing)."""

    @abstractmethod
    def prepare(self) -> None:
        """Create what writes need besides the groups (idempotent)."""

    @abstractmethod
    def put_meta(self, path: str, text: str) -> None:
        """Write (or replace) one metadata file whole."""

    @abstractmethod
    def write_durable(self, path: str, text: str) -> None:
        """Write (or replace) one file whole and durably (flushed to disk where it can be)."""

    @abstractmethod
    def remove_tree(self, path: str) -> None:
        """Delete a file or folder and everything under it, if it exists."""

    @abstractmethod
    def probe_write(self) -> None:
        """Raise what the file system raises when the store cannot be written."""

    @abstractmethod
    def write_group(
        self, key: str, ds: xr.Dataset, summary: Mapping[str, Any], provenance: Mapping[str, Any]
    ) -> dict[str, Any]:
        """Write a run's stable catalogue and then its marker; return the marker."""

    @abstractmethod
    def put_group(
        self, key: str, files: Mapping[str, bytes], meta: Mapping[str, Any]
    ) -> dict[str, Any]:
        """Store a run given as checked files and marker document; return the marker."""

    @abstractmethod
    def delete(self, key: str, reason: str) -> None:
        """Remove a run's marker, then its group (``key`` already checked)."""

    @abstractmethod
    def zarr_target(self, key: str) -> Any:
        """What ``xarray.open_zarr`` opens to read a run group."""

    @abstractmethod
    def claim(self, key: str, ttl_s: float) -> Lease | None:
        """Claim the computation of a run (see :meth:`RunStore.claim`)."""

    @abstractmethod
    def clean_temporaries(self, older_than_s: float) -> int:
        """Delete what killed writers left; the number of entries removed."""

    # -- reads shared by both ------------------------------------------------------------
    def read_group_files(self, key: str) -> dict[str, bytes]:
        """Relative path -> bytes of every file of a run group."""
        base = self.path(RUNS, key)
        return {rel: self.read_bytes(f"{base}/{rel}") for rel in self.list_files(key)}

    def group_digests(self, key: str) -> dict[str, str] | None:
        """SHA-256 of every file of a run group (None when there is no group)."""
        if not self.list_files(key):
            return None
        try:
            files = self.read_group_files(key)
        except OSError:  # being replaced under us
            return None
        return {rel: hashlib.sha256(data).hexdigest() for rel, data in files.items()}

    def read_marker(self, key: str) -> dict[str, Any] | None:
        """The valid completion marker of a run, or ``None`` (see :meth:`RunStore.read_marker`)."""
        try:
            meta = json.loads(self.read_bytes(self.path(COMPLETE, key, "zarr.json")))
            marker = meta["attributes"][MARKER_ATTR]
        except (OSError, ValueError, KeyError, TypeError):
            return None
        if not isinstance(marker, dict) or marker.get("key") != key:
            return None
        summary = marker.get("summary")
        if not isinstance(summary, dict):
            return None
        # Format 1 (schema-1 stores) had no summary digest; its runs stay readable. Format 2:
        # the types and ranges of run_meta (a poisoned marker makes its run invisible).
        if marker.get("format", 1) >= 2 and marker_problems(key, marker, run_key=False):
            return None
        files = marker.get("files")
        if not isinstance(files, dict):
            return None
        sizes = self.list_files(key)
        if set(sizes) != set(files):
            return None
        if any(sizes[rel] != entry.get("size") for rel, entry in files.items()):
            return None
        return marker
