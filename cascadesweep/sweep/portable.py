"""Portable results: export a sweep's complete runs to one Zarr zip store, import them back.

This is how a sweep moves from a cluster to a laptop, or survives a change
of machine: export the complete runs, carry (or commit) the zip, import it
into the sweep's store anywhere, and submit again: only what is missing is
computed.

The zip is a Zarr v3 store with the run store's own layout::

    zarr.json                      root group; attribute ``cascadesweep_export``
                                   (the manifest: sweep, versions, SHA-256 of every entry)
    runs/<key>/...                 each run's group, the store's bytes verbatim
    complete/<key>/zarr.json       each run's completion marker

so ``zarr.open_group(zarr.storage.ZipStore(path, mode="r"))`` and
``xarray.open_zarr`` read it directly. With ``traces=False`` the activity
traces (``activity``, the bulk of small runs) are left out; such a run's
marker lists only the files kept and says ``trimmed: ["activity"]``.

Import checks everything before it writes anything: the manifest, the
versions (runs computed by another schema or results version are never
merged), every entry's SHA-256 against the manifest and against its run's
marker. Then each run not yet in the store is written through the store's
atomic path; a run already present under its key is kept (same key, same run).
"""

from __future__ import annotations

import hashlib
import json
import os
import time
import uuid
import zipfile
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cascadesweep import __version__
from cascadesweep.errors import InputError, StoreError
from cascadesweep.kernels import RESULTS_VERSION
from cascadesweep.messages import with_progress
from cascadesweep.params import SCHEMA_VERSION
from cascadesweep.sweep.store import COMPLETE, MARKER_ATTR, RUNS, RunStore

__all__ = [
    "EXPORT_ATTR",
    "ExportError",
    "ExportReport",
    "ImportReport",
    "export_runs",
    "import_runs",
]

EXPORT_ATTR = "cascadesweep_export"
EXPORT_FORMAT = 1
TRACE_VARIABLES = ("activity",)
_GROUP = {"zarr_format": 3, "node_type": "group", "attributes": {}}


class ExportError(InputError):
    """An export or import cannot be made as asked (the message says why, nothing written)."""


@dataclass
class ExportReport:
    """What :func:`export_runs` wrote."""

    path: Path
    runs: int
    bytes: int
    traces: bool


@dataclass
class ImportReport:
    """What :func:`import_runs` did."""

    sweep: str
    added: list[str] = field(default_factory=list)
    kept: list[str] = field(default_factory=list)


def _json(obj: Any) -> bytes:
    return json.dumps(obj, indent=1, sort_keys=True).encode()


def export_runs(
    store: RunStore,
    keys: Iterable[str],
    out: str | Path,
    *,
    sweep: str,
    traces: bool = True,
    overwrite: bool = False,
) -> ExportReport:
    """Write the given complete runs of ``store`` into one Zarr zip store at ``out``.

    Parameters
    ----------
    store
        The sweep's run store.
    keys
        The run keys to export (each must be complete and verify).
    out
        The zip to write; written under a temporary name and renamed into place.
    sweep
        The sweep's name (recorded in the manifest).
    traces
        Keep the activity traces (``False``: leave them out).
    overwrite
        Replace an existing ``out``.

    Raises
    ------
    ExportError
        No runs, ``out`` exists (without ``overwrite``) or is not writable.
    StoreError
        A run is incomplete or fails its checksums.
    """
    keys = sorted(set(keys))
    out = Path(out)
    if not keys:
        raise ExportError(f"export: no complete runs to export in {store.url}")
    if out.exists() and not overwrite:
        raise ExportError(f"--out: {out} exists; pass --overwrite to replace it")
    if out.exists() and out.is_dir():
        raise ExportError(f"--out: {out} is a directory, not a zip file")
    if not out.parent.is_dir():
        raise ExportError(f"--out: the folder {out.parent} does not exist")
    if not os.access(out.parent, os.W_OK):
        raise ExportError(f"--out: the folder {out.parent} is not writable")
    entries: dict[str, bytes] = {
        f"{RUNS}/zarr.json": _json(_GROUP),
        f"{COMPLETE}/zarr.json": _json(_GROUP),
    }
    for key in with_progress(keys, "export"):
        files = store.group_files(key)
        marker = dict(store.read_marker(key) or {})
        if not traces:
            drop = {rel for rel in files if rel.split("/", 1)[0] in TRACE_VARIABLES}
            files = {rel: data for rel, data in files.items() if rel not in drop}
            marker["files"] = {rel: e for rel, e in marker["files"].items() if rel not in drop}
            marker["trimmed"] = sorted({rel.split("/", 1)[0] for rel in drop})
        for rel, data in files.items():
            entries[f"{RUNS}/{key}/{rel}"] = data
        meta = {"zarr_format": 3, "node_type": "group", "attributes": {MARKER_ATTR: marker}}
        entries[f"{COMPLETE}/{key}/zarr.json"] = _json(meta)
    manifest = {
        "format": EXPORT_FORMAT,
        "sweep": sweep,
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "package_version": __version__,
        "schema_version": SCHEMA_VERSION,
        "results_version": RESULTS_VERSION,
        "runs": keys,
        "traces": traces,
        "sha256": {name: hashlib.sha256(data).hexdigest() for name, data in entries.items()},
    }
    root = {"zarr_format": 3, "node_type": "group", "attributes": {EXPORT_ATTR: manifest}}
    tmp = out.with_name(f".{out.name}.{uuid.uuid4().hex}.tmp")
    try:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_STORED) as zf:
            zf.writestr("zarr.json", _json(root))
            for name in sorted(entries):
                zf.writestr(name, entries[name])
        os.replace(tmp, out)
    except OSError as exc:
        raise ExportError(f"--out: cannot write {out}: {exc.strerror or exc}") from None
    finally:
        if tmp.exists():
            tmp.unlink()
    return ExportReport(path=out, runs=len(keys), bytes=out.stat().st_size, traces=traces)


