"""What a run's metadata may say: the models a marker, its summary and its arrays must satisfy.

A run's marker (``complete/<key>/zarr.json``) and the Zarr metadata of its
group are JSON that anyone who hands over a store or an export could have
written. The store reads its own markers through :func:`marker_problems`
(:meth:`~cascadesweep.storage.store.RunStore.read_marker`), and an import
checks every run it is given with the same function and with
:func:`group_problems` before a byte is written:

* types and ranges: counts are whole numbers within int64, floats are finite,
  digests are SHA-256 hex, the per-rule lists of the summary have one entry
  per rule;
* arrays: a Zarr v3 array of a dtype the catalogue uses, a regular chunk grid
  whose chunks are the files present, and a size that is bounded, absolutely
  and relative to the bytes stored (an array header claiming 10^12 elements
  over a few bytes of chunks is refused here, before anything opens it).

Each function returns a list of problems (empty: valid), so a caller can
name every problem of a run at once.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from collections.abc import Mapping
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

__all__ = [
    "KEY_PATTERN",
    "MAX_ARRAY_BYTES",
    "MAX_SINCE_BINS",
    "array_meta_problems",
    "group_problems",
    "is_run_key",
    "is_store_key",
    "marker_problems",
    "summary_digest",
]

#: A run key: the first 24 hex digits of a SHA-256 (:func:`cascadesweep.sweep.plan.run_key`).
KEY_PATTERN = re.compile(r"[0-9a-f]{24}")
_SHA256 = re.compile(r"[0-9a-f]{64}")
_STORE_KEY = re.compile(r"[A-Za-z0-9_-]{1,128}")
#: Histograms of since_perturbation in a summary hold at most this many bins.
MAX_SINCE_BINS = 4096
#: The most bytes one array of a run may expand to when it is opened.
MAX_ARRAY_BYTES = 8 * 2**30
#: Beyond this many bytes, an array must be backed by at least 1/MAX_EXPANSION of them.
FREE_ARRAY_BYTES = 64 * 2**20
MAX_EXPANSION = 10_000

_INT64 = 2**63 - 1
Count = Annotated[int, Field(strict=True, ge=0, le=_INT64)]
Int = Annotated[int, Field(strict=True, ge=-_INT64, le=_INT64)]
Finite = Annotated[float, Field(strict=True, allow_inf_nan=False)]
NonNegative = Annotated[float, Field(strict=True, allow_inf_nan=False, ge=0)]
Digest = Annotated[str, Field(strict=True, pattern=_SHA256.pattern)]
Name = Annotated[str, Field(strict=True, max_length=200)]
Scalar = Int | Finite | Annotated[str, Field(strict=True, max_length=10_000)] | bool | None


def summary_digest(summary: Mapping[str, Any]) -> str:
    """SHA-256 of a summary's canonical JSON (kept in the marker beside it)."""
    text = json.dumps(dict(summary), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def is_run_key(value: object) -> bool:
    """True when ``value`` is a string in the run-key format (24 lowercase hex digits)."""
    return isinstance(value, str) and KEY_PATTERN.fullmatch(value) is not None


def is_store_key(value: object) -> bool:
    """True when ``value`` can name a run's folder: one path segment of letters, digits, _ -.

    The store accepts any such key (tests and tools name runs freely); an import only
    accepts :func:`is_run_key` keys.
    """
    return isinstance(value, str) and _STORE_KEY.fullmatch(value) is not None


class _Summary(BaseModel):
    """:class:`~cascadesweep.summary.RunSummary`, checked (extra fields allowed)."""

    model_config = ConfigDict(extra="allow")

    key: Name
    L: Annotated[int, Field(strict=True, ge=1, le=1_000_000)]
    eta: Finite
    seed: Count
    variant: Name
    perturb_every: Count
    n_perturbations: Count
    thresholds: list[Finite]
    rules: list[Name]
    n_avalanches: list[Count]
    dropped: list[Count]
    since_hist: list[Annotated[list[Count], Field(max_length=MAX_SINCE_BINS)]]
    first_hist: list[Annotated[list[Count], Field(max_length=MAX_SINCE_BINS)]]
    kernel_seconds: NonNegative
    particle_updates: NonNegative
    schema_version: Int
    results_version: Int

    @model_validator(mode="after")
    def _per_rule(self) -> _Summary:
        n = len(self.rules)
        lengths = {
            name: len(getattr(self, name))
            for name in ("thresholds", "n_avalanches", "dropped", "since_hist", "first_hist")
        }
        wrong = {name: k for name, k in lengths.items() if k != n}
        if wrong:
            raise ValueError(f"per-rule lists must have one entry per rule ({n}): got {wrong}")
        return self


class _FileEntry(BaseModel):
    model_config = ConfigDict(extra="forbid")
    size: Count
    sha256: Digest


class _Marker(BaseModel):
    model_config = ConfigDict(extra="allow")

    format: Literal[2]
    key: Name
    files: dict[Name, _FileEntry]
    content_sha256: Digest
    summary: _Summary
    summary_sha256: Digest
    provenance: dict[Name, Scalar] = Field(default_factory=dict)
    written_at: Annotated[str, Field(strict=True, max_length=64)] | None = None
    trimmed: list[Name] = Field(default_factory=list)


def _errors(exc: ValidationError, where: str) -> list[str]:
    out = []
    for err in exc.errors()[:20]:
        loc = ".".join(str(p) for p in err["loc"])
        got = repr(err.get("input"))
        got = got if len(got) <= 60 else got[:57] + "..."
        out.append(f"{where}{'.' + loc if loc else ''}: {err['msg']} (got {got})")
    return out


def marker_problems(key: str, marker: Any, *, run_key: bool = True) -> list[str]:
    """Every problem of a run's marker (format 2): types, ranges, its key, its summary digest.

    ``run_key``: the key must be in the run-key format (else any :func:`is_store_key`).
    """
    if not (is_run_key(key) if run_key else is_store_key(key)):
        return [f"run key {key!r} is not a run key (24 lowercase hex digits)"]
    try:
        checked = _Marker.model_validate(marker)
    except ValidationError as exc:
        return _errors(exc, "marker")
    problems = []
    if checked.key != key:
        problems.append(f"marker.key: {checked.key!r} is not the run's key {key!r}")
    if checked.summary.key != key:
        problems.append(f"marker.summary.key: {checked.summary.key!r} is not {key!r}")
    if summary_digest(marker["summary"]) != checked.summary_sha256:
        problems.append("marker.summary_sha256: does not match the summary")
    return problems


# -- the Zarr metadata of a run group -----------------------------------------------------------
_DTYPES = {
    "bool": 1,
    "int8": 1,
    "int16": 2,
    "int32": 4,
    "int64": 8,
    "uint8": 1,
    "uint16": 2,
    "uint32": 4,
    "uint64": 8,
    "float32": 4,
    "float64": 8,
    "string": 1,
}
_CODECS = {"bytes", "zstd", "vlen-utf8", "blosc", "gzip", "crc32c", "transpose"}
_DIM = Annotated[int, Field(strict=True, ge=0, le=2**40)]
_POS = Annotated[int, Field(strict=True, ge=1, le=2**40)]


class _GridConfig(BaseModel):
    chunk_shape: list[_POS] = Field(max_length=8)


class _Grid(BaseModel):
    name: Literal["regular"]
    configuration: _GridConfig


class _KeyEncodingConfig(BaseModel):
    separator: Literal["/"] = "/"


class _KeyEncoding(BaseModel):
    name: Literal["default"]
    configuration: _KeyEncodingConfig = Field(default_factory=_KeyEncodingConfig)


class _Codec(BaseModel):
    model_config = ConfigDict(extra="allow")
    name: Annotated[str, Field(strict=True, max_length=64)]


class _ArrayMeta(BaseModel):
    model_config = ConfigDict(extra="allow")

    zarr_format: Literal[3]
    node_type: Literal["array"]
    shape: list[_DIM] = Field(max_length=8)
    data_type: Annotated[str, Field(strict=True, max_length=32)]
    chunk_grid: _Grid
    chunk_key_encoding: _KeyEncoding
    codecs: list[_Codec] = Field(max_length=16)
    attributes: dict[Name, Any] = Field(default_factory=dict)
    dimension_names: list[Name | None] | None = None
    storage_transformers: list[Any] = Field(default_factory=list, max_length=0)


class _GroupMeta(BaseModel):
    model_config = ConfigDict(extra="allow")
    zarr_format: Literal[3]
    node_type: Literal["group"]
    attributes: dict[Name, Any] = Field(default_factory=dict)


def array_meta_problems(name: str, meta: Any, chunks: Mapping[str, int]) -> list[str]:
    """Problems of one array's ``zarr.json`` given its chunk files (key under ``c`` -> size).

    ``chunks`` maps each chunk file's path below the array (``c/0``, ``c/0/1``, ``c``) to
    its size in bytes.
    """
    where = f"{name}/zarr.json"
    try:
        arr = _ArrayMeta.model_validate(meta)
    except ValidationError as exc:
        return _errors(exc, where)
    problems = []
    if arr.data_type not in _DTYPES:
        problems.append(f"{where}: data_type {arr.data_type!r} is not one a catalogue uses")
    bad = [c.name for c in arr.codecs if c.name not in _CODECS]
    if bad:
        problems.append(f"{where}: codecs {bad} are not ones a catalogue uses")
    shape, chunk = arr.shape, arr.chunk_grid.configuration.chunk_shape
    if len(chunk) != len(shape):
        return [*problems, f"{where}: chunk_shape {chunk} does not match shape {shape}"]
    if arr.dimension_names is not None and len(arr.dimension_names) != len(shape):
        problems.append(f"{where}: {len(arr.dimension_names)} dimension_names for {shape}")
    itemsize = _DTYPES.get(arr.data_type, 8)
    nbytes = math.prod(shape) * itemsize
    stored = sum(chunks.values())
    if nbytes > MAX_ARRAY_BYTES or nbytes > FREE_ARRAY_BYTES + MAX_EXPANSION * stored:
        problems.append(
            f"{where}: shape {shape} ({nbytes:.3g} bytes of {arr.data_type}) is not backed by "
            f"its {stored} bytes of chunks (refused before opening it)"
        )
    if math.prod(chunk) * itemsize > MAX_ARRAY_BYTES:
        problems.append(f"{where}: chunk_shape {chunk} is too large")
    grid = [-(-n // c) for n, c in zip(shape, chunk, strict=True)]
    # uncompressed fixed-size chunks: each file holds exactly one chunk's bytes
    exact = [c.name for c in arr.codecs] == ["bytes"] and arr.data_type != "string"
    for rel in chunks:
        if exact and chunks[rel] != math.prod(chunk) * itemsize:
            problems.append(
                f"{name}/{rel}: {chunks[rel]} bytes, but an uncompressed chunk of {chunk} "
                f"{arr.data_type} holds {math.prod(chunk) * itemsize}"
            )
        parts = rel.split("/")
        if parts[0] != "c" or len(parts) != len(shape) + 1:
            problems.append(f"{name}/{rel}: not a chunk of a {len(shape)}-d array")
            continue
        idx = [int(p) for p in parts[1:]]
        if any(i >= g for i, g in zip(idx, grid, strict=True)):
            problems.append(f"{name}/{rel}: outside the chunk grid {grid}")
    return problems


def group_problems(files: Mapping[str, bytes | int]) -> list[str]:
    """Problems of a run group's Zarr metadata; ``files`` maps each relative path to its bytes.

    Only the ``zarr.json`` files are parsed (values of chunk files may be their sizes).
    """
    import json

    problems: list[str] = []
    arrays: dict[str, dict[str, int]] = {}
    metas: dict[str, Any] = {}
    for rel, data in files.items():
        if rel == "zarr.json":
            continue
        node, _, rest = rel.partition("/")
        if rest == "zarr.json":
            metas[node] = data
        else:
            arrays.setdefault(node, {})[rest] = data if isinstance(data, int) else len(data)
    if "zarr.json" not in files:
        return ["zarr.json: the group's metadata is missing"]
    for rel in ["zarr.json", *sorted(f"{n}/zarr.json" for n in metas)]:
        raw = files[rel]
        try:
            meta = json.loads(raw) if not isinstance(raw, int) else None
        except (ValueError, RecursionError) as exc:
            problems.append(f"{rel}: not JSON ({exc})")
            continue
        if rel == "zarr.json":
            try:
                _GroupMeta.model_validate(meta)
            except ValidationError as exc:
                problems.extend(_errors(exc, rel))
            continue
        node = rel[: -len("/zarr.json")]
        problems.extend(array_meta_problems(node, meta, arrays.get(node, {})))
    for node in sorted(set(arrays) - set(metas)):
        problems.append(f"{node}: chunks without the array's zarr.json")
    return problems
