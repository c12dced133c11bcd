"""What counts as one avalanche: ``min_active`` k, ``merge_gap`` g, a ``response`` per perturbation.

The kernel records avalanches under one definition (docs/concepts/model.md, "Avalanches"):
a frame is *active* when at least one follower turns by more than the
threshold, and an avalanche is a maximal run of active frames. The paper
leaves two choices open (its fish text asks for "more than one" active
individual and then defines the duration with "at least one"), and a
response to a perturbation that pauses for a quiet frame ends there. Two
analysis options redefine the avalanches of a stored run
(:func:`redefine_avalanches`), a third groups them
(selection ``response``, :func:`merge_responses`):

``min_active`` k (default 1)
    a frame is active when at least k followers turn. Size = the sum of the
    active frames' counts (frames with fewer than k turning add nothing),
    initiators = the count of the first frame.
``merge_gap`` g (default 0)
    bursts (maximal runs of active frames) separated by at most g quiet
    frames form one avalanche. Its duration runs from its first to its last
    active frame, the quiet frames inside included; its size adds the bursts'
    sizes; its start, ``since_perturbation`` and initiators are the first
    burst's. An avalanche is complete when g + 1 quiet frames follow it inside
    the recording (g = 0: one quiet frame, the kernel's rule); one still open
    when the recording stops is dropped, as the kernel drops one.
``response`` (a selection, beside ``all``, ``induced``, ``first``)
    all avalanches that start inside the window W after one perturbation,
    ``0 <= since_perturbation < W``, form one event: size = the sum of their
    sizes, duration = from the first one's start to the last one's end (quiet
    frames included), start, ``since_perturbation`` and initiators the first
    one's. A perturbation with no avalanche in its window gives no event (as
    with ``first``). An avalanche belongs to the perturbation before its start,
    so a response still going on at the next perturbation stays in the
    earlier event, whole, and the next event holds the avalanches that start
    after that perturbation.

The window W of ``induced``, ``first`` and ``response`` is a property of the
perturbation's response, not of the definition: it is chosen on the kernel's
avalanches (k = 1, g = 0; :mod:`cascadesweep.analysis.selection`) and applied
to the avalanches of every definition.

What the store holds, and what each option needs
------------------------------------------------
Per avalanche (per threshold rule): ``size, duration, start,
since_perturbation, n_initiators``; per run, ``activity``: the active
follower counts of the first ``trace_frames`` recorded frames. ``merge_gap``
and ``response`` at k = 1 need the avalanche records only (the counts of the
quiet frames in between are zero). ``min_active`` >= 2 needs the per-frame
counts of the whole recording: a run whose trace does not cover it is an
error that names the option and the run. Where the trace covers the
recording, every definition is computed from it (exact, also for the one
avalanche per run and rule that the records cannot close: a burst that
would have merged with the avalanche open at the end of the recording).
A run whose recording starts inside an avalanche (left-censored, dropped by
the kernel) drops the redefined avalanche that starts at frame 0 too.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import xarray as xr

from cascadesweep.errors import InputError

__all__ = [
    "AvalancheDefinition",
    "DefinitionError",
    "activity_records",
    "make_definition",
    "merge_bursts",
    "merge_responses",
    "redefine_avalanches",
    "trace_problem",
]

_FIELDS = ("size", "duration", "start", "since_perturbation", "n_initiators")


class DefinitionError(InputError):
    """An avalanche definition that is not valid, or not computable from a run."""


@dataclass(frozen=True)
class AvalancheDefinition:
    """What counts as one avalanche (module docstring): ``min_active`` k and ``merge_gap`` g."""

    min_active: int = 1
    merge_gap: int = 0

    def __post_init__(self) -> None:
        problems = []
        for name, value, least in (
            ("min_active", self.min_active, 1),
            ("merge_gap", self.merge_gap, 0),
        ):
            if isinstance(value, bool) or not isinstance(value, int | np.integer):
                problems.append(f"{name}: must be a whole number >= {least}, got {value!r}")
            elif value < least:
                problems.append(f"{name}: must be at least {least}, got {value}")
        if problems:
            raise DefinitionError("; ".join(problems))

    @property
    def is_default(self) -> bool:
        """True for the kernel's own definition (k = 1, g = 0)."""
        return self.min_active == 1 and self.merge_gap == 0

    @property
    def label(self) -> str:
        """``k<min_active>g<merge_gap>``, e.g. ``k1g0`` (cache names, file names)."""
        return f"k{self.min_active}g{self.merge_gap}"

    def key_suffix(self) -> str:
        """``,min_active=k,merge_gap=g`` for MLflow keys; empty for the default (old keys hold)."""
        return (
            "" if self.is_default else f",min_active={self.min_active},merge_gap={self.merge_gap}"
        )

    def file_suffix(self) -> str:
        """``_k<k>g<g>`` for file names; empty for the default."""
        return "" if self.is_default else f"_{self.label}"

    def as_dict(self) -> dict[str, int]:
        return {"min_active": int(self.min_active), "merge_gap": int(self.merge_gap)}


