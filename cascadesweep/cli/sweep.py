"""The sweep service's commands: validate, submit, status, export, import, sync, ui."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import typer

from cascadesweep.choices import Selection
from cascadesweep.cli._app import app
from cascadesweep.cli._base import Command, window_value
from cascadesweep.cli._options import (
    FORCE,
    MERGE_GAP,
    MIN_ACTIVE,
    OVERWRITE,
    SCALE,
    SCHEDULER,
    SELECTION,
    SETS,
    SWEEP_FILE,
    TRACKING_URI,
    WINDOW,
    WORKERS,
)
from cascadesweep.credentials import redact
from cascadesweep.messages import name_some

if TYPE_CHECKING:
    from cascadesweep.storage.store import RunStore
    from cascadesweep.sweep.config import SweepConfig
    from cascadesweep.sweep.plan import CellStatus, RunSpec


@app.command("validate", cls=Command)
def sweep_validate(
    file: str = SWEEP_FILE,
    scale: str | None = SCALE,
    sets: list[str] = SETS,
    scheduler: str | None = SCHEDULER,
    workers: int | None = WORKERS,
    tracking_uri: str | None = TRACKING_URI,
    force: bool = FORCE,
) -> None:
    """Check a sweep file and what `submit` will need; every problem at once (writes nothing)."""
    from cascadesweep.sweep.plan import plan_runs

    cfg = _submission(file, scale, sets, scheduler, workers, tracking_uri, force)
    specs = plan_runs(cfg)
    typer.echo(
        f"{file}: valid sweep {cfg.name!r}: "
        + (f"{len(cfg.variants)} variants x " if cfg.multi_variant else "")
        + f"{len(cfg.grid.L)} L x {len(cfg.grid.eta)} eta x "
        f"{len(cfg.grid.thresholds)} thresholds, {len(specs)} runs planned "
        f"({cfg.model.steps} recorded steps each); store {redact(cfg.store)}; "
        f"tracking {redact(cfg.tracking_uri)}"
    )


def _submission(
    file: str,
    scale: str | None,
    sets: list[str],
    scheduler: str | None,
    workers: int | None,
    tracking_uri: str | None,
    force: bool,
    track: bool | None = None,
) -> SweepConfig:
    """The sweep file with the command's options, checked ready to submit; its warnings shown."""
    from cascadesweep.sweep.runner import load_submission

    cfg = load_submission(
        file,
        scale,
        sets=sets,
        scheduler=scheduler,
        workers=workers,
        tracking_uri=tracking_uri,
        track=track,
        force=force,
    )
    for note in cfg.warnings():
        typer.secho(f"warning: {note}", err=True, fg=typer.colors.YELLOW)
    return cfg


@app.command("submit", cls=Command)
def sweep_submit(
    file: str = SWEEP_FILE,
    scale: str | None = SCALE,
    sets: list[str] = SETS,
    scheduler: str | None = SCHEDULER,
    workers: int | None = WORKERS,
    tracking_uri: str | None = TRACKING_URI,
    no_track: bool = typer.Option(False, "--no-track", help="Do not write to MLflow."),
    no_progress: bool = typer.Option(False, "--no-progress", help="No progress bar."),
    verify: bool = typer.Option(
        False, "--verify", help="Check stored runs' checksums; recompute corrupted ones."
    ),
    force: bool = FORCE,
    dry_run: bool = typer.Option(
        False,
        "--dry-run",
        help="List the runs a submit would compute, with their particle updates and time at "
        "the store's last measured rate; compute and write nothing.",
    ),
) -> None:
    """Run every missing run of a sweep on Dask, store it, track it in MLflow."""
    from cascadesweep.sweep import runner

    cfg = _submission(
        file,
        scale,
        sets,
        scheduler,
        workers,
        tracking_uri,
        force,
        track=False if no_track else None,
    )
    if dry_run:
        from cascadesweep.sweep.dry_run import plan_dry_run

        for line in plan_dry_run(cfg).lines():
            typer.echo(line)
        return
    hint = f"run `cascadesweep sync {file}` once MLflow is reachable"
    try:
        report = runner.submit_sweep(cfg, progress=not no_progress, verify=verify)
    except runner.SweepInterrupted as exc:
        typer.secho(str(exc), err=True, fg=typer.colors.YELLOW)
        if exc.report.tracking_error:
            typer.secho(f"tracking gave up; {hint}", err=True, fg=typer.colors.YELLOW)
        raise typer.Exit(128 + exc.report.signum) from None  # 130 for Ctrl-C, 143 for SIGTERM
    typer.echo(
        f"sweep {cfg.name}: {report.stored}/{report.planned} runs stored "
        f"({len(report.computed)} computed now), {report.avalanches} avalanches, "
        f"{runner.process_seconds():.1f} s"
    )
    if report.tracking_error:
        error = report.tracking_error.splitlines()[0][:300]
        typer.secho(f"tracking was not updated ({error}); {hint}", err=True, fg=typer.colors.YELLOW)


