"""Jobs: work over a store or a recording that writes results.

Each job loads its input (a sweep's store, a tracked recording), computes
through :mod:`cascadesweep.analysis`, draws through :mod:`cascadesweep.plots`,
writes every file through :mod:`cascadesweep.jobs.output` (all or nothing) and
logs through :mod:`cascadesweep.tracking.client` (a sweep's job also through
:mod:`cascadesweep.sweep.tracking`, the sweep's experiment and parent run):

* :mod:`~cascadesweep.jobs.aggregate`: ``cascadesweep aggregate``, the exponents table;
* :mod:`~cascadesweep.jobs.report`: ``cascadesweep report``, every figure and a summary;
* :mod:`~cascadesweep.jobs.tracks`: ``cascadesweep tracks analyse``.

Modules are imported on demand (``from cascadesweep.jobs.aggregate import ...``).
"""
