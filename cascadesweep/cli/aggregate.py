"""`cascadesweep aggregate`: the exponents of a sweep (scaling analysis)."""

from __future__ import annotations

import typer

from cascadesweep.choices import Selection
from cascadesweep.cli._app import app
from cascadesweep.cli._base import Command, check_bootstraps, window_value
from cascadesweep.cli._options import (
    BOOT_SEED,
    COLLAPSE_BOOT,
    MERGE_GAP,
    MIN_ACTIVE,
    N_BOOT,
    SCALE,
    SCHEDULER,
    SELECTION,
    SETS,
    SWEEP_FILE,
    WINDOW,
    WORKERS,
)
from cascadesweep.messages import note


@app.command("aggregate", cls=Command)
def scaling_aggregate(
    file: str = SWEEP_FILE,
    scale: str | None = SCALE,
    sets: list[str] = SETS,
    n_boot: int = N_BOOT,
    collapse_boot: int = COLLAPSE_BOOT,
    seed: int = BOOT_SEED,
    tracking_uri: str | None = typer.Option(None, "--tracking-uri", help="MLflow tracking URI."),
    no_track: bool = typer.Option(False, "--no-track", help="Do not write to MLflow."),
    selection: Selection | None = SELECTION,
    window: str | None = WINDOW,
    min_active: int | None = MIN_ACTIVE,
    merge_gap: int | None = MERGE_GAP,
    scheduler: str | None = SCHEDULER,
    workers: int | None = WORKERS,
    catalogue: bool = typer.Option(
        False, "--catalogue", help="Load every avalanche here (not per-run statistics)."
    ),
) -> None:
    """Exponents per (eta, threshold rule) across L from a sweep's complete runs: table + MLflow.

    Each cell's line gives the status of its four fits (ok, poor, unreliable, failed) and its
    verdict, the worst of them (docs/verdicts.md).

    Per-run statistics are computed on the sweep's Dask cluster when it names a scheduler or
    batch system, or with --scheduler / --workers; else in this process, one run at a time.
    """
    from cascadesweep.analysis.finite_size import Bootstrap
    from cascadesweep.jobs.aggregate import run_aggregate
    from cascadesweep.sweep.cluster import Compute
    from cascadesweep.sweep.config import load_sweep

    check_bootstraps(n_boot, collapse_boot)
    cfg = load_sweep(file, scale, sets=sets).with_overrides(
        tracking_uri=tracking_uri,
        track=False if no_track else None,
        selection=selection,
        window=window_value(window),
        min_active=min_active,
        merge_gap=merge_gap,
        scheduler=scheduler,
        workers=workers,
    )
    report = run_aggregate(
        cfg,
        boot=Bootstrap(n_boot, collapse_boot, seed),
        echo=note,  # lines above the progress bars
        method="catalogue" if catalogue else "stats",
        compute=Compute.from_options(scheduler, workers),
    )
    for line in report.lines():
        typer.echo(line)
    typer.echo(f"{report.n_runs} runs; table {report.csv_path}; tracked: {report.tracked}")
