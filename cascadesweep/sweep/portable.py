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

The manifest also holds a provenance record per run (``provenance``: run
key, the package version that computed it, schema and results versions, the
parameters; :func:`~cascadesweep.sweep.reproduce.provenance_record`).
Exports of older versions have none: their runs import with provenance
"unknown" (or "sweep file", when the sweep file's parameters give the key).

Import treats the zip as hostile (:mod:`cascadesweep.sweep.archive`): every
member name and size is checked before anything is read, and a zip with any
member no export writes is refused whole. Then each run is checked on its
own: its members streamed under the sizes its marker declares, every SHA-256
against the manifest and the marker, its marker and Zarr metadata against the
store's models (:mod:`cascadesweep.storage.run_meta`), its data opened and
its summary recomputed; with ``verify`` a sample is re-simulated and compared
bit for bit (:mod:`cascadesweep.sweep.reproduce`). A run that fails is refused
by name and the others import; each accepted run is written through the
store's atomic path, so nothing is half-written; a run already present under
its key is kept (same key, same run). See ``docs/how-to/move-results.md``.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
import uuid
import zipfile
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cascadesweep import __version__
from cascadesweep.errors import StoreError
from cascadesweep.kernels import RESULTS_VERSION
from cascadesweep.messages import with_progress
from cascadesweep.params import SCHEMA_VERSION, SimulationParams
from cascadesweep.storage.backend import COMPLETE, MARKER_ATTR, RUNS
from cascadesweep.storage.run_meta import group_problems, marker_problems
from cascadesweep.storage.store import RunStore
from cascadesweep.sweep.archive import (
    EXPORT_ATTR,
    EXPORT_FORMAT,
    ExportArchive,
    ExportError,
    ImportLimits,
    MemberRefused,
    open_export,
)
from cascadesweep.sweep.config import SweepConfig
from cascadesweep.sweep.reproduce import (
    choose_sample,
    provenance_record,
    resimulate_problems,
    run_params,
)
from cascadesweep.sweep.stored import catalogue_problems

__all__ = ["ExportReport", "ImportReport", "VerifyPlan", "export_runs", "import_runs"]

TRACE_VARIABLES = ("activity",)
_GROUP = {"zarr_format": 3, "node_type": "group", "attributes": {}}
#: The most bytes of a marker an import reads.
MAX_MARKER_BYTES = 16 * 2**20


@dataclass
class ExportReport:
    """What :func:`export_runs` wrote."""

    path: Path
    runs: int
    bytes: int
    traces: bool


@dataclass
class ImportReport:
    """What :func:`import_runs` did.

    ``refused``: run key -> why (not written); ``provenance``: run key -> where its
    parameters are known from (``record``, ``sweep file``, ``unknown``); ``verified``:
    the runs re-simulated bit for bit.
    """

    sweep: str
    added: list[str] = field(default_factory=list)
    kept: list[str] = field(default_factory=list)
    refused: dict[str, str] = field(default_factory=dict)
    provenance: dict[str, str] = field(default_factory=dict)
    verified: list[str] = field(default_factory=list)
    has_records: bool = False


@dataclass(frozen=True)
class VerifyPlan:
    """Which imported runs to re-simulate: the cheapest of each group, plus ``fraction``."""

    fraction: float | None = None
    seed: int = 0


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
    params: Mapping[str, SimulationParams] | None = None,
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
    params
        Run key -> its parameters, recorded in the run's provenance record.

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
    records: dict[str, Any] = {}
    for key in with_progress(keys, "export"):
        files = store.group_files(key)
        marker = dict(store.read_marker(key) or {})
        records[key] = provenance_record(key, (params or {}).get(key), marker)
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
        "provenance": records,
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


def import_runs(
    path: str | Path,
    store: RunStore,
    *,
    cfg: SweepConfig | None = None,
    verify: VerifyPlan | None = None,
    limits: ImportLimits | None = None,
    echo: Callable[[str], None] | None = None,
) -> ImportReport:
    """Check an export run by run and merge the runs that pass into ``store`` by run key.

    Parameters
    ----------
    path
        The zip (hostile until checked; see the module docstring).
    store
        The store to merge into (only complete runs are written, atomically).
    cfg
        The sweep the runs are imported into: runs of an export without provenance
        records get their parameters from it when its plan gives their key.
    verify
        Re-simulate a sample of the runs and refuse those that differ.
    limits
        Caps on sizes (:class:`~cascadesweep.sweep.archive.ImportLimits`).
    echo
        Where progress lines go.

    Raises
    ------
    ExportError
        The file is missing, not a zip, not an export, holds a member no export
        writes, of another schema or results version: nothing is written then.
        A run that fails its checks does not raise: it is in ``report.refused``.
    """
    say = echo or (lambda _m: None)
    path = Path(path)
    with open_export(path, limits) as archive:
        manifest = archive.manifest
        versions = (manifest.get("schema_version"), manifest.get("results_version"))
        if versions != (SCHEMA_VERSION, RESULTS_VERSION):
            raise ExportError(
                f"import: {path} holds runs of schema {versions[0]}, results version "
                f"{versions[1]}; this cascadesweep computes schema {SCHEMA_VERSION}, results "
                f"version {RESULTS_VERSION}: runs of another version are never merged"
            )
        records = manifest.get("provenance")
        report = ImportReport(sweep=str(manifest.get("sweep", "")), has_records=records is not None)
        present = store.complete_keys() if store.exists() else set()
        markers: dict[str, dict[str, Any]] = {}
        params: dict[str, SimulationParams | None] = {}
        for key in manifest["runs"]:
            if key in present:
                report.kept.append(key)
                continue
            try:
                marker = _read_marker(archive, key)
                record = None if records is None else records.get(key)
                if records is not None and record is None:
                    raise MemberRefused("the export has provenance records but none for this run")
                params[key], report.provenance[key] = run_params(
                    key, record, marker["summary"], cfg
                )
            except (MemberRefused, ValueError) as exc:
                report.refused[key] = str(exc)
                continue
            markers[key] = marker
        sample = _sample(markers, params, verify, say)
        for key in with_progress(sorted(markers), "import"):
            try:
                files = _read_run(archive, key, markers[key])
                p = params[key]
                if key in sample and p is not None:
                    problems = resimulate_problems(key, p, files, markers[key])
                    if problems:
                        raise MemberRefused("; ".join(problems))
                    report.verified.append(key)
            except MemberRefused as exc:
                report.refused[key] = str(exc)
                continue
            try:
                store.put_run(key, files, markers[key])
            except StoreError as exc:
                raise ExportError(f"import: {exc}") from None
            report.added.append(key)
    return report


def _sample(
    markers: Mapping[str, Mapping[str, Any]],
    params: Mapping[str, SimulationParams | None],
    verify: VerifyPlan | None,
    say: Callable[[str], None],
) -> set[str]:
    if verify is None or not markers:
        return set()
    known = {k: m["summary"] for k, m in markers.items() if params.get(k) is not None}
    sample = choose_sample(known, verify.fraction, verify.seed)
    cost = sum(float(known[k]["particle_updates"]) for k in sample)
    say(
        f"re-simulating {len(sample)} of {len(markers)} runs to compare them bit for bit "
        f"({cost:.3g} particle updates)"
    )
    if len(known) < len(markers):
        say(
            f"{len(markers) - len(known)} runs cannot be re-simulated: their parameters are "
            "unknown (no provenance record, and the sweep file does not give their key)"
        )
    return set(sample)


def _read_marker(archive: ExportArchive, key: str) -> dict[str, Any]:
    name = f"{COMPLETE}/{key}/zarr.json"
    info = archive.members.get(name)
    if info is None:
        raise MemberRefused("it has no marker (complete/<key>/zarr.json) in the zip")
    if info.file_size > MAX_MARKER_BYTES:
        raise MemberRefused(f"its marker declares {info.file_size} bytes (cap {MAX_MARKER_BYTES})")
    try:
        marker = json.loads(archive.read(name))["attributes"][MARKER_ATTR]
    except (KeyError, TypeError, ValueError, RecursionError):
        raise MemberRefused("its marker is not readable JSON with a completion record") from None
    problems = marker_problems(key, marker)
    if problems:
        raise MemberRefused("its marker is invalid: " + "; ".join(problems[:8]))
    return dict(marker)


def _read_run(archive: ExportArchive, key: str, marker: Mapping[str, Any]) -> dict[str, bytes]:
    """The run's files, each streamed under the size its marker lists, digests checked."""
    members = archive.run_members(key)
    listed = marker["files"]
    missing, extra = sorted(set(listed) - set(members)), sorted(set(members) - set(listed))
    if missing or extra:
        raise MemberRefused(
            "its files are not those its marker lists"
            + (f" (missing: {', '.join(missing[:5])})" if missing else "")
            + (f" (not listed: {', '.join(extra[:5])})" if extra else "")
        )
    total = sum(int(e["size"]) for e in listed.values())
    if total > archive.limits.run_bytes:
        raise MemberRefused(f"its files declare {total} bytes (cap {archive.limits.run_bytes})")
    problems = group_problems(
        {rel: (e["size"] if not rel.endswith("zarr.json") else b"") for rel, e in listed.items()}
        | {
            rel: archive.read(f"{RUNS}/{key}/{rel}", int(listed[rel]["size"]))
            for rel in listed
            if rel.endswith("zarr.json")
        }
    )
    if problems:
        raise MemberRefused("its Zarr metadata is invalid: " + "; ".join(problems[:8]))
    files = {}
    for rel, entry in sorted(listed.items()):
        data = archive.read(f"{RUNS}/{key}/{rel}", int(entry["size"]))
        if hashlib.sha256(data).hexdigest() != entry["sha256"]:
            raise MemberRefused(f"it does not match its digest ({rel} changed)")
        files[rel] = data
    problems = catalogue_problems(key, files, marker)
    if problems:
        raise MemberRefused("; ".join(problems))
    return files
