"""Which avalanches count: ``all``, ``induced``, the ``first``, or a ``response`` per perturbation.

The kernel records every avalanche with ``since_perturbation``, the frames
between the last leader perturbation and the avalanche's first frame. In a
large box most avalanches are spontaneous (noise-driven, their number grows
with N, they pile up at s = 1-3); the paper studies those *induced* by the
perturbed leader. Three selections:

``all``
    every avalanche (the only choice without a perturbed leader);
``induced``
    avalanches that start within ``W`` frames of a perturbation,
    ``0 <= since_perturbation < W``;
``first``
    per perturbation, the first avalanche that starts within the window
    (at most one per perturbation and threshold);
``response``
    per perturbation, every avalanche that starts within the window, as one
    event (:func:`cascadesweep.analysis.definitions.merge_responses`: sizes
    added, duration from the first start to the last end).

The window rule (``window="auto"``)
-----------------------------------
Pooled over the runs of a cell, the histogram h(k) of ``since_perturbation``
(k = 0 ... P - 1, P the perturbation period) is a peak over a flat
background of spontaneous starts. The background b per frame is the mean of
h over the second half of the period, k in [P/2, P), where the response to
the perturbation has died out (the paper chooses P "larger than the maximum
avalanche duration"). The induced excess is E = sum over the first half of
h(k) - b. The window W is the smallest w whose cumulative excess reaches
``COVERAGE`` = 90% of E. The spontaneous avalanches left inside the window
are estimated as W b, reported as a fraction of the selected avalanches.
A cell whose excess is not at least three standard errors above zero has
no induced response to select from, and selecting from it is an error.

The choice of selection is ours where the paper is ambiguous; every result
names it.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import xarray as xr

from cascadesweep.choices import Selection
from cascadesweep.errors import InputError

__all__ = [
    "CELL_COORDS",
    "COVERAGE",
    "SelectionError",
    "WindowChoice",
    "choose_window",
    "choose_windows",
    "parse_selection",
    "perturbation_histograms",
    "select",
    "selected_count",
    "windows_from_attrs",
]

#: Fraction of the induced excess the automatic window keeps.
COVERAGE = 0.9
#: Least significance (standard errors) of the induced excess for a window to exist.
MIN_EXCESS_SIGMA = 3.0
#: Per-avalanche coordinates that define a cell of a concatenated catalogue.
CELL_COORDS = ("variant", "L", "eta", "rule")


class SelectionError(InputError):
    """A selection cannot be made: bad option, no perturbations, no induced response."""


def parse_selection(value: str | Selection) -> Selection:
    """The :class:`Selection` named by ``value``; a clear error for anything else."""
    try:
        return Selection(str(value))
    except ValueError:
        choices = ", ".join(s.value for s in Selection)
        raise SelectionError(f"selection: {value!r} is not one of {choices}") from None


@dataclass(frozen=True)
class WindowChoice:
    """The automatic window of one cell and what it leaves in.

    Attributes
    ----------
    window
        W in frames: avalanches with ``0 <= since_perturbation < W`` are induced.
    period
        The perturbation period P (frames).
    background
        Spontaneous starts per frame offset, pooled (mean of h over [P/2, P)).
    excess, excess_err
        Induced starts above the background over the first half period, and its
        standard error.
    in_window
        Avalanches starting inside the window.
    spontaneous_fraction
        Estimated fraction of spontaneous avalanches among those in the window,
        ``W * background / in_window``.
    coverage
        The fraction of the excess the window was asked to keep.
    """

    window: int
    period: int
    background: float
    excess: float
    excess_err: float
    in_window: int
    spontaneous_fraction: float
    coverage: float = COVERAGE

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def choose_window(
    hist: np.ndarray, coverage: float = COVERAGE, what: str = "this cell"
) -> WindowChoice:
    """The automatic window from a histogram of ``since_perturbation`` (module docstring).

    Parameters
    ----------
    hist
        h(k): avalanche starts at ``since_perturbation == k``, k = 0 ... P - 1.
    coverage
        Fraction of the induced excess to keep, in (0, 1].
    what
        Names the cell in error messages.

    Raises
    ------
    SelectionError
        When the period is shorter than 4 frames or there is no significant
        induced excess.
    """
    h = np.asarray(hist, dtype=np.float64)
    period = int(h.shape[0])
    if period < 4:
        raise SelectionError(f"{what}: a perturbation period of {period} frames is too short")
    if not 0.0 < coverage <= 1.0:
        raise SelectionError(f"coverage: must lie in (0, 1], got {coverage}")
    half = period // 2
    tail = h[half:]
    background = float(tail.mean())
    background_err = math.sqrt(float(tail.sum())) / tail.shape[0]
    excess_k = h[:half] - background
    excess = float(excess_k.sum())
    excess_err = math.sqrt(float(h[:half].sum()) + (half * background_err) ** 2)
    if excess <= 0.0 or excess < MIN_EXCESS_SIGMA * excess_err:
        raise SelectionError(
            f"{what}: no induced response to select: the starts after a perturbation exceed "
            f"the spontaneous background by {excess:.1f} +- {excess_err:.1f} avalanches "
            f"(need {MIN_EXCESS_SIGMA:g} standard errors); use selection 'all'"
        )
    cumulative = np.cumsum(excess_k)
    window = int(np.argmax(cumulative >= coverage * excess)) + 1
    in_window = int(h[:window].sum())
    spont = min(1.0, window * background / in_window) if in_window else 1.0
    return WindowChoice(
        window=window,
        period=period,
        background=background,
        excess=excess,
        excess_err=excess_err,
        in_window=in_window,
        spontaneous_fraction=spont,
        coverage=coverage,
    )


def perturbation_histograms(
    since: np.ndarray, start: np.ndarray, period: int
) -> tuple[np.ndarray, np.ndarray]:
    """Histograms of ``since_perturbation`` for one run and one threshold rule.

    Parameters
    ----------
    since, start
        The avalanches' ``since_perturbation`` and ``start`` (any order).
    period
        Perturbation period P; the histograms have P bins.

    Returns
    -------
    (all_starts, first_starts)
        ``all_starts[k]``: avalanches with ``since == k``; ``first_starts[k]``:
        perturbations whose first avalanche starts ``k`` frames after it. The
        count of ``induced`` avalanches in a window W is ``all_starts[:W].sum()``,
        that of ``first`` ones ``first_starts[:W].sum()``.
    """
    since = np.asarray(since, dtype=np.int64)
    start = np.asarray(start, dtype=np.int64)
    ok = (since >= 0) & (since < period)
    all_starts = np.bincount(since[ok], minlength=period)[:period]
    first_starts = np.zeros(period, np.int64)
    if ok.any():
        s, t = since[ok], start[ok]
        perturbation = t - s
        order = np.lexsort((t, perturbation))
        p_sorted = perturbation[order]
        first = np.ones(p_sorted.shape[0], bool)
        first[1:] = p_sorted[1:] != p_sorted[:-1]
        first_starts = np.bincount(s[order][first], minlength=period)[:period]
    return all_starts.astype(np.int64), first_starts.astype(np.int64)


def selected_count(
    all_starts: np.ndarray,
    first_starts: np.ndarray,
    total: int,
    selection: Selection | str,
    window: int,
) -> int:
    """Avalanches a selection keeps, from the histograms of :func:`perturbation_histograms`."""
    sel = parse_selection(selection)
    if sel is Selection.ALL:
        return int(total)
    hist = all_starts if sel is Selection.INDUCED else first_starts  # first, response
    return int(np.asarray(hist)[:window].sum())


# --- selection on a concatenated catalogue ------------------------------------------------
#
# Cells and runs are constant over long stretches of a concatenated catalogue (runs are
# contiguous, and within a run each rule's avalanches are), so the work is done per
# *segment* (a maximal stretch where no coordinate changes): a few thousand segments for
# 10^7 avalanches, instead of hashing strings per avalanche.


@dataclass(frozen=True)
class _Segments:
    starts: np.ndarray  # first avalanche of each segment
    lengths: np.ndarray
    values: dict[str, np.ndarray]  # each coordinate's value per segment

    def per_avalanche(self, per_segment: np.ndarray) -> np.ndarray:
        return np.repeat(per_segment, self.lengths)


def _segments(ds: xr.Dataset, names: Sequence[str]) -> _Segments:
    n = ds.sizes["avalanche"]
    present = [name for name in names if name in ds.coords or name in ds.data_vars]
    arrays = {name: np.asarray(ds[name].values) for name in present}
    change = np.zeros(max(n - 1, 0), bool)
    for values in arrays.values():
        if values.dtype.kind in "US" and n and values.itemsize:
            # compare fixed-width strings as rows of integers (much faster than str compare)
            unit = np.uint32 if values.dtype.kind == "U" else np.uint8
            rows = np.ascontiguousarray(values).view(unit).reshape(n, -1)
            change |= (rows[1:] != rows[:-1]).any(axis=1)
        else:
            change |= values[1:] != values[:-1]
    starts = np.concatenate([[0], np.flatnonzero(change) + 1]) if n else np.zeros(0, np.int64)
    lengths = np.diff(np.concatenate([starts, [n]])) if n else np.zeros(0, np.int64)
    return _Segments(starts, lengths, {name: v[starts] for name, v in arrays.items()})


def _codes(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    uniques, codes = np.unique(values, return_inverse=True)
    return codes.astype(np.int64).reshape(-1), uniques


def _cell_codes(
    ds: xr.Dataset, by: Sequence[str], segments: _Segments | None = None
) -> tuple[np.ndarray, list[dict[str, Any]]]:
    """A cell index per avalanche (0 ... n_cells - 1) and each cell's coordinate values."""
    seg = segments if segments is not None else _segments(ds, by)
    names = [name for name in by if name in seg.values]
    code = np.zeros(seg.starts.shape[0], np.int64)
    parts = []
    for name in names:
        c, u = _codes(seg.values[name])
        code = code * max(len(u), 1) + c
        parts.append((name, c, u))
    if code.size == 0:
        return np.zeros(0, np.int64), []
    _, first, inverse = np.unique(code, return_index=True, return_inverse=True)
    cells = [{name: _plain(u[c[i]]) for name, c, u in parts} for i in first.tolist()]
    return seg.per_avalanche(inverse.astype(np.int64).reshape(-1)), cells