def make_definition(min_active: Any = 1, merge_gap: Any = 0) -> AvalancheDefinition:
    """An :class:`AvalancheDefinition` from user values; every bad one named in one error."""
    return AvalancheDefinition(min_active=min_active, merge_gap=merge_gap)


def trace_problem(min_active: int, trace_frames: int, steps: int) -> str | None:
    """Why a sweep's runs cannot give ``min_active`` (their trace is short), or None."""
    if min_active < 2 or trace_frames >= steps:
        return None
    return (
        f"analysis.min_active: {min_active} needs the per-frame activity of the whole "
        f"recording, but model.trace_frames={trace_frames} keeps fewer than the {steps} "
        "recorded steps (perturbations * perturb_every): set trace_frames to at least that, "
        "or use min_active 1"
    )


def _empty_records() -> dict[str, np.ndarray]:
    return {name: np.zeros(0, np.int64) for name in _FIELDS}


def activity_records(
    counts: np.ndarray,
    min_active: int = 1,
    merge_gap: int = 0,
    *,
    period: int | None = None,
    censored_start: bool = False,
) -> dict[str, np.ndarray]:
    """The avalanches of one per-frame activity series under a definition.

    Parameters
    ----------
    counts
        Active followers per recorded frame (the whole recording).
    min_active, merge_gap
        k and g (module docstring).
    period
        The perturbation period (recorded frame 0 is a perturbation):
        ``since_perturbation = start % period``; None: -1 (no perturbations).
    censored_start
        The recording starts inside an avalanche (dropped by the kernel): the
        avalanche that starts at frame 0, if any, is dropped.

    Returns
    -------
    dict
        ``size, duration, start, since_perturbation, n_initiators`` (int64 arrays).
    """
    c = np.asarray(counts, dtype=np.int64).ravel()
    n = c.size
    active = c >= min_active
    if not active.any():
        return _empty_records()
    edges = np.diff(np.concatenate([[0], active.astype(np.int8), [0]]))
    b_start = np.flatnonzero(edges == 1)
    b_end = np.flatnonzero(edges == -1)  # first quiet frame after each burst
    # merge bursts across at most merge_gap quiet frames
    new_group = np.ones(b_start.size, bool)
    new_group[1:] = b_start[1:] - b_end[:-1] > merge_gap
    first = np.flatnonzero(new_group)
    last = np.concatenate([first[1:], [b_start.size]]) - 1
    start = b_start[first]
    end = b_end[last]
    cum = np.concatenate([[0], np.cumsum(np.where(active, c, 0))])
    size = cum[end] - cum[start]
    keep = end + merge_gap < n  # g + 1 quiet frames follow inside the recording
    if censored_start:
        keep &= start != 0
    start, end, size = start[keep], end[keep], size[keep]
    since = start % period if period else np.full(start.size, -1, np.int64)
    return {
        "size": size.astype(np.int64),
        "duration": (end - start).astype(np.int64),
        "start": start.astype(np.int64),
        "since_perturbation": since.astype(np.int64),
        "n_initiators": c[start].astype(np.int64),
    }


