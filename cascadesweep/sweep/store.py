"""The run store: a Zarr v3 hierarchy with one group per run, written atomically.

Layout (a local directory, or any fsspec URL)::

    <store>/zarr.json                  root group
    <store>/runs/zarr.json             group of the runs
    <store>/runs/<run_key>/...         one run's catalogue (xarray -> Zarr v3)
    <store>/complete/zarr.json         group of the completion markers
    <store>/complete/<run_key>/zarr.json   the run's marker (group attributes), written last
    <store>.tmp/writes/                local writes in progress (never read)
    <store>.tmp/leases/<run_key>       claims on computing a run (:mod:`cascadesweep.sweep.lease`)

Every node is a valid Zarr v3 group or array (the marker is a group whose
attribute ``cascadesweep_complete`` holds it), so Zarr tools and
``xarray.open_datatree`` walk the store and see only runs and markers: the
temporaries live beside it (a store of an older version may still hold a
``.tmp`` group inside; :meth:`RunStore.clean_temporaries` removes it once
empty). The root group's attribute ``cascadesweep`` names the schema,
results and package versions and the sweeps that wrote to the store. Each run
group carries consolidated metadata, so ``xarray.open_zarr(<store>/runs/<key>)``
opens it without a warning; the store itself never relies on it (readers
check markers and digests). A run exists for readers only when its marker exists, names its key
and lists the group's files with their sizes; :meth:`RunStore.open_run`
also checks every file's SHA-256 against the marker before returning data,
so a torn or altered group is never read, and it is recomputed by the next
submit. Locally a run is written under ``<store>.tmp/writes/<key>-<uuid>`` and made visible
by one ``os.rename`` (then marked complete, the marker also renamed into
place); on object stores the marker, a single object written last, is the
commit.

The marker also carries a small summary of the run (:class:`RunSummary`:
rule labels, thresholds, avalanche and dropped counts, the histograms of
``since_perturbation`` that avalanche selections count from, kernel time,
particle updates) so status, planning and tracking never need to open the
catalogues; ``summary_sha256`` covers it (a marker whose summary was edited
is not valid) and :meth:`RunStore.verify_run` recomputes it from the data.

Same key, same bytes: the volatile attributes of a catalogue
(:data:`VOLATILE_ATTRS`: timings, package version, host) are not written
into the run's group but into the marker's ``provenance``, and
:meth:`RunStore.open_run` puts them back. Two computations of one run key
therefore write identical groups, so concurrent writers of a key converge
whichever marker lands last. ``content_sha256`` digests the group's files.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import time
import uuid
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import fsspec
import numpy as np
import xarray as xr

from cascadesweep.catalogue import (
    concat_catalogues,
    stack_runs,
    upgrade_catalogue,
    without_implicit_indexes,
)
from cascadesweep.errors import StoreError
from cascadesweep.sweep.config import is_url
from cascadesweep.sweep.files import (
    VOLATILE_ATTRS,
    consolidated_group_meta,
    content_digest,
    fsync_dir,
    fsync_tree,
    json_scalar,
    resolve_inside,
    safe_relative,
)
from cascadesweep.sweep.lease import LEASE_TTL_S, Lease, claim_lease, clean_trash, lease_is_stale
from cascadesweep.sweep.run_meta import is_store_key, marker_problems
from cascadesweep.sweep.summary import RunSummary, run_summary, same_summary, summary_digest

MARKER_ATTR = "cascadesweep_complete"
MARKER_FORMAT = 2
#: Tries to commit a group or a marker while other writers of the key race.
_COMMIT_ATTEMPTS = 50
RUNS = "runs"
COMPLETE = "complete"
TMP = ".tmp"  # inside the store: older versions' temporaries
ROOT_ATTR = "cascadesweep"
_GROUP_META = json.dumps({"zarr_format": 3, "node_type": "group", "attributes": {}}, indent=2)


def _stable(ds: xr.Dataset) -> tuple[xr.Dataset, dict[str, Any]]:
    """The catalogue without its volatile attributes, and those attributes."""
    out = ds.copy()
    provenance = {k: v for k, v in ds.attrs.items() if k in VOLATILE_ATTRS}
    out.attrs = {k: v for k, v in ds.attrs.items() if k not in VOLATILE_ATTRS}
    return out, provenance


class RunStore:
    """A Zarr v3 store of run catalogues.

    Parameters
    ----------
    url
        A local directory (created on the first write) or an fsspec URL
        (``s3://bucket/prefix``, ``memory://name``, ...).
    storage_options
        Passed to fsspec for URLs.
    """

    def __init__(self, url: str | Path, storage_options: Mapping[str, Any] | None = None):
        text = str(url)
        if text.startswith("file://"):
            text = text[len("file://") :]
        self.url = text
        self.storage_options = dict(storage_options or {})
        self.local = not is_url(text)
        if self.local:
            self.root = Path(text)
        else:
            self.fs, self._root = fsspec.core.url_to_fs(text, **self.storage_options)

    def __repr__(self) -> str:
        return f"RunStore({self.url!r})"

    # -- paths and raw files -------------------------------------------------------------
    def _path(self, *parts: str) -> str:
        if self.local:
            return str(self.root.joinpath(*parts))
        return "/".join([self._root.rstrip("/"), *parts])

    def _read_bytes(self, path: str) -> bytes:
        if self.local:
            return Path(path).read_bytes()
        return bytes(self.fs.cat_file(path))

    def _list_files(self, key: str) -> dict[str, int]:
        """Relative path -> size of every file of a run group."""
        base = self._path(RUNS, key)
        out: dict[str, int] = {}
        if self.local:
            for dirpath, _, names in os.walk(base):
                for name in names:
                    full = os.path.join(dirpath, name)
                    rel = os.path.relpath(full, base).replace(os.sep, "/")
                    out[rel] = os.path.getsize(full)
            return out
        self.fs.invalidate_cache(base)  # workers write the store: no cached listing
        if not self.fs.exists(base):
            return out
        for full, info in self.fs.find(base, detail=True).items():
            rel = full[len(base.rstrip("/")) + 1 :]
            out[rel] = int(info["size"])
        return out

    def _read_group_files(self, key: str) -> dict[str, bytes]:
        base = self._path(RUNS, key)
        return {rel: self._read_bytes(f"{base}/{rel}") for rel in self._list_files(key)}

    def _children(self, *parts: str) -> list[str]:
        base = self._path(*parts)
        if self.local:
            if not os.path.isdir(base):
                return []
            return sorted(e.name for e in os.scandir(base) if e.is_dir())
        # other processes (the workers) write the store: a listing cached by this process's
        # file system object (s3fs keeps one per set of options) would miss their runs
        self.fs.invalidate_cache(base)
        if not self.fs.exists(base):
            return []
        return sorted(
            e["name"].rstrip("/").rsplit("/", 1)[-1]
            for e in self.fs.ls(base, detail=True)
            if e["type"] == "directory"
        )

    # -- structure -----------------------------------------------------------------------
    @property
    def work_dir(self) -> Path:
        """Beside a local store: ``writes/`` in progress and ``leases/`` (not in the hierarchy)."""
        return self.root.with_name(self.root.name + ".tmp")

    @property
    def writes_dir(self) -> Path:
        return self.work_dir / "writes"

    @property
    def leases_dir(self) -> Path:
        return self.work_dir / "leases"

    def ensure(self, sweep: str | None = None) -> None:
        """Create the root, ``runs`` and ``complete`` groups (idempotent).

        The root group's ``cascadesweep`` attribute records the versions and,
        with ``sweep``, adds the sweep's name to the sweeps that use the store.
        """
        from cascadesweep import __version__
        from cascadesweep.kernels import RESULTS_VERSION
        from cascadesweep.params import SCHEMA_VERSION

        if self.local:
            self.writes_dir.mkdir(parents=True, exist_ok=True)
        root = self._path("zarr.json")
        try:
            meta = json.loads(self._read_bytes(root))
        except (OSError, ValueError):
            meta = {"zarr_format": 3, "node_type": "group", "attributes": {}}
        attrs = dict(meta.get("attributes", {}).get(ROOT_ATTR, {}))
        sweeps = sorted(set(attrs.get("sweeps", [])) | ({sweep} if sweep else set()))
        wanted = {
            "schema_version": SCHEMA_VERSION,
            "results_version": RESULTS_VERSION,
            "package_version": __version__,
            "sweeps": sweeps,
        }
        if attrs != wanted:
            meta.setdefault("attributes", {})[ROOT_ATTR] = wanted
            self._put_meta(root, json.dumps(meta, indent=2))
        for parts in ((RUNS,), (COMPLETE,)):
            meta_path = self._path(*parts, "zarr.json")
            if self.local:
                if not os.path.exists(meta_path):
                    self._put_meta(meta_path, _GROUP_META)
            elif not self.fs.exists(meta_path):
                self.fs.pipe_file(meta_path, _GROUP_META.encode())

    def _put_meta(self, path: str, text: str) -> None:
        if self.local:
            os.makedirs(os.path.dirname(path), exist_ok=True)
            tmp = f"{path}.{uuid.uuid4().hex}"
            Path(tmp).write_text(text)
            os.replace(tmp, path)
        else:
            self.fs.pipe_file(path, text.encode())

    def probe_write(self) -> None:
        """Check that the store can be written (the pre-flight of submit); raise if not.

        A URL store writes and removes one small object under its root (which proves the
        endpoint, the bucket and the credentials); a local store's nearest existing
        directory must be writable. Raises what the file system raises.
        """
        if self.local:
            here = self.root
            while not here.exists() and here != here.parent:
                here = here.parent
            if not (here.is_dir() and os.access(here, os.W_OK | os.X_OK)):
                raise PermissionError(f"{here} is not a writable directory")
            return
        probe = self._path(f".cascadesweep-probe-{uuid.uuid4().hex}")
        self.fs.pipe_file(probe, b"")
        self.fs.rm_file(probe)

    def exists(self) -> bool:
        """True when the store has been created."""
        meta = self._path("zarr.json")
        return os.path.exists(meta) if self.local else bool(self.fs.exists(meta))

    # -- markers -------------------------------------------------------------------------
    def read_marker(self, key: str) -> dict[str, Any] | None:
        """The completion marker of a run, or ``None`` when the run is not complete.

        A marker counts only if it parses, names ``key`` and every file of the
        run group exists with the size it lists, and no other file exists (a
        cheap check; :meth:`verify_run` also compares SHA-256 digests).
        """
        try:
            meta = json.loads(self._read_bytes(self._path(COMPLETE, key, "zarr.json")))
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
        sizes = self._list_files(key)
        if set(sizes) != set(files):
            return None
        if any(sizes[rel] != entry.get("size") for rel, entry in files.items()):
            return None
        return marker

    def complete_keys(self) -> set[str]:
        """Keys of every complete run (valid marker); torn groups are left out."""
        return set(self.summaries())

    def summaries(self) -> dict[str, dict[str, Any]]:
        """Key -> summary (from the marker) of every complete run."""
        out = {}
        for key in self._children(COMPLETE):
            marker = self.read_marker(key)
            if marker is not None:
                out[key] = marker["summary"]
        return out

    def markers(self) -> dict[str, dict[str, Any]]:
        """Key -> full marker of every complete run."""
        out = {}
        for key in self._children(COMPLETE):
            marker = self.read_marker(key)
            if marker is not None:
                out[key] = marker
        return out

    def torn_keys(self) -> set[str]:
        """Run groups present without a valid marker (invisible; recomputed on submit)."""
        return {k for k in self._children(RUNS) if self.read_marker(k) is None}

    def verify_run(self, key: str, *, summary: bool = False) -> bool:
        """True when the run is complete and every file matches the marker's SHA-256.

        With ``summary``, the marker's summary is also recomputed from the
        data and compared (timings excepted).
        """
        marker = self.read_marker(key)
        if marker is None:
            return False
        files = self._read_group_files(key)
        ok = set(files) == set(marker["files"]) and all(
            hashlib.sha256(data).hexdigest() == marker["files"][rel]["sha256"]
            for rel, data in files.items()
        )
        if ok and summary:
            try:
                fresh = dict(run_summary(key, self._open(key)))
            except (OSError, ValueError, KeyError) as exc:  # unreadable despite its digests
                raise StoreError(f"run {key} in {self.url} cannot be read: {exc}") from exc
            ok = same_summary(fresh, marker["summary"])
        return ok

    # -- write ---------------------------------------------------------------------------
    def write_run(self, key: str, ds: xr.Dataset) -> dict[str, Any]:
        """Write a run's catalogue atomically and return its marker.

        Idempotent: when the run is already complete nothing is written and the
        existing marker is returned (two computations of a key are identical).
        A torn group of the same key is replaced.

        Raises
        ------
        StoreError
            When the store cannot be written.
        """
        existing = self.read_marker(key)
        if existing is not None:
            return existing
        summary = run_summary(key, ds)
        stable, provenance = _stable(ds)
        try:
            self.ensure()
            if self.local:
                return self._write_local(key, stable, summary, provenance)
            return self._write_remote(key, stable, summary, provenance)
        except OSError as exc:
            raise StoreError(f"cannot write run {key} to {self.url}: {exc}") from exc

    @staticmethod
    def _to_zarr(ds: xr.Dataset, target: Any) -> None:
        ds = without_implicit_indexes(ds).copy()
        for var in ds.variables.values():
            var.encoding = {}
        ds.to_zarr(target, mode="w-", zarr_format=3, consolidated=False)

    @staticmethod
    def _marker_meta(
        key: str, summary: RunSummary, provenance: Mapping[str, Any], files: Mapping[str, bytes]
    ) -> dict[str, Any]:
        marker = {
            "format": MARKER_FORMAT,
            "key": key,
            "files": {
                rel: {"size": len(data), "sha256": hashlib.sha256(data).hexdigest()}
                for rel, data in sorted(files.items())
            },
            "content_sha256": content_digest(files),
            "summary": summary,
            "summary_sha256": summary_digest(summary),
            "provenance": {k: json_scalar(v) for k, v in provenance.items()},
            "written_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        }
        return {"zarr_format": 3, "node_type": "group", "attributes": {MARKER_ATTR: marker}}

    def _write_local(
        self, key: str, ds: xr.Dataset, summary: RunSummary, provenance: Mapping[str, Any]
    ) -> dict[str, Any]:
        tmp = self.writes_dir / f"{key}-{uuid.uuid4().hex}"
        try:
            self._to_zarr(ds, str(tmp))
            files = {
                p.relative_to(tmp).as_posix(): p.read_bytes() for p in tmp.rglob("*") if p.is_file()
            }
            files["zarr.json"] = consolidated_group_meta(files)
            (tmp / "zarr.json").write_bytes(files["zarr.json"])
            meta = self._marker_meta(key, summary, provenance, files)
            return self._commit_local(key, tmp, meta)
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)

    def put_run(
        self, key: str, files: Mapping[str, bytes], marker: Mapping[str, Any]
    ) -> dict[str, Any]:
        """Store a run given as its group's files and its marker (an import); atomic.

        The files must be those the marker lists, with its SHA-256s; a run
        already complete under ``key`` is kept (same key, same run).

        Raises
        ------
        StoreError
            When the files do not match the marker, or the store cannot be written.
        """
        listed = marker.get("files", {})
        if not is_store_key(key) or not all(safe_relative(rel) for rel in files):
            raise StoreError(f"run {key!r}: not a run key, or a file name that leaves its group")
        if (
            marker.get("key") != key
            or set(listed) != set(files)
            or any(
                hashlib.sha256(data).hexdigest() != listed[rel]["sha256"]
                for rel, data in files.items()
            )
        ):
            raise StoreError(f"run {key}: its files do not match its marker's digests")
        existing = self.read_marker(key)
        if existing is not None:
            return existing
        meta = {"zarr_format": 3, "node_type": "group", "attributes": {MARKER_ATTR: dict(marker)}}
        try:
            self.ensure()
            if not self.local:
                for rel, data in files.items():
                    self.fs.pipe_file(self._path(RUNS, key, rel), bytes(data))
                self.fs.pipe_file(self._path(COMPLETE, key, "zarr.json"), json.dumps(meta).encode())
                return dict(marker)
            tmp = self.writes_dir / f"{key}-{uuid.uuid4().hex}"
            try:
                for rel, data in files.items():
                    path = tmp / rel
                    path.parent.mkdir(parents=True, exist_ok=True)
                    resolve_inside(path, tmp).write_bytes(data)
                return self._commit_local(key, tmp, meta)
            finally:
                if tmp.exists():
                    shutil.rmtree(tmp, ignore_errors=True)
        except OSError as exc:
            raise StoreError(f"cannot write run {key} to {self.url}: {exc}") from exc

    def group_files(self, key: str) -> dict[str, bytes]:
        """The files of a complete run's group, checked against its marker (an export)."""
        marker = self.read_marker(key)
        if marker is None:
            raise StoreError(f"run {key} is not complete in {self.url}")
        files = self._read_group_files(key)
        if set(files) != set(marker["files"]) or any(
            hashlib.sha256(data).hexdigest() != marker["files"][rel]["sha256"]
            for rel, data in files.items()
        ):
            raise StoreError(
                f"run {key} in {self.url} does not match its checksums (corrupted); "
                "re-submit the sweep to recompute it"
            )
        return files

    def _commit_local(self, key: str, tmp: Path, meta: Mapping[str, Any]) -> dict[str, Any]:
        """Make the group written in ``tmp`` visible as ``runs/<key>``, then its marker.

        Concurrent writers of one key converge: the group of a key is the same
        bytes whoever writes it, so an identical group already in place is
        marked rather than replaced, and whichever marker lands first stands.
        """
        tmp_marker = self.writes_dir / f"marker-{key}-{uuid.uuid4().hex}"
        dest = resolve_inside(self.root / RUNS / key, self.root / RUNS)
        marker = meta["attributes"][MARKER_ATTR]
        digests = {rel: entry["sha256"] for rel, entry in marker["files"].items()}
        try:
            fsync_tree(tmp)
            for _ in range(_COMMIT_ATTEMPTS):
                done = self.read_marker(key)
                if done is not None:
                    return done  # another writer of this key finished first (same bytes)
                if self._group_digests(key) == digests:
                    break  # an identical group is in place (same key, same bytes): mark it
                if dest.exists():
                    self._delete_group_if_unmarked(key)  # torn, or another kernel's bytes
                try:
                    os.rename(tmp, dest)
                    fsync_dir(dest.parent)
                    break
                except OSError:
                    time.sleep(0.01 + 0.05 * np.random.default_rng().random())
            else:
                raise StoreError(
                    f"cannot commit run {key} in {self.url}: other writers keep racing"
                )
            tmp_marker.mkdir()
            (tmp_marker / "zarr.json").write_text(json.dumps(meta, indent=1))
            fsync_tree(tmp_marker)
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
                    time.sleep(0.01 + 0.05 * np.random.default_rng().random())
            raise StoreError(f"cannot mark run {key} complete in {self.url}: other writers race")
        finally:
            if tmp_marker.exists():
                shutil.rmtree(tmp_marker, ignore_errors=True)

    def _group_digests(self, key: str) -> dict[str, str] | None:
        """SHA-256 of every file of a run group (None when there is no group)."""
        if not self._list_files(key):
            return None
        try:
            files = self._read_group_files(key)
        except OSError:  # being replaced under us
            return None
        return {rel: hashlib.sha256(data).hexdigest() for rel, data in files.items()}

    def _move_aside(self, path: Path, reason: str) -> None:
        """Rename a local node into the store's writes folder (atomic), then delete it."""
        trash = self.writes_dir / f"{reason}-{path.name}-{uuid.uuid4().hex}"
        resolve_inside(path, self.root, self.work_dir)
        with contextlib.suppress(FileNotFoundError):
            os.rename(path, trash)
            if trash.is_dir():
                shutil.rmtree(trash, ignore_errors=True)
            else:
                trash.unlink()

    def _delete_group_if_unmarked(self, key: str) -> None:
        """Move a local run group without a valid marker aside (never a complete run)."""
        if self.read_marker(key) is None:
            self._move_aside(self.root / RUNS / key, "torn")

    def _remove_torn(self, key: str) -> None:
        """Delete a torn group (and any stale marker): locally moved aside first."""
        if self.read_marker(key) is not None:
            return
        self._delete(key, "torn")

    def _delete(self, key: str, reason: str) -> None:
        """Remove a run's marker, then its group; locally each is renamed aside first."""
        if not is_store_key(key):
            raise StoreError(f"refusing to delete run {key!r}: not a run key")
        if self.local:
            for part in (COMPLETE, RUNS):
                src = resolve_inside(self.root / part / key, self.root / part)
                trash = self.writes_dir / f"{reason}-{part}-{key}-{uuid.uuid4().hex}"
                with contextlib.suppress(FileNotFoundError):
                    os.rename(src, trash)
                    shutil.rmtree(trash, ignore_errors=True)
        else:
            for part in (COMPLETE, RUNS):
                path = self._path(part, key)
                if self.fs.exists(path):
                    self.fs.rm(path, recursive=True)

    def _write_remote(
        self, key: str, ds: xr.Dataset, summary: RunSummary, provenance: Mapping[str, Any]
    ) -> dict[str, Any]:
        from zarr.storage import FsspecStore

        self._remove_torn(key)
        zstore = FsspecStore.from_mapper(self.fs.get_mapper(self._path(RUNS, key)))
        self._to_zarr(ds, zstore)
        self.fs.pipe_file(
            self._path(RUNS, key, "zarr.json"),
            consolidated_group_meta(self._read_group_files(key)),
        )
        meta = self._marker_meta(key, summary, provenance, self._read_group_files(key))
        self.fs.pipe_file(self._path(COMPLETE, key, "zarr.json"), json.dumps(meta).encode())
        return dict(meta["attributes"][MARKER_ATTR])

    # -- read ----------------------------------------------------------------------------
    def open_run(self, key: str) -> xr.Dataset:
        """Load one complete run's catalogue into memory, after checking its checksums.

        Raises
        ------
        StoreError
            When the run is missing, torn, or its files do not match the marker.
        """
        marker = self.read_marker(key)
        if marker is None:
            raise StoreError(f"run {key} is not complete in {self.url}")
        if not self.verify_run(key):
            raise StoreError(
                f"run {key} in {self.url} does not match its checksums (corrupted); "
                "re-submit the sweep to recompute it"
            )
        ds = self._open(key)
        ds.attrs.update(marker.get("provenance", {}))
        return ds

    def _open(self, key: str) -> xr.Dataset:
        """Load a run group (no checks) in the current catalogue schema."""
        target: Any = self._path(RUNS, key)
        if not self.local:
            from zarr.storage import FsspecStore

            target = FsspecStore.from_mapper(self.fs.get_mapper(target), read_only=True)
        with xr.open_zarr(target, consolidated=False, zarr_format=3) as ds:
            return upgrade_catalogue(ds.load())

    def invalidate(self, key: str) -> None:
        """Forget a run (marker first, then its group) so the next submit recomputes it."""
        self._delete(key, "drop")

    def load_catalogue(self, keys: Iterable[str] | None = None) -> tuple[xr.Dataset, xr.Dataset]:
        """The concatenated avalanche table and the stacked per-run variables.

        Parameters
        ----------
        keys
            Runs to load (default: every complete run, in key order).

        Returns
        -------
        (xr.Dataset, xr.Dataset)
            :func:`~cascadesweep.catalogue.concat_catalogues` and
            :func:`~cascadesweep.catalogue.stack_runs` of the runs.

        Raises
        ------
        StoreError
            When there is no run, or a run is incomplete or corrupted.
        """
        chosen = sorted(self.complete_keys()) if keys is None else list(keys)
        if not chosen:
            raise StoreError(f"no complete runs in {self.url}")
        cats = [self.open_run(k) for k in chosen]
        return concat_catalogues(cats), stack_runs(cats)

    # -- leases --------------------------------------------------------------------------
    def claim(self, key: str, ttl_s: float = LEASE_TTL_S) -> Lease | None:
        """Claim the computation of a run, or ``None`` while a live holder has it.

        Local stores keep one lease file per key in ``<store>.tmp/leases/``, created
        exclusively (``O_EXCL``); it records the holder's host and PID and is
        renewed by :meth:`Lease.renew`. A lease is stale, and taken over, when
        it was not renewed for ``ttl_s`` seconds or its holder's PID is gone on
        this host. Object stores grant every claim (no exclusive create there):
        two clients may then compute one run twice, which the identical bytes
        of a key make harmless.
        """
        if not self.local:
            return Lease(None, uuid.uuid4().hex)
        return claim_lease(self.leases_dir, key, ttl_s, trash=self.writes_dir)

    def clean_temporaries(self, older_than_s: float = 24 * 3600.0) -> int:
        """Delete what killed writers left: temporaries older than ``older_than_s``, stale leases.

        Returns the number of entries removed. Writes in progress are never
        touched: a temporary lives for the seconds a group takes to write.
        """
        if not self.local:
            return 0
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
