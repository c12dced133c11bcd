"""netCDF and Zarr datasets in the layout of the ``movement`` package.

``movement`` keeps poses as ``position`` with dimensions ``time``, ``space``,
``keypoints`` (poses only) and ``individuals`` (any order; older releases put
``individuals`` second), attributes ``fps``, ``time_unit`` and
``source_software``. Keypoints are reduced to one point per individual: the
named ``keypoint`` or, by default, the mean of the keypoints present (the
centroid). ``movement`` 0.17 and later name the dimensions ``keypoint`` and
``individual``: both spellings are read.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr

from cascadesweep.io._dataset import TrajectoryError, make_trajectories


def _pickle_codecs(store: Path) -> list[str]:
    """Arrays of a Zarr store whose codecs unpickle (numcodecs' ``pickle``), from metadata."""
    found = []
    for meta in [*store.rglob(".zarray"), *store.rglob("zarr.json")]:
        try:
            text = meta.read_text()
        except (OSError, UnicodeDecodeError):
            continue
        if '"pickle"' in text:
            found.append(meta.parent.relative_to(store).as_posix() or ".")
    return sorted(found)


def open_movement_dataset(path: str | Path) -> xr.Dataset:
    """Open a movement netCDF file or Zarr store (format from the path).

    A Zarr store whose metadata name a ``pickle`` codec is refused before it
    is opened: decoding it would run any code the data name.
    """
    p = Path(path)
    if p.is_dir():
        pickled = _pickle_codecs(p)
        if pickled:
            raise TrajectoryError(
                f"{path}: arrays {pickled} are stored with a pickle codec; they are not read "
                "(unpickling runs code)"
            )
    try:
        if p.is_dir() or p.suffix == ".zarr":
            return xr.open_zarr(p, consolidated=None, chunks=None).load()
        with xr.open_dataset(p) as ds:
            return ds.load()
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise TrajectoryError(f"{path}: cannot open as netCDF/Zarr ({exc})") from exc


def from_movement_dataset(
    ds: xr.Dataset,
    *,
    fps: float | None = None,
    keypoint: str | None = None,
    source_file: str = "",
) -> xr.Dataset:
    """Convert a movement poses/bboxes dataset to the trajectories layout."""
    singular = {"keypoint": "keypoints", "individual": "individuals"}
    ds = ds.rename({k: v for k, v in singular.items() if k in ds.dims and v not in ds.dims})
    if "position" not in ds:
        raise TrajectoryError(
            f"{source_file}: no 'position' variable (variables: {list(ds.data_vars)})"
        )
    pos = ds["position"]
    need = {"time", "space", "individuals"}
    missing = need - set(pos.dims)
    extra = set(pos.dims) - need - {"keypoints"}
    if missing or extra:
        raise TrajectoryError(
            f"{source_file}: 'position' has dims {pos.dims}; expected time, space, "
            "individuals (and keypoints)"
        )
    if pos.sizes["space"] != 2:
        raise TrajectoryError(
            f"{source_file}: only 2-D positions are supported, 'space' has {pos.sizes['space']}"
        )
    if "keypoints" in pos.dims:
        if keypoint is not None:
            names = [str(k) for k in pos["keypoints"].values] if "keypoints" in pos.coords else []
            if keypoint not in names:
                raise TrajectoryError(f"{source_file}: keypoint {keypoint!r} not in {names}")
            pos = pos.sel(keypoints=keypoint)
        else:
            with np.errstate(invalid="ignore"):
                pos = pos.mean("keypoints", skipna=True)
    arr = pos.transpose("time", "individuals", "space").to_numpy().astype(np.float64)
    fps_source = "given" if fps else ""
    stored = ds.attrs.get("fps")
    if fps is None and stored is not None and np.isfinite(float(stored)) and float(stored) > 0:
        fps, fps_source = float(stored), "file (fps attribute)"
    frames = None
    if "time" in ds.coords:
        t = np.asarray(ds["time"].values, np.float64)
        unit = ds.attrs.get("time_unit", "frames")
        if unit == "seconds" and fps:
            frames = np.round(t * fps).astype(np.int64)
        elif unit != "seconds":
            frames = np.round(t).astype(np.int64)
    individuals = [str(v) for v in ds["individuals"].values] if "individuals" in ds.coords else None
    conf = None
    if "confidence" in ds and "keypoints" not in ds["confidence"].dims:
        c = ds["confidence"]
        if set(c.dims) == {"time", "individuals"}:
            conf = c.transpose("time", "individuals").to_numpy()
    return make_trajectories(
        arr,
        fps=fps,
        individuals=individuals,
        frames=frames,
        confidence=conf,
        space_unit=str(ds.attrs.get("space_unit", "pixels")),
        source_software=f"movement ({ds.attrs.get('source_software', 'unknown')})",
        source_file=source_file,
        fps_source=fps_source,
    )


def load_movement(
    path: str | Path, *, fps: float | None = None, keypoint: str | None = None
) -> xr.Dataset:
    """Read a movement dataset saved as netCDF (``.nc``) or Zarr (``.zarr``)."""
    return from_movement_dataset(
        open_movement_dataset(path), fps=fps, keypoint=keypoint, source_file=str(path)
    )
