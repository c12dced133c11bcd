"""`cascadesweep tracks analyse`: tracked trajectories."""

from __future__ import annotations

import typer

from cascadesweep.choices import NullForm, TrackFormat
from cascadesweep.cli._app import tracks_app
from cascadesweep.cli._base import Command
from cascadesweep.cli._options import (
    OVERWRITE,
)
from cascadesweep.errors import InputError
from cascadesweep.messages import name_some


def parse_thresholds(spec: str) -> tuple[float, ...]:
    """Thresholds from ``"a:b:n"`` (n values from a to b) or ``"x,y,z"`` (radians).

    Raises
    ------
    InputError
        When ``spec`` is neither form (the message quotes it).
    """
    import numpy as np

    try:
        if ":" in spec:
            a, b, n = spec.split(":")
            values = np.linspace(float(a), float(b), int(n))
        else:
            values = np.array([float(v) for v in spec.split(",") if v.strip()])
    except ValueError as exc:
        raise InputError(
            f"thresholds must be 'start:stop:count' or a comma-separated list, got {spec!r}"
        ) from exc
    return tuple(float(v) for v in np.round(values, 9))


def parse_interval(spec: str) -> tuple[float, float]:
    """A fixed threshold interval from ``"low,high"`` (radians).

    Raises
    ------
    InputError
        When ``spec`` is not two numbers separated by a comma.
    """
    try:
        low, high = (float(v) for v in spec.split(","))
    except ValueError:
        raise InputError(f"--interval must be 'low,high', got {spec!r}") from None
    return low, high


@tracks_app.command("analyse", cls=Command)
def tracks_analyse(
    paths: list[str] = typer.Argument(
        ..., help="Tracker output: a file, a folder (TRex export), or TRex .npz files."
    ),
    out: str = typer.Option(..., "--out", help="Output folder (new, or --overwrite)."),
    overwrite: bool = OVERWRITE,
    fps: float | None = typer.Option(None, "--fps", help="Frames per second (overrides the file)."),
    format: TrackFormat | None = typer.Option(
        None, "--format", help="Tracker format (default: detected).", case_sensitive=False
    ),
    thresholds: str = typer.Option(
        "0.05:1.5:30", "--thresholds", help="Radians: 'start:stop:count' or 'a,b,c'."
    ),
    max_gap: int = typer.Option(3, "--max-gap", help="Interpolate gaps up to this many frames."),
    window: int = typer.Option(
        7, "--smooth-window", help="Savitzky-Golay smoothing window (frames, odd)."
    ),
    old_window: int | None = typer.Option(
        None, "--window", hidden=True, help="Old name of --smooth-window (one more release)."
    ),
    order: int = typer.Option(3, "--order", help="Savitzky-Golay polynomial order."),
    min_speed: float | None = typer.Option(
        None, "--min-speed", help="Count no turn below this speed (units/s; per frame if no fps)."
    ),
    min_duration: int = typer.Option(
        5, "--min-duration", help="Leadership: avalanches longer than this many frames."
    ),
    level: float = typer.Option(0.99, "--level", help="Coverage of the leadership null interval."),
    null_form: NullForm = typer.Option(
        NullForm.EXACT, "--null-form", help="Leadership null model.", case_sensitive=False
    ),
    fdr: float | None = typer.Option(
        None, "--fdr", help="Flag leadership at this false discovery rate (Benjamini-Hochberg)."
    ),
    min_avalanches: int = typer.Option(
        1000, "--min-avalanches", help="Interval rule: fewest avalanches per threshold."
    ),
    min_fluctuation: float = typer.Option(
        1.0, "--min-fluctuation", help="Interval rule: sigma/mu of s and t above this."
    ),
    interval: str | None = typer.Option(
        None, "--interval", help="Fix the threshold interval 'low,high' (radians)."
    ),
    seed: int = typer.Option(0, "--seed", help="Seed of the randomised null and bootstrap."),
    n_boot: int = typer.Option(50, "--n-boot", help="Bootstrap replicates of the exponents."),
    tracking_uri: str | None = typer.Option(
        None, "--tracking-uri", help="MLflow URI (default: sqlite file in the output folder)."
    ),
    experiment: str = typer.Option("tracks", "--experiment", help="MLflow experiment name."),
    figures: bool = typer.Option(True, "--figures/--no-figures", help="Write the figures."),
    track: bool = typer.Option(True, "--track/--no-track", help="Log an MLflow run."),
    allow_pickle: bool = typer.Option(
        False, "--allow-pickle", help="Trust the file: unpickle idtracker.ai's .npy (runs code)."
    ),
) -> None:
    """Avalanches, threshold scan, exponents, null models and leadership of a tracked group."""
    from cascadesweep.analysis.tracks import TrackSettings
    from cascadesweep.jobs.tracks import run_tracks_analyse
    from cascadesweep.preflight import check_output_location

    check_output_location(out, "--out", exists_ok=overwrite, allow_url=False)
    if old_window is not None:  # --window means the induced window everywhere else
        typer.secho(
            "warning: --window is the old name of --smooth-window here (it goes in the next "
            "release; --window is the induced-avalanche window of aggregate, report, status)",
            err=True,
            fg=typer.colors.YELLOW,
        )
        window = old_window

    fixed = None if interval is None else parse_interval(interval)
    settings = TrackSettings(
        thresholds=parse_thresholds(thresholds),
        max_gap=max_gap,
        smooth_window=window,
        smooth_order=order,
        min_speed=min_speed,
        min_duration=min_duration,
        level=level,
        null_form=null_form,
        fdr=fdr,
        min_avalanches=min_avalanches,
        min_fluctuation=min_fluctuation,
        interval=fixed,
        seed=seed,
    )
    result, run_id = run_tracks_analyse(
        paths,
        out,
        settings=settings,
        format=format.value if format is not None else None,
        fps=fps,
        tracking_uri=tracking_uri,
        experiment=experiment,
        figures=figures,
        n_boot=n_boot,
        track=track,
        allow_pickle=allow_pickle,
        overwrite=overwrite,
    )
    ex = result.exponents
    typer.echo(
        f"{result.source['n_individuals']} individuals, {result.source['n_frames']} frames, "
        f"{len(settings.thresholds)} thresholds; interval {result.interval}"
    )
    for key in ("tau_s", "sigma_s", "tau_t", "sigma_t", "m"):
        if key in ex:
            typer.echo(f"  {key} = {ex[key]:.3f} +- {ex.get(key + '_err', float('nan')):.3f}")
    if "interval_problem" in ex:
        typer.secho(f"warning: {ex['interval_problem']}", err=True, fg=typer.colors.YELLOW)
    tests, n_out, expected = result.leadership_tests()
    typer.echo(
        f"  leadership: {tests} tests (threshold x individual), {n_out} outside the "
        f"{level:.0%} null interval, {expected:.1f} expected by chance"
        + ("" if fdr is not None else "; --fdr 0.05 controls the false discovery rate")
    )
    names = result.flagged_individuals()
    how = f"flagged at FDR {fdr:g}" if fdr is not None else "outside the leadership null interval"
    typer.echo(f"  {how} at some threshold: {name_some(names, limit=10) or 'none'}")
    typer.echo(f"wrote {out}" + (f"; MLflow run {run_id}" if run_id else ""))
