"""The sweep service: sweep files -> runs on Dask -> a run store -> MLflow.

Modules: :mod:`~cascadesweep.sweep.config` (sweep files), :mod:`~cascadesweep.sweep.plan`
(RunSpecs and run keys), :mod:`~cascadesweep.sweep.cluster` (Dask clients),
:mod:`~cascadesweep.sweep.runner` (submit, resume), :mod:`~cascadesweep.sweep.stored`
(stored runs checked against their data) and :mod:`~cascadesweep.sweep.tracking` (the
MLflow writer). The run store itself is :mod:`cascadesweep.storage`.
"""