@app.command("status", cls=Command)
def sweep_status(
    file: str = SWEEP_FILE,
    scale: str | None = SCALE,
    sets: list[str] = SETS,
    verify: bool = typer.Option(
        False, "--verify", help="Also check every run's checksums and the statistics cache."
    ),
    selection: Selection | None = SELECTION,
    window: str | None = WINDOW,
    min_active: int | None = MIN_ACTIVE,
    merge_gap: int | None = MERGE_GAP,
    force: bool = FORCE,
) -> None:
    """Per cell (L, eta, threshold rule such as c2.5 = 2.5 pi eta): runs and avalanches so far."""
    from cascadesweep.storage.store import RunStore
    from cascadesweep.sweep.config import load_sweep
    from cascadesweep.sweep.plan import plan_runs, summarize_cells

    cfg = load_sweep(file, scale, force=force, sets=sets).with_overrides(
        selection=selection,
        window=window_value(window),
        min_active=min_active,
        merge_gap=merge_gap,
    )
    store = RunStore(cfg.store, cfg.store_options)
    summaries = store.summaries() if store.exists() else {}
    specs = plan_runs(cfg, summaries)
    cells = summarize_cells(cfg, specs, summaries)
    _echo_status_table(cfg, cells)
    done = sum(1 for s in specs if s.key in summaries)
    typer.echo(f"runs: {done}/{len(specs)} complete")
    _echo_status_notes(file, store, cells, specs, summaries)
    if verify and _echo_verification(store, specs, summaries):
        raise typer.Exit(1)


def _echo_status_table(cfg: SweepConfig, cells: list[CellStatus]) -> None:
    """The status table: one line per cell, with the selection, drift and targets."""
    from cascadesweep.analysis.stationarity import drift_label

    targets = cfg.grid.targets()
    sel = cfg.analysis.selection.value
    typer.echo(f"sweep {cfg.name}  store {redact(cfg.store)}  selection {sel}")
    if not cfg.analysis.definition.is_default:
        d = cfg.analysis.definition
        typer.echo(
            f"avalanches: min_active {d.min_active}, merge_gap {d.merge_gap} (counts below are "
            "the kernel's avalanches, min_active 1, merge_gap 0: an upper bound)"
        )
    header = f"{'L':>6} {'eta':>8} {'rule':>10} {'phi_th':>8} {'runs':>11} {'avalanches':>12}"
    if sel != "all":
        header += f" {sel:>10} {'window':>7}"
    if cfg.multi_variant:
        header = f"{'variant':>18} " + header
    header += f" {'drift':>9}"
    typer.echo(header + ("  target" if targets else ""))
    for c in cells:
        line = (
            f"{c.L:>6} {c.eta:>8g} {c.rule:>10} {c.threshold:>8.4f} "
            f"{f'{c.runs_done}/{c.runs_planned}':>11} {c.avalanches:>12}"
        )
        if sel != "all":
            window = "-" if c.window is None else str(c.window)
            line += f" {c.selected:>10} {window:>7}"
        if cfg.multi_variant:
            line = f"{c.variant or '':>18} " + line
        line += f" {drift_label(c.drifts):>9}"
        if c.rule in targets:
            target = targets[c.rule]
            line += f"  {min(c.selected, target) * 100 // target:>3}% of {target}"
        typer.echo(line)


