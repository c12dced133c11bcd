"""The run store in a local directory: groups renamed into place, exclusive leases.

A run is written under ``<store>.tmp/writes/<key>-<uuid>`` and made visible by
one ``os.rename``, then marked complete (the marker also renamed into place).
Every write, rename and delete is resolved after symlinks and checked to stay
inside the store or its work folder (:func:`~cascadesweep.storage.files.resolve_inside`).
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import time
import uuid
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from cascadesweep.errors import StoreError
from cascadesweep.storage.backend import (
    COMPLETE,
    MARKER_ATTR,
    RUNS,
    TMP,
    Backend,
    marker_document,
    write_zarr,
)
from cascadesweep.storage.files import (
    consolidated_group_meta,
    fsync_dir,
    fsync_tree,
    resolve_inside,
)
from cascadesweep.storage.lease import LEASE_TTL_S, Lease, claim_lease, clean_trash, lease_is_stale

__all__ = ["LocalBackend"]

#: Tries to commit a group or a marker while other writers of the key race.
_COMMIT_ATTEMPTS = 50


def _backoff() -> None:
    time.sleep(0.01 + 0.05 * np.random.default_rng().random())


class LocalBackend(Backend):
    """A store in the directory ``root``, with its work folder ``<root>.tmp`` beside it."""

    is_local = True

    def __init__(self, root: Path, url: str):
        self.root = root
        self.url = url  # for messages

    # -- the work folder beside the store ------------------------------------------------
    @property
    def work_dir(self) -> Path:
        """Beside the store: ``writes/`` in progress and ``leases/`` (not in the hierarchy)."""
        return self.root.with_name(self.root.name + ".tmp")

    @property
    def writes_dir(self) -> Path:
        return self.work_dir / "writes"

    @property
    def leases_dir(self) -> Path:
        return self.work_dir / "leases"

    # -- raw operations ------------------------------------------------------------------
    def path(self, *parts: str) -> str:
        return str(self.root.joinpath(*parts))

    def read_bytes(self, path: str) -> bytes:
        return Path(path).read_bytes()

    def exists(self, path: str) -> bool:
        return os.path.exists(path)

    def list_files(self, key: str) -> dict[str, int]:
        base = self.path(RUNS, key)
        out: dict[str, int] = {}
        for dirpath, _, names in os.walk(base):
            for name in names:
                full = os.path.join(dirpath, name)
                rel = os.path.relpath(full, base).replace(os.sep, "/")
                out[rel] = os.path.getsize(full)
        return out

    def children(self, *parts: str) -> list[str]:
        base = self.path(*parts)
        if not os.path.isdir(base):
            return []
        return sorted(e.name for e in os.scandir(base) if e.is_dir())

    def prepare(self) -> None:
        self.writes_dir.mkdir(parents=True, exist_ok=True)

    def put_meta(self, path: str, text: str) -> None:
        os.makedirs(os.path.dirname(path), exist_ok=True)
        tmp = f"{path}.{uuid.uuid4().hex}"
        Path(tmp).write_text(text)
        os.replace(tmp, path)

    def write_durable(self, path: str, text: str) -> None:
        os.makedirs(os.path.dirname(path), exist_ok=True)
        tmp = f"{path}.{uuid.uuid4().hex}.tmp"
        with open(tmp, "w") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)

    def remove_tree(self, path: str) -> None:
        shutil.rmtree(path, ignore_errors=True)

    def probe_write(self) -> None:
        here = self.root
        while not here.exists() and here != here.parent:
            here = here.parent
        if not (here.is_dir() and os.access(here, os.W_OK | os.X_OK)):
            raise PermissionError(f"{here} is not a writable directory")

    def zarr_target(self, key: str) -> Any:
        return self.path(RUNS, key)

    # -- writes --------------------------------------------------------------------------
    def write_group(
        self, key: str, ds: xr.Dataset, summary: Mapping[str, Any], provenance: Mapping[str, Any]
    ) -> dict[str, Any]:
        tmp = self.writes_dir / f"{key}-{uuid.uuid4().hex}"
        try:
            write_zarr(ds, str(tmp))
            files = {
                p.relative_to(tmp).as_posix(): p.read_bytes() for p in tmp.rglob("*") if p.is_file()
            }
            files["zarr.json"] = consolidated_group_meta(files)
            (tmp / "zarr.json").write_bytes(files["zarr.json"])
            meta = marker_document(key, summary, provenance, files)
            return self._commit(key, tmp, meta)
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)

    def put_group(
        self, key: str, files: Mapping[str, bytes], meta: Mapping[str, Any]
    ) -> dict[str, Any]:
        tmp = self.writes_dir / f"{key}-{uuid.uuid4().hex}"
        try:
            for rel, data in files.items():
                path = tmp / rel
                path.parent.mkdir(parents=True, exist_ok=True)
                resolve_inside(path, tmp).write_bytes(data)
            return self._commit(key, tmp, meta)
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)

    def _commit(self, key: str, tmp: Path, meta: Mapping[str, Any]) -> dict[str, Any]:
        """Make the group written in ``tmp`` visible as ``runs/<key>``, then its marker.

        Concurrent writers of one key converge: the group of a key is the same
        bytes whoever writes it, so an identical group already in place is
        marked rather than replaced, and whichever marker lands first stands.
        """
        tmp_marker = self.writes_dir / f"marker-{key}-{uuid.uuid4().hex}"
        marker = meta["attributes"][MARKER_ATTR]
        try:
            fsync_tree(tmp)
            done = self._commit_group(key, tmp, marker)
            if done is not None:
                return done
            tmp_marker.mkdir()
            (tmp_marker / "zarr.json").write_text(json.dumps(meta, indent=1))
            fsync_tree(tmp_marker)
            return self._commit_marker(key, tmp_marker, marker)
        finally:
            if tmp_marker.exists():
                shutil.rmtree(tmp_marker, ignore_errors=True)

    def _commit_group(
        self, key: str, tmp: Path, marker: Mapping[str, Any]
    ) -> dict[str, Any] | None:
        """Rename the group into place; the marker of a writer that finished first, if any."""
        dest = resolve_inside(self.root / RUNS / key, self.root / RUNS)
        digests = {rel: entry["sha256"] for rel, entry in marker["files"].items()}
        for _ in range(_COMMIT_ATTEMPTS):
            done = self.read_marker(key)
            if done is not None:
                return done  # another writer of this key finished first (same bytes)
            if self.group_digests(key) == digests:
                return None  # an identical group is in place (same key, same bytes): mark it
            if dest.exists():
                self._delete_group_if_unmarked(key)  # torn, or another kernel's bytes
            try:
                os.rename(tmp, dest)
                fsync_dir(dest.parent)
                return None
            except OSError:
                _backoff()
        raise StoreError(f"cannot commit run {key} in {self.url}: other writers keep racing")

    def _commit_marker(
        self, key: str, tmp_marker: Path, marker: Mapping[str, Any]
    ) -> dict[str, Any]:
        """Rename the marker into place (unless another writer's landed first)."""
        marker_dir = resolve_inside(self.root / COMPLETE / key, self.root / COMPLETE)
        for _ in range(_COMMIT_ATTEMPTS):
            done = self.read_marker(key)
            if done is not None:
                return done
            if marker_dir.exists():
                self._move_aside(marker_dir, "stale")  # a marker of other bytes
            try:
                os.rename(tmp_marker, marker_dir)
                fsync_dir(marker_dir.parent)
                return dict(marker)
            except OSError:
                _backoff()
        raise StoreError(f"cannot mark run {key} complete in {self.url}: other writers race")

    # -- deletes -------------------------------------------------------------------------
    def _move_aside(self, path: Path, reason: str) -> None:
        """Rename a node into the writes folder (atomic), then delete it."""
        trash = self.writes_dir / f"{reason}-{path.name}-{uuid.uuid4().hex}"
        resolve_inside(path, self.root, self.work_dir)
        with contextlib.suppress(FileNotFoundError):
            os.rename(path, trash)
            if trash.is_dir():
                shutil.rmtree(trash, ignore_errors=True)
            else:
                trash.unlink()

    def _delete_group_if_unmarked(self, key: str) -> None:
        """Move a run group without a valid marker aside (never a complete run)."""
        if self.read_marker(key) is None:
            self._move_aside(self.root / RUNS / key, "torn")

    def delete(self, key: str, reason: str) -> None:
        for part in (COMPLETE, RUNS):
            src = resolve_inside(self.root / part / key, self.root / part)
            trash = self.writes_dir / f"{reason}-{part}-{key}-{uuid.uuid4().hex}"
            with contextlib.suppress(FileNotFoundError):
                os.rename(src, trash)
                shutil.rmtree(trash, ignore_errors=True)

    # -- leases and temporaries ----------------------------------------------------------
    def claim(self, key: str, ttl_s: float) -> Lease | None:
        return claim_lease(self.leases_dir, key, ttl_s, trash=self.writes_dir)

    def clean_temporaries(self, older_than_s: float) -> int:
        legacy = self.root / TMP  # an older version's temporaries, inside the store
        n = sum(clean_trash(folder, older_than_s) for folder in (self.writes_dir, legacy))
        for folder in (self.leases_dir, self.root / ".leases"):
            if folder.is_dir():
                for lease in folder.iterdir():
                    if lease_is_stale(lease, LEASE_TTL_S):
                        self._move_aside(lease, "lease")
                        n += 1
        for folder in (legacy, self.root / ".leases"):
            # once empty (but for its group metadata), the legacy folder goes
            if folder.is_dir() and {e.name for e in os.scandir(folder)} <= {"zarr.json"}:
                shutil.rmtree(folder, ignore_errors=True)
        return n
