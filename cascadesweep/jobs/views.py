"""What the analysis jobs read of a sweep's config and of its run store, as ``Protocol``s.

The aggregation and report jobs (:mod:`cascadesweep.jobs.aggregate`,
:mod:`cascadesweep.jobs.aggregate_stats`, :mod:`cascadesweep.jobs.report`,
:mod:`cascadesweep.jobs.report_stats`) take these views instead of ``Any``:
:class:`~cascadesweep.sweep.config.SweepConfig` and
:class:`~cascadesweep.storage.store.RunStore` satisfy them (mypy checks it at every
call), and so does any other backend of the store that offers the same reads.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any, Protocol

if TYPE_CHECKING:
    import xarray as xr

    from cascadesweep.params import Variant

__all__ = ["GridView", "RunsView", "SweepView"]


class GridView(Protocol):
    """The grid axes the analysis keeps runs by."""

    @property
    def L(self) -> Sequence[int]: ...

    @property
    def eta(self) -> Sequence[float]: ...


class SweepView(Protocol):
    """The parts of a sweep config that the analysis of its runs reads."""

    @property
    def name(self) -> str: ...

    @property
    def store(self) -> str: ...

    @property
    def grid(self) -> GridView: ...

    @property
    def variants(self) -> list[Variant]: ...

    @property
    def multi_variant(self) -> bool: ...


class RunsView(Protocol):
    """The reads of a run store that the analysis jobs make (complete runs only)."""

    @property
    def url(self) -> str: ...

    @property
    def storage_options(self) -> Mapping[str, Any]: ...

    def summaries(self) -> dict[str, dict[str, Any]]:
        """Run key -> marker summary of every complete run."""
        ...

    def open_run(self, key: str) -> xr.Dataset:
        """One complete run's catalogue, its checksums checked."""
        ...

    def load_catalogue(self, keys: Iterable[str] | None = None) -> tuple[xr.Dataset, xr.Dataset]:
        """The concatenated avalanche table and the stacked per-run variables."""
        ...
