"""The one in-memory representation of tracked trajectories, shared by every reader.

A trajectories dataset is an :class:`xarray.Dataset` with

``position`` (``time``, ``individual``, ``space``), float64
    Centroid positions; NaN where the tracker lost the individual (readers
    turn TRex's ``inf`` and idtracker.ai's NaN into NaN).
``confidence`` (``time``, ``individual``), float64, optional
    Identity probability or tracker confidence where the format has one.

coordinates ``frame`` (on ``time``, int64, the tracker's frame index),
``time`` (seconds when ``fps`` is known, else frames), ``individual``
(names, str) and ``space`` (``"x"``, ``"y"``), and attributes ``fps``
(NaN when unknown), ``fps_source``, ``time_unit``, ``space_unit``,
``source_software`` and ``source_file``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import xarray as xr

from cascadesweep.errors import InputError


class TrajectoryError(InputError):
    """A trajectory file cannot be read, or its content is inconsistent."""


class TrajectoryWarning(UserWarning):
    """Tracked data were read or cleaned with a loss the user should know about."""


def make_trajectories(
    position: np.ndarray,
    *,
    fps: float | None = None,
    individuals: Sequence[str] | None = None,
    frames: np.ndarray | None = None,
    confidence: np.ndarray | None = None,
    space_unit: str = "pixels",
    source_software: str = "unknown",
    source_file: str | Sequence[str] = "",
    fps_source: str = "",
) -> xr.Dataset:
    """Assemble a trajectories dataset from a ``(frames, individuals, 2)`` array.

    Parameters
    ----------
    position
        Positions, shape ``(T, N, 2)``; non-finite values become NaN, and an
        individual with one coordinate missing in a frame is missing in both.
    fps
        Frames per second, or None when unknown (times are then in frames).
    individuals
        Names, one per individual (default ``"0"``, ``"1"``...).
    frames
        Frame index of each row (default ``0..T-1``); must increase strictly.
    confidence
        Optional ``(T, N)`` tracker confidence.
    space_unit, source_software, source_file, fps_source
        Provenance, stored as attributes.

    Raises
    ------
    TrajectoryError
        When shapes disagree, naming both shapes.
    """
    pos = np.array(position, dtype=np.float64)
    if pos.ndim != 3 or pos.shape[2] != 2:
        raise TrajectoryError(
            f"{_source_name(source_file)}: positions must have shape (frames, individuals, 2), "
            f"got {pos.shape}"
        )
    n_frames, n_ind, _ = pos.shape
    bad = ~np.isfinite(pos).all(axis=2)
    pos[bad] = np.nan
    names = [str(i) for i in range(n_ind)] if individuals is None else [str(n) for n in individuals]
    if len(names) != n_ind:
        raise TrajectoryError(f"{len(names)} individual names for {n_ind} individuals")
    if len(set(names)) != len(names):
        raise TrajectoryError(f"individual names are not unique: {names}")
    frame = np.arange(n_frames, dtype=np.int64) if frames is None else np.asarray(frames)
    if frame.shape != (n_frames,):
        raise TrajectoryError(f"{frame.shape[0]} frame indices for {n_frames} frames of positions")
    frame = frame.astype(np.int64)
    if n_frames > 1 and np.any(np.diff(frame) <= 0):
        raise TrajectoryError("frame indices must increase strictly")
    if fps is not None and not (math.isfinite(fps) and fps > 0):
        raise TrajectoryError(f"fps must be a positive number, got {fps!r}")
    time = frame / fps if fps else frame.astype(np.float64)
    data_vars: dict[str, tuple[tuple[str, ...], np.ndarray]] = {
        "position": (("time", "individual", "space"), pos)
    }
    if confidence is not None:
        conf = np.asarray(confidence, dtype=np.float64).reshape(n_frames, -1)
        if conf.shape != (n_frames, n_ind):
            raise TrajectoryError(
                f"confidence has shape {conf.shape}, positions imply {(n_frames, n_ind)}"
            )
        data_vars["confidence"] = (("time", "individual"), conf)
    files = [source_file] if isinstance(source_file, str) else list(source_file)
    return xr.Dataset(
        data_vars,
        coords={
            "time": ("time", time),
            "frame": ("time", frame),
            "individual": ("individual", np.array(names, dtype=object)),
            "space": ("space", np.array(["x", "y"], dtype=object)),
        },
        attrs={
            "fps": float(fps) if fps else float("nan"),
            "fps_source": fps_source or ("given" if fps else "unknown"),
            "time_unit": "seconds" if fps else "frames",
            "space_unit": space_unit,
            "source_software": source_software,
            "source_file": ";".join(str(f) for f in files),
        },
    )


def align_by_frame(
    frames_per_individual: Sequence[np.ndarray], xy_per_individual: Sequence[np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    """Put per-individual tracks on the union of their frames (NaN where absent).

    Returns the common frame index ``(T,)`` and positions ``(T, N, 2)``.
    """
    all_frames = np.unique(np.concatenate([np.asarray(f, np.int64) for f in frames_per_individual]))
    out = np.full((all_frames.shape[0], len(xy_per_individual), 2), np.nan)
    for i, (f, xy) in enumerate(zip(frames_per_individual, xy_per_individual, strict=True)):
        rows = np.searchsorted(all_frames, np.asarray(f, np.int64))
        out[rows, i] = xy
    return all_frames, out


def _source_name(source_file: str | Sequence[str] | Path) -> str:
    if isinstance(source_file, str | Path):
        return str(source_file) or "<array>"
    items = list(source_file)
    return str(items[0]) + (f" (+{len(items) - 1} files)" if len(items) > 1 else "")