def merge_bursts(
    records: dict[str, np.ndarray], merge_gap: int, n_frames: int | None = None
) -> dict[str, np.ndarray]:
    """Merge one run's and one rule's avalanche records across at most ``merge_gap`` quiet frames.

    Exact at k = 1 (quiet frames hold no active follower). ``records`` must be
    in start order (as the kernel writes them). With ``n_frames`` (the
    recorded frames), a merged avalanche not followed by ``merge_gap + 1``
    quiet frames inside the recording is dropped.
    """
    start = np.asarray(records["start"], np.int64)
    if start.size == 0:
        return {k: np.asarray(v, np.int64) for k, v in records.items()}
    if np.any(np.diff(start) < 0):
        raise InputError("merge_bursts: the avalanche records are not in start order")
    duration = np.asarray(records["duration"], np.int64)
    end = start + duration
    reach = np.maximum.accumulate(end)  # the latest end so far (records of tracked or
    new_group = np.ones(start.size, bool)  # synthetic data may overlap; the kernel's do not)
    new_group[1:] = start[1:] - reach[:-1] > merge_gap
    first = np.flatnonzero(new_group)
    group = np.cumsum(new_group) - 1
    size = np.bincount(group, weights=np.asarray(records["size"], np.float64)).astype(np.int64)
    g_end = np.maximum.reduceat(end, first)
    out = {name: np.asarray(records[name], np.int64)[first] for name in _FIELDS}
    out["size"] = size
    out["duration"] = g_end - start[first]
    if n_frames is not None:
        keep = g_end + merge_gap < n_frames
        out = {k: v[keep] for k, v in out.items()}
    return out


def _run_frames(ds: xr.Dataset) -> int | None:
    steps = ds.attrs.get("steps")
    return None if steps is None else int(steps)


def _period(ds: xr.Dataset) -> int | None:
    from cascadesweep.params import Variant

    variant = str(ds.attrs.get("variant", ""))
    known = {v.value for v in Variant}
    if variant in known and not Variant(variant).perturbed:
        return None
    every = ds.attrs.get("perturb_every")
    return None if every is None else int(every)


def redefine_avalanches(
    ds: xr.Dataset, definition: AvalancheDefinition | None = None, **options: Any
) -> xr.Dataset:
    """One run's catalogue with its avalanches under another definition (module docstring).

    Parameters
    ----------
    ds
        One run's catalogue as stored (per-avalanche ``rule`` and records,
        ``activity`` and the run's attrs ``steps``, ``perturb_every``, ``variant``).
    definition
        The definition, or give ``min_active=`` / ``merge_gap=`` as keywords.

    Returns
    -------
    xarray.Dataset
        The same catalogue, its ``avalanche`` dimension rebuilt per rule (in the
        run's rule order, each rule's avalanches in start order), ``n_avalanches``
        updated, and attrs ``min_active`` and ``merge_gap``. The default
        definition returns ``ds`` unchanged.

    Raises
    ------
    DefinitionError
        For a bad option, or ``min_active`` >= 2 on a run whose ``activity``
        trace does not cover its recording.
    """
    d = definition if definition is not None else make_definition(**options)
    if d.is_default:
        return ds
    key = str(ds.attrs.get("run_key", "")) or "this run"
    n_frames = _run_frames(ds)
    act = np.asarray(ds["activity"].values) if "activity" in ds else np.zeros((0, 0), np.int64)
    full = n_frames is not None and act.ndim == 2 and act.shape[1] >= n_frames > 0
    if d.min_active >= 2 and not full:
        have = act.shape[1] if act.ndim == 2 else 0
        raise DefinitionError(
            f"min_active: {d.min_active} needs the per-frame activity of the whole recording, "
            f"but run {key} keeps {have} of its {n_frames if n_frames is not None else '?'} "
            "frames (model.trace_frames); rerun with trace_frames >= the recorded steps, or use "
            "min_active 1"
        )
    labels = [str(x) for x in np.asarray(ds["threshold_rule"].values)]
    values = np.asarray(ds["threshold_value"].values, np.float64)
    rule_of = np.asarray(ds["rule"].values).astype(str)
    start_all = np.asarray(ds["start"].values, np.int64)
    period = _period(ds)
    parts = []
    for i, label in enumerate(labels):
        mine = np.flatnonzero(rule_of == label)
        mine = mine[np.argsort(start_all[mine], kind="stable")]
        records = {name: np.asarray(ds[name].values, np.int64)[mine] for name in _FIELDS}
        if full:
            assert n_frames is not None
            counts = act[i, :n_frames]
            censored = bool(counts[0] > 0) and not bool(np.any(records["start"] == 0))
            new = activity_records(
                counts, d.min_active, d.merge_gap, period=period, censored_start=censored
            )
        else:
            new = merge_bursts(records, d.merge_gap, n_frames)
        parts.append((label, float(values[i]), new))
    return _rebuild(ds, parts, d)


