"""`cascadesweep ...`: a thin command line over the library.

Errors derived from :class:`cascadesweep.errors.CascadesweepError` become a
one-paragraph message and exit code 2; ``--debug`` re-raises them instead.
Each area keeps its commands in its own section below; commands import the
library lazily so ``cascadesweep --help`` stays fast.
"""

from __future__ import annotations

import sys

import typer

from cascadesweep.errors import CascadesweepError

app = typer.Typer(
    name="cascadesweep",
    help="Behavioural cascades in collective motion: simulate, sweep, analyse, track.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
)
tracks_app = typer.Typer(help="Avalanche analysis of tracked trajectories.", no_args_is_help=True)
app.add_typer(tracks_app, name="tracks")

_state = {"debug": False}


@app.callback()
def _root(
    debug: bool = typer.Option(False, "--debug", help="Re-raise errors with a traceback."),
) -> None:
    _state["debug"] = debug


# --- simulation core (issue 2) ---------------------------------------------------------

# --- sweep service (issue 3) -----------------------------------------------------------


_SWEEP_FILE = typer.Argument(..., help="Sweep file (YAML).")


@app.command("validate")
def sweep_validate(file: str = _SWEEP_FILE) -> None:
    """Check a sweep file; report every problem with its field path (submits nothing)."""
    from cascadesweep.sweep.cluster import check_scheduler
    from cascadesweep.sweep.config import ClusterKind, load_sweep
    from cascadesweep.sweep.plan import plan_runs

    cfg = load_sweep(file)
    if cfg.cluster.kind is ClusterKind.ADDRESS and cfg.cluster.address is not None:
        check_scheduler(cfg.cluster.address)
    for note in cfg.warnings():
        typer.secho(f"warning: {note}", err=True, fg=typer.colors.YELLOW)
    specs = plan_runs(cfg)
    typer.echo(
        f"{file}: valid sweep {cfg.name!r}: {len(cfg.grid.L)} L x {len(cfg.grid.eta)} eta x "
        f"{len(cfg.grid.thresholds)} thresholds, {len(specs)} runs planned "
        f"({cfg.model.steps} recorded steps each); store {cfg.store}; tracking {cfg.tracking_uri}"
    )


@app.command("submit")
def sweep_submit(
    file: str = _SWEEP_FILE,
    scheduler: str | None = typer.Option(
        None, "--scheduler", help="Join a running Dask scheduler, tcp://HOST:PORT."
    ),
    workers: int | None = typer.Option(None, "--workers", help="Local workers (or batch jobs)."),
    tracking_uri: str | None = typer.Option(None, "--tracking-uri", help="MLflow tracking URI."),
    no_track: bool = typer.Option(False, "--no-track", help="Do not write to MLflow."),
    no_progress: bool = typer.Option(False, "--no-progress", help="No progress bar."),
) -> None:
    """Run every missing run of a sweep on Dask, store it, track it in MLflow."""
    from cascadesweep.sweep.cluster import open_client
    from cascadesweep.sweep.config import load_sweep
    from cascadesweep.sweep.runner import SweepInterrupted, run_sweep

    cfg = load_sweep(file).with_overrides(
        scheduler=scheduler,
        workers=workers,
        tracking_uri=tracking_uri,
        track=False if no_track else None,
    )
    for note in cfg.warnings():
        typer.secho(f"warning: {note}", err=True, fg=typer.colors.YELLOW)
    try:
        with open_client(cfg, echo=lambda m: typer.echo(m, err=True)) as client:
            report = run_sweep(cfg, client, progress=not no_progress)
    except SweepInterrupted as exc:
        typer.secho(str(exc), err=True, fg=typer.colors.YELLOW)
        raise typer.Exit(130) from None
    typer.echo(
        f"sweep {cfg.name}: {report.done}/{report.planned} runs stored "
        f"({len(report.computed)} computed now), {report.avalanches} avalanches, "
        f"{report.wall_seconds:.1f} s"
    )
    if report.tracking_error:
        typer.secho(
            f"tracking was not updated ({report.tracking_error}); run `cascadesweep track {file}`",
            err=True,
            fg=typer.colors.YELLOW,
        )


