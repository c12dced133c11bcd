"""The tracked-data pipeline: each step of :mod:`cascadesweep.analysis.tracks` in turn, timed.

:func:`analyse_tracks` runs the whole analysis of a trajectories dataset in memory
(preprocessing, detection, null models, leadership, catalogues) and records how long
each stage took; :mod:`cascadesweep.jobs.tracks` writes what it returns.
"""

from __future__ import annotations

import time

import numpy as np
import xarray as xr

from cascadesweep import __version__
from cascadesweep.analysis.leadership import analyse_leadership
from cascadesweep.analysis.nullmodel import analytic_null_model, randomise_turning_angles
from cascadesweep.analysis.tracks import (
    TrackAnalysis,
    TrackSettings,
    check_tracks,
    detect_track_avalanches,
    select_threshold_interval,
    threshold_scan,
    tracks_catalogue,
)
from cascadesweep.analysis.trajectories import (
    PreprocessReport,
    regularise_frames,
    turning_angles_from_trajectories,
)
from cascadesweep.errors import InputError
from cascadesweep.kernels.avalanches import REC_DURATION, REC_START

__all__ = ["analyse_tracks"]


def analyse_tracks(ds: xr.Dataset, settings: TrackSettings | None = None) -> TrackAnalysis:
    """Run the whole tracked-data analysis in memory (no files).

    Parameters
    ----------
    ds
        A trajectories dataset (:func:`cascadesweep.io.load_trajectories`).
    settings
        Analysis settings (validated first).

    Returns
    -------
    TrackAnalysis
        Every step's result, and the seconds each took (``timings``).

    Raises
    ------
    InputError
        Bad settings, fewer than two individuals with data, too few frames.
    """
    settings = settings or TrackSettings()
    settings.validate()
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    ds, phi_da, vel_da, report = _preprocess(ds, settings)
    phi = np.ascontiguousarray(phi_da.to_numpy())
    if not np.isfinite(phi).any():
        raise InputError("no valid turning angle in the whole recording (see warnings)")
    timings["preprocess_s"] = time.perf_counter() - t0
    thr = np.asarray(settings.thresholds, dtype=np.float64)
    names = [str(n) for n in ds["individual"].values]
    t1 = time.perf_counter()
    records, dropped, counts, members = detect_track_avalanches(phi, thr)
    timings["detect_s"] = time.perf_counter() - t1
    t1 = time.perf_counter()
    rng = np.random.default_rng(settings.seed)
    phi_null = randomise_turning_angles(phi, rng)
    null_records, null_dropped, null_counts, _ = detect_track_avalanches(
        phi_null, thr, membership=False
    )
    null_model = analytic_null_model(phi, thr)
    timings["null_s"] = time.perf_counter() - t1
    t1 = time.perf_counter()
    leadership = analyse_leadership(
        phi,
        thr,
        [r[:, REC_START] for r in records],
        [r[:, REC_DURATION] for r in records],
        min_duration=settings.min_duration,
        level=settings.level,
        form=settings.null_form,
        membership=members,
        fdr=settings.fdr,
    )
    timings["leadership_s"] = time.perf_counter() - t1
    scan = _scan(thr, records, dropped, null_records, null_model)
    interval = settings.interval or select_threshold_interval(
        scan, settings.min_avalanches, settings.min_fluctuation
    )
    source = _source(ds, phi)
    attrs = {
        **source,
        "data": "tracked",
        "individuals": names,
        "settings": settings.as_dict(),
        "package_version": __version__,
    }
    t1 = time.perf_counter()
    velocity, frames = vel_da.to_numpy(), settings.trace_frames
    catalogue = tracks_catalogue(
        thr, records, dropped, counts, phi, velocity, members, attrs, frames
    )
    null_attrs = {
        **attrs,
        "data": "tracked, randomised null (turning angles shuffled per individual)",
    }
    null_catalogue = tracks_catalogue(
        thr, null_records, null_dropped, null_counts, phi_null, velocity, None, null_attrs, frames
    )
    timings["catalogue_s"] = time.perf_counter() - t1
    timings["total_s"] = time.perf_counter() - t0
    return TrackAnalysis(
        settings=settings,
        source=source,
        individuals=names,
        phi=phi_da,
        report=report,
        catalogue=catalogue,
        null_catalogue=null_catalogue,
        scan=scan,
        null_model=null_model,
        leadership=leadership,
        interval=interval,
        timings=timings,
    )


def _preprocess(
    ds: xr.Dataset, settings: TrackSettings
) -> tuple[xr.Dataset, xr.DataArray, xr.DataArray, PreprocessReport]:
    """The checked dataset on regular frames, its turning angles, velocities and report."""
    ds = check_tracks(regularise_frames(ds), settings)
    phi_da, vel_da, report = turning_angles_from_trajectories(
        ds,
        max_gap=settings.max_gap,
        window=settings.smooth_window,
        order=settings.smooth_order,
        min_speed=settings.min_speed,
    )
    return ds, phi_da, vel_da, report


def _scan(
    thr: np.ndarray,
    records: list[np.ndarray],
    dropped: np.ndarray,
    null_records: list[np.ndarray],
    null_model: xr.Dataset,
) -> xr.Dataset:
    """The threshold scan with the analytic null's curves beside it (``analytic_*``)."""
    analytic = ("Q", "q_mean", "mean_duration", "mean_active", "size_cutoff")
    scan = threshold_scan(thr, records, dropped, null_records)
    return xr.merge(
        [scan, null_model[list(analytic)].rename({v: f"analytic_{v}" for v in analytic})]
    )


def _source(ds: xr.Dataset, phi: np.ndarray) -> dict[str, object]:
    """Where the recording comes from and its size (kept in the results and the catalogue)."""
    return {
        "source_software": ds.attrs.get("source_software", ""),
        "source_file": ds.attrs.get("source_file", ""),
        "fps": float(ds.attrs.get("fps", float("nan"))),
        "fps_source": ds.attrs.get("fps_source", ""),
        "space_unit": ds.attrs.get("space_unit", ""),
        "n_frames": int(phi.shape[0]),
        "n_individuals": int(phi.shape[1]),
        "first_frame": int(ds["frame"].values[0]),
    }
