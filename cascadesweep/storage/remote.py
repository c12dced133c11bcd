"""The run store on any fsspec URL (``s3://``, ``memory://``, ...): the marker is the commit.

Object stores have no atomic rename of a folder and no exclusive create: a run's
group is written in place and its marker, a single object written last, makes it
visible. Every listing is taken fresh (other processes, the workers, write the
store; a listing cached by this process's file system object would miss their runs).
"""

from __future__ import annotations

import json
import uuid
from collections.abc import Mapping
from typing import Any

import fsspec
import xarray as xr

from cascadesweep.errors import StoreError
from cascadesweep.storage.backend import (
    COMPLETE,
    MARKER_ATTR,
    RUNS,
    Backend,
    marker_document,
    write_zarr,
)
from cascadesweep.storage.files import consolidated_group_meta
from cascadesweep.storage.lease import Lease
from cascadesweep.storage.run_meta import is_store_key

__all__ = ["FsspecBackend"]


class FsspecBackend(Backend):
    """A store under an fsspec URL, opened with ``storage_options``."""

    is_local = False

    def __init__(self, url: str, storage_options: Mapping[str, Any]):
        self.fs, self.root = fsspec.core.url_to_fs(url, **storage_options)

    # -- raw operations ------------------------------------------------------------------
    def path(self, *parts: str) -> str:
        return "/".join([self.root.rstrip("/"), *parts])

    def read_bytes(self, path: str) -> bytes:
        return bytes(self.fs.cat_file(path))

    def exists(self, path: str) -> bool:
        return bool(self.fs.exists(path))

    def list_files(self, key: str) -> dict[str, int]:
        base = self.path(RUNS, key)
        out: dict[str, int] = {}
        self.fs.invalidate_cache(base)  # workers write the store: no cached listing
        if not self.fs.exists(base):
            return out
        for full, info in self.fs.find(base, detail=True).items():
            rel = full[len(base.rstrip("/")) + 1 :]
            out[rel] = int(info["size"])
        return out

    def children(self, *parts: str) -> list[str]:
        base = self.path(*parts)
        # s3fs keeps one file system object (and its listings) per set of options
        self.fs.invalidate_cache(base)
        if not self.fs.exists(base):
            return []
        return sorted(
            e["name"].rstrip("/").rsplit("/", 1)[-1]
            for e in self.fs.ls(base, detail=True)
            if e["type"] == "directory"
        )

    def prepare(self) -> None:
        return None  # nothing beside the groups

    def put_meta(self, path: str, text: str) -> None:
        self.fs.pipe_file(path, text.encode())

    def write_durable(self, path: str, text: str) -> None:
        self.fs.pipe_file(path, text.encode())  # an object is written whole, or not at all

    def remove_tree(self, path: str) -> None:
        if self.fs.exists(path):
            self.fs.rm(path, recursive=True)

    def probe_write(self) -> None:
        """Write and remove one small object (proves the endpoint, bucket and credentials)."""
        probe = self.path(f".cascadesweep-probe-{uuid.uuid4().hex}")
        self.fs.pipe_file(probe, b"")
        self.fs.rm_file(probe)

    def zarr_target(self, key: str) -> Any:
        from zarr.storage import FsspecStore

        return FsspecStore.from_mapper(self.fs.get_mapper(self.path(RUNS, key)), read_only=True)

    # -- writes --------------------------------------------------------------------------
    def write_group(
        self, key: str, ds: xr.Dataset, summary: Mapping[str, Any], provenance: Mapping[str, Any]
    ) -> dict[str, Any]:
        from zarr.storage import FsspecStore

        if self.read_marker(key) is None:  # a torn group (and any stale marker) goes first
            if not is_store_key(key):
                raise StoreError(f"refusing to delete run {key!r}: not a run key")
            self.delete(key, "torn")
        zstore = FsspecStore.from_mapper(self.fs.get_mapper(self.path(RUNS, key)))
        write_zarr(ds, zstore)
        self.fs.pipe_file(
            self.path(RUNS, key, "zarr.json"),
            consolidated_group_meta(self.read_group_files(key)),
        )
        meta = marker_document(key, summary, provenance, self.read_group_files(key))
        self.fs.pipe_file(self.path(COMPLETE, key, "zarr.json"), json.dumps(meta).encode())
        return dict(meta["attributes"][MARKER_ATTR])

    def put_group(
        self, key: str, files: Mapping[str, bytes], meta: Mapping[str, Any]
    ) -> dict[str, Any]:
        for rel, data in files.items():
            self.fs.pipe_file(self.path(RUNS, key, rel), bytes(data))
        self.fs.pipe_file(self.path(COMPLETE, key, "zarr.json"), json.dumps(meta).encode())
        return dict(meta["attributes"][MARKER_ATTR])

    def delete(self, key: str, reason: str) -> None:
        del reason  # nothing is moved aside on an object store
        for part in (COMPLETE, RUNS):
            path = self.path(part, key)
            if self.fs.exists(path):
                self.fs.rm(path, recursive=True)

    # -- leases and temporaries ----------------------------------------------------------
    def claim(self, key: str, ttl_s: float) -> Lease | None:
        """Every claim is granted (no exclusive create on object stores)."""
        del key, ttl_s
        return Lease(None, uuid.uuid4().hex)

    def clean_temporaries(self, older_than_s: float) -> int:
        del older_than_s
        return 0  # writes go in place: no temporaries
