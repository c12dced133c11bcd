"""Grid -> :class:`RunSpec` list with content-addressed run keys.

One run is one simulation at (L, eta, seed); it records avalanches for every
threshold rule of the sweep at once (all thresholds come from one
simulation). A *cell* of the sweep is (L, eta, threshold rule): status
tables and MLflow child runs are per cell, and a cell's runs are the runs of
its (L, eta) *group*.

The run key is the first 24 hex digits of the SHA-256 of the canonical JSON
of :meth:`SimulationParams.canonical` (every parameter that changes the
result, thresholds, seed, the catalogue schema version and the kernels'
results version); it never depends on the sweep's name or file.

With ``target_avalanches``, a cell's count is that of the sweep's avalanche
selection (``analysis.selection``), read from the histograms of
``since_perturbation`` in the stored runs' summaries; with ``window: auto``
the window is chosen from the cell's pooled histogram by the rule of
:mod:`cascadesweep.analysis.selection`.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cascadesweep.analysis.selection import SelectionError, choose_window, selected_count
from cascadesweep.analysis.stationarity import cell_drifts
from cascadesweep.choices import Selection
from cascadesweep.drift import Drift
from cascadesweep.params import SimulationParams
from cascadesweep.sweep.config import SweepConfig

KEY_LENGTH = 24


def run_key(params: SimulationParams) -> str:
    """Content-addressed key of a run: hash of the canonical parameter JSON."""
    text = json.dumps(params.canonical(), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:KEY_LENGTH]


def group_id(L: int, eta: float, variant: str | None = None) -> str:
    """Identifier of an (L, eta) group, e.g. ``L=8,eta=0.1``.

    Sweeps over several variants prefix it: ``variant=fixed_leader,L=8,eta=0.1``.
    """
    base = f"L={L},eta={eta:g}"
    return f"variant={variant},{base}" if variant else base


def cell_id(L: int, eta: float, rule: str, variant: str | None = None) -> str:
    """Identifier of a cell (L, eta, threshold rule), e.g. ``L=8,eta=0.1,rule=c2.5``."""
    return f"{group_id(L, eta, variant)},rule={rule}"


def short_run_name(
    *,
    eta: float,
    rule: str,
    L: int | None = None,
    selection: str | None = None,
    variant: str | None = None,
) -> str:
    """A run name short enough to read in the runs table: ``η0.2 c2.5 induced``, ``L16 η0.2 c2.5``.

    The variant leads only in sweeps over several variants; the run's tags and
    params keep the full identity (``cascadesweep.key``).
    """
    parts = [variant] if variant else []
    parts += [f"L{L}"] if L is not None else []
    parts += [f"η{eta:g}", rule]
    parts += [selection] if selection else []
    return " ".join(parts)


@dataclass(frozen=True)
class RunSpec:
    """One run to compute.

    Attributes
    ----------
    key
        Content-addressed run key (names the Zarr group ``runs/<key>``).
    params
        Its :class:`SimulationParams`.
    cell
        ``{"L", "eta", "variant", "seed", "group", "rules"}``; ``rules`` maps each
        threshold rule's label (``c2.5``, ``abs0.6``) to its value in radians.
    """

    key: str
    params: SimulationParams
    cell: dict[str, Any] = field(hash=False, compare=False)

    @property
    def seed(self) -> int:
        return self.params.seed

    @property
    def group(self) -> str:
        return str(self.cell["group"])


def _variant_label(cfg: SweepConfig, variant: str | None) -> str | None:
    """The variant in ids: only for sweeps over several variants."""
    if not cfg.multi_variant:
        return None
    return str(variant if variant is not None else cfg.variants[0].value)


def make_spec(
    cfg: SweepConfig, L: int, eta: float, seed: int, variant: str | None = None
) -> RunSpec:
    """The RunSpec of one (variant, L, eta, seed) of a sweep (default: its first variant)."""
    params = cfg.simulation_params(L, eta, seed, variant)
    cell = {
        "L": L,
        "eta": eta,
        "variant": params.variant.value,
        "seed": seed,
        "group": group_id(L, eta, _variant_label(cfg, params.variant.value)),
        "rules": {r.label: r.value(eta) for r in cfg.grid.thresholds},
    }
    return RunSpec(key=run_key(params), params=params, cell=cell)


def rule_counts(summary: Mapping[str, Any]) -> dict[str, tuple[int, int]]:
    """(avalanches, dropped) per rule label from a stored run's summary."""
    return {
        str(label): (int(n), int(d))
        for label, n, d in zip(
            summary.get("rules", []), summary["n_avalanches"], summary["dropped"], strict=True
        )
    }


