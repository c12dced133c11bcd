"""Finite-size analysis of one sweep cell: every exponent of an (eta, threshold rule) across L.

:func:`analyse_cell` takes the avalanches of one cell (sizes, durations, system
sizes, run labels) and runs the moment analysis of sizes (``D``, ``tau_s``) and
durations (``z``, ``tau_t``), ``<s>(t) ~ t**m`` at the largest ``L``, the
scaling relations as z-scores, and the finite-size collapses of ``P_c(s)`` and
``P_c(t)``. One bootstrap draw over runs (stratified by ``L``) is shared by the
moment analyses and ``<s>(t)`` so the z-scores are paired. Every exponent
carries a statistical and a systematic error (the spread of its sensitivity
refits); the ``<s>(t)`` fit at the largest ``L`` counts the refit at the
next largest ``L`` among its refits.
:func:`aggregate_catalogue` does it for every (eta, rule) of a concatenated
catalogue, after the avalanche selection (:mod:`cascadesweep.analysis.selection`):
cells are found by their rule *label* (the catalogue's ``rule`` coordinate).
Pure computation: reading the store and writing the table are the aggregation
job's (:mod:`cascadesweep.jobs.aggregate`).

A fit that cannot be made becomes a :class:`~cascadesweep.analysis.problems.Problem`
(code ``fit_failed``) of the cell, never a silent number; the cell's
``status`` is the worst of its fits' statuses, each computed from the problems'
codes (:func:`cell_status`, :mod:`cascadesweep.analysis.verdicts`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import xarray as xr

from cascadesweep.analysis.collapse import CollapseResult, collapse_ccdfs
from cascadesweep.analysis.definitions import AvalancheDefinition
from cascadesweep.analysis.distributions import bootstrap_weights
from cascadesweep.analysis.effective import effective_summary
from cascadesweep.analysis.moments import MomentScalingResult, fit_moment_scaling
from cascadesweep.analysis.problems import (
    Problem,
    ProblemCode,
    join_codes,
    join_messages,
)
from cascadesweep.analysis.scaling import (
    AverageSizeResult,
    ScalingRelations,
    check_scaling_relations,
    fit_average_size,
)
from cascadesweep.analysis.selection import parse_selection, select, windows_from_attrs
from cascadesweep.analysis.verdicts import (
    COLUMNS,
    FITS,
    FitStatus,
    cell_verdict,
    fit_statuses,
)
from cascadesweep.errors import CascadesweepError, InputError
from cascadesweep.params import Selection

__all__ = [
    "STATUS_FITS",
    "CellAnalysis",
    "CellFits",
    "aggregate_catalogue",
    "analyse_cell",
    "analyse_cell_with",
    "cell_status",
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
        out["problems"] = join_messages(self.problems)
        out["problem_codes"] = join_codes(self.problems)
        return out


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
    size = np.asarray(size)
    Ls = np.unique(np.asarray(L, dtype=np.float64))
    labels, first = np.unique(np.asarray(runs), return_index=True)
    cell = CellAnalysis(
        eta=float(eta),
        rule=rule,
        threshold=float(threshold),
        L=Ls,
        n_runs=int(labels.size),
        n_avalanches=int(size.size),
        data={"size": size, "duration": np.asarray(duration), "L": np.asarray(L), "runs": runs},
    )
    if size.size == 0:
        cell.status = "empty: no avalanches"
        return cell
    run_L = np.asarray(L, dtype=np.float64)[first]
    fits = _AvalancheFits(size, np.asarray(duration), np.asarray(L, dtype=np.float64), runs)
    return analyse_cell_with(
        fits, cell, run_L, n_boot=n_boot, collapse_boot=collapse_boot, seed=seed
    )


class CellFits(Protocol):
    """The fits :func:`analyse_cell_with` orchestrates, from avalanches or from run statistics.

    Runs are the sorted run labels of the cell; ``weights`` are bootstrap
    weights over them.
    """

    def moments(self, quantity: str, weights: np.ndarray) -> MomentScalingResult:
        """The moment analysis of ``"size"`` or ``"duration"``."""

    def average(self, L: float, weights: np.ndarray | None) -> AverageSizeResult:
        """``<s>(t)`` at one system size (``weights`` over its runs; None: no bootstrap)."""

    def collapse(
        self, quantity: str, start: tuple[float, float] | None, n_boot: int, seed: int
    ) -> CollapseResult:
        """The finite-size collapse of ``P_c`` of ``"size"`` or ``"duration"``."""


@dataclass
class _AvalancheFits:
    size: np.ndarray
    duration: np.ndarray
    L: np.ndarray
    runs: np.ndarray

    def moments(self, quantity: str, weights: np.ndarray) -> MomentScalingResult:
        values = self.size if quantity == "size" else self.duration
        return fit_moment_scaling(values, self.L, self.runs, weights=weights, quantity=quantity)

    def average(self, L: float, weights: np.ndarray | None) -> AverageSizeResult:
        at = self.L == L
        if weights is None:
            return fit_average_size(
                self.size[at], self.duration[at], None, n_boot=2, sensitivity=False
            )
        return fit_average_size(
            self.size[at], self.duration[at], np.asarray(self.runs)[at], weights=weights
        )

    def collapse(
        self, quantity: str, start: tuple[float, float] | None, n_boot: int, seed: int
    ) -> CollapseResult:
        values = self.size if quantity == "size" else self.duration
        Ls = np.unique(self.L)
        by_L = [self.L == x for x in Ls]
        r = np.asarray(self.runs)
        return collapse_ccdfs(
            [values[m] for m in by_L],
            Ls,
            [r[m] for m in by_L],
            convention="size",
            start=start,
            n_boot=n_boot,
            seed=seed,
        )


def analyse_cell_with(
    fits: CellFits,
    cell: CellAnalysis,
    run_L: np.ndarray,
    *,
    n_boot: int = 200,
    collapse_boot: int = 50,
    seed: int = 0,
) -> CellAnalysis:
    """The analyses of :func:`analyse_cell`, from any :class:`CellFits` of the cell's runs.

    ``run_L`` is the system size of each run (sorted run labels); ``cell`` is
    filled in and returned.
    """
    Ls = np.unique(run_L)
    weights = bootstrap_weights(run_L, n_boot, np.random.default_rng(seed))

    def attempt(name: str, fn: Callable[[], Any]) -> Any:
        try:
            return fn()
        except CascadesweepError as exc:
            cell.problems.append(Problem.of(ProblemCode.FIT_FAILED, str(exc), source=name))
            return None

    cell.sizes = attempt("sizes", lambda: fits.moments("size", weights))
    cell.durations = attempt("durations", lambda: fits.moments("duration", weights))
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
            ("collapse_size", "size", cell.sizes),
            ("collapse_duration", "duration", cell.durations),
        ):
            start = None
            if mom is not None and np.isfinite(mom.tau) and np.isfinite(mom.slope):
                start = (mom.tau, mom.slope)

            def fit(q: str = quantity, s0: tuple[float, float] | None = start) -> CollapseResult:
                return fits.collapse(q, s0, collapse_boot, seed)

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
    return cell


def aggregate_catalogue(
    avalanches: xr.Dataset,
    rules: Sequence[str],
    *,
    L_values: Sequence[float] | None = None,
    eta_values: Sequence[float] | None = None,
    variant: str | None = None,
    selection: Selection | str = Selection.ALL,
    window: int | str | None = None,
    n_boot: int = 200,
    collapse_boot: int = 50,
    seed: int = 0,
) -> list[CellAnalysis]:
    """Analyse every (eta, rule) of a concatenated catalogue across its system sizes.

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
    n_boot, collapse_boot, seed
        See :func:`analyse_cell`.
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
    Lv = np.asarray(chosen["L"].values, dtype=np.float64)
    ev = np.asarray(chosen["eta"].values, dtype=np.float64)
    rv = np.asarray(chosen["rule"].values).astype(str)
    thr = np.asarray(chosen["threshold"].values, dtype=np.float64)
    etas = np.unique(ev) if eta_values is None else np.asarray(eta_values, np.float64)
    size = np.asarray(chosen["size"].values)
    duration = np.asarray(chosen["duration"].values)
    runs = np.asarray(chosen["run_key"].values).astype(str)
    cells = []
    for eta in etas:
        for label in rules:
            sel = (ev == float(eta)) & (rv == label)
            th = float(thr[sel][0]) if sel.any() else float("nan")
            cell = analyse_cell(
                size[sel],
                duration[sel],
                Lv[sel],
                runs[sel],
                eta=float(eta),
                rule=label,
                threshold=th,
                n_boot=n_boot,
                collapse_boot=collapse_boot,
                seed=seed,
            )
            cell.variant = variant or ""
            cell.selection = sel_kind.value
            cell.windows = [
                w for w in windows if w.get("eta") == float(eta) and w.get("rule") == label
            ]
            cell.problems.extend(
                Problem.of(ProblemCode.NO_INDUCED_RESPONSE, str(w["problem"]), source="selection")
                for w in cell.windows
                if w.get("problem")
            )
            cells.append(cell)
    return cells
