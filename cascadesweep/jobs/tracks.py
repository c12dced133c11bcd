"""The ``cascadesweep tracks analyse`` job: read a recording, analyse it, write, log.

:func:`run_tracks_analyse` checks the settings, the output folder and the
input before any compute, loads the trajectories (:mod:`cascadesweep.io`),
runs the analysis (:func:`cascadesweep.jobs.track_pipeline.analyse_tracks` and
:func:`~cascadesweep.analysis.tracks.fit_track_exponents`), writes the output
folder all or nothing (:func:`write_track_analysis`) and logs one MLflow run
(:func:`log_track_analysis`, through :mod:`cascadesweep.tracking.client`); a
tracking failure only warns (:class:`TrackingWarning`).
"""

from __future__ import annotations

import json
import time
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from cascadesweep import __version__
from cascadesweep.analysis.tracks import TrackAnalysis, TrackSettings, fit_track_exponents
from cascadesweep.errors import InputError, StoreError
from cascadesweep.jobs.output import atomic_path, to_jsonable
from cascadesweep.jobs.track_pipeline import analyse_tracks
from cascadesweep.messages import progress_bar

__all__ = [
    "TrackingWarning",
    "log_track_analysis",
    "run_tracks_analyse",
    "save_figures",
    "summary",
    "write_track_analysis",
]


def save_figures(result: TrackAnalysis, folder: Path) -> list[Path]:
    """Write the four figures as PNG into ``folder`` (each atomically); returns their paths."""
    from cascadesweep.plots.tracks import (
        plot_distributions,
        plot_leadership,
        plot_leadership_vs_threshold,
        plot_threshold_scan,
    )

    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, fn in (
        ("threshold_scan", plot_threshold_scan),
        ("distributions", plot_distributions),
        ("leadership", plot_leadership),
        ("leadership_vs_threshold", plot_leadership_vs_threshold),
    ):
        path = folder / f"{name}.png"
        with atomic_path(path) as tmp:
            fn(result).savefig(tmp, dpi=90)
        paths.append(path)
    return paths


def _zarr(ds: xr.Dataset, path: Path) -> None:
    ds.to_zarr(path, mode="w-", zarr_format=3, consolidated=False)


def summary(result: TrackAnalysis) -> dict[str, Any]:
    """The JSON summary written as ``exponents.json`` (exponents, interval, settings, leaders)."""
    lead = result.leadership
    leaders: dict[str, list[float]] = {}
    for k, t in enumerate(lead["threshold"].values):
        for i in np.flatnonzero(lead["outside"].values[k]):
            leaders.setdefault(result.individuals[i], []).append(float(t))
    exponents = {k: v for k, v in result.exponents.items() if not k.startswith("_")}
    return to_jsonable(
        {
            "exponents": exponents,
            "interval": list(result.interval) if result.interval else None,
            "settings": result.settings.as_dict(),
            "source": result.source,
            "individuals": result.individuals,
            "outside_null_interval": leaders,
            "long_gaps": {k: [list(r) for r in v] for k, v in result.report.long_gaps.items()},
            "timings": result.timings,
            "package_version": __version__,
        }
    )


def write_track_analysis(
    result: TrackAnalysis, out: str | Path, *, figures: bool = True, overwrite: bool = False
) -> Path:
    """Write the analysis into the folder ``out``, all or nothing.

    Everything goes into a temporary sibling folder first, which is renamed
    to ``out`` only when complete (:func:`cascadesweep.jobs.output.atomic_path`):
    a crash leaves no partial ``out``. The folder and its files get the
    permissions the umask allows, like any other the process creates.

    Layout: ``catalogue.zarr`` (avalanches with initiators/participants),
    ``null_catalogue.zarr`` (randomised null), ``analysis.zarr`` (threshold
    scan, analytic null, leadership, preprocessing counts),
    ``turning_angles.zarr``, ``exponents.json``, ``leadership.csv``,
    ``threshold_scan.csv`` and ``figures/*.png``.

    Raises
    ------
    StoreError
        When ``out`` already exists (without ``overwrite``) or cannot be written.
    """
    out = Path(out)
    try:
        with atomic_path(out, folder=True, replace=overwrite) as tmp:
            _write_folder(result, tmp, figures=figures)
    except StoreError:
        raise
    except OSError as exc:
        raise StoreError(f"cannot write the analysis to {out}: {exc}") from exc
    return out


