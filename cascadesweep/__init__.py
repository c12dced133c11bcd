"""cascadesweep: behavioural cascades (avalanches) in collective motion.

Numba kernels for the Vicsek model with a perturbed global leader, Dask sweeps
into a Zarr catalogue store, scaling analysis and MLflow tracking, and the same
avalanche analysis on tracked trajectories. No import-time side effects.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("cascadesweep")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0"

__all__ = ["__version__"]