def _echo_status_notes(
    file: str,
    store: RunStore,
    cells: list[CellStatus],
    specs: list[RunSpec],
    summaries: dict[str, dict[str, Any]],
) -> None:
    """What the table does not say: drifting cells, an empty store, foreign and torn runs."""
    from cascadesweep.analysis.problems import ProblemCode
    from cascadesweep.analysis.stationarity import DEFAULT_BLOCKS, drifting
    from cascadesweep.drift import REL_DRIFT, Z_DRIFT
    from cascadesweep.sweep.plan import foreign_runs_report

    drifted = [c for c in cells if drifting(c.drifts)]
    if drifted:
        typer.echo(
            f"{ProblemCode.DRIFTING_STATE}: {len(drifted)} cells drift over their recording "
            f"(first to last of {DEFAULT_BLOCKS} blocks, |z| > {Z_DRIFT:g} and > {REL_DRIFT:.0%}"
            f"): {name_some([c.cell_id for c in drifted])}; their exponents average a transient"
        )
    if any(not c.drifts for c in cells if c.runs_done):
        typer.echo("drift '-': runs stored before the stationarity probe (or without leader)")
    if not summaries:
        typer.echo(
            f"nothing stored yet: `cascadesweep submit {file}` computes the planned runs "
            "(add --dry-run to list them and their cost first)"
        )
    for line in foreign_runs_report(summaries, {s.key for s in specs}):
        typer.echo(line)
    torn = store.torn_keys() if store.exists() else set()
    if torn:
        typer.echo(f"torn groups (ignored, recomputed on submit): {len(torn)}")


def _echo_verification(
    store: RunStore, specs: list[RunSpec], summaries: dict[str, dict[str, Any]]
) -> bool:
    """Check the planned stored runs and the statistics cache (``--verify``); True if bad."""
    from cascadesweep.sweep.stats_cache import StatsCache
    from cascadesweep.sweep.stored import verify_run_summary

    bad = sorted(
        k for k in (s.key for s in specs if s.key in summaries) if not verify_run_summary(store, k)
    )
    typer.echo(f"checksums: {len(bad)} corrupted" + (": " + name_some(bad) if bad else ""))
    stale = StatsCache(store).check() if store.exists() else []
    typer.echo(
        f"statistics cache: {len(stale)} entries do not match their digests"
        + (
            f" (runs {name_some(sorted({k for k, _ in stale}))}; the next aggregate "
            "recomputes them)"
            if stale
            else ""
        )
    )
    return bool(bad or stale)


@app.command("export", cls=Command)
def sweep_export(
    file: str = SWEEP_FILE,
    out: str = typer.Option(..., "--out", help="The zip file to write (a Zarr zip store)."),
    scale: str | None = SCALE,
    sets: list[str] = SETS,
    traces: bool = typer.Option(
        True, "--traces/--no-traces", help="Keep the activity traces (--no-traces: smaller)."
    ),
    overwrite: bool = OVERWRITE,
) -> None:
    """Write the complete runs of a sweep's store into one zip (to move or commit results)."""
    from cascadesweep.storage.store import RunStore
    from cascadesweep.sweep.archive import ExportError
    from cascadesweep.sweep.config import load_sweep
    from cascadesweep.sweep.plan import plan_runs
    from cascadesweep.sweep.portable import export_runs

    cfg = load_sweep(file, scale, sets=sets)
    store = RunStore(cfg.store, cfg.store_options)
    if not store.exists():
        raise ExportError(f"export: the sweep's store {cfg.store} does not exist (submit first)")
    summaries = store.summaries()
    specs = {s.key: s.params for s in plan_runs(cfg, summaries) if s.key in summaries}
    keys = list(specs)
    report = export_runs(
        store, keys, out, sweep=cfg.name, traces=traces, overwrite=overwrite, params=specs
    )
    typer.echo(
        f"exported {report.runs} runs of sweep {cfg.name} to {report.path} "
        f"({report.bytes / 1e6:.1f} MB{'' if traces else ', without activity traces'})"
    )


