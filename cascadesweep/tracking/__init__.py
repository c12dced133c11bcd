"""Tracking in MLflow: the only package that imports ``mlflow``.

:mod:`~cascadesweep.tracking.client` holds the general helpers (a bounded client,
batches, child runs upserted by tag) that the sweep service and the jobs share;
:mod:`~cascadesweep.tracking.outage` how a client lives through a server outage.
What a sweep records there is :mod:`cascadesweep.sweep.tracking`.
"""
