"""The report's stationarity section: does each cell's recording drift?

Per (eta, L) group of runs: the block statistics of the runs
(:mod:`cascadesweep.analysis.stationarity`), from their summaries, or computed
from their catalogues for runs stored before the probe (those have no
``neighbours``: the density column reads n/a). Per cell: the change from the
first to the last block of every quantity in standard errors; cells whose
recording drifts carry the problem code ``drifting_state``, and so does every
finite-size cell (eta, rule) that fits a drifting size. A figure shows the
neighbours (the polarization where no run has the probe) and the early
avalanche rate against time, one line per size.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from typing import Any

import numpy as np

from cascadesweep.analysis.problems import ProblemCode
from cascadesweep.analysis.stationarity import (
    DEFAULT_BLOCKS,
    block_statistics,
    cell_drifts,
    drifting,
)
from cascadesweep.drift import REL_DRIFT, Z_DRIFT, Drift
from cascadesweep.jobs.views import RunsView
from cascadesweep.plots.stationarity import stationarity_figure

__all__ = ["run_blocks", "stationarity_section"]

_COLUMNS = ("neighbours", "polarization", "rate_early", "duration_early", "size_early")


def run_blocks(
    store: RunsView,
    summaries: Mapping[str, Mapping[str, Any]],
    keys: Iterable[str],
    say: Callable[[str], None] = lambda _m: None,
) -> dict[str, dict[str, Any]]:
    """Key -> block statistics: the summary's, else computed from the run's catalogue."""
    keys = list(keys)
    out: dict[str, dict[str, Any]] = {}
    for k in keys:
        stored = summaries[k].get("blocks")
        if stored is not None and stored.get("n_blocks") == DEFAULT_BLOCKS:
            out[k] = stored
    missing = [k for k in keys if k not in out]
    if missing:
        say(f"stationarity: {len(missing)} runs stored before the probe, blocks from catalogues")
    for k in missing:
        out[k] = block_statistics(store.open_run(k), DEFAULT_BLOCKS)
    return out


def _cell(d: Drift) -> str:
    if not np.isfinite(d.delta):
        return "n/a"
    mark = " **drift**" if d.drifts else ""
    return f"{d.mean:.3g}, {d.relative:+.1%} ({d.z:+.1f}σ){mark}"


def stationarity_section(
    store: RunsView,
    summaries: Mapping[str, Mapping[str, Any]],
    keys: Iterable[str],
    rules: Iterable[str],
    save: Callable[[Any, str], str],
    lines: list[str],
    say: Callable[[str], None] = lambda _m: None,
) -> dict[str, Any]:
    """Append the section to ``lines``; return its numbers (per group and rule)."""
    keys = sorted(keys)
    blocks = run_blocks(store, summaries, keys, say)
    groups: dict[tuple[float, int], list[str]] = {}
    for k in keys:
        s = summaries[k]
        if int(s.get("n_perturbations", 0)) > 0:
            groups.setdefault((float(s["eta"]), int(s["L"])), []).append(k)
    if not groups:
        return {}
    rules = list(rules)
    lines += [
        "## Stationarity",
        "",
        f"Each run's recording cut into {DEFAULT_BLOCKS} blocks; per cell the block values "
        "pooled over its runs, a straight line fitted, and the change from the first to the "
        "last block given as the mean, the relative change and its size in standard errors "
        f"(residual scatter of the blocks). A quantity drifts when |z| > {Z_DRIFT:g} and the "
        f"change exceeds {REL_DRIFT:.0%}. Early avalanches start within "
        "0.3 perturbation periods of a perturbation (the induced proxy).",
        "",
    ]
    numbers: dict[str, Any] = {}
    flagged: dict[tuple[float, str], list[int]] = {}
    header = "| eta | L | rule | runs | " + " | ".join(_COLUMNS) + " |"
    lines += [header, "|" + "---|" * (4 + len(_COLUMNS))]
    for (eta, L), mine in sorted(groups.items()):
        for rule in rules:
            if any(rule not in blocks[k]["rules"] for k in mine):
                continue  # a rule of other runs in the store
            drifts = cell_drifts([blocks[k] for k in mine], rule)
            bad = drifting(drifts)
            if bad:
                flagged.setdefault((eta, rule), []).append(L)
            numbers[f"eta={eta:g},L={L},{rule}"] = {
                q: {"mean": d.mean, "delta": d.delta, "err": d.err, "z": d.z}
                for q, d in drifts.items()
            } | {"drifting": bad, "runs": len(mine)}
            cells = " | ".join(_cell(drifts[q]) for q in _COLUMNS)
            lines.append(f"| {eta:g} | {L} | {rule} | {len(mine)} | {cells} |")
    lines.append("")
    if flagged:
        lines.append(f"Problem `{ProblemCode.DRIFTING_STATE}`: the exponents of these cells fit")
        lines.append("sizes whose recording drifts (a time average over a transient):")
        lines.append("")
        for (eta, rule), sizes in sorted(flagged.items()):
            lines.append(f"- eta = {eta:g}, {rule}: L = {', '.join(map(str, sorted(sizes)))}")
    else:
        lines.append("No cell drifts: every recording is a steady state by this test.")
    lines.append("")
    name = save(stationarity_figure(groups, blocks, rules[0]), "stationarity")
    lines += [f"![stationarity]({name})", ""]
    numbers["flagged"] = {f"eta={e:g},{r}": s for (e, r), s in flagged.items()}
    return numbers
