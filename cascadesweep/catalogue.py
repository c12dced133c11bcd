"""The avalanche catalogue: one xarray Dataset per run (docs/concepts/catalogue.md).

Layout of one run's catalogue (schema version 2)
------------------------------------------------
dimension ``avalanche`` (one row per closed avalanche, all thresholds):
    ``size``, ``duration``, ``start``, ``since_perturbation``, ``n_initiators``
    (int64) and the coordinates ``threshold`` (radians) and ``rule`` (the
    threshold rule's label, ``c2.5`` or ``abs0.35``). Tracked data add
    ``initiator_offset`` / ``participant_offset`` (int64, start of each
    avalanche's slice in the flat ``initiators`` / ``participants`` arrays,
    dimensions ``initiator_entry`` / ``participant_entry``).
dimension ``threshold_index`` (the run's rules, ascending by value; index coordinate):
    coordinates ``threshold_value`` (radians) and ``threshold_rule`` (labels);
    ``n_avalanches`` and ``dropped``.
dimension ``turning_bin`` (index coordinate):
    ``turning_hist`` (int64 counts of follower turning angles) with the
    coordinate ``turning_angle`` (bin centres, radians); the bins split
    [0, pi] into ``turning_hist.shape[0]`` equal parts.
dimension ``sample`` (index coordinate):
    ``polarization`` sampled every ``attrs['sample_every']`` recorded frames,
    coordinate ``sample_frame``; simulations since the stationarity probe also
    ``neighbours`` (mean neighbours within R per particle) on the same frames.
dimensions (``threshold_index``, ``trace_frame``) (index coordinate: the frame):
    ``activity``: active counts of the first recorded frames.
scalar ``polarization_mean``.

Every variable carries ``units`` and ``long_name``. attrs: every parameter,
``run_key``, ``seed``, ``schema_version``, ``package_version`` and the timings
``kernel_seconds``, ``particle_updates_per_second`` (the run store keeps the
timings and the package version in the run's marker, so that a run's group is
the same bytes whoever computes it). Values that are not scalars (lists, None)
are stored as JSON strings so the dataset round-trips through Zarr and netCDF.
Schema version 1 (no rule labels) is still read: :func:`upgrade_catalogue`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import xarray as xr

from cascadesweep.errors import InputError
from cascadesweep.kernels.avalanches import RECORD_COLUMNS, RECORD_FIELDS
from cascadesweep.params import SCHEMA_VERSION, absolute_label, factor_label

__all__ = [
    "AVALANCHE_FIELDS",
    "N_TURNING_BINS",
    "PER_RUN_COORDS",
    "SCHEMA_VERSION",
    "CatalogueError",
    "avalanche_table",
    "build_catalogue",
    "concat_catalogues",
    "run_attr",
    "stack_runs",
    "turning_bin_edges",
    "upgrade_catalogue",
    "validate_catalogue",
    "without_implicit_indexes",
]

N_TURNING_BINS = 2000  # bin width pi/2000 = 0.0005 pi: places phi_c to 0.01 pi
AVALANCHE_FIELDS = RECORD_FIELDS  # size, duration, start, since_perturbation, n_initiators
PER_RUN_COORDS = ("L", "eta", "seed", "variant", "perturb_every", "run_key")

#: ``units`` and ``long_name`` of every catalogue variable.
VARIABLE_ATTRS: dict[str, tuple[str, str]] = {
    "size": ("particles", "avalanche size: active followers summed over its frames"),
    "duration": ("frames", "avalanche duration"),
    "start": ("frames", "first frame of the avalanche (recorded frames from 0)"),
    "since_perturbation": (
        "frames",
        "frames since the last leader perturbation at the first frame (-1: none)",
    ),
    "n_initiators": ("particles", "followers active in the first frame"),
    "threshold": ("rad", "turning-angle threshold phi_th"),
    "rule": ("1", "threshold rule (c<c>: c pi eta; abs<value>: radians)"),
    "threshold_index": ("1", "index of the run's threshold rules, ascending by value"),
    "threshold_value": ("rad", "turning-angle threshold phi_th"),
    "threshold_rule": ("1", "threshold rule (c<c>: c pi eta; abs<value>: radians)"),
    "n_avalanches": ("1", "closed avalanches per threshold"),
    "dropped": ("1", "avalanches dropped per threshold (open at the start or the end)"),
    "turning_bin": ("1", "turning-angle histogram bin"),
    "turning_angle": ("rad", "turning-angle bin centre"),
    "turning_hist": ("1", "follower turning angles per bin (all recorded frames)"),
    "sample": ("1", "polarization sample"),
    "sample_frame": ("frames", "recorded frame of the polarization sample"),
    "polarization": ("1", "polarization |mean heading vector| of the followers"),
    "polarization_mean": ("1", "polarization averaged over the recorded frames"),
    "neighbours": ("particles", "mean neighbours within R per particle (self excluded)"),
    "trace_frame": ("frames", "recorded frame of the activity trace"),
    "activity": ("particles", "active followers per frame, first recorded frames"),
    "initiator_offset": ("1", "start of the avalanche's slice of initiators"),
    "initiator_count": ("individuals", "initiators of the avalanche"),
    "initiators": ("1", "individual index of each initiator"),
    "participant_offset": ("1", "start of the avalanche's slice of participants"),
    "participant_count": ("individuals", "participants of the avalanche"),
    "participants": ("1", "individual index of each participant"),
}


#: Index coordinates that are ``0, 1, ..., n - 1`` by definition: a store leaves them out
#: of a run's group (a 250 000-frame ``trace_frame`` is ~280 kB of Zarr, its ``activity``
#: ~25-200 kB) and :func:`upgrade_catalogue` puts them back on reading.
IMPLICIT_INDEXES = ("trace_frame",)


def without_implicit_indexes(ds: xr.Dataset) -> xr.Dataset:
    """``ds`` without the :data:`IMPLICIT_INDEXES` that are exactly ``arange`` (for storing)."""
    drop = [
        name
        for name in IMPLICIT_INDEXES
        if name in ds.coords
        and np.array_equal(ds[name].values, np.arange(ds.sizes[name], dtype=np.int64))
    ]
    return ds.drop_vars(drop)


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


def _describe(ds: xr.Dataset) -> xr.Dataset:
    """Attach ``units`` and ``long_name`` to every variable the schema knows."""
    for name, var in ds.variables.items():
        if name in VARIABLE_ATTRS:
            units, long_name = VARIABLE_ATTRS[str(name)]
            var.attrs.update(units=units, long_name=long_name)
    return ds


def _labels(values: Sequence[str] | np.ndarray) -> np.ndarray:
    """Rule labels as a NumPy unicode array (stored as Zarr v3 variable-length strings)."""
    return np.asarray([str(v) for v in values], dtype=object)


def build_catalogue(
    *,
    thresholds: np.ndarray,
    records: Sequence[np.ndarray],
    dropped: np.ndarray,
    turning_hist: np.ndarray,
    rules: Sequence[str] | None = None,
    polarization: np.ndarray | None = None,
    sample_every: int = 1,
    polarization_mean: float = float("nan"),
    activity: np.ndarray | None = None,
    neighbours: np.ndarray | None = None,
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
        Per threshold, int64 array ``(n_k, RECORD_COLUMNS)`` with columns size,
        duration, start, since_perturbation, n_initiators (as from
        :func:`cascadesweep.kernels.avalanches.detect_avalanches`).
    dropped
        Dropped (censored) avalanches per threshold, ``(K,)``.
    turning_hist
        Counts of follower turning angles in equal bins on [0, pi].
    rules
        The label of each threshold's rule (``c2.5``, ``abs0.35``); default:
        absolute labels of the values.
    polarization, sample_every, polarization_mean
        Sampled polarization series and its time average.
    activity
        Active counts of the first frames, shape ``(K, n_trace)``.
    neighbours
        Mean neighbours within R per particle on the polarization samples'
        frames (simulations; the stationarity probe). Tracked data and runs
        stored before the probe have none (the variable is left out).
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
    labels = [absolute_label(t) for t in thresholds] if rules is None else [str(r) for r in rules]
    if len(labels) != n_thr or len(set(labels)) != n_thr:
        raise CatalogueError(f"rules {labels} must name each of the {n_thr} thresholds once")
    recs = [np.asarray(r, dtype=np.int64).reshape(-1, RECORD_COLUMNS) for r in records]
    table = np.concatenate(recs, axis=0) if recs else np.zeros((0, RECORD_COLUMNS), np.int64)
    thr_col = np.concatenate([np.full(len(r), thresholds[k]) for k, r in enumerate(recs)])
    rule_col = np.concatenate(
        [np.full(len(r), labels[k], dtype=object) for k, r in enumerate(recs)]
    )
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
    if neighbours is not None:
        nbr = np.asarray(neighbours, np.float64)
        if nbr.shape != pol.shape:
            raise CatalogueError(f"{nbr.shape[0]} neighbour samples for {pol.shape[0]} samples")
        data_vars["neighbours"] = ("sample", nbr)
    act = np.zeros((n_thr, 0), np.int64) if activity is None else np.asarray(activity, np.int64)
    data_vars["activity"] = (("threshold_index", "trace_frame"), act)
    coords: dict[str, Any] = {
        "threshold": ("avalanche", thr_col.astype(np.float64)),
        "rule": ("avalanche", _labels(rule_col)),
        "threshold_index": ("threshold_index", np.arange(n_thr, dtype=np.int64)),
        "threshold_value": ("threshold_index", thresholds),
        "threshold_rule": ("threshold_index", _labels(labels)),
        "turning_bin": ("turning_bin", np.arange(n_bins, dtype=np.int64)),
        "turning_angle": ("turning_bin", 0.5 * (edges[:-1] + edges[1:])),
        "sample": ("sample", np.arange(pol.shape[0], dtype=np.int64)),
        "sample_frame": ("sample", np.arange(pol.shape[0], dtype=np.int64) * int(sample_every)),
        "trace_frame": ("trace_frame", np.arange(act.shape[1], dtype=np.int64)),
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
    ds = _describe(xr.Dataset(data_vars, coords=coords))
    all_attrs = {"schema_version": SCHEMA_VERSION, "sample_every": int(sample_every)}
    all_attrs.update(dict(attrs or {}))
    ds.attrs = {k: _attr_value(v) for k, v in all_attrs.items()}
    validate_catalogue(ds)
    return ds


def _legacy_rule_labels(ds: xr.Dataset) -> list[str]:
    """Rule labels of a schema-1 run, rebuilt from its parameters (legacy stores only).

    Schema 1 stored thresholds as floats; its runs' attrs hold the parameters
    they came from (``thresholds``, ``threshold_factors``, ``eta``), from which
    the labels follow exactly as :class:`cascadesweep.params.SimulationParams`
    makes them. Values no rule explains get an absolute label.
    """
    known: dict[float, str] = {}
    eta = float(ds.attrs.get("eta", float("nan")))
    for c in run_attr(ds, "threshold_factors") if "threshold_factors" in ds.attrs else []:
        known[float(c) * math.pi * eta] = factor_label(float(c))
    for a in run_attr(ds, "thresholds") if "thresholds" in ds.attrs else []:
        known[float(a)] = absolute_label(float(a))
    out = []
    for value in np.asarray(ds["threshold_value"].values, dtype=np.float64):
        match = [lab for v, lab in known.items() if abs(v - value) <= 1e-12 * max(1.0, v)]
        out.append(match[0] if match else absolute_label(float(value)))
    return out


def upgrade_catalogue(ds: xr.Dataset) -> xr.Dataset:
    """Bring a stored catalogue to the current schema (in memory); validate it.

    Schema 1 lacks rule labels and index coordinates: they are added (labels
    from the run's parameters, :func:`_legacy_rule_labels`). Labels read from
    Zarr come back as NumPy unicode arrays.
    """
    version = int(ds.attrs.get("schema_version", -1))
    if version not in (1, SCHEMA_VERSION):
        raise CatalogueError(
            f"schema_version {ds.attrs.get('schema_version')!r} is not readable "
            f"(this cascadesweep reads 1 and {SCHEMA_VERSION})"
        )
    if version == 1:
        labels = _legacy_rule_labels(ds)
        thr = np.asarray(ds["threshold_value"].values, np.float64)
        values = np.asarray(ds["threshold"].values, np.float64)
        idx = np.searchsorted(thr, values).clip(0, max(len(thr) - 1, 0))
        rule_col = np.asarray(labels, dtype=object)[idx] if len(thr) else np.zeros(0, object)
        ds = ds.assign_coords(
            rule=("avalanche", rule_col),
            threshold_rule=("threshold_index", _labels(labels)),
        )
        for dim in ("threshold_index", "turning_bin", "sample", "trace_frame"):
            if dim in ds.dims and dim not in ds.coords:
                ds = ds.assign_coords({dim: np.arange(ds.sizes[dim], dtype=np.int64)})
        ds.attrs["schema_version"] = SCHEMA_VERSION
        ds.attrs["upgraded_from_schema"] = 1
        ds = _describe(ds)
    if "trace_frame" in ds.dims and "trace_frame" not in ds.coords:
        # stored without its index (see IMPLICIT_INDEXES): the frame numbers 0, 1, ...
        n = ds.sizes["trace_frame"]
        ds = _describe(ds.assign_coords(trace_frame=np.arange(n, dtype=np.int64)))
    for name in ("rule", "threshold_rule"):
        if name in ds.coords and ds[name].dtype.kind != "U":
            ds = ds.assign_coords(
                {name: (ds[name].dims, ds[name].values.astype(object).astype(str))}
            )
            ds = _describe(ds)
    validate_catalogue(ds)
    return ds


def validate_catalogue(ds: xr.Dataset) -> None:
    """Check a single-run catalogue against the schema; raise listing every problem."""
    problems: list[str] = []
    for name in (*AVALANCHE_FIELDS, "threshold", "rule"):
        if name not in ds.variables:
            problems.append(f"missing avalanche variable {name!r}")
        elif ds[name].dims != ("avalanche",):
            problems.append(f"{name!r} has dims {ds[name].dims}, expected ('avalanche',)")
    for name in ("turning_hist", "n_avalanches", "dropped", "threshold_value", "threshold_rule"):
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
        thr_col = np.asarray(ds["threshold"].values)
        rule_col = np.asarray(ds["rule"].values).astype(str)
        n_listed = [int(n) for n in ds["n_avalanches"].values]
        per_thr = [int((thr_col == v).sum()) for v in ds["threshold_value"].values]
        labels = [str(r) for r in np.asarray(ds["threshold_rule"].values)]
        per_rule = [int((rule_col == r).sum()) for r in labels]
        if per_thr != n_listed:
            problems.append(f"n_avalanches {n_listed} disagrees with the avalanche table {per_thr}")
        if per_rule != n_listed:
            problems.append(
                f"n_avalanches {n_listed} per rule {labels} disagrees with the avalanches' "
                f"rule labels {per_rule}"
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
    ``run_threshold_rule`` with ``""``, ``n_avalanches`` and ``dropped`` with -1.
    """
    if not catalogues:
        raise CatalogueError("no catalogues to stack")
    n_thr = max(int(ds.sizes.get("threshold_index", 0)) for ds in catalogues)

    def padded(ds: xr.Dataset, name: str, fill: Any) -> np.ndarray:
        values = np.asarray(ds[name].values)
        if isinstance(fill, str):
            out = np.full(n_thr, fill, dtype=object)
            out[: values.shape[0]] = values.astype(str)
            return out.astype(str)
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
                "run_threshold_rule": ("threshold_index", padded(ds, "threshold_rule", "")),
            }
        )
        part = part.expand_dims("run").assign_coords(
            {name: ("run", [ds.attrs[name]]) for name in run_coords if name in ds.attrs}
        )
        parts.append(part)
    return xr.concat(parts, dim="run", join="outer")
