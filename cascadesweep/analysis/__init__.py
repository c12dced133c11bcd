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

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the names below, imported on first use (PEP 562)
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
        run_sums,
    )
    from cascadesweep.analysis.effective import EffectiveExponents, effective_exponents
    from cascadesweep.analysis.finite_size import (
        CellAnalysis,
        aggregate_catalogue,
        analyse_cell,
        cell_status,
    )
    from cascadesweep.analysis.moments import (
        MomentScalingResult,
        fit_moment_scaling,
        moment_analysis,
    )
    from cascadesweep.analysis.problems import Problem, ProblemCode, Severity
    from cascadesweep.analysis.scaling import (
        AverageSizeResult,
        ScalingRelations,
        check_scaling_relations,
        fit_average_size,
    )

#: Where each public name lives: the package imports a module when one of its names is first
#: used, so that importing one analysis module (a Dask worker reading a run's summary) does not
#: import SciPy's interpolation and every fit. ``moments`` (the function) is not among them:
#: the name is the submodule :mod:`cascadesweep.analysis.moments`, which Python binds here once
#: it is imported; the function is ``cascadesweep.analysis.distributions.moments``.
_LAZY = {
    "AvalancheDefinition": "cascadesweep.analysis.definitions",
    "AverageSizeResult": "cascadesweep.analysis.scaling",
    "CellAnalysis": "cascadesweep.analysis.finite_size",
    "CollapseResult": "cascadesweep.analysis.collapse",
    "EffectiveExponents": "cascadesweep.analysis.effective",
    "LogBinnedDensity": "cascadesweep.analysis.distributions",
    "MomentScalingResult": "cascadesweep.analysis.moments",
    "Problem": "cascadesweep.analysis.problems",
    "ProblemCode": "cascadesweep.analysis.problems",
    "ScalingRelations": "cascadesweep.analysis.scaling",
    "Severity": "cascadesweep.analysis.problems",
    "aggregate_catalogue": "cascadesweep.analysis.finite_size",
    "analyse_cell": "cascadesweep.analysis.finite_size",
    "bootstrap_moments": "cascadesweep.analysis.distributions",
    "bootstrap_weights": "cascadesweep.analysis.distributions",
    "catalogue_arrays": "cascadesweep.analysis.distributions",
    "ccdf": "cascadesweep.analysis.distributions",
    "ccdf_at": "cascadesweep.analysis.distributions",
    "cell_status": "cascadesweep.analysis.finite_size",
    "check_scaling_relations": "cascadesweep.analysis.scaling",
    "collapse_ccdfs": "cascadesweep.analysis.collapse",
    "effective_exponents": "cascadesweep.analysis.effective",
    "fit_average_size": "cascadesweep.analysis.scaling",
    "fit_moment_scaling": "cascadesweep.analysis.moments",
    "log_binned_density": "cascadesweep.analysis.distributions",
    "make_definition": "cascadesweep.analysis.definitions",
    "moment_analysis": "cascadesweep.analysis.moments",
    "redefine_avalanches": "cascadesweep.analysis.definitions",
    "run_sums": "cascadesweep.analysis.distributions",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_LAZY])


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
    "redefine_avalanches",
    "run_sums",
]
