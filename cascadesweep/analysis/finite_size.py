"""Finite-size analysis of a sweep's cells: every exponent of an (eta, threshold rule) across L.

One path, on per-run statistics. The input of every cell is its runs'
:class:`~cascadesweep.analysis.run_stats.RunStats` (one per run and rule, all
the sums the fits resample), and the analysis is two pure steps:

1. :func:`plan_cells` groups the statistics into cells and says what each cell
   needs from its runs' full statistics (:attr:`CellPlan.queries`: counts at the
   collapse points, sums in the duration bins, chosen from the pooled compact
   statistics);
2. the caller answers the queries where the full statistics are (in this
   process with :func:`~cascadesweep.analysis.run_stats.answer_query`, or on the
   Dask workers: :mod:`cascadesweep.jobs.run_stats`), and :func:`finish_cells`
   makes the fits.

Per cell: the moment analysis of sizes (``D``, ``tau_s``) and durations (``z``,
``tau_t``), ``<s>(t) ~ t**m`` at the largest ``L``, the scaling relations as
z-scores, and the finite-size collapses of ``P_c(s)`` and ``P_c(t)``. One
bootstrap draw over runs (stratified by ``L``) is shared by the moment analyses
and ``<s>(t)`` so the z-scores are paired. Every exponent carries a statistical
and a systematic error (the spread of its sensitivity refits); the ``<s>(t)``
fit at the largest ``L`` counts the refit at the next largest ``L`` among its
refits.

The avalanche entries compute the statistics in process and go through the same
steps: :func:`aggregate_catalogue` for every (eta, rule) of a concatenated
catalogue, after the avalanche selection (:mod:`cascadesweep.analysis.selection`;
cells are found by their rule *label*, the catalogue's ``rule`` coordinate), and
:func:`analyse_cell` for one cell's avalanche arrays. Pure computation: reading
the store and writing the table are the aggregation job's
(:mod:`cascadesweep.jobs.aggregate`).

A fit that cannot be made becomes a :class:`~cascadesweep.analysis.problems.Problem`
(code ``fit_failed``) of the cell, never a silent number; the cell's
``status`` is the worst of its fits' statuses, each computed from the problems'
codes (:func:`cell_status`, :mod:`cascadesweep.analysis.verdicts`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import xarray as xr

from cascadesweep.analysis.cell_stats import StatsFits, ccdf_by_L, cell_queries
from cascadesweep.analysis.collapse import CollapseResult
from cascadesweep.analysis.definitions import AvalancheDefinition
from cascadesweep.analysis.distributions import bootstrap_weights
from cascadesweep.analysis.effective import effective_summary
from cascadesweep.analysis.moments import MomentScalingResult
from cascadesweep.analysis.problems import (
    Problem,
    ProblemCode,
    join_messages,
    problem_columns,
)
from cascadesweep.analysis.run_stats import (
    RunAnswer,
    RunQuery,
    RunStats,
    answer_query,
    samples_run_stats,
)
from cascadesweep.analysis.scaling import (
    AverageSizeResult,
    ScalingRelations,
    check_scaling_relations,
)
from cascadesweep.analysis.selection import parse_selection, select, windows_from_attrs
from cascadesweep.analysis.verdicts import (
    COLUMNS,
    FITS,
    FitStatus,
    cell_verdict,
    fit_statuses,
)
from cascadesweep.choices import Quantity, Selection
from cascadesweep.errors import CascadesweepError, InputError

__all__ = [
    "STATUS_FITS",
    "Bootstrap",
    "CellAnalysis",
    "CellPlan",
    "aggregate_catalogue",
    "analyse_cell",
    "analyse_run_stats",
    "cell_status",
    "finish_cells",
    "plan_cells",
    "plan_queries",
]

#: The fits whose problems decide a cell's status (see :mod:`cascadesweep.analysis.verdicts`).
STATUS_FITS = tuple(FITS)


def cell_status(problems: Sequence[Problem], fits: Mapping[str, FitStatus] | None = None) -> str:
    """A cell's verdict: the worst status of its fits (:mod:`cascadesweep.analysis.verdicts`).

    ``"failed: <problems>"`` when neither the size nor the duration moment
    analysis could be made (no exponent at all); else the worst of ``fits``
    (``ok < poor < unreliable < failed``), by default computed from the
    problems' codes and sources alone, as if every fit had been made.
    """
    failed = {p.source for p in problems if p.code == ProblemCode.FIT_FAILED}
    if {"sizes", "durations"} <= failed:
        return "failed: " + join_messages(problems)[:500]
    if fits is None:
        fits = fit_statuses(problems, dict.fromkeys(FITS, True))
    return cell_verdict(fits)


#: A collapse's extra starting point, ``(tau, exponent)`` from the moments.
Start = tuple[float, float] | None


@dataclass(frozen=True)
class Bootstrap:
    """The bootstraps of a cell's fits: one draw over runs shared by the moments and ``<s>(t)``.

    Attributes
    ----------
    n_boot
        Replicates of the moment analyses and ``<s>(t)`` (shared draws).
    collapse_boot
        Replicates of each collapse.
    seed
        Seed of every bootstrap.
    """

    n_boot: int = 200
    collapse_boot: int = 50
    seed: int = 0


@dataclass
class CellAnalysis:
    """Everything computed for one (eta, threshold rule) across system sizes."""

    eta: float
    rule: str
    threshold: float
    L: np.ndarray
    n_runs: int
    n_avalanches: int
    sizes: MomentScalingResult | None = None
    durations: MomentScalingResult | None = None
    average: AverageSizeResult | None = None
    relations: ScalingRelations | None = None
    collapse_size: CollapseResult | None = None
    collapse_duration: CollapseResult | None = None
    problems: list[Problem] = field(default_factory=list)
    status: str = "ok"
    #: the status of each fit (moments, <s>(t), collapse_size, collapse_duration)
    fits: dict[str, FitStatus] = field(default_factory=dict)
    #: the avalanches (``size``, ``duration``, ``L``, ``runs``), or from run statistics
    #: ``ccdf_size``/``ccdf_duration``: per L, ``(x, P_c(x))`` at the histograms' points
    data: dict[str, Any] = field(default_factory=dict, repr=False)
    variant: str = ""  # set in sweeps over several variants
    selection: str = Selection.ALL.value
    #: per L: the selection window and the estimated spontaneous fraction (induced, first)
    windows: list[dict[str, Any]] = field(default_factory=list)
    #: what counts as one avalanche (:mod:`cascadesweep.analysis.definitions`)
    definition: AvalancheDefinition = field(default_factory=AvalancheDefinition)

    @property
    def key(self) -> str:
        """The MLflow key of the cell's child run.

        ``[variant=<v>,]eta=<eta>,rule=<rule>,selection=<selection>[,min_active=<k>,
        merge_gap=<g>]`` (the definition only when it is not the kernel's k = 1, g = 0).
        """
        base = f"eta={self.eta:g},rule={self.rule},selection={self.selection}"
        base += self.definition.key_suffix()
        return f"variant={self.variant},{base}" if self.variant else base

    def row(self) -> dict[str, Any]:
        """One row of the exponents table (numbers, flags, problems)."""
        out: dict[str, Any] = {"variant": self.variant} if self.variant else {}
        out |= {
            "eta": self.eta,
            "rule": self.rule,
            "selection": self.selection,
            "min_active": self.definition.min_active,
            "merge_gap": self.definition.merge_gap,
            "threshold_rad": self.threshold,
            "L_values": " ".join(f"{x:g}" for x in self.L),
            "n_runs": self.n_runs,
            "n_avalanches": self.n_avalanches,
            "status": self.status,
        }
        out |= {COLUMNS[fit]: str(status) for fit, status in self.fits.items()}
        found = [w for w in self.windows if w.get("window") is not None]
        if self.windows:
            out["windows"] = " ".join(f"{w['L']:g}:{w.get('window') or '-'}" for w in self.windows)
        if found:
            out["spontaneous_fraction_max"] = max(w["spontaneous_fraction"] for w in found)
        if self.sizes is not None:
            out.update(self.sizes.summary(), **effective_summary(self.sizes))
        if self.durations is not None:
            out.update(self.durations.summary(), **effective_summary(self.durations))
        if self.average is not None:
            out.update(m=self.average.m, m_err=self.average.m_err, m_sys=self.average.m_sys)
        if self.relations is not None:
            out.update(self.relations.summary())
        if self.collapse_size is not None:
            out.update(self.collapse_size.summary("collapse_s_"))
        if self.collapse_duration is not None:
            out.update(self.collapse_duration.summary("collapse_t_"))
        out.update(problem_columns(self.problems))
        return out


def _fit_cell(fits: StatsFits, cell: CellAnalysis, run_L: np.ndarray, boot: Bootstrap) -> None:
    """Every fit of one cell from its runs' statistics, filled into ``cell``.

    ``run_L`` is the system size of each run (runs sorted by key).
    """
    Ls = np.unique(run_L)
    weights = bootstrap_weights(run_L, boot.n_boot, np.random.default_rng(boot.seed))

    def attempt(name: str, fn: Callable[[], Any]) -> Any:
        try:
            return fn()
        except CascadesweepError as exc:
            cell.problems.append(Problem.of(ProblemCode.FIT_FAILED, str(exc), source=name))
            return None

    cell.sizes = attempt("sizes", lambda: fits.moments(Quantity.SIZE, weights))
    cell.durations = attempt("durations", lambda: fits.moments(Quantity.DURATION, weights))
    cols = np.flatnonzero(run_L == Ls[-1])
    cell.average = attempt("<s>(t)", lambda: fits.average(Ls[-1], weights[:, cols]))
    if cell.average is not None and Ls.size >= 2:
        # finite size: <s>(t) at the next largest L is one of the refits behind m_sys
        try:
            alt = fits.average(Ls[-2], None)
        except CascadesweepError:
            alt = None
        if alt is not None:
            cell.average.sensitivity.append(
                {"change": "next_largest_L", "t_range": alt.t_range, "m": alt.m}
            )
            cell.average.m_sys = max(abs(d["m"] - cell.average.m) for d in cell.average.sensitivity)
    if cell.sizes is not None and cell.durations is not None and cell.average is not None:
        cell.relations = check_scaling_relations(
            cell.sizes, cell.durations, cell.average, paired=True
        )
    for res in (cell.sizes, cell.durations, cell.average):
        if res is not None:
            source = getattr(res, "quantity", "<s>(t)")
            cell.problems.extend(p.within(source) for p in res.problems)
    if Ls.size >= 2:
        for attr, quantity, mom in (
            ("collapse_size", Quantity.SIZE, cell.sizes),
            ("collapse_duration", Quantity.DURATION, cell.durations),
        ):
            start = None
            if mom is not None and np.isfinite(mom.tau) and np.isfinite(mom.slope):
                start = (mom.tau, mom.slope)

            def fit(q: Quantity = quantity, s0: Start = start) -> CollapseResult:
                return fits.collapse(q, s0, boot.collapse_boot, boot.seed)

            res = attempt(attr, fit)
            setattr(cell, attr, res)
            if res is not None:
                cell.problems.extend(p.within(attr) for p in res.problems)
    two = True if Ls.size >= 2 else None
    made = {
        "moments": cell.sizes is not None and cell.durations is not None,
        "<s>(t)": cell.average is not None,
        "collapse_size": two and cell.collapse_size is not None,
        "collapse_duration": two and cell.collapse_duration is not None,
    }
    cell.fits = fit_statuses(cell.problems, made)
    cell.status = cell_status(cell.problems, cell.fits)


@dataclass(frozen=True)
class CellPlan:
    """One cell's runs and what it asks of their full statistics (:func:`plan_cells`).

    ``stats`` are the cell's compact statistics with avalanches, sorted by run
    key; ``queries`` maps run key -> :class:`~cascadesweep.analysis.run_stats.RunQuery`;
    ``errors`` per quantity the error its collapse raises (too few samples or range).
    """

    eta: float
    rule: str
    stats: tuple[RunStats, ...]
    queries: Mapping[str, RunQuery]
    errors: Mapping[str, Exception]


def plan_cells(
    stats: Sequence[RunStats], rules: Sequence[str], eta_values: Sequence[float]
) -> list[CellPlan]:
    """The first step: every (eta, rule) cell's runs and the queries its fits need.

    Parameters
    ----------
    stats
        :class:`~cascadesweep.analysis.run_stats.RunStats` of the chosen runs
        (compact or full), one per run and rule.
    rules, eta_values
        The cells: every eta of ``eta_values`` (outer) and rule of ``rules``.
    """
    plans = []
    for eta in np.asarray(eta_values, np.float64):
        for rule in rules:
            mine = sorted(
                (st for st in stats if st.eta == float(eta) and st.rule == rule and st.n > 0),
                key=lambda st: st.key,
            )
            queries, errors = cell_queries(mine) if mine else ({}, {})
            plans.append(CellPlan(float(eta), rule, tuple(mine), queries, errors))
    return plans


def plan_queries(plans: Sequence[CellPlan]) -> dict[tuple[str, str], RunQuery]:
    """Every plan's queries, keyed by ``(run key, rule)``: what the caller answers."""
    return {(key, p.rule): q for p in plans for key, q in p.queries.items()}


def finish_cells(
    plans: Sequence[CellPlan],
    answers: Mapping[tuple[str, str], RunAnswer],
    *,
    variant: str | None = None,
    selection: Selection = Selection.ALL,
    windows: Sequence[Mapping[str, Any]] = (),
    boot: Bootstrap = Bootstrap(),
    definition: AvalancheDefinition | None = None,
) -> list[CellAnalysis]:
    """The second step: every planned cell's fits, from the answers to its queries.

    Parameters
    ----------
    plans
        :func:`plan_cells`.
    answers
        ``(run key, rule)`` -> the :class:`~cascadesweep.analysis.run_stats.RunAnswer`
        to that run's query (:func:`plan_queries`).
    variant
        Labels the cells (sweeps over several variants).
    selection, windows
        The selection, and the window records per cell (those of
        :func:`~cascadesweep.analysis.cell_stats.selection_windows`, or the
        catalogue's ``selection_windows``).
    boot
        The bootstraps' sizes and seed.
    definition
        The avalanche definition the statistics were computed under (labels the cells).
    """
    d = definition or AvalancheDefinition()
    cells = []
    for plan in plans:
        mine = list(plan.stats)
        cell = CellAnalysis(
            eta=plan.eta,
            rule=plan.rule,
            threshold=float(mine[0].threshold) if mine else float("nan"),
            L=np.unique([st.L for st in mine]),
            n_runs=len(mine),
            n_avalanches=int(sum(st.n for st in mine)),
        )
        if not mine:
            cell.status = "empty: no avalanches"
        else:
            mine_answers = {st.key: answers[(st.key, plan.rule)] for st in mine}
            fits = StatsFits(mine, mine_answers, plan.queries, dict(plan.errors))
            cell.data = {
                "ccdf_size": ccdf_by_L(mine, "size"),
                "ccdf_duration": ccdf_by_L(mine, "duration"),
            }
            _fit_cell(fits, cell, fits.run_L, boot)
        cell.variant = variant or ""
        cell.selection = selection.value
        cell.definition = d
        cell.windows = [
            dict(w) for w in windows if w.get("eta") == plan.eta and w.get("rule") == plan.rule
        ]
        cell.problems.extend(
            Problem.of(ProblemCode.NO_INDUCED_RESPONSE, str(w["problem"]), source="selection")
            for w in cell.windows
            if w.get("problem")
        )
        cells.append(cell)
    return cells


def analyse_run_stats(
    stats: Sequence[RunStats],
    rules: Sequence[str],
    eta_values: Sequence[float],
    *,
    variant: str | None = None,
    selection: Selection = Selection.ALL,
    windows: Sequence[Mapping[str, Any]] = (),
    boot: Bootstrap = Bootstrap(),
) -> list[CellAnalysis]:
    """Both steps in this process, from the runs' *full* statistics (the kernel's avalanches).

    The arguments are those of :func:`plan_cells` and :func:`finish_cells`.
    """
    full = {(st.key, st.rule): st for st in stats}
    plans = plan_cells(stats, rules, eta_values)
    answers = {k: answer_query(full[k], q) for k, q in plan_queries(plans).items()}
    return finish_cells(
        plans, answers, variant=variant, selection=selection, windows=windows, boot=boot
    )


def analyse_cell(
    size: np.ndarray,
    duration: np.ndarray,
    L: np.ndarray,
    runs: np.ndarray,
    *,
    eta: float = float("nan"),
    rule: str = "",
    threshold: float = float("nan"),
    n_boot: int = 200,
    collapse_boot: int = 50,
    seed: int = 0,
) -> CellAnalysis:
    """All finite-size analyses of one cell; failures become problems, never silent numbers.

    The runs' statistics are computed here and analysed as :func:`finish_cells` does.

    Parameters
    ----------
    size, duration, L, runs
        Per avalanche: size, duration, system size, run label.
    eta, rule, threshold
        Labels of the cell.
    n_boot
        Bootstrap replicates of the moment analyses and ``<s>(t)`` (shared draws).
    collapse_boot
        Bootstrap replicates of each collapse.
    seed
        Seed of every bootstrap.
    """
    size, duration = np.asarray(size), np.asarray(duration)
    Lf = np.asarray(L, dtype=np.float64)
    labels, idx = np.unique(np.asarray(runs), return_inverse=True)
    order = np.argsort(idx, kind="stable")
    width = len(str(labels.size))  # keys sort as the labels do
    stats = [
        samples_run_stats(
            size[grp],
            duration[grp],
            key=f"{i:0{width}d}",
            L=float(Lf[grp[0]]),
            eta=0.0,  # a placeholder: the cell is labelled below
            variant="",
            rule=rule,
            threshold=float(threshold),
            selection=Selection.ALL,
            window=None,
            definition=AvalancheDefinition(),
        )
        for i, grp in enumerate(np.split(order, np.flatnonzero(np.diff(idx[order])) + 1))
        if grp.size
    ]
    (cell,) = analyse_run_stats(stats, [rule], [0.0], boot=Bootstrap(n_boot, collapse_boot, seed))
    cell.eta, cell.threshold = float(eta), float(threshold)
    cell.data = {"size": size, "duration": duration, "L": np.asarray(L), "runs": runs}
    return cell


def _catalogue_stats(
    chosen: xr.Dataset, selection: Selection, windows: Sequence[Mapping[str, Any]]
) -> list[RunStats]:
    """The full statistics of every (run, rule) of a selected catalogue."""
    runs = np.asarray(chosen["run_key"].values).astype(str)
    rv = np.asarray(chosen["rule"].values).astype(str)
    if runs.size == 0:
        return []
    Lv = np.asarray(chosen["L"].values, dtype=np.float64)
    ev = np.asarray(chosen["eta"].values, dtype=np.float64)
    thr = np.asarray(chosen["threshold"].values, dtype=np.float64)
    size = np.asarray(chosen["size"].values)
    duration = np.asarray(chosen["duration"].values)
    variant = (
        np.asarray(chosen["variant"].values).astype(str)
        if "variant" in chosen.variables
        else np.full(runs.size, "")
    )
    _, run_idx = np.unique(runs, return_inverse=True)
    rule_ids, rule_idx = np.unique(rv, return_inverse=True)
    pair = run_idx.astype(np.int64) * rule_ids.size + rule_idx
    order = np.argsort(pair, kind="stable")
    out = []
    for grp in np.split(order, np.flatnonzero(np.diff(pair[order])) + 1):
        i = grp[0]
        out.append(
            samples_run_stats(
                size[grp],
                duration[grp],
                key=str(runs[i]),
                L=float(Lv[i]),
                eta=float(ev[i]),
                variant=str(variant[i]),
                rule=str(rv[i]),
                threshold=float(thr[i]),
                selection=selection,
                window=_window_of(windows, Lv[i], ev[i], str(rv[i])),
                definition=AvalancheDefinition(),
            )
        )
    return out


def _window_of(windows: Sequence[Mapping[str, Any]], L: float, eta: float, rule: str) -> int | None:
    for w in windows:
        if "L" not in w or (w["L"] == L and w.get("eta") == eta and w.get("rule") == rule):
            return None if w.get("window") is None else int(w["window"])
    return None


def aggregate_catalogue(
    avalanches: xr.Dataset,
    rules: Sequence[str],
    *,
    L_values: Sequence[float] | None = None,
    eta_values: Sequence[float] | None = None,
    variant: str | None = None,
    selection: Selection | str = Selection.ALL,
    window: int | str | None = None,
    boot: Bootstrap = Bootstrap(),
) -> list[CellAnalysis]:
    """Analyse every (eta, rule) of a concatenated catalogue across its system sizes.

    The avalanches are selected on the pooled catalogue, reduced to each run's
    statistics here, and analysed as the per-run statistics of a store are
    (:func:`plan_cells`, :func:`finish_cells`).

    Parameters
    ----------
    avalanches
        A concatenated catalogue with per-avalanche ``size``, ``duration``,
        ``rule``, ``threshold``, ``L``, ``eta``, ``run_key`` (and for the
        induced selections ``since_perturbation``, ``start``, ``perturb_every``).
    rules
        The rule labels to analyse (``c2.5``, ``abs0.35``).
    L_values, eta_values
        Keep only these sizes / noises (default: all present).
    variant
        Keep only runs of this model variant (per-avalanche ``variant``), and
        label the cells with it (default: every run, unlabelled).
    selection, window
        Which avalanches count (:func:`cascadesweep.analysis.selection.select`);
        the automatic window is chosen per (variant, L, eta, rule).
    boot
        The bootstraps' sizes and seed (:func:`finish_cells`).
    """
    missing = [
        n
        for n in ("size", "duration", "rule", "threshold", "L", "eta", "run_key")
        if n not in avalanches.variables
    ]
    if missing:
        raise InputError(f"catalogue lacks per-avalanche variables {missing}")
    if not rules:
        raise InputError("no threshold rules to aggregate")
    sel_kind = parse_selection(selection)
    keep = np.ones(avalanches.sizes["avalanche"], bool)
    if L_values is not None:
        keep &= np.isin(
            np.asarray(avalanches["L"].values, np.float64), np.asarray(L_values, np.float64)
        )
    if eta_values is not None:
        keep &= np.isin(
            np.asarray(avalanches["eta"].values, np.float64), np.asarray(eta_values, np.float64)
        )
    keep &= np.isin(np.asarray(avalanches["rule"].values).astype(str), list(rules))
    if variant is not None:
        if "variant" not in avalanches.variables:
            raise InputError("catalogue lacks the per-avalanche 'variant' to select runs by")
        keep &= np.asarray(avalanches["variant"].values).astype(str) == variant
    chosen = avalanches.isel(avalanche=np.flatnonzero(keep)) if not keep.all() else avalanches
    if sel_kind is not Selection.ALL and chosen.sizes["avalanche"]:
        chosen = select(chosen, sel_kind, window, strict=False)
    windows = windows_from_attrs(chosen.attrs)
    ev = np.asarray(chosen["eta"].values, dtype=np.float64)
    etas = np.unique(ev) if eta_values is None else np.asarray(eta_values, np.float64)
    stats = _catalogue_stats(chosen, sel_kind, windows)
    return analyse_run_stats(
        stats,
        rules,
        [float(e) for e in etas],
        variant=variant,
        selection=sel_kind,
        windows=windows,
        boot=boot,
    )
