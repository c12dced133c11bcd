"""The avalanche catalogue: one xarray Dataset per run (DESIGN.md, "The catalogue").

Layout of one run's catalogue
-----------------------------
dimension ``avalanche`` (one row per closed avalanche, all thresholds):
    ``size``, ``duration``, ``start``, ``since_perturbation``, ``n_initiators``
    (int64) and the coordinate ``threshold`` (radians). Tracked data add
    ``initiator_offset`` / ``participant_offset`` (int64, start of each
    avalanche's slice in the flat ``initiators`` / ``participants`` arrays,
    dimensions ``initiator_entry`` / ``participant_entry``).
dimension ``threshold_index`` (the run's thresholds, ascending):
    coordinate ``threshold_value`` (radians); ``n_avalanches`` and ``dropped``.
dimension ``turning_bin``:
    ``turning_hist`` (int64 counts of follower turning angles) with the
    coordinate ``turning_angle`` (bin centres, radians); the bins split
    [0, pi] into ``turning_hist.shape[0]`` equal parts.
dimension ``sample``:
    ``polarization`` sampled every ``attrs['sample_every']`` recorded frames,
    coordinate ``sample_frame``.
dimensions (``threshold_index``, ``trace_frame``):
    ``activity``: active counts of the first recorded frames.
scalar ``polarization_mean``.

attrs: every parameter, ``run_key``, ``seed``, ``schema_version``,
``package_version``, ``kernel_seconds``, ``particle_updates_per_second``.
Values that are not scalars (lists, None) are stored as JSON strings so the
dataset round-trips through Zarr and netCDF.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import xarray as xr

from cascadesweep.errors import InputError

SCHEMA_VERSION = 1
N_TURNING_BINS = 2000  # bin width pi/2000 = 0.0005 pi: places phi_c to 0.01 pi
AVALANCHE_FIELDS = ("size", "duration", "start", "since_perturbation", "n_initiators")
PER_RUN_COORDS = ("L", "eta", "seed", "variant", "run_key")


class CatalogueError(InputError):
    """A dataset does not follow the catalogue schema (every problem listed)."""


def turning_bin_edges(n_bins: int = N_TURNING_BINS) -> np.ndarray:
    """Edges of the turning-angle histogram bins on [0, pi]."""
    return np.linspace(0.0, np.pi, n_bins + 1)


def _attr_value(value: Any) -> Any:
    if isinstance(value, bool | np.bool_):
        return int(value)
    if isinstance(value, int | float | str | np.integer | np.floating):
        return value
    return json.dumps(value, sort_keys=True, default=str)


def build_catalogue(
    *,
    thresholds: np.ndarray,
    records: Sequence[np.ndarray],
    dropped: np.ndarray,
    turning_hist: np.ndarray,
    polarization: np.ndarray | None = None,
    sample_every: int = 1,
    polarization_mean: float = float("nan"),
    activity: np.ndarray | None = None,
    attrs: Mapping[str, Any] | None = None,
    initiators: Sequence[Sequence[np.ndarray]] | None = None,
    participants: Sequence[Sequence[np.ndarray]] | None = None,
) -> xr.Dataset:
    """Assemble a catalogue from detector output.

    Parameters
    ----------
    thresholds
        Thresholds in radians, ascending, shape ``(K,)``.
    records
        Per threshold, int64 array ``(n_k, 5)`` with columns size, duration,
        start, since_perturbation, n_initiators (as from
        :func:`cascadesweep.kernels.avalanches.detect_avalanches`).
    dropped
        Dropped (censored) avalanches per threshold, ``(K,)``.
    turning_hist
        Counts of follower turning angles in equal bins on [0, pi].
    polarization, sample_every, polarization_mean
        Sampled polarization series and its time average.
    activity
        Active counts of the first frames, shape ``(K, n_trace)``.
    attrs
        Run parameters and provenance.
    initiators, participants
        Tracked data only: per threshold, per avalanche, the individual
        indices active in the first frame / in any frame.
    """
    thresholds = np.asarray(thresholds, dtype=np.float64)
    n_thr = thresholds.shape[0]
    if len(records) != n_thr:
        raise CatalogueError(f"{len(records)} record arrays for {n_thr} thresholds")
    if n_thr > 1 and np.any(np.diff(thresholds) <= 0):
        raise CatalogueError(f"thresholds must be strictly ascending, got {thresholds.tolist()}")
    recs = [np.asarray(r, dtype=np.int64).reshape(-1, len(AVALANCHE_FIELDS)) for r in records]
    table = np.concatenate(recs, axis=0) if recs else np.zeros((0, 5), np.int64)
    thr_col = np.concatenate([np.full(len(r), thresholds[k]) for k, r in enumerate(recs)])
    data_vars: dict[str, Any] = {
        name: ("avalanche", table[:, j].copy()) for j, name in enumerate(AVALANCHE_FIELDS)
    }
    n_bins = int(np.asarray(turning_hist).shape[0])
    edges = turning_bin_edges(n_bins)
    data_vars["turning_hist"] = ("turning_bin", np.asarray(turning_hist, dtype=np.int64))
    data_vars["n_avalanches"] = ("threshold_index", np.array([len(r) for r in recs], np.int64))
    data_vars["dropped"] = ("threshold_index", np.asarray(dropped, dtype=np.int64))
    pol = np.zeros(0) if polarization is None else np.asarray(polarization, np.float64)
    data_vars["polarization"] = ("sample", pol)
    data_vars["polarization_mean"] = ((), float(polarization_mean))
    act = np.zeros((n_thr, 0), np.int64) if activity is None else np.asarray(activity, np.int64)
    data_vars["activity"] = (("threshold_index", "trace_frame"), act)
    coords: dict[str, Any] = {
        "threshold": ("avalanche", thr_col.astype(np.float64)),
        "threshold_value": ("threshold_index", thresholds),
        "turning_angle": ("turning_bin", 0.5 * (edges[:-1] + edges[1:])),
        "sample_frame": ("sample", np.arange(pol.shape[0], dtype=np.int64) * int(sample_every)),
    }
    for name, groups in (("initiator", initiators), ("participant", participants)):
        if groups is None:
            continue
        flat = [np.asarray(m, np.int64) for per_thr in groups for m in per_thr]
        lengths = np.array([len(m) for m in flat], np.int64)
        if len(flat) != table.shape[0]:
            raise CatalogueError(f"{len(flat)} {name} lists for {table.shape[0]} avalanches")
        offsets = np.concatenate([[0], np.cumsum(lengths)[:-1]]) if len(flat) else lengths
        data_vars[f"{name}_offset"] = ("avalanche", offsets.astype(np.int64))
        data_vars[f"{name}_count"] = ("avalanche", lengths)
        data_vars[f"{name}s"] = (
            f"{name}_entry",
            np.concatenate(flat) if flat else np.zeros(0, np.int64),
        )
    ds = xr.Dataset(data_vars, coords=coords)
    all_attrs = {"schema_version": SCHEMA_VERSION, "sample_every": int(sample_every)}
    all_attrs.update(dict(attrs or {}))
    ds.attrs = {k: _attr_value(v) for k, v in all_attrs.items()}
    validate_catalogue(ds)
    return ds


def validate_catalogue(ds: xr.Dataset) -> None:
    """Check a single-run catalogue against the schema; raise listing every problem."""
    problems: list[str] = []
    for name in (*AVALANCHE_FIELDS, "threshold"):
        if name not in ds.variables:
            problems.append(f"missing avalanche variable {name!r}")
        elif ds[name].dims != ("avalanche",):
            problems.append(f"{name!r} has dims {ds[name].dims}, expected ('avalanche',)")
    for name in ("turning_hist", "n_avalanches", "dropped", "threshold_value"):
        if name not in ds.variables:
            problems.append(f"missing per-run variable {name!r}")
    if not problems:
        if ds.sizes["avalanche"]:
            if int(ds["size"].min()) < 1 or int(ds["duration"].min()) < 1:
                problems.append("size and duration must be >= 1")
            if bool((ds["size"] < ds["duration"]).any()):
                problems.append("size must be >= duration (at least one active per frame)")
            n_init = ds["n_initiators"]
            if bool((n_init < 1).any()) or bool((n_init > ds["size"]).any()):
                problems.append("n_initiators must lie in [1, size]")
        per_thr = [int((ds["threshold"] == v).sum()) for v in ds["threshold_value"].values]
        if per_thr != [int(n) for n in ds["n_avalanches"].values]:
            problems.append(
                f"n_avalanches {ds['n_avalanches'].values.tolist()} disagrees with the "
                f"avalanche table {per_thr}"
            )
        if int(ds.attrs.get("schema_version", -1)) != SCHEMA_VERSION:
            problems.append(
                f"schema_version {ds.attrs.get('schema_version')!r}, expected {SCHEMA_VERSION}"
            )
    if problems:
        raise CatalogueError("invalid catalogue: " + "; ".join(problems))


def run_attr(ds: xr.Dataset, name: str) -> Any:
    """Read an attribute, decoding the JSON that :func:`build_catalogue` wrote for lists."""
    value = ds.attrs[name]
    if isinstance(value, str) and (value[:1] in '[{"' or value in ("null", "true", "false")):
        try:
            return json.loads(value)
        except (TypeError, json.JSONDecodeError):
            return value
    return value


def avalanche_table(ds: xr.Dataset) -> xr.Dataset:
    """The per-avalanche part of a catalogue (only variables on ``avalanche``)."""
    names = [n for n in ds.data_vars if ds[n].dims == ("avalanche",)]
    return ds[names]


def concat_catalogues(
    catalogues: Sequence[xr.Dataset], run_coords: Sequence[str] = PER_RUN_COORDS
) -> xr.Dataset:
    """Concatenate runs' avalanche tables along ``avalanche``.

    Each name in ``run_coords`` found in a run's attrs becomes a per-avalanche
    coordinate, so ``ds.groupby("L")`` (or a multi-key groupby) selects any
    cell of a sweep. Per-run variables are stacked by :func:`stack_runs`.
    """
    if not catalogues:
        raise CatalogueError("no catalogues to concatenate")
    tables = []
    for ds in catalogues:
        tab = avalanche_table(ds)
        n = tab.sizes.get("avalanche", 0)
        extra = {
            name: ("avalanche", np.repeat(np.asarray(ds.attrs[name]), n))
            for name in run_coords
            if name in ds.attrs
        }
        tables.append(tab.assign_coords(extra))
    out = xr.concat(
        tables, dim="avalanche", data_vars="all", coords="minimal", join="outer", compat="override"
    )
    out.attrs = {"schema_version": SCHEMA_VERSION, "n_runs": len(catalogues)}
    return out


def stack_runs(
    catalogues: Sequence[xr.Dataset], run_coords: Sequence[str] = PER_RUN_COORDS
) -> xr.Dataset:
    """Stack per-run variables (histogram, counts, polarization) along a ``run`` dimension.

    ``run_coords`` found in the attrs become coordinates on ``run``. Runs with
    fewer thresholds than others are padded: ``run_threshold_value`` with NaN,
    ``n_avalanches`` and ``dropped`` with -1.
    """
    if not catalogues:
        raise CatalogueError("no catalogues to stack")
    n_thr = max(int(ds.sizes.get("threshold_index", 0)) for ds in catalogues)

    def padded(ds: xr.Dataset, name: str, fill: float) -> np.ndarray:
        values = np.asarray(ds[name].values)
        out = np.full(n_thr, fill, dtype=values.dtype if fill != -1 else np.int64)
        out[: values.shape[0]] = values
        return out

    parts = []
    for ds in catalogues:
        part = xr.Dataset(
            {
                "turning_hist": ds["turning_hist"],
                "polarization_mean": ds["polarization_mean"],
                "n_avalanches": ("threshold_index", padded(ds, "n_avalanches", -1)),
                "dropped": ("threshold_index", padded(ds, "dropped", -1)),
                "run_threshold_value": (
                    "threshold_index",
                    padded(ds, "threshold_value", np.nan),
                ),
            }
        )
        part = part.expand_dims("run").assign_coords(
            {name: ("run", [ds.attrs[name]]) for name in run_coords if name in ds.attrs}
        )
        parts.append(part)
    return xr.concat(parts, dim="run", join="outer")
