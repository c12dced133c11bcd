"""Scaling analysis of avalanche catalogues: distributions, moments, collapses, relations.

Pure computation on arrays and datasets: no store, no files, no MLflow. The
public API of the scaling analysis is re-exported here; the tracked-data
analysis is :mod:`cascadesweep.analysis.tracks` (with
:mod:`~cascadesweep.analysis.trajectories`, :mod:`~cascadesweep.analysis.nullmodel`
and :mod:`~cascadesweep.analysis.leadership`), synthetic catalogues with known
exponents :mod:`cascadesweep.analysis.synthetic`, what counts as one avalanche
:mod:`cascadesweep.analysis.definitions` (``select(..., "response")`` in
:mod:`~cascadesweep.analysis.selection`). Fits report their diagnostics
as :class:`~cascadesweep.analysis.problems.Problem` codes. Jobs that read stores
and write results are in :mod:`cascadesweep.jobs`, figures in :mod:`cascadesweep.plots`.
"""

from __future__ import annotations

from cascadesweep.analysis.collapse import CollapseResult, collapse_ccdfs
from cascadesweep.analysis.definitions import (
    AvalancheDefinition,
    make_definition,
    redefine_avalanches,
)
from cascadesweep.analysis.distributions import (
    LogBinnedDensity,
    bootstrap_moments,
    bootstrap_weights,
    catalogue_arrays,
    ccdf,
    ccdf_at,
    log_binned_density,
    moments,
    run_sums,
)
from cascadesweep.analysis.effective import EffectiveExponents, effective_exponents
from cascadesweep.analysis.finite_size import (
    CellAnalysis,
    aggregate_catalogue,
    analyse_cell,
    cell_status,
)
from cascadesweep.analysis.moments import MomentScalingResult, fit_moment_scaling, moment_analysis
from cascadesweep.analysis.problems import Problem, ProblemCode, Severity
from cascadesweep.analysis.scaling import (
    AverageSizeResult,
    ScalingRelations,
    check_scaling_relations,
    fit_average_size,
)

__all__ = [
    "AvalancheDefinition",
    "AverageSizeResult",
    "CellAnalysis",
    "CollapseResult",
    "EffectiveExponents",
    "LogBinnedDensity",
    "MomentScalingResult",
    "Problem",
    "ProblemCode",
    "ScalingRelations",
    "Severity",
    "aggregate_catalogue",
    "analyse_cell",
    "bootstrap_moments",
    "bootstrap_weights",
    "catalogue_arrays",
    "ccdf",
    "ccdf_at",
    "cell_status",
    "check_scaling_relations",
    "collapse_ccdfs",
    "effective_exponents",
    "fit_average_size",
    "fit_moment_scaling",
    "log_binned_density",
    "make_definition",
    "moment_analysis",
    "moments",
    "redefine_avalanches",
    "run_sums",
]
