"""``submit --dry-run``: the runs a submit would compute, their cost, nothing written.

The plan is the one :func:`cascadesweep.sweep.runner.run_sweep` submits first:
:func:`cascadesweep.sweep.plan.plan_runs` over the store's complete runs, less
those already stored. A sweep with ``target_avalanches`` may add seeds once
these are in (up to ``max_seeds`` per (L, eta)); the dry run says so and
cannot list those, as they depend on the avalanches counted.

Cost: particle updates of a run = N (warm-up + recorded steps), N = rho L^2.
Time = updates at the rate of the store's most recently written runs (their
particle updates over their kernel seconds), spread over the workers; no
rate is invented for a store without runs.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from cascadesweep.storage.store import RunStore
from cascadesweep.sweep.config import SweepConfig
from cascadesweep.sweep.plan import RunSpec, plan_runs

__all__ = ["DryRun", "measured_rate", "plan_dry_run"]

#: Runs whose kernel rate makes "the last measured rate".
RATE_RUNS = 20


@dataclass
class DryRun:
    """What a submit would compute now: runs, particle updates, estimated seconds."""

    planned: int
    stored: int
    runs: list[RunSpec] = field(default_factory=list)
    rate: float | None = None  # particle updates per kernel second, None: never measured
    rate_runs: int = 0
    workers: int = 1
    target: bool = False

    @staticmethod
    def updates(spec: RunSpec) -> int:
        p = spec.params
        return int(p.n_particles) * int(p.warmup + p.steps)

    @property
    def total_updates(self) -> int:
        return sum(self.updates(s) for s in self.runs)

    def seconds(self, spec: RunSpec) -> float | None:
        return None if not self.rate else self.updates(spec) / self.rate

    def lines(self) -> list[str]:
        """The plan as text: one line per run, then the totals."""
        out = [
            f"{'run key':<24} {'variant':>16} {'L':>5} {'eta':>6} {'seed':>5} "
            f"{'particle updates':>17} {'est. time':>10}"
        ]
        for s in self.runs:
            sec = self.seconds(s)
            out.append(
                f"{s.key:<24} {s.params.variant.value:>16} {s.params.L:>5} "
                f"{s.params.eta:>6g} {s.seed:>5} {self.updates(s):>17.3g} "
                f"{_duration(sec) if sec is not None else '?':>10}"
            )
        total = self.total_updates
        out.append(
            f"dry run: {len(self.runs)} runs to compute ({self.stored} of {self.planned} planned "
            f"already stored), {total:.3g} particle updates"
        )
        if self.rate:
            wall = total / self.rate / max(1, min(self.workers, len(self.runs) or 1))
            out.append(
                f"estimated {_duration(total / self.rate)} of kernel time, about "
                f"{_duration(wall)} on {self.workers} worker{'s' * (self.workers > 1)}, at "
                f"{self.rate:.3g} particle updates/s (the last {self.rate_runs} runs stored), "
                "plus the cluster's start and Numba's compilation (tens of seconds)"
            )
        else:
            out.append(
                "no rate measured yet (the store holds no run): time unknown; a small sweep "
                "first measures it"
            )
        if self.target:
            out.append(
                "target_avalanches: more seeds may be added once these runs are in "
                "(up to grid.max_seeds per L and eta); a dry run cannot list those"
            )
        out.append("nothing was written; drop --dry-run to compute")
        return out


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.1f} h"


def measured_rate(
    markers: Mapping[str, Mapping[str, Any]], last: int = RATE_RUNS
) -> tuple[float | None, int]:
    """Particle updates per kernel second of the ``last`` runs written, and how many counted."""
    timed = []
    for marker in markers.values():
        summary = marker.get("summary", {})
        seconds = float(summary.get("kernel_seconds", 0.0) or 0.0)
        updates = float(summary.get("particle_updates", 0.0) or 0.0)
        if seconds > 0 and updates > 0:
            timed.append((str(marker.get("written_at", "")), updates, seconds))
    timed.sort()
    recent = timed[-last:]
    if not recent:
        return None, 0
    return sum(u for _, u, _ in recent) / sum(s for _, _, s in recent), len(recent)


def plan_dry_run(cfg: SweepConfig, workers: int | None = None) -> DryRun:
    """The runs ``submit`` would compute first, read-only (the store is not created)."""
    store = RunStore(cfg.store, cfg.store_options)
    markers = store.markers() if store.exists() else {}
    summaries = {k: m["summary"] for k, m in markers.items()}
    specs: Sequence[RunSpec] = plan_runs(cfg, summaries)
    rate, n = measured_rate(markers)
    return DryRun(
        planned=len(specs),
        stored=sum(1 for s in specs if s.key in summaries),
        runs=[s for s in specs if s.key not in summaries],
        rate=rate,
        rate_runs=n,
        workers=workers or cfg.cluster.workers,
        target=bool(cfg.grid.targets()),
    )
