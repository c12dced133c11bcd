"""The run store: a Zarr v3 hierarchy with one group per run, written atomically.

Layout (a local directory, or any fsspec URL)::

    <store>/zarr.json                  root group
    <store>/runs/zarr.json             group of the runs
    <store>/runs/<run_key>/...         one run's catalogue (xarray -> Zarr v3)
    <store>/complete/zarr.json         group of the completion markers
    <store>/complete/<run_key>/zarr.json   the run's marker (group attributes), written last
    <store>.tmp/writes/                local writes in progress (never read)
    <store>.tmp/leases/<run_key>       claims on computing a run (:mod:`cascadesweep.storage.lease`)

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
submit. Two backends write behind one interface
(:class:`~cascadesweep.storage.backend.Backend`): in a local directory
(:class:`~cascadesweep.storage.local.LocalBackend`) a run is written under
``<store>.tmp/writes/<key>-<uuid>`` and made visible by one ``os.rename`` (then
marked complete, the marker also renamed into place); on an fsspec URL
(:class:`~cascadesweep.storage.remote.FsspecBackend`) the marker, a single object
written last, is the commit.

The marker also carries a small summary of the run
(:class:`cascadesweep.summary.RunSummary`, computed by the caller from the catalogue:
rule labels, thresholds, avalanche and dropped counts, the histograms of
``since_perturbation`` that avalanche selections count from, kernel time,
particle updates) so status, planning and tracking never need to open the
catalogues; ``summary_sha256`` covers it (a marker whose summary was edited
is not valid) and :func:`cascadesweep.sweep.stored.verify_run_summary` recomputes
it from the data. The store itself never runs analysis code.

Same key, same bytes: the volatile attributes of a catalogue
(:data:`VOLATILE_ATTRS`: timings, package version, host) are not written
into the run's group but into the marker's ``provenance``, and
:meth:`RunStore.open_run` puts them back. Two computations of one run key
therefore write identical groups, so concurrent writers of a key converge
whichever marker lands last. ``content_sha256`` digests the group's files.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import xarray as xr

from cascadesweep.catalogue import concat_catalogues, stack_runs, upgrade_catalogue
from cascadesweep.errors import StoreError
from cascadesweep.locations import is_url
from cascadesweep.storage.backend import (
    COMPLETE,
    GROUP_META,
    MARKER_ATTR,
    ROOT_ATTR,
    RUNS,
    Backend,
)
from cascadesweep.storage.files import VOLATILE_ATTRS, safe_relative
from cascadesweep.storage.lease import LEASE_TTL_S, Lease
from cascadesweep.storage.local import LocalBackend
from cascadesweep.storage.remote import FsspecBackend
from cascadesweep.storage.run_meta import is_store_key

__all__ = ["RunStore", "read_group", "stable_catalogue"]


def stable_catalogue(ds: xr.Dataset) -> tuple[xr.Dataset, dict[str, Any]]:
    """The catalogue without its volatile attributes, and those attributes (its provenance)."""
    out = ds.copy()
    provenance = {k: v for k, v in ds.attrs.items() if k in VOLATILE_ATTRS}
    out.attrs = {k: v for k, v in ds.attrs.items() if k not in VOLATILE_ATTRS}
    return out, provenance


def read_group(target: Any) -> xr.Dataset:
    """A run group (any Zarr store or path ``xarray.open_zarr`` takes) loaded into memory, in
    the current schema. Read here with Zarr alone, no Dask: a distributed client that is the
    process's default is never sent the read (its workers may not see this store, and a
    run is small)."""
    with xr.open_zarr(target, consolidated=False, zarr_format=3, chunks=None) as ds:
        return upgrade_catalogue(ds.load())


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
        self.backend: Backend
        if is_url(text):
            self.backend = FsspecBackend(text, self.storage_options)
        else:
            self.backend = LocalBackend(Path(text), text)

    def __repr__(self) -> str:
        return f"RunStore({self.url!r})"

    # -- structure -----------------------------------------------------------------------
    @property
    def local(self) -> bool:
        """Whether the store is a local directory."""
        return self.backend.is_local

    @property
    def local_backend(self) -> LocalBackend:
        """The backend of a local store: its directory ``root`` and, beside it, ``work_dir``
        with ``writes/`` in progress and ``leases/`` (not in the hierarchy)."""
        if not isinstance(self.backend, LocalBackend):
            raise AttributeError(f"{self!r} is not a local store: it has no directory")
        return self.backend

    @property
    def root(self) -> Path:
        """The directory of a local store."""
        return self.local_backend.root

    def children(self, *parts: str) -> list[str]:
        """The folders under a node of the store (``children("complete")``), sorted and fresh."""
        return self.backend.children(*parts)

    def ensure(self, sweep: str | None = None) -> None:
        """Create the root, ``runs`` and ``complete`` groups (idempotent).

        The root group's ``cascadesweep`` attribute records the versions and,
        with ``sweep``, adds the sweep's name to the sweeps that use the store.
        """
        from cascadesweep import __version__
        from cascadesweep.kernels import RESULTS_VERSION
        from cascadesweep.params import SCHEMA_VERSION

        backend = self.backend
        backend.prepare()
        root = backend.path("zarr.json")
        try:
            meta = json.loads(backend.read_bytes(root))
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
            backend.put_meta(root, json.dumps(meta, indent=2))
        for parts in ((RUNS,), (COMPLETE,)):
            meta_path = backend.path(*parts, "zarr.json")
            if not backend.exists(meta_path):
                backend.put_meta(meta_path, GROUP_META)

    def probe_write(self) -> None:
        """Check that the store can be written (the pre-flight of submit); raise if not.

        A URL store writes and removes one small object under its root (which proves the
        endpoint, the bucket and the credentials); a local store's nearest existing
        directory must be writable. Raises what the file system raises.
        """
        self.backend.probe_write()

    def exists(self) -> bool:
        """True when the store has been created."""
        return self.backend.exists(self.backend.path("zarr.json"))

    # -- markers -------------------------------------------------------------------------
    def read_marker(self, key: str) -> dict[str, Any] | None:
        """The completion marker of a run, or ``None`` when the run is not complete.

        A marker counts only if it parses, names ``key`` and every file of the
        run group exists with the size it lists, and no other file exists (a
        cheap check; :meth:`verify_run` also compares SHA-256 digests).
        """
        return self.backend.read_marker(key)

    def complete_keys(self) -> set[str]:
        """Keys of every complete run (valid marker); torn groups are left out."""
        return set(self.summaries())

    def summaries(self) -> dict[str, dict[str, Any]]:
        """Key -> summary (from the marker) of every complete run."""
        return {key: marker["summary"] for key, marker in self.markers().items()}

    def markers(self) -> dict[str, dict[str, Any]]:
        """Key -> full marker of every complete run."""
        out = {}
        for key in self.backend.children(COMPLETE):
            marker = self.read_marker(key)
            if marker is not None:
                out[key] = marker
        return out

    def torn_keys(self) -> set[str]:
        """Run groups present without a valid marker (invisible; recomputed on submit)."""
        return {k for k in self.backend.children(RUNS) if self.read_marker(k) is None}

    def verify_run(self, key: str) -> bool:
        """True when the run is complete and every file matches the marker's SHA-256.

        :func:`cascadesweep.sweep.stored.verify_run_summary` also recomputes the
        marker's summary from the data.
        """
        marker = self.read_marker(key)
        if marker is None:
            return False
        return self._matches(self.backend.read_group_files(key), marker)

    @staticmethod
    def _matches(files: Mapping[str, bytes], marker: Mapping[str, Any]) -> bool:
        return set(files) == set(marker["files"]) and all(
            hashlib.sha256(data).hexdigest() == marker["files"][rel]["sha256"]
            for rel, data in files.items()
        )

    # -- write ---------------------------------------------------------------------------
    def write_run(self, key: str, ds: xr.Dataset, summary: Mapping[str, Any]) -> dict[str, Any]:
        """Write a run's catalogue atomically and return its marker.

        Idempotent: when the run is already complete nothing is written and the
        existing marker is returned (two computations of a key are identical).
        A torn group of the same key is replaced.

        Parameters
        ----------
        key
            The run's key (its group's name).
        ds
            The run's catalogue.
        summary
            What the marker says about the run
            (:func:`cascadesweep.summary.run_summary` of ``key`` and ``ds``).

        Raises
        ------
        StoreError
            When the store cannot be written.
        """
        existing = self.read_marker(key)
        if existing is not None:
            return existing
        stable, provenance = stable_catalogue(ds)
        try:
            self.ensure()
            return self.backend.write_group(key, stable, summary, provenance)
        except OSError as exc:
            raise StoreError(f"cannot write run {key} to {self.url}: {exc}") from exc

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
            return self.backend.put_group(key, files, meta)
        except OSError as exc:
            raise StoreError(f"cannot write run {key} to {self.url}: {exc}") from exc

    def group_files(self, key: str) -> dict[str, bytes]:
        """The files of a complete run's group, checked against its marker (an export)."""
        marker = self.read_marker(key)
        if marker is None:
            raise StoreError(f"run {key} is not complete in {self.url}")
        files = self.backend.read_group_files(key)
        if not self._matches(files, marker):
            raise StoreError(
                f"run {key} in {self.url} does not match its checksums (corrupted); "
                "re-submit the sweep to recompute it"
            )
        return files

    def _delete(self, key: str, reason: str) -> None:
        """Remove a run's marker, then its group; locally each is renamed aside first."""
        if not is_store_key(key):
            raise StoreError(f"refusing to delete run {key!r}: not a run key")
        self.backend.delete(key, reason)

    def invalidate(self, key: str) -> None:
        """Forget a run (marker first, then its group) so the next submit recomputes it."""
        self._delete(key, "drop")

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
        ds = self.open_group(key)
        ds.attrs.update(marker.get("provenance", {}))
        return ds

    def open_group(self, key: str) -> xr.Dataset:
        """Load a run group as stored (no checks, no provenance) in the current schema.

        Check the run first (:meth:`verify_run`); :meth:`open_run` does both.
        """
        return read_group(self.backend.zarr_target(key))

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
        return self.backend.claim(key, ttl_s)

    def clean_temporaries(self, older_than_s: float = 24 * 3600.0) -> int:
        """Delete what killed writers left: temporaries older than ``older_than_s``, stale leases.

        Returns the number of entries removed. Writes in progress are never
        touched: a temporary lives for the seconds a group takes to write.
        An object store has none (its writes go in place).
        """
        return self.backend.clean_temporaries(older_than_s)
