"""The sweep service: sweep files -> runs on Dask -> a Zarr store -> MLflow.

Modules: :mod:`~cascadesweep.sweep.config` (sweep files), :mod:`~cascadesweep.sweep.plan`
(RunSpecs and run keys), :mod:`~cascadesweep.sweep.store` (the run store),
:mod:`~cascadesweep.sweep.cluster` (Dask clients), :mod:`~cascadesweep.sweep.runner`
(submit, resume) and :mod:`~cascadesweep.sweep.tracking` (the MLflow writer).
"""

from cascadesweep.sweep.config import SweepConfig, load_sweep
from cascadesweep.sweep.plan import RunSpec, plan_runs, run_key
from cascadesweep.sweep.store import RunStore

__all__ = ["RunSpec", "RunStore", "SweepConfig", "load_sweep", "plan_runs", "run_key"]
