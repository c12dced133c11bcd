"""Runs stored with the summary of their catalogue, and checked against it.

The store writes what it is given and checks digests and sizes
(:meth:`~cascadesweep.storage.store.RunStore.verify_run`) but never runs analysis
code. Here a run's summary (:func:`cascadesweep.summary.run_summary`) is computed
for the store (:func:`store_run`) and recomputed to compare with the one its marker
carries: :func:`verify_run_summary` for a run in a store (``status --verify``,
``submit --verify``), :func:`catalogue_problems` for a run being imported.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import xarray as xr

from cascadesweep.errors import StoreError
from cascadesweep.storage.files import content_digest
from cascadesweep.storage.store import RunStore, read_group
from cascadesweep.summary import run_summary, same_summary

__all__ = ["catalogue_problems", "store_run", "verify_run_summary"]


def store_run(store: RunStore, key: str, ds: xr.Dataset) -> dict[str, Any]:
    """Write a run's catalogue with its summary (:meth:`RunStore.write_run`); its marker.

    Raises
    ------
    StoreError
        When the store cannot be written.
    """
    return store.write_run(key, ds, run_summary(key, ds))


def verify_run_summary(store: RunStore, key: str) -> bool:
    """True when the run verifies (:meth:`RunStore.verify_run`) and its summary matches its data.

    The marker's summary is recomputed from the stored group and compared, timings excepted
    (:func:`cascadesweep.summary.same_summary`).

    Raises
    ------
    StoreError
        When the run's files match their digests but cannot be read as a catalogue.
    """
    if not store.verify_run(key):
        return False
    marker = store.read_marker(key)
    if marker is None:  # removed since
        return False
    try:
        fresh = dict(run_summary(key, store.open_group(key)))
    except (OSError, ValueError, KeyError) as exc:  # unreadable despite its digests
        raise StoreError(f"run {key} in {store.url} cannot be read: {exc}") from exc
    return same_summary(fresh, marker["summary"])


def catalogue_problems(
    key: str, files: Mapping[str, bytes], marker: Mapping[str, Any]
) -> list[str]:
    """Problems of a run's data: it opens as a valid catalogue and agrees with its marker.

    Call only after :func:`~cascadesweep.storage.run_meta.group_problems` found none (that
    bounds what opening it costs). The summary is recomputed from the data and compared
    with the marker's (timings excepted), and the content digest with the marker's (unless
    the run was trimmed).
    """
    from zarr.core.buffer import cpu
    from zarr.storage import MemoryStore

    mem = MemoryStore({rel: cpu.Buffer.from_bytes(data) for rel, data in files.items()})
    try:
        ds = read_group(mem)
        fresh = dict(run_summary(key, ds))
    except Exception as exc:  # hostile bytes past the header checks: say what broke
        text = " ".join(str(exc).split())[:300]
        return [f"its data cannot be read as a catalogue ({type(exc).__name__}: {text})"]
    problems = []
    if not same_summary(fresh, marker["summary"]):
        stored = marker["summary"]
        differ = sorted(
            k
            for k in set(fresh) | set(stored)
            if k != "kernel_seconds" and fresh.get(k) != stored.get(k)
        )
        problems.append(f"its marker's summary disagrees with its data in {differ}")
    if not marker.get("trimmed") and content_digest(files) != marker.get("content_sha256"):
        problems.append("its content_sha256 does not match its files")
    return problems
