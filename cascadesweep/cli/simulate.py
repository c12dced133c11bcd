"""`cascadesweep simulate`: one simulation (the simulation core, issue 2)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import typer

from cascadesweep.cli._app import app
from cascadesweep.cli._base import Command
from cascadesweep.cli._options import (
    OVERWRITE,
)
from cascadesweep.params import PositionUpdate, Variant

if TYPE_CHECKING:
    import xarray as xr

    from cascadesweep.params import SimulationParams
    from cascadesweep.recording import TrajectoryRecording


@app.command("simulate", cls=Command)
def simulate_cmd(
    L: int = typer.Option(64, "--L", "--l", help="Box side (N = rho L^2 particles)."),
    eta: float = typer.Option(0.2, "--eta", help="Noise amplitude in [0, 1]."),
    rho: float = typer.Option(1.0, "--rho", help="Density."),
    R: float = typer.Option(1.0, "--R", "--r", help="Interaction radius."),
    v0: float = typer.Option(0.03, "--v0", help="Speed."),
    variant: Variant = typer.Option(
        Variant.PERTURBED_LEADER, "--variant", help="Model variant.", case_sensitive=False
    ),
    position_update: PositionUpdate = typer.Option(
        PositionUpdate.CURRENT,
        "--position-update",
        help="Heading that moves a particle: current (e(t), the paper's Eq. 1) or new (e(t+1)).",
        case_sensitive=False,
    ),
    leader_weight: float = typer.Option(1.0, "--leader-weight", help="Leader counted w times."),
    perturb_every: int = typer.Option(250, "--perturb-every", help="Steps between perturbations."),
    perturb_amplitude: float | None = typer.Option(
        None, "--perturb-amplitude", help="Fixed |Delta| (random sign); default U[-pi, pi]."
    ),
    steps: int = typer.Option(100_000, "--steps", help="Recorded steps."),
    warmup: int = typer.Option(10_000, "--warmup", help="Steps before recording."),
    threshold: list[float] = typer.Option(
        [], "--threshold", help="Absolute threshold in radians (repeatable)."
    ),
    threshold_factor: list[float] = typer.Option(
        [], "--threshold-factor", help="c in phi_th = c pi eta (repeatable; default 2.5)."
    ),
    seed: int = typer.Option(0, "--seed", help="Random seed."),
    sample_every: int = typer.Option(100, "--sample-every", help="Polarization sampling period."),
    trace_frames: int = typer.Option(10_000, "--trace-frames", help="Frames of activity kept."),
    chunk_steps: int = typer.Option(10_000, "--chunk-steps", help="Steps per kernel call."),
    out: str | None = typer.Option(None, "--out", help="Write the catalogue here (Zarr)."),
    overwrite: bool = OVERWRITE,
    no_progress: bool = typer.Option(False, "--no-progress", help="No progress bar."),
    trajectories: str | None = typer.Option(
        None, "--trajectories", help="Record every particle's positions into this netCDF file."
    ),
    record_frames: str | None = typer.Option(
        None, "--record-frames", metavar="N", help="Frames to record from the end of the warm-up."
    ),
    record_every: str = typer.Option(
        "1", "--record-every", metavar="K", help="Steps between recorded frames."
    ),
) -> None:
    """Run one simulation, print a summary, optionally write its catalogue and trajectories."""
    import warnings

    from cascadesweep.errors import InputError
    from cascadesweep.model import NoiseFloorWarning, make_params, prepare_kernels
    from cascadesweep.preflight import check_output_location

    kwargs: dict[str, object] = dict(
        L=L,
        eta=eta,
        rho=rho,
        R=R,
        v0=v0,
        variant=variant,
        position_update=position_update,
        leader_weight=leader_weight,
        perturb_every=perturb_every,
        perturb_amplitude=perturb_amplitude,
        steps=steps,
        warmup=warmup,
        seed=seed,
        sample_every=sample_every,
        trace_frames=trace_frames,
    )
    if threshold or threshold_factor:
        kwargs["thresholds"] = tuple(threshold)
        kwargs["threshold_factors"] = tuple(threshold_factor)
    if out is not None:
        check_output_location(out, "--out", exists_ok=overwrite)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", NoiseFloorWarning)
        params = make_params(**kwargs)
    for w in caught:
        typer.secho(f"warning: {w.message}", err=True, fg=typer.colors.YELLOW)
    from cascadesweep.recording import recording_from_options

    recording = recording_from_options(params, trajectories, record_frames, record_every)

    jit_seconds = prepare_kernels(params)  # so that the rate below is the kernel's own
    ds, traj = _run(params, recording, chunk_steps, progress=not no_progress)
    _echo_summary(params, ds, jit_seconds)
    if out is not None:
        try:
            ds.to_zarr(out, mode="w" if overwrite else "w-", consolidated=False, zarr_format=3)
        except (FileExistsError, ValueError) as exc:  # ValueError: zarr's "already exists"
            raise InputError(f"--out: cannot write {out!r}: {exc}") from None
        from cascadesweep.storage.files import consolidate_group

        consolidate_group(out)  # one run, written once: xr.open_zarr(out) opens it, no warning
        typer.echo(f"catalogue written to {out}")
    if recording is not None and trajectories is not None and traj is not None:
        from cascadesweep.io.export import write_netcdf

        write_netcdf(traj, trajectories)
        typer.echo(f"trajectories ({recording.frames} frames) written to {trajectories}")


def _run(
    params: SimulationParams,
    recording: TrajectoryRecording | None,
    chunk_steps: int,
    progress: bool,
) -> tuple[xr.Dataset, xr.Dataset | None]:
    """The catalogue (and the recorded trajectories), with a progress bar if asked."""
    from cascadesweep.model import simulate
    from cascadesweep.recording import record_trajectories

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=params.warmup + params.steps, unit="step", unit_scale=True)

    def _progress(done: int, total: int) -> None:
        if bar is not None:
            bar.update(done - bar.n)

    try:
        if recording is None:
            return simulate(params, chunk_steps=chunk_steps, progress=_progress), None
        return record_trajectories(params, recording, chunk_steps=chunk_steps, progress=_progress)
    finally:
        if bar is not None:
            bar.close()


def _echo_summary(params: SimulationParams, ds: xr.Dataset, jit_seconds: float) -> None:
    """The run, its avalanches per threshold, its polarization and the kernel's rate."""
    import math

    typer.echo(
        f"N={params.n_particles} L={params.L} eta={params.eta} variant={params.variant.value} "
        f"steps={params.steps} (+{params.warmup} warm-up)"
    )
    typer.echo(f"{'threshold (rad)':>16} {'/(pi eta)':>10} {'avalanches':>11} {'dropped':>8}")
    for k, th in enumerate(ds["threshold_value"].values):
        rel = th / (math.pi * params.eta) if params.eta > 0 else float("nan")
        typer.echo(
            f"{th:16.4f} {rel:10.3f} {int(ds['n_avalanches'][k]):11d} {int(ds['dropped'][k]):8d}"
        )
    typer.echo(f"polarization (time average): {float(ds['polarization_mean']):.4f}")
    typer.echo(
        f"kernel time: {ds.attrs['kernel_seconds']:.2f} s, "
        f"{ds.attrs['particle_updates_per_second'] / 1e6:.2f} M particle-updates/s"
        + (f" (Numba compilation before it, {jit_seconds:.1f} s, excluded)" if jit_seconds else "")
    )