def turning_angles_dataset(result: TrackAnalysis) -> xr.Dataset:
    """The turning angles in movement's layout: ``(time, individuals)``, names as coordinate.

    Attrs ``fps``, ``time_unit`` (``seconds`` with an fps, else ``frames``) and
    ``source_software``, as movement's datasets carry them.
    """
    phi = result.phi.astype(np.float32)
    phi = phi.drop_vars("individual").rename(individual="individuals")
    names = np.asarray([str(n) for n in result.individuals], dtype=object)  # vlen strings
    phi = phi.assign_coords(individuals=("individuals", names))
    ds = phi.to_dataset(name="turning_angle")
    ds["turning_angle"].attrs.update(units="rad", long_name="turning angle (Eq. 2), [0, pi]")
    given = result.source.get("fps")
    fps = float(given) if isinstance(given, int | float) and np.isfinite(given) else float("nan")
    has_fps = fps > 0
    ds.attrs = {
        **{k: v for k, v in result.phi.attrs.items() if k != "individuals"},
        "fps": fps if has_fps else float("nan"),
        "time_unit": "seconds" if has_fps else "frames",
        "source_software": str(result.source.get("source_software", "") or "unknown"),
    }
    return ds


def _write_folder(result: TrackAnalysis, tmp: Path, *, figures: bool) -> None:
    _zarr(result.catalogue, tmp / "catalogue.zarr")
    _zarr(result.null_catalogue, tmp / "null_catalogue.zarr")
    analysis = xr.merge(
        [
            result.scan,
            result.null_model.rename({v: f"analytic_{v}" for v in ("q",)})[["analytic_q"]],
            result.leadership.drop_vars("n_long_avalanches"),
            result.leadership[["n_long_avalanches"]],
        ],
        compat="override",
    )
    report = result.report.as_dataset()
    analysis = analysis.merge(report)
    analysis.attrs = {
        "individuals": json.dumps(result.individuals),
        "settings": json.dumps(result.settings.as_dict()),
        "interval": json.dumps(list(result.interval) if result.interval else None),
        "leadership_min_duration": int(result.settings.min_duration),
        "leadership_level": float(result.settings.level),
        "leadership_form": result.settings.null_form,
    }
    _zarr(analysis, tmp / "analysis.zarr")
    _zarr(turning_angles_dataset(result), tmp / "turning_angles.zarr")
    (tmp / "exponents.json").write_text(json.dumps(summary(result), indent=2, allow_nan=False))
    lead = result.leadership.drop_vars("n_long_avalanches").to_dataframe().reset_index()
    lead.insert(2, "name", [result.individuals[i] for i in lead["individual"]])
    lead.to_csv(tmp / "leadership.csv", index=False)
    result.scan.to_dataframe().to_csv(tmp / "threshold_scan.csv")
    if figures:
        save_figures(result, tmp / "figures")


def log_track_analysis(
    result: TrackAnalysis,
    out: Path,
    tracking_uri: str | None = None,
    experiment: str = "tracks",
    run_name: str | None = None,
) -> str:
    """Log one MLflow run: settings as params, exponents as metrics, figures as artifacts.

    ``tracking_uri`` defaults to a SQLite file ``mlflow.db`` in ``out``
    (artifacts in ``out/mlartifacts``). Returns the run id. Bulk data stay
    in the Zarr stores; MLflow gets their path as a tag.
    """
    from cascadesweep.tracking.client import check_tracking, log_batch, tracking_client

    uri = tracking_uri or f"sqlite:///{(out / 'mlflow.db').resolve()}"
    check_tracking(uri)
    client = tracking_client(uri)
    exp = client.get_experiment_by_name(experiment)
    if exp is None:
        location = (out / "mlartifacts").resolve().as_uri() if uri.startswith("sqlite:") else None
        exp_id = client.create_experiment(experiment, artifact_location=location)
    else:
        exp_id = exp.experiment_id
    s = result.settings
    params = {
        "source_software": result.source.get("source_software", ""),
        "n_individuals": result.source.get("n_individuals"),
        "n_frames": result.source.get("n_frames"),
        "fps": result.source.get("fps"),
        "thresholds": f"{s.thresholds[0]:g}..{s.thresholds[-1]:g} ({len(s.thresholds)})",
        "max_gap": s.max_gap,
        "smooth_window": s.smooth_window,
        "smooth_order": s.smooth_order,
        "min_speed": s.min_speed,
        "min_duration": s.min_duration,
        "level": s.level,
        "null_form": s.null_form,
        "min_avalanches": s.min_avalanches,
        "min_fluctuation": s.min_fluctuation,
        "seed": s.seed,
        "interval": str(list(result.interval) if result.interval else None),
    }
    run = client.create_run(
        exp_id,
        run_name=run_name or Path(str(result.source.get("source_file", "tracks"))).stem[:60],
        tags={"cascadesweep.role": "tracks", "cascadesweep.output": str(out.resolve())},
    )
    run_id = run.info.run_id
    try:
        metrics = {
            k: float(v)
            for k, v in result.exponents.items()
            if not k.startswith("_")
            and isinstance(v, int | float | np.floating)
            and not isinstance(v, bool)
            and np.isfinite(v)
        }
        n_out = int(result.leadership["outside"].values.any(axis=0).sum())
        metrics["n_individuals_outside_null"] = float(n_out)
        metrics["analysis_seconds"] = float(result.timings.get("total_s", 0))
        log_batch(client, run_id, params=params, metrics=metrics)
        client.log_artifact(run_id, str(out / "exponents.json"))
        if (out / "figures").is_dir():
            client.log_artifacts(run_id, str(out / "figures"), artifact_path="figures")
        client.set_terminated(run_id, "FINISHED")
    except Exception:
        client.set_terminated(run_id, "FAILED")
        raise
    return str(run_id)


