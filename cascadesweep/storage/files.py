"""Files of a run group: the digest of its content and durable writes.

Helpers of :mod:`cascadesweep.storage.store`: :func:`content_digest` digests a
group's files (the group's own ``zarr.json`` without its volatile attributes,
so that two computations of a key agree), and :func:`fsync_tree` /
:func:`fsync_dir` make a local write durable before it is renamed into place.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from cascadesweep.errors import StoreError

__all__ = [
    "VOLATILE_ATTRS",
    "consolidate_group",
    "consolidated_group_meta",
    "content_digest",
    "fsync_dir",
    "fsync_tree",
    "json_scalar",
    "resolve_inside",
    "safe_relative",
]

#: Attributes that differ between two computations of the same run (timings, host, version).
VOLATILE_ATTRS = frozenset(
    {
        "kernel_seconds",
        "particle_updates_per_second",
        "wall_seconds",
        "compile_seconds",
        "hostname",
        "written_at",
        "package_version",
    }
)


def _volatile_free_group_meta(raw: bytes) -> bytes:
    meta = json.loads(raw)
    attrs = meta.get("attributes", {})
    meta["attributes"] = {k: v for k, v in attrs.items() if k not in VOLATILE_ATTRS}
    return json.dumps(meta, sort_keys=True, separators=(",", ":")).encode()


def content_digest(files: Mapping[str, bytes]) -> str:
    """Digest of a run group's deterministic content (see module docstring).

    Parameters
    ----------
    files
        Relative path (``/``-separated) -> bytes for every file of the group
        except the marker.
    """
    h = hashlib.sha256()
    for rel in sorted(files):
        data = files[rel]
        if rel == "zarr.json":
            data = _volatile_free_group_meta(data)
        h.update(rel.encode() + b"\0" + hashlib.sha256(data).digest())
    return h.hexdigest()


def consolidated_group_meta(files: Mapping[str, bytes]) -> bytes:
    """The group's ``zarr.json`` with its arrays' metadata consolidated inline.

    Written beside the arrays of a run group so that ``xarray.open_zarr``
    opens it with its defaults and no warning (zarr's own consolidation warns
    that the feature is not yet in the v3 specification, and its warning
    filter is not thread-safe). The store never relies on it.
    """
    group = json.loads(files["zarr.json"])
    arrays = {
        rel[: -len("/zarr.json")]: json.loads(data)
        for rel, data in files.items()
        if rel.endswith("/zarr.json") and rel.count("/") == 1
    }
    group["consolidated_metadata"] = {
        "kind": "inline",
        "must_understand": False,
        "metadata": {name: arrays[name] for name in sorted(arrays)},
    }
    return json.dumps(group, indent=2, sort_keys=True).encode()


def consolidate_group(url: str, storage_options: Mapping[str, Any] | None = None) -> None:
    """Rewrite a group's ``zarr.json`` with :func:`consolidated_group_meta` (any fsspec URL).

    For a group nobody writes any more (``simulate --out``): ``xarray.open_zarr``
    then opens it with its defaults and no warning.
    """
    import fsspec

    mapper = fsspec.get_mapper(url, **dict(storage_options or {}))
    names = [
        k for k in mapper if k == "zarr.json" or (k.endswith("/zarr.json") and k.count("/") == 1)
    ]
    mapper["zarr.json"] = consolidated_group_meta({k: mapper[k] for k in names})


def json_scalar(value: Any) -> Any:
    """A NumPy scalar as the Python scalar JSON writes."""
    if isinstance(value, np.generic):
        return value.item()
    return value


def fsync_tree(path: Path) -> None:
    """Flush every file and folder under ``path`` to disk."""
    for dirpath, _, names in os.walk(path):
        for name in names:
            fd = os.open(os.path.join(dirpath, name), os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        fsync_dir(Path(dirpath))


def fsync_dir(path: Path) -> None:
    """Flush a folder's entries (a rename into it) to disk, where the platform allows."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory fds
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def safe_relative(rel: str) -> bool:
    """True for a normalised relative ``/`` path: no ``..``, ``.`` or empty segment, no drive."""
    parts = rel.split("/")
    return (
        bool(rel)
        and "\\" not in rel
        and "\0" not in rel
        and ":" not in parts[0]
        and all(p not in ("", ".", "..") for p in parts)
    )


def resolve_inside(path: Path | str, *bases: Path) -> Path:
    """``path`` with symlinks resolved, checked to lie inside one of ``bases`` (also resolved).

    A symlink at ``path`` itself must point inside too, so no write, rename or delete
    through a link in the store reaches outside it.

    Raises
    ------
    StoreError
        When it resolves elsewhere (the message names both).
    """
    path = Path(path)
    full = Path(os.path.realpath(path))
    roots = [Path(os.path.realpath(b)) for b in bases]
    if not any(full == r or r in full.parents for r in roots):
        raise StoreError(
            f"refusing to touch {path}: it resolves to {full}, outside {', '.join(map(str, roots))}"
        )
    return path
