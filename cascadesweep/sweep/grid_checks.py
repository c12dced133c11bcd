"""The checks of a sweep's grid beyond its schema: the run count, and every (L, eta) as a run.

:func:`cascadesweep.sweep.config.load_sweep` runs them after the schema, and
reports their problems with the schema's, all at once.
"""

from __future__ import annotations

from typing import Any, Protocol

from pydantic import ValidationError

from cascadesweep.sweep.document import format_errors

__all__ = ["GridView", "check_grid_points", "check_run_count"]


class GridView(Protocol):
    """What the checks read of a :class:`~cascadesweep.sweep.config.SweepConfig`."""

    grid: Any
    max_runs: int

    @property
    def planned_runs_bound(self) -> int: ...

    @property
    def variants(self) -> list[Any]: ...

    @property
    def multi_variant(self) -> bool: ...

    def simulation_params(self, L: int, eta: float, seed: int) -> Any: ...


def check_run_count(cfg: GridView) -> str | None:
    """The problem of a grid that plans more than ``max_runs`` runs (O(1): no expansion)."""
    n = cfg.planned_runs_bound
    if n <= cfg.max_runs:
        return None
    g = cfg.grid
    seeds = g.seeds if isinstance(g.seeds, int) else len(g.seeds)
    parts = [f"{len(cfg.variants)} variants"] if cfg.multi_variant else []
    parts += [f"{len(g.L)} L", f"{len(g.eta)} eta", f"{seeds} seeds"]
    return (
        f"grid: {n} runs planned ({' x '.join(parts)}) exceeds max_runs={cfg.max_runs}; "
        "raise max_runs in the file or pass --force if that many runs are meant"
    )


def check_grid_points(cfg: GridView) -> list[str]:
    """Validate every (L, eta) as SimulationParams; report each distinct problem once."""
    problems: list[str] = []
    seen: set[str] = set()
    for i, L in enumerate(cfg.grid.L):
        for j, eta in enumerate(cfg.grid.eta):
            try:
                cfg.simulation_params(L, eta, 0)
            except ValidationError as exc:
                for line in format_errors(exc):
                    field, _, msg = line.partition(": ")
                    if field == "sweep":
                        field = "parameters"
                    text = f"grid (L={L} at grid.L.{i}, eta={eta} at grid.eta.{j}): {field}: {msg}"
                    if text not in seen:
                        seen.add(text)
                        problems.append(text)
    return problems