def _read_export(path: Path) -> tuple[dict[str, Any], dict[str, bytes]]:
    if not path.exists():
        raise ExportError(f"import: {path} does not exist")
    if path.is_dir() or not zipfile.is_zipfile(path):
        raise ExportError(f"import: {path} is not a zip file (expected a cascadesweep export)")
    try:
        with zipfile.ZipFile(path) as zf:
            entries = {name: zf.read(name) for name in zf.namelist() if not name.endswith("/")}
    except (zipfile.BadZipFile, OSError, EOFError) as exc:
        raise ExportError(f"import: {path} is a corrupt zip file ({exc})") from None
    try:
        manifest = json.loads(entries.pop("zarr.json"))["attributes"][EXPORT_ATTR]
        if not isinstance(manifest, dict) or manifest.get("format") != EXPORT_FORMAT:
            raise TypeError
    except (KeyError, TypeError, ValueError):
        raise ExportError(
            f"import: {path} is not a cascadesweep export (its zarr.json has no "
            f"'{EXPORT_ATTR}' manifest of format {EXPORT_FORMAT})"
        ) from None
    return manifest, entries


def import_runs(path: str | Path, store: RunStore) -> ImportReport:
    """Verify an export and merge its runs into ``store`` by run key.

    Raises
    ------
    ExportError
        The file is missing, not a zip, not an export, of another schema or
        results version, or an entry does not match its digest (the run is
        named); nothing is written then.
    """
    path = Path(path)
    manifest, entries = _read_export(path)
    versions = (manifest.get("schema_version"), manifest.get("results_version"))
    if versions != (SCHEMA_VERSION, RESULTS_VERSION):
        raise ExportError(
            f"import: {path} holds runs of schema {versions[0]}, results version {versions[1]}; "
            f"this cascadesweep computes schema {SCHEMA_VERSION}, results version "
            f"{RESULTS_VERSION}: runs of another version are never merged"
        )
    digests = manifest.get("sha256", {})
    for name in sorted(set(entries) | set(digests)):
        if name not in entries or name not in digests:
            raise ExportError(
                f"import: {path}: {_run_of(name)} is incomplete ({name} "
                f"{'missing from the zip' if name not in entries else 'not in its manifest'})"
            )
        if hashlib.sha256(entries[name]).hexdigest() != digests[name]:
            raise ExportError(
                f"import: {path}: {_run_of(name)} does not match its digest ({name} changed); "
                "nothing was imported"
            )
    runs: dict[str, tuple[dict[str, bytes], dict[str, Any]]] = {}
    for key in manifest.get("runs", []):
        prefix = f"{RUNS}/{key}/"
        files = {
            name[len(prefix) :]: data for name, data in entries.items() if name.startswith(prefix)
        }
        try:
            marker = json.loads(entries[f"{COMPLETE}/{key}/zarr.json"])["attributes"][MARKER_ATTR]
        except (KeyError, ValueError, TypeError):
            raise ExportError(f"import: {path}: run {key} has no readable marker") from None
        listed = marker.get("files", {})
        if set(listed) != set(files) or any(
            hashlib.sha256(data).hexdigest() != listed[rel]["sha256"] for rel, data in files.items()
        ):
            raise ExportError(
                f"import: {path}: run {key} does not match its marker's digests; nothing was "
                "imported"
            )
        runs[key] = (files, marker)
    report = ImportReport(sweep=str(manifest.get("sweep", "")))
    present = store.complete_keys() if store.exists() else set()
    for key, (files, marker) in with_progress(sorted(runs.items()), "import"):
        if key in present:
            report.kept.append(key)
            continue
        try:
            store.put_run(key, files, marker)
        except StoreError as exc:
            raise ExportError(f"import: {exc}") from None
        report.added.append(key)
    return report


def _run_of(name: str) -> str:
    parts = name.split("/")
    if len(parts) >= 2 and parts[0] in (RUNS, COMPLETE) and parts[1] != "zarr.json":
        return f"run {parts[1]}"
    return f"entry {name}"
