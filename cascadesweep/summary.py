"""The summary a run's completion marker carries: what status, planning and tracking read.

Computed from the run's catalogue (:mod:`cascadesweep.catalogue`) by the code that
stores it (:func:`run_summary`, handed ready to
:meth:`~cascadesweep.storage.store.RunStore.write_run`: the store never runs
analysis code), kept in the marker with its digest
(:func:`cascadesweep.storage.run_meta.summary_digest`), and recomputed from the
data by :func:`cascadesweep.sweep.stored.verify_run_summary`. Lists are per threshold
rule, in the run's rule order (ascending by value). ``since_hist`` and
``first_hist`` are the histograms of ``since_perturbation`` from which the
avalanche selections (:mod:`cascadesweep.analysis.selection`) are counted
without opening the catalogue. ``blocks`` holds the run's stationarity block
statistics (:func:`cascadesweep.analysis.stationarity.block_statistics`);
summaries written before the probe lack it and stay valid.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, NotRequired, TypedDict

import numpy as np
import xarray as xr

from cascadesweep.analysis.selection import perturbation_histograms
from cascadesweep.analysis.stationarity import DEFAULT_BLOCKS, block_statistics
from cascadesweep.params import Variant
from cascadesweep.storage.run_meta import MAX_SINCE_BINS

__all__ = [
    "OPTIONAL_FIELDS",
    "TIMING_FIELDS",
    "RunSummary",
    "run_summary",
    "same_summary",
]


class RunSummary(TypedDict):
    """What a marker says about its run (lists are per threshold rule, ascending by value)."""

    key: str
    L: int
    eta: float
    seed: int
    variant: str
    perturb_every: int
    n_perturbations: int
    thresholds: list[float]
    rules: list[str]
    n_avalanches: list[int]
    dropped: list[int]
    since_hist: list[list[int]]
    first_hist: list[list[int]]
    kernel_seconds: float
    particle_updates: float
    schema_version: int
    results_version: int
    position_update: NotRequired[str]  # "new" only: the default ("current") is left out
    blocks: NotRequired[dict[str, Any]]  # stationarity probe (absent in runs stored before it)


#: Summary fields that are timings, not data (left out of the recomputation check).
TIMING_FIELDS = ("kernel_seconds",)
#: Summary fields added later: a stored summary without them is complete.
OPTIONAL_FIELDS = ("position_update", "blocks")


def run_summary(key: str, ds: xr.Dataset) -> RunSummary:
    """The small summary kept in a run's marker, computed from the catalogue."""
    attrs = ds.attrs
    n_particles = attrs.get("n_particles")
    if n_particles is None:
        n_particles = round(float(attrs.get("rho", 1.0)) * int(attrs["L"]) ** 2)
    steps = int(attrs.get("steps", 0))
    # a warm-up chosen from the state (warmup_auto) records the steps it took
    total_steps = steps + int(attrs.get("warmup_steps", attrs.get("warmup", 0)))
    variant = str(attrs.get("variant", ""))
    period = int(attrs.get("perturb_every", 0))
    perturbed = variant in {v.value for v in Variant} and Variant(variant).perturbed
    n_pert = -(-steps // period) if perturbed and period > 0 else 0
    rules = [str(r) for r in np.asarray(ds["threshold_rule"].values)]
    rule_col = np.asarray(ds["rule"].values).astype(str)
    since = np.asarray(ds["since_perturbation"].values)
    start = np.asarray(ds["start"].values)
    since_hist, first_hist = [], []
    for rule in rules:
        mine = rule_col == rule
        if n_pert:
            h_all, h_first = perturbation_histograms(since[mine], start[mine], period)
            since_hist.append([int(v) for v in h_all[:MAX_SINCE_BINS]])
            first_hist.append([int(v) for v in h_first[:MAX_SINCE_BINS]])
        else:
            since_hist.append([])
            first_hist.append([])
    out = RunSummary(
        key=key,
        L=int(attrs["L"]),
        eta=float(attrs["eta"]),
        seed=int(attrs["seed"]),
        variant=variant,
        perturb_every=period,
        n_perturbations=n_pert,
        thresholds=[float(t) for t in np.asarray(ds["threshold_value"].values)],
        rules=rules,
        n_avalanches=[int(n) for n in np.asarray(ds["n_avalanches"].values)],
        dropped=[int(n) for n in np.asarray(ds["dropped"].values)],
        since_hist=since_hist,
        first_hist=first_hist,
        kernel_seconds=float(attrs.get("kernel_seconds", 0.0)),
        particle_updates=float(n_particles) * total_steps,
        schema_version=int(attrs.get("upgraded_from_schema", attrs.get("schema_version", 0))),
        results_version=int(attrs.get("results_version", 0)),
    )
    if str(attrs.get("position_update", "current")) != "current":
        out["position_update"] = str(attrs["position_update"])
    if "neighbours" in ds and steps >= DEFAULT_BLOCKS:
        out["blocks"] = block_statistics(ds)
    return out


def same_summary(fresh: Mapping[str, Any], stored: Mapping[str, Any]) -> bool:
    """Whether a recomputed summary agrees with a stored one.

    Timings are left out, and so are the :data:`OPTIONAL_FIELDS` a stored
    summary lacks (it was written before they existed).
    """
    fresh, stored = dict(fresh), dict(stored)
    for name in TIMING_FIELDS:
        fresh.pop(name, None)
        stored.pop(name, None)
    for name in OPTIONAL_FIELDS:
        if name not in stored:
            fresh.pop(name, None)
    return fresh == stored
