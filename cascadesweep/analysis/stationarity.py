"""Is a run's recording a steady state? Block statistics and their drift.

A run's recording is cut into ``n_blocks`` equal blocks of frames. Per block
(:func:`block_statistics`):

* ``neighbours``: mean neighbours within R per particle (the catalogue's
  ``neighbours`` samples; NaN for runs stored before the probe existed, and
  for tracked data). A condensing flock's count grows;
* ``polarization``: mean of the polarization samples;
* per threshold rule: ``n`` avalanches starting in the block, and of those
  starting within ``early`` frames after a perturbation (the induced proxy,
  ``early = EARLY_FRACTION * perturb_every``, which covers the induced
  windows the data choose at every size: 15-72 frames of 250) their number
  ``n_early`` and summed ``duration`` and ``size``. Per perturbation period:
  ``rate = n / periods``, ``rate_early``; and ``duration_early`` /
  ``size_early`` means.

:func:`cascadesweep.drift.drift` fits a straight line to a quantity's block
values (one value per block, pooled over runs as a mean) and reports the
change from the first to the last block in standard errors. Blocks are long
(25 000 frames of a size-range run against decorrelation times of ~10^3), so
block values are close to independent and the residual scatter is an honest
error.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import xarray as xr

from cascadesweep.drift import Drift, drift

__all__ = [
    "BLOCK_QUANTITIES",
    "DEFAULT_BLOCKS",
    "EARLY_FRACTION",
    "block_statistics",
    "block_values",
    "cell_drifts",
    "drift_label",
    "drifting",
]

DEFAULT_BLOCKS = 10
EARLY_FRACTION = 0.3
#: Quantities of a block (per rule where the name ends in a rule suffix), in report order.
BLOCK_QUANTITIES = (
    "neighbours",
    "polarization",
    "rate",
    "rate_early",
    "duration_early",
    "size_early",
)


def block_statistics(ds: xr.Dataset, n_blocks: int = DEFAULT_BLOCKS) -> dict[str, Any]:
    """Block statistics of one run's catalogue (JSON-ready; see the module docstring).

    Block means with no sample are ``None`` (JSON has no NaN).
    Returns ``{"n_blocks", "frames", "early", "neighbours": [B], "polarization": [B],
    "periods": [B], "rules": {rule: {"n": [B], "n_early": [B], "duration_early": [B],
    "size_early": [B]}}}`` with sums (not means) for the avalanche columns, so that
    runs and blocks pool exactly.
    """
    if isinstance(n_blocks, bool) or not isinstance(n_blocks, int) or n_blocks < 2:
        raise ValueError(f"n_blocks must be an integer >= 2, got {n_blocks!r}")
    attrs = ds.attrs
    frames = int(attrs.get("steps", 0))
    if frames < n_blocks:
        raise ValueError(f"a recording of {frames} frames cannot be cut into {n_blocks} blocks")
    period = int(attrs.get("perturb_every", 0))
    edges = np.linspace(0, frames, n_blocks + 1).round().astype(np.int64)
    early = max(1, round(EARLY_FRACTION * period)) if period > 0 else 0

    def per_block(frame: np.ndarray, values: np.ndarray) -> list[float | None]:
        b = np.searchsorted(edges, frame, side="right") - 1
        out: list[float | None] = []
        for k in range(n_blocks):
            v = values[b == k]
            mean = float(v.mean()) if v.size else math.nan
            out.append(mean if math.isfinite(mean) else None)  # JSON has no NaN
        return out

    sample_frame = np.asarray(ds["sample_frame"].values) if "sample_frame" in ds else np.zeros(0)
    pol = np.asarray(ds["polarization"].values, np.float64)
    nbr = (
        np.asarray(ds["neighbours"].values, np.float64)
        if "neighbours" in ds
        else np.full(pol.shape, np.nan)
    )
    periods = [0] * n_blocks
    if period > 0:
        starts = np.arange(0, frames, period)
        counts = np.bincount(np.searchsorted(edges, starts, side="right") - 1, minlength=n_blocks)
        periods = [int(c) for c in counts[:n_blocks]]
    rule_col = np.asarray(ds["rule"].values).astype(str)
    start = np.asarray(ds["start"].values, np.int64)
    since = np.asarray(ds["since_perturbation"].values, np.int64)
    duration = np.asarray(ds["duration"].values, np.int64)
    size = np.asarray(ds["size"].values, np.int64)
    block = np.clip(np.searchsorted(edges, start, side="right") - 1, 0, n_blocks - 1)
    is_early = (since >= 0) & (since < early)
    rules: dict[str, dict[str, list[int]]] = {}
    for rule in (str(r) for r in np.asarray(ds["threshold_rule"].values)):
        mine = rule_col == rule
        sel = mine & is_early

        def sums(mask: np.ndarray, weights: np.ndarray | None = None) -> list[int]:
            w = None if weights is None else weights[mask]
            return [int(v) for v in np.bincount(block[mask], w, minlength=n_blocks)]

        rules[rule] = {
            "n": sums(mine),
            "n_early": sums(sel),
            "duration_early": sums(sel, duration.astype(np.float64)),
            "size_early": sums(sel, size.astype(np.float64)),
        }
    return {
        "n_blocks": n_blocks,
        "frames": frames,
        "early": early,
        "neighbours": per_block(sample_frame, nbr),
        "polarization": per_block(sample_frame, pol),
        "periods": periods,
        "rules": rules,
    }


def block_values(blocks: Sequence[Mapping[str, Any]], quantity: str, rule: str = "") -> np.ndarray:
    """One value per block of ``quantity``, pooled over runs (array of length B).

    ``neighbours`` and ``polarization``: the mean over runs. ``rate`` and
    ``rate_early``: avalanches (of ``rule``) per perturbation period, pooled;
    ``duration_early`` and ``size_early``: pooled means of the early avalanches.
    """
    if not blocks:
        return np.zeros(0)
    n = int(blocks[0]["n_blocks"])
    if any(int(b["n_blocks"]) != n for b in blocks):
        raise ValueError("runs with different block counts cannot be pooled")
    if quantity in ("neighbours", "polarization"):
        with np.errstate(invalid="ignore"):
            rows = [[math.nan if v is None else v for v in b[quantity]] for b in blocks]
            values = np.array(rows, np.float64)
            ok = np.isfinite(values)
            total = np.where(ok, values, 0.0).sum(axis=0)
            count = ok.sum(axis=0)
            return np.where(count > 0, total / np.maximum(count, 1), np.nan)
    per = [b["rules"][rule] for b in blocks]
    if quantity in ("rate", "rate_early"):
        num = np.sum([p["n" if quantity == "rate" else "n_early"] for p in per], axis=0)
        den = np.sum([b["periods"] for b in blocks], axis=0)
    elif quantity in ("duration_early", "size_early"):
        num = np.sum([p[quantity] for p in per], axis=0)
        den = np.sum([p["n_early"] for p in per], axis=0)
    else:
        raise ValueError(f"unknown block quantity {quantity!r}; one of {BLOCK_QUANTITIES}")
    num = np.asarray(num, np.float64)
    den = np.asarray(den, np.float64)
    return np.where(den > 0, num / np.maximum(den, 1.0), np.nan)


#: Short names of the quantities in one-line summaries (``status``).
SHORT_NAMES = {
    "neighbours": "nb",
    "polarization": "pol",
    "rate": "rate",
    "rate_early": "rate_e",
    "duration_early": "dur_e",
    "size_early": "size_e",
}


def cell_drifts(blocks: Sequence[Mapping[str, Any]], rule: str) -> dict[str, Drift]:
    """The drift of every block quantity of one cell (its runs' blocks pooled), for ``rule``."""
    return {q: drift(block_values(blocks, q, rule)) for q in BLOCK_QUANTITIES}


def drifting(drifts: Mapping[str, Drift]) -> list[str]:
    """The quantities that drift (:attr:`Drift.drifts`), in :data:`BLOCK_QUANTITIES` order."""
    return [q for q in BLOCK_QUANTITIES if q in drifts and drifts[q].drifts]


def drift_label(drifts: Mapping[str, Drift] | None) -> str:
    """One word for a table: ``-`` (no probe), ``steady``, or the worst drift (``nb+12σ``)."""
    if not drifts or all(not math.isfinite(d.delta) for d in drifts.values()):
        return "-"
    bad = drifting(drifts)
    if not bad:
        return "steady"
    worst = max(bad, key=lambda q: abs(drifts[q].z))
    z = drifts[worst].z
    return f"{SHORT_NAMES[worst]}{z:+.0f}σ"