@app.command("status")
def sweep_status(
    file: str = _SWEEP_FILE,
    verify: bool = typer.Option(False, "--verify", help="Also check every run's checksums."),
) -> None:
    """Per cell (L, eta, threshold rule): runs done/planned and avalanches collected."""
    from cascadesweep.sweep.config import load_sweep
    from cascadesweep.sweep.plan import plan_runs, summarize_cells
    from cascadesweep.sweep.store import RunStore

    cfg = load_sweep(file)
    store = RunStore(cfg.store)
    summaries = store.summaries() if store.exists() else {}
    specs = plan_runs(cfg, summaries)
    cells = summarize_cells(cfg, specs, summaries)
    target = cfg.grid.target_avalanches
    typer.echo(f"sweep {cfg.name}  store {cfg.store}")
    header = f"{'L':>6} {'eta':>8} {'rule':>10} {'phi_th':>8} {'runs':>11} {'avalanches':>12}"
    typer.echo(header + ("  target" if target else ""))
    for c in cells:
        line = (
            f"{c.L:>6} {c.eta:>8g} {c.rule:>10} {c.threshold:>8.4f} "
            f"{f'{c.runs_done}/{c.runs_planned}':>11} {c.avalanches:>12}"
        )
        if target:
            line += f"  {min(c.avalanches, target) * 100 // target:>3}%"
        typer.echo(line)
    done = sum(1 for s in specs if s.key in summaries)
    typer.echo(f"runs: {done}/{len(specs)} complete")
    torn = store.torn_keys() if store.exists() else set()
    if torn:
        typer.echo(f"torn groups (ignored, recomputed on submit): {len(torn)}")
    if verify:
        bad = sorted(k for k in (s.key for s in specs if s.key in summaries)
                     if not store.verify_run(k))
        typer.echo(f"checksums: {len(bad)} corrupted" + (": " + ", ".join(bad) if bad else ""))
        if bad:
            raise typer.Exit(1)


@app.command("track")
def sweep_track(
    file: str = _SWEEP_FILE,
    tracking_uri: str | None = typer.Option(None, "--tracking-uri", help="MLflow tracking URI."),
) -> None:
    """Bring MLflow up to date from the store (after a tracking outage)."""
    from cascadesweep.sweep.config import load_sweep
    from cascadesweep.sweep.runner import track_sweep

    cfg = load_sweep(file).with_overrides(tracking_uri=tracking_uri)
    tracker = track_sweep(cfg, echo=lambda m: typer.echo(m, err=True))
    typer.echo(f"tracking {cfg.tracking_uri} is up to date (sweep run {tracker.parent_run_id})")


@app.command("ui")
def sweep_ui(
    file: str = _SWEEP_FILE,
    port: int = typer.Option(5000, "--port", help="Port on 127.0.0.1."),
) -> None:
    """Open the MLflow UI on 127.0.0.1 for the sweep's tracking store."""
    import subprocess

    from cascadesweep.sweep.config import load_sweep
    from cascadesweep.sweep.tracking import ui_command

    cfg = load_sweep(file)
    cmd = ui_command(cfg, port)
    if cmd is None:
        typer.echo(f"tracking is served by {cfg.tracking_uri}: open it in a browser")
        return
    typer.echo(f"MLflow UI for {cfg.name}: http://127.0.0.1:{port}  (Ctrl-C stops it)")
    try:
        subprocess.run(cmd, check=False)
    except KeyboardInterrupt:
        pass


# --- scaling analysis (issue 4) --------------------------------------------------------

# --- tracked trajectories (issue 5) ----------------------------------------------------

# --- paper reproduction (issue 6) ------------------------------------------------------


def main() -> None:
    """Console-script entry point."""
    try:
        app()
    except CascadesweepError as exc:
        if _state["debug"]:
            raise
        typer.secho(f"error: {exc}", err=True, fg=typer.colors.RED)
        sys.exit(2)


if __name__ == "__main__":  # pragma: no cover
    main()