def _plain(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    return value


def _periods(ds: xr.Dataset) -> np.ndarray:
    """The perturbation period of every avalanche (coordinate, or the catalogue's attrs)."""
    n = ds.sizes["avalanche"]
    if "perturb_every" in ds.coords:
        return np.asarray(ds["perturb_every"].values, dtype=np.int64)
    if "perturb_every" in ds.attrs:
        return np.full(n, int(ds.attrs["perturb_every"]), np.int64)
    raise SelectionError(
        "this catalogue does not say its perturbation period (no 'perturb_every' coordinate "
        "or attribute): only selection 'all' applies"
    )


def _check_perturbed(ds: xr.Dataset, selection: Selection, seg: _Segments) -> None:
    from cascadesweep.params import Variant

    if "variant" in seg.values:
        variants = {str(v) for v in np.unique(seg.values["variant"])}
    elif "variant" in ds.attrs:
        variants = {str(ds.attrs["variant"])}
    else:
        variants = set()
    known = {v.value for v in Variant}
    unperturbed = sorted(v for v in variants if v in known and not Variant(v).perturbed)
    if unperturbed:
        raise SelectionError(
            f"selection {selection.value!r} needs leader perturbations, but variant "
            f"{', '.join(unperturbed)} has none: only selection 'all' applies"
        )
    since = np.asarray(ds["since_perturbation"].values)
    if since.size and not (since >= 0).any():
        raise SelectionError(
            f"selection {selection.value!r} needs leader perturbations, but no avalanche of "
            "this catalogue follows one (since_perturbation is -1 throughout): only "
            "selection 'all' applies"
        )


def _windows(
    ds: xr.Dataset,
    keys: np.ndarray,
    cells: list[dict[str, Any]],
    coverage: float,
    strict: bool = True,
) -> list[tuple[dict[str, Any], WindowChoice | SelectionError]]:
    since = np.asarray(ds["since_perturbation"].values, dtype=np.int64)
    periods = _periods(ds)
    period = int(periods.max()) if periods.size else 0
    out: list[tuple[dict[str, Any], WindowChoice | SelectionError]] = []
    ok = (since >= 0) & (since < periods)
    flat = np.bincount(keys[ok] * period + since[ok], minlength=len(cells) * period)
    hists = flat.reshape(len(cells), period)
    for j, cell in enumerate(cells):
        p_cell = int(periods[keys == j].max()) if len(cells) > 1 else period
        what = ", ".join(f"{k}={v}" for k, v in cell.items()) or "the catalogue"
        try:
            out.append((cell, choose_window(hists[j, :p_cell], coverage, what)))
        except SelectionError as exc:
            if strict:
                raise
            out.append((cell, exc))
    return out


def choose_windows(
    ds: xr.Dataset, by: Sequence[str] = CELL_COORDS, coverage: float = COVERAGE
) -> list[tuple[dict[str, Any], WindowChoice]]:
    """The automatic window of every cell of a concatenated catalogue.

    Returns
    -------
    list of (cell, WindowChoice)
        ``cell`` maps the coordinates of ``by`` present in ``ds`` to its values.
    """
    keys, cells = _cell_codes(ds, by)
    return [
        (cell, w) for cell, w in _windows(ds, keys, cells, coverage) if isinstance(w, WindowChoice)
    ]


def select(
    ds: xr.Dataset,
    selection: Selection | str,
    window: int | str | None = None,
    *,
    by: Sequence[str] = CELL_COORDS,
    run: str = "run_key",
    strict: bool = True,
) -> xr.Dataset:
    """Keep the avalanches a selection counts, on a (concatenated) catalogue.

    Parameters
    ----------
    ds
        A catalogue with ``since_perturbation`` and ``start`` on ``avalanche``
        (one run, or runs concatenated by
        :func:`cascadesweep.catalogue.concat_catalogues`).
    selection
        ``all``, ``induced``, ``first`` or ``response`` (module docstring).
    window
        W in frames for every cell, or ``None`` / ``"auto"`` for the automatic
        window of each cell (cells: the coordinates ``by``).
    by
        Coordinates that define a cell for the automatic window.
    run
        Coordinate naming the run of each avalanche (``first`` is per run,
        rule and perturbation); a single-run catalogue needs none.
    strict
        A cell without an induced response is an error; ``False``: it keeps
        no avalanche and its entry in ``selection_windows`` has ``window``
        None and the reason as ``problem``.

    Returns
    -------
    xarray.Dataset
        The selected avalanches. ``attrs['selection']`` names the selection and
        ``attrs['selection_windows']`` (JSON) lists each cell's window and its
        estimated spontaneous fraction.

    Raises
    ------
    SelectionError
        For an unknown selection, a window outside [1, period], a catalogue
        without leader perturbations (standard model, fixed leader, tracked
        data) or a cell without an induced response.
    """
    sel = parse_selection(selection)
    if sel is Selection.ALL:
        out = ds.copy()
        out.attrs["selection"] = sel.value
        return out
    seg = _segments(ds, [*by, run, "threshold"])
    _check_perturbed(ds, sel, seg)
    periods = _periods(ds)
    since = np.asarray(ds["since_perturbation"].values, dtype=np.int64)
    n = since.shape[0]
    if window is None or (isinstance(window, str) and window == "auto"):
        keys, cells = _cell_codes(ds, by, seg)
        choices = _windows(ds, keys, cells, COVERAGE, strict)
        w_cell = np.array(
            [c.window if isinstance(c, WindowChoice) else 0 for _, c in choices], np.int64
        )
        w = w_cell[keys] if n else np.zeros(0, np.int64)
        described = [
            {**cell, **choice.as_dict()}
            if isinstance(choice, WindowChoice)
            else {**cell, "window": None, "problem": str(choice)}
            for cell, choice in choices
        ]
    else:
        if isinstance(window, bool) or not isinstance(window, int | np.integer):
            raise SelectionError(
                f"window: must be a whole number of frames or 'auto', got {window!r}"
            )
        period = int(periods.min()) if n else 0
        if not 1 <= int(window) <= max(period, 1):
            raise SelectionError(
                f"window: {window} frames must lie in [1, {period}] (the perturbation period)"
            )
        w = np.full(n, int(window), np.int64)
        described = [{"window": int(window)}]
    keep = (since >= 0) & (since < w)
    if sel is Selection.FIRST:
        keep = _first_per_perturbation(ds, keep, seg)
    out = ds.isel(avalanche=np.flatnonzero(keep))
    if sel is Selection.RESPONSE:
        out = _responses(out, seg.per_avalanche(np.arange(seg.starts.size))[keep])
    out.attrs = dict(ds.attrs)
    out.attrs["selection"] = sel.value
    out.attrs["selection_windows"] = json.dumps(described, sort_keys=True, default=float)
    return out


def _responses(ds: xr.Dataset, segment: np.ndarray) -> xr.Dataset:
    """One event per (segment: run, rule; perturbation) of the induced avalanches ``ds``."""
    from cascadesweep.analysis.definitions import merge_responses

    start = np.asarray(ds["start"].values, np.int64)
    perturbation = start - np.asarray(ds["since_perturbation"].values, np.int64)
    _, group = np.unique(np.stack([segment, perturbation]), axis=1, return_inverse=True)
    return merge_responses(ds, np.asarray(group).reshape(-1))


def _first_per_perturbation(ds: xr.Dataset, keep: np.ndarray, seg: _Segments) -> np.ndarray:
    """Among ``keep``, the earliest avalanche per (run, rule, perturbation).

    ``seg`` are segments over (at least) the run, rule and threshold coordinates.
    """
    idx = np.flatnonzero(keep)
    if idx.size == 0:
        return keep
    group = seg.per_avalanche(np.arange(seg.starts.shape[0], dtype=np.int64))[idx]
    start = np.asarray(ds["start"].values, dtype=np.int64)[idx]
    perturbation = start - np.asarray(ds["since_perturbation"].values, dtype=np.int64)[idx]
    same_group = group[1:] == group[:-1]
    if np.any(same_group & (start[1:] < start[:-1])):  # not in start order: sort first
        order = np.lexsort((start, perturbation, group))
    else:  # a perturbation's candidates are contiguous and in start order
        order = np.arange(idx.size)
    g, p = group[order], perturbation[order]
    first = np.ones(order.size, bool)
    first[1:] = (g[1:] != g[:-1]) | (p[1:] != p[:-1])
    out = np.zeros_like(keep)
    out[idx[order[first]]] = True
    return out


def windows_from_attrs(attrs: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The per-cell windows that :func:`select` recorded (empty for ``all``)."""
    raw = attrs.get("selection_windows")
    return list(json.loads(raw)) if isinstance(raw, str) else []
