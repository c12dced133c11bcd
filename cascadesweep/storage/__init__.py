"""The run store: one Zarr v3 group per run, written atomically, behind one class.

:class:`~cascadesweep.storage.store.RunStore` is the interface; two backends do the
file system work (:mod:`~cascadesweep.storage.local`: a directory, renames and
exclusive leases; :mod:`~cascadesweep.storage.remote`: any fsspec URL, the marker
as the commit), on what they share (:mod:`~cascadesweep.storage.backend`: the
layout's names, the marker, its reading). :mod:`~cascadesweep.storage.run_meta`
holds what a marker and a group's metadata may say, :mod:`~cascadesweep.storage.files`
digests and durable writes, :mod:`~cascadesweep.storage.lease` the claims on runs.

Storage never imports analysis, jobs or the CLI: a run's summary arrives ready
(:func:`cascadesweep.summary.run_summary`).
"""