class TrackingWarning(UserWarning):
    """MLflow could not record the run; the files in the output folder are complete."""


def run_tracks_analyse(
    paths: Sequence[str | Path],
    out: str | Path,
    *,
    settings: TrackSettings | None = None,
    format: str | None = None,
    fps: float | None = None,
    tracking_uri: str | None = None,
    experiment: str = "tracks",
    figures: bool = True,
    n_boot: int = 50,
    track: bool = True,
    allow_pickle: bool = False,
    overwrite: bool = False,
) -> tuple[TrackAnalysis, str | None]:
    """Everything ``cascadesweep tracks analyse`` does: read, analyse, fit, write, log.

    Settings, the output folder and the input are checked before any
    compute. The files are written all-or-nothing
    (:func:`write_track_analysis`); a tracking failure only warns.

    ``allow_pickle`` trusts the input: an idtracker.ai ``trajectories.npy`` (a
    pickle) is read only with it. Returns the analysis and the MLflow run id
    (None when not tracked).
    """
    from cascadesweep.io import load_trajectories

    settings = settings or TrackSettings()
    settings.validate()
    out = Path(out)
    if out.exists() and not overwrite:
        raise StoreError(f"output folder {out} already exists; pass --overwrite to replace it")
    if n_boot < 0:
        raise InputError(f"n_boot must be >= 0, got {n_boot}")
    with progress_bar(4 + bool(track), "tracks", unit="step") as bar:  # ETA over the stages
        bar.set_postfix_str("read")
        ds = load_trajectories(list(paths), format=format, fps=fps, allow_pickle=allow_pickle)
        bar.update(1)
        bar.set_postfix_str("avalanches, null models, leadership")
        result = analyse_tracks(ds, settings)
        bar.update(1)
        bar.set_postfix_str("exponents")
        t0 = time.perf_counter()
        if result.interval is not None:
            result.exponents = fit_track_exponents(
                result.catalogue, result.interval, n_boot=n_boot, seed=settings.seed
            )
        else:
            result.exponents = {
                "interval_problem": (
                    f"no threshold gives >= {settings.min_avalanches} avalanches with sigma/mu "
                    f"of s and t > {settings.min_fluctuation}; pass --interval or lower "
                    "--min-avalanches"
                )
            }
        result.timings["exponents_s"] = time.perf_counter() - t0
        bar.update(1)
        bar.set_postfix_str("write")
        write_track_analysis(result, out, figures=figures, overwrite=overwrite)
        bar.update(1)
        run_id = None
        if track:
            bar.set_postfix_str("track")
            try:
                run_id = log_track_analysis(result, out, tracking_uri, experiment)
            except Exception as exc:  # tracking must never lose results
                warnings.warn(
                    f"MLflow tracking failed ({exc}); the results in {out} are complete",
                    TrackingWarning,
                    stacklevel=2,
                )
            bar.update(1)
    return result, run_id