def _rebuild(
    ds: xr.Dataset, parts: list[tuple[str, float, dict[str, np.ndarray]]], d: AvalancheDefinition
) -> xr.Dataset:
    out = ds.drop_dims("avalanche")
    cat = {name: np.concatenate([p[2][name] for p in parts]) for name in _FIELDS}
    n_each = [p[2]["size"].size for p in parts]
    for name in _FIELDS:
        out[name] = xr.Variable(("avalanche",), cat[name], attrs=dict(ds[name].attrs))
    out = out.assign_coords(
        threshold=xr.Variable(
            ("avalanche",),
            np.repeat([p[1] for p in parts], n_each),
            attrs=dict(ds["threshold"].attrs),
        ),
        rule=xr.Variable(
            ("avalanche",),
            np.repeat(np.array([p[0] for p in parts], dtype=object), n_each),
            attrs=dict(ds["rule"].attrs),
        ),
    )
    if "n_avalanches" in ds:
        out["n_avalanches"] = xr.Variable(
            ("threshold_index",), np.array(n_each, np.int64), attrs=dict(ds["n_avalanches"].attrs)
        )
    out.attrs = dict(ds.attrs) | d.as_dict()
    return out


def merge_responses(ds: xr.Dataset, group: np.ndarray) -> xr.Dataset:
    """One event per group of avalanches (selection ``response``; module docstring).

    Parameters
    ----------
    ds
        The selected (induced) avalanches, concatenated or of one run.
    group
        Per avalanche, an integer naming its (run, rule, perturbation).

    Returns
    -------
    xarray.Dataset
        One row per group, in the order of each group's first avalanche: its
        per-avalanche coordinates and initiators are the first avalanche's,
        ``size`` the sum, ``duration`` from the first start to the last end.
    """
    n = ds.sizes["avalanche"]
    if n == 0:
        return ds
    g = np.asarray(group, np.int64)
    start = np.asarray(ds["start"].values, np.int64)
    order = np.lexsort((start, g))
    gs = g[order]
    new = np.ones(n, bool)
    new[1:] = gs[1:] != gs[:-1]
    first_pos = np.flatnonzero(new)
    idx = np.cumsum(new) - 1
    size = np.bincount(idx, weights=np.asarray(ds["size"].values, np.float64)[order])
    end = (start + np.asarray(ds["duration"].values, np.int64))[order]
    g_end = np.maximum.reduceat(end, first_pos)
    first = order[first_pos]
    chrono = np.argsort(first, kind="stable")
    out = ds.isel(avalanche=first[chrono])
    out["size"] = out["size"].copy(data=size.astype(np.int64)[chrono])
    out["duration"] = out["duration"].copy(data=(g_end - start[first])[chrono].astype(np.int64))
    return out