def cell_windows(cfg: SweepConfig, summaries: Iterable[Mapping[str, Any]]) -> dict[str, int | None]:
    """The selection window of each rule of one (L, eta) group, from its stored runs.

    ``None`` for a rule whose pooled histogram shows no induced response yet
    (or with no runs). For ``selection: all`` every window is ``None``.
    """
    rules = [r.label for r in cfg.grid.thresholds]
    sel = cfg.analysis.selection
    if sel is Selection.ALL:
        return dict.fromkeys(rules)
    if isinstance(cfg.analysis.window, int):
        return dict.fromkeys(rules, cfg.analysis.window)
    pooled: dict[str, np.ndarray] = {}
    for summary in summaries:
        for label, hist in zip(
            summary.get("rules", []), summary.get("since_hist", []), strict=True
        ):
            h = np.asarray(hist, np.int64)
            if label in pooled and pooled[label].shape == h.shape:
                pooled[label] = pooled[label] + h
            elif h.size:
                pooled[label] = h
    out: dict[str, int | None] = {}
    for label in rules:
        try:
            out[label] = choose_window(pooled[label]).window if label in pooled else None
        except SelectionError:
            out[label] = None
    return out


def selected_counts(
    cfg: SweepConfig,
    summaries: Sequence[Mapping[str, Any]],
    windows: Mapping[str, int | None] | None = None,
) -> dict[str, int]:
    """Selected avalanches per rule label over the given runs of one (L, eta) group.

    ``windows``: the group's :func:`cell_windows`, when the caller has them already.
    """
    if windows is None:
        windows = cell_windows(cfg, summaries)
    sel = cfg.analysis.selection
    totals = {r.label: 0 for r in cfg.grid.thresholds}
    for summary in summaries:
        rules = list(summary.get("rules", []))
        for label in totals:
            if label not in rules:
                continue
            i = rules.index(label)
            if sel is Selection.ALL:
                totals[label] += int(summary["n_avalanches"][i])
                continue
            window = windows[label]
            if window is None:
                continue
            totals[label] += selected_count(
                np.asarray(summary["since_hist"][i]),
                np.asarray(summary["first_hist"][i]),
                int(summary["n_avalanches"][i]),
                sel,
                window,
            )
    return totals


def _without_response(
    cfg: SweepConfig, summaries: Sequence[Mapping[str, Any]], windows: Mapping[str, int | None]
) -> set[str]:
    """Rules whose runs hold avalanches but no induced response to select from.

    Under ``induced`` or ``first`` with ``window: auto``, a rule whose pooled
    histogram of start times shows no response to the perturbations (the
    background drowns it, e.g. 2.5 pi eta at eta = 0.3 and L = 220) selects none
    however many seeds run: more seeds are not planned for it (its target stays
    unmet and ``status`` shows its window as ``-``). A rule without any
    avalanche yet still gets more seeds (the first batch may just be short).
    """
    if cfg.analysis.selection is Selection.ALL or isinstance(cfg.analysis.window, int):
        return set()
    found: dict[str, int] = {}
    for summary in summaries:
        for i, label in enumerate(summary.get("rules", [])):
            found[label] = found.get(label, 0) + int(summary["n_avalanches"][i])
    return {label for label, w in windows.items() if w is None and found.get(label, 0) > 0}