@app.command("import", cls=Command)
def sweep_import(
    archive: str = typer.Argument(..., help="A zip written by `cascadesweep export`."),
    file: str = SWEEP_FILE,
    scale: str | None = SCALE,
    sets: list[str] = SETS,
    store: str | None = typer.Option(
        None, "--store", help="Import into this store instead of the sweep file's."
    ),
    verify_physics: bool = typer.Option(
        False,
        "--verify-physics",
        help="Re-simulate the cheapest run of each (L, eta) group and compare it bit for bit; "
        "a run that differs is refused.",
    ),
    verify_fraction: float | None = typer.Option(
        None,
        "--verify-fraction",
        help="With --verify-physics: also re-simulate this fraction (0-1] of the runs.",
    ),
) -> None:
    """Check an export run by run and merge the runs that pass into the sweep's store."""
    from cascadesweep.messages import note as progress_note
    from cascadesweep.storage.store import RunStore
    from cascadesweep.sweep.archive import ExportError
    from cascadesweep.sweep.config import load_sweep
    from cascadesweep.sweep.portable import VerifyPlan, import_runs

    if verify_fraction is not None and not 0 < verify_fraction <= 1:
        raise ExportError(f"--verify-fraction: {verify_fraction} is not in (0, 1]")
    if verify_fraction is not None and not verify_physics:
        raise ExportError(f"--verify-fraction {verify_fraction} needs --verify-physics")
    cfg = load_sweep(file, scale, sets=sets)
    target = cfg.store if store is None else load_sweep_store(store)
    verify = VerifyPlan(fraction=verify_fraction) if verify_physics else None
    report = import_runs(
        archive,
        RunStore(target, cfg.store_options if store is None else None),
        cfg=cfg,
        verify=verify,
        echo=progress_note,
    )
    note = f" (exported from sweep {report.sweep})" if report.sweep != cfg.name else ""
    typer.echo(
        f"imported {len(report.added)} runs into {target}, {len(report.kept)} already "
        f"there kept{note}; `cascadesweep submit {file}` computes what is still missing"
    )
    for line in provenance_lines(report):
        typer.echo(line)
    if report.refused:
        lines = [f"run {k} refused: {why}" for k, why in sorted(report.refused.items())]
        raise ExportError(
            f"import: {archive}: {len(report.refused)} run(s) refused, not written "
            "(the others were imported):\n"
            + "\n".join(lines[:20])
            + (f"\n... and {len(lines) - 20} more" if len(lines) > 20 else "")
        )


def load_sweep_store(store: str) -> str:
    """``--store``: a local folder (absolute) or a URL; a clear error for what it cannot be."""
    from pathlib import Path

    from cascadesweep.locations import is_url
    from cascadesweep.sweep.archive import ExportError

    if is_url(store):
        return store
    path = Path(store).expanduser().absolute()
    if path.exists() and not path.is_dir():
        raise ExportError(f"--store: {store} exists and is not a folder")
    return str(path)


def provenance_lines(report: object) -> list[str]:
    """What the import knows about where its runs come from (for the CLI)."""
    from collections import Counter

    from cascadesweep.sweep.portable import ImportReport

    assert isinstance(report, ImportReport)
    added = set(report.added)
    sources = Counter(v for k, v in report.provenance.items() if k in added)
    out = []
    if added and not report.has_records:
        out.append(
            "provenance unknown: this export has no provenance records (written by an older "
            f"cascadesweep); {sources['sweep file']} of the {len(added)} runs imported have the "
            "sweep file's parameters for their key"
        )
    elif sources["unknown"]:
        out.append(f"provenance: {sources['unknown']} runs imported without known parameters")
    if report.verified:
        out.append(f"re-simulated bit for bit: {len(report.verified)} runs identical")
    if added:
        out.append(
            "digests prove the bytes arrived intact, not that the runs are what their keys "
            "name; `--verify-physics` re-simulates a sample (docs/how-to/move-results.md)"
        )
    return out


@app.command("sync", cls=Command)
def sweep_sync(
    file: str = SWEEP_FILE,
    scale: str | None = SCALE,
    sets: list[str] = SETS,
    tracking_uri: str | None = TRACKING_URI,
    force: bool = FORCE,
) -> None:
    """Bring MLflow up to date from the store (after a tracking outage or a killed client)."""
    from cascadesweep.sweep.config import load_sweep
    from cascadesweep.sweep.runner import track_sweep

    cfg = load_sweep(file, scale, force=force, sets=sets).with_overrides(tracking_uri=tracking_uri)
    tracker = track_sweep(cfg, echo=lambda m: typer.echo(m, err=True))
    typer.echo(f"tracking {cfg.tracking_uri} is up to date (sweep run {tracker.parent_run_id})")


app.command("track", cls=Command, hidden=True, help="Old name of `sync` (one more release).")(
    sweep_sync
)


@app.command("ui", cls=Command)
def sweep_ui(
    file: str = SWEEP_FILE,
    scale: str | None = SCALE,
    sets: list[str] = SETS,
    port: int = typer.Option(5000, "--port", help="Port on 127.0.0.1."),
    open_browser: bool = typer.Option(False, "--open", help="Open the runs table in a browser."),
) -> None:
    """Serve the MLflow UI on 127.0.0.1; print the runs table's address once it answers.

    The server's access log and warnings go to mlflow-ui.log beside the tracking database.
    """
    from cascadesweep.sweep.config import load_sweep
    from cascadesweep.sweep.ui import run_ui

    code = run_ui(
        load_sweep(file, scale, sets=sets),
        port,
        open_browser=open_browser,
        echo=typer.echo,
        note=lambda m: typer.echo(m, err=True),
    )
    if code:
        raise typer.Exit(code)
