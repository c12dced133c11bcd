"""`cascadesweep report`: every figure of a sweep and its summary (paper reproduction)."""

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
    OVERWRITE,
    SCALE,
    SCHEDULER,
    SETS,
    SWEEP_FILE,
    WINDOW,
    WORKERS,
)
from cascadesweep.messages import note


@app.command("report", cls=Command)
def paper_report(
    file: str = SWEEP_FILE,
    scale: str | None = SCALE,
    sets: list[str] = SETS,
    out: str = typer.Option(..., "--out", help="Folder for the figures and summary.md."),
    n_boot: int = N_BOOT,
    collapse_boot: int = COLLAPSE_BOOT,
    seed: int = BOOT_SEED,
    selection: list[Selection] = typer.Option(
        [],
        "--selection",
        help="Avalanche selections side by side (repeatable; default: the sweep file's).",
        case_sensitive=False,
    ),
    window: str | None = WINDOW,
    min_active: int | None = MIN_ACTIVE,
    merge_gap: int | None = MERGE_GAP,
    overwrite: bool = OVERWRITE,
    scheduler: str | None = SCHEDULER,
    workers: int | None = WORKERS,
) -> None:
    """Every figure of a sweep (PNG + PDF, paper panel labels) and a Markdown summary.

    The avalanche figures and tables come from per-run statistics, cached in the store as
    `aggregate` caches them: computed on the sweep's Dask cluster when it names a scheduler or
    batch system, or with --scheduler / --workers; else in this process, one run at a time.
    """
    from cascadesweep.analysis.finite_size import Bootstrap
    from cascadesweep.jobs.report import build_report
    from cascadesweep.preflight import check_output_location
    from cascadesweep.sweep.cluster import Compute
    from cascadesweep.sweep.config import load_sweep

    check_bootstraps(n_boot, collapse_boot)
    check_output_location(out, "--out", exists_ok=overwrite, allow_url=False)
    cfg = load_sweep(file, scale, sets=sets).with_overrides(
        window=window_value(window),
        scheduler=scheduler,
        workers=workers,
        min_active=min_active,
        merge_gap=merge_gap,
    )
    result = build_report(
        cfg,
        out,
        boot=Bootstrap(n_boot, collapse_boot, seed),
        echo=note,  # lines above the progress bars
        selections=[s.value for s in selection] or None,
        overwrite=overwrite,
        compute=Compute.from_options(scheduler, workers),
    )
    typer.echo(f"{out}/summary.md: {len(result.figures)} figure files")