def _seed_sequence(initial: Sequence[int]) -> Iterable[int]:
    yield from initial
    nxt = max(initial) + 1
    while True:
        yield nxt
        nxt += 1


def plan_group_seeds(
    cfg: SweepConfig, L: int, eta: float, completed: Mapping[int, Mapping[str, Any]]
) -> list[int]:
    """Seeds to run at (L, eta).

    Without ``target_avalanches`` these are the grid's seeds. With it, enough
    further seeds (continuing after the largest listed seed) are planned for
    every targeted threshold rule of the group to reach its target of
    selected avalanches (:func:`selected_counts`), estimated from the
    ``completed`` runs (seed -> summary); with no run done yet the grid's
    seeds are the first batch. At most ``max_seeds`` (or the listed seeds,
    if more).
    """
    initial = cfg.grid.seed_list
    targets = cfg.grid.targets()
    if not targets:
        return list(initial)
    done = dict(completed)
    n_done = len(done)
    planned = len(initial)
    if n_done:
        runs = list(done.values())
        windows = cell_windows(cfg, runs)
        totals = selected_counts(cfg, runs, windows)
        unreachable = _without_response(cfg, runs, windows)
        need = 0
        for label, target in targets.items():
            have = totals[label]
            if have < target and label not in unreachable:
                per_run = have / n_done
                more = math.ceil((target - have) / per_run) if per_run > 0 else n_done
                need = max(need, more)
        planned = max(planned, n_done + need)
    cap = max(cfg.grid.max_seeds, len(initial))
    planned = min(planned, cap)
    seeds = sorted(done)
    for s in _seed_sequence(initial):
        if len(seeds) >= planned:
            break
        if s not in done:
            seeds.append(s)
    return seeds


def plan_runs(
    cfg: SweepConfig, summaries: Mapping[str, Mapping[str, Any]] | None = None
) -> list[RunSpec]:
    """Expand a sweep into RunSpecs, grouped by (L, eta), seeds ascending.

    Parameters
    ----------
    cfg
        The validated sweep.
    summaries
        Stored runs (key -> summary, :meth:`RunStore.summaries`); only used to
        size cells that have a ``target_avalanches``.
    """
    specs: list[RunSpec] = []
    for variant in cfg.variants:
        for L in cfg.grid.L:
            for eta in cfg.grid.eta:
                specs.extend(plan_group(cfg, L, eta, summaries, variant.value))
    return specs


def plan_group(
    cfg: SweepConfig,
    L: int,
    eta: float,
    summaries: Mapping[str, Mapping[str, Any]] | None = None,
    variant: str | None = None,
) -> list[RunSpec]:
    """The RunSpecs of one (variant, L, eta) group (see :func:`plan_group_seeds`)."""
    summaries = summaries or {}
    completed: dict[int, Mapping[str, Any]] = {}
    if cfg.grid.targets():
        # A stored run counts only if its key is this sweep's key for that seed.
        for seed in _stored_seeds(cfg, L, eta, summaries, variant):
            completed[seed] = summaries[make_spec(cfg, L, eta, seed, variant).key]
    return [
        make_spec(cfg, L, eta, seed, variant) for seed in plan_group_seeds(cfg, L, eta, completed)
    ]


def _stored_seeds(
    cfg: SweepConfig,
    L: int,
    eta: float,
    summaries: Mapping[str, Mapping[str, Any]],
    variant: str | None = None,
) -> list[int]:
    candidates = sorted(
        {
            int(s["seed"])
            for s in summaries.values()
            if int(s.get("L", -1)) == L and math.isclose(float(s.get("eta", -1.0)), eta)
        }
    )
    return [seed for seed in candidates if make_spec(cfg, L, eta, seed, variant).key in summaries]


