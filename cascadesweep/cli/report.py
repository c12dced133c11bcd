"""`cascadesweep report`: every figure of a sweep and its summary (paper reproduction)."""

from __future__ import annotations

import typer

from cascadesweep.cli._app import app
from cascadesweep.cli._base import Command, window_value
from cascadesweep.cli._options import (
    MERGE_GAP,
    MIN_ACTIVE,
    OVERWRITE,
    SCALE,
    SCHEDULER,
    SETS,
    WINDOW,
    WORKERS,
)
from cascadesweep.messages import note
from cascadesweep.params import Selection


@app.command("report", cls=Command)
def paper_report(
    file: str = typer.Argument(..., help="Sweep file (YAML)."),
    scale: str | None = SCALE,
    sets: list[str] = SETS,
    out: str = typer.Option(..., "--out", help="Folder for the figures and summary.md."),
    n_boot: int = typer.Option(200, "--n-boot", help="Bootstrap replicates of the moments."),
    collapse_boot: int = typer.Option(
        50, "--collapse-boot", help="Bootstrap replicates of each collapse."
    ),
    seed: int = typer.Option(0, "--seed", help="Seed of the bootstraps."),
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
    from cascadesweep.errors import InputError
    from cascadesweep.jobs.report import build_report
    from cascadesweep.preflight import check_output_location
    from cascadesweep.sweep.config import load_sweep

    if n_boot < 2 or collapse_boot < 0:
        raise InputError(
            f"need --n-boot >= 2 and --collapse-boot >= 0, got {n_boot}, {collapse_boot}"
        )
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
        n_boot=n_boot,
        collapse_boot=collapse_boot,
        seed=seed,
        echo=note,  # lines above the progress bars
        selections=[s.value for s in selection] or None,
        overwrite=overwrite,
        cluster=True if scheduler is not None or workers is not None else None,
    )
    typer.echo(f"{out}/summary.md: {len(result.figures)} figure files")