@dataclass
class CellStatus:
    """Progress of one cell (L, eta, threshold rule)."""

    L: int
    eta: float
    rule: str
    threshold: float
    runs_planned: int
    runs_done: int = 0
    avalanches: int = 0
    selected: int = 0
    selection: str = "all"
    window: int | None = None
    dropped: int = 0
    kernel_seconds: float = 0.0
    particle_updates: float = 0.0
    keys_done: list[str] = field(default_factory=list)
    variant: str | None = None  # set in sweeps over several variants
    #: stationarity (analysis.stationarity.cell_drifts) over the runs with a probe; empty: none
    drifts: dict[str, Drift] = field(default_factory=dict)

    @property
    def cell_id(self) -> str:
        return cell_id(self.L, self.eta, self.rule, self.variant)

    @property
    def complete(self) -> bool:
        return self.runs_done >= self.runs_planned

    @property
    def updates_per_second(self) -> float:
        """Kernel throughput: particle updates per kernel second."""
        return self.particle_updates / self.kernel_seconds if self.kernel_seconds > 0 else 0.0


def summarize_cells(
    cfg: SweepConfig, specs: Sequence[RunSpec], summaries: Mapping[str, Mapping[str, Any]]
) -> list[CellStatus]:
    """Per cell: runs done/planned, avalanches (all and selected), dropped, kernel time."""
    cells: dict[tuple[str | None, int, float, str], CellStatus] = {}
    groups: dict[tuple[str | None, int, float], list[Mapping[str, Any]]] = {}
    for spec in specs:
        L, eta = spec.cell["L"], spec.cell["eta"]
        variant = _variant_label(cfg, spec.cell["variant"])
        for rule in cfg.grid.thresholds:
            k = (variant, L, eta, rule.label)
            if k not in cells:
                cells[k] = CellStatus(
                    L,
                    eta,
                    rule.label,
                    rule.value(eta),
                    runs_planned=0,
                    variant=variant,
                    selection=cfg.analysis.selection.value,
                )
            cells[k].runs_planned += 1
        summary = summaries.get(spec.key)
        if summary is None:
            continue
        groups.setdefault((variant, L, eta), []).append(summary)
        counts = rule_counts(summary)
        for rule in cfg.grid.thresholds:
            c = cells[(variant, L, eta, rule.label)]
            n, d = counts.get(rule.label, (0, 0))
            c.runs_done += 1
            c.avalanches += n
            c.dropped += d
            c.kernel_seconds += float(summary.get("kernel_seconds", 0.0))
            c.particle_updates += float(summary.get("particle_updates", 0.0))
            c.keys_done.append(spec.key)
    for (variant, L, eta), done in groups.items():
        blocks = [s["blocks"] for s in done if "blocks" in s]
        if blocks and len({int(b["n_blocks"]) for b in blocks}) == 1:
            for rule in cfg.grid.thresholds:
                cells[(variant, L, eta, rule.label)].drifts = cell_drifts(blocks, rule.label)
        windows = cell_windows(cfg, done)
        for label, n in selected_counts(cfg, done, windows).items():
            cells[(variant, L, eta, label)].selected = n
            cells[(variant, L, eta, label)].window = windows[label]
    return list(cells.values())


def foreign_runs_report(summaries: Mapping[str, Any], planned: set[str]) -> list[str]:
    """Lines saying how many stored runs a sweep does not plan, and which were other kernels'."""
    from cascadesweep.kernels import RESULTS_VERSION
    from cascadesweep.params import SCHEMA_VERSION

    def versions_of(s: Mapping[str, Any]) -> tuple[int, int]:
        return int(s.get("schema_version", 1)), int(s.get("results_version", 0))

    other = [s for k, s in summaries.items() if k not in planned]
    if not other:
        return []
    lines = [f"other runs in the store (not planned by this file): {len(other)}"]
    current = (SCHEMA_VERSION, RESULTS_VERSION)
    for schema, results in sorted({versions_of(s) for s in other} - {current}):
        n = sum(1 for s in other if versions_of(s) == (schema, results))
        lines.append(
            f"  {n} written under schema {schema}, results version {results} (this "
            f"cascadesweep: schema {SCHEMA_VERSION}, results {RESULTS_VERSION}); never merged "
            "into this sweep"
        )
    return lines
