"""TRex output: one ``.npz`` per individual with ``X``, ``Y``, ``frame``/``time``, ``missing``."""

from __future__ import annotations

import re
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import xarray as xr

from cascadesweep.io._dataset import (
    TrajectoryError,
    TrajectoryWarning,
    align_by_frame,
    make_trajectories,
)
from cascadesweep.io._npy import check_npz

_NUMBER = re.compile(r"(\d+)")


def _natural_key(path: Path) -> tuple[object, ...]:
    return tuple(int(p) if p.isdigit() else p for p in _NUMBER.split(path.stem))


def trex_files(path: str | Path | Sequence[str | Path]) -> list[Path]:
    """The per-individual ``.npz`` files of a TRex export (a folder or a list of files)."""
    items = [Path(path)] if isinstance(path, str | Path) else [Path(p) for p in path]
    files: list[Path] = []
    for item in items:
        if item.is_dir():
            files.extend(p for p in item.iterdir() if p.suffix == ".npz")
        else:
            files.append(item)
    if not files:
        raise TrajectoryError(f"no TRex .npz files in {[str(i) for i in items]}")
    return sorted(set(files), key=_natural_key)


def _individual_name(path: Path, common: str) -> str:
    stem = path.stem
    name = stem[len(common) :] if common and stem.startswith(common) else stem
    return name.lstrip("_") or stem


def load_trex(path: str | Path | Sequence[str | Path], *, fps: float | None = None) -> xr.Dataset:
    """Read a TRex export: a folder of ``.npz`` files, or the files themselves.

    Each file holds one individual: ``X``, ``Y`` (in TRex's calibrated units,
    cm when the arena was calibrated), ``frame`` (or ``time``) and
    ``missing`` (1 where TRex lost it; such rows, and ``inf`` values, become
    NaN). Individuals are aligned on the union of their frames. Names are
    the file stems without their common prefix (``fish0``, ``fish1``...).

    The frame rate: ``fps`` when given; otherwise inferred from ``time``.
    TRex writes ``time`` at the video's *playback* rate, which can differ
    from the recording rate (the shared locust data were recorded at 5 fps
    and play back at 30 fps), so pass ``fps`` when you know it; a warning
    says when it was inferred.
    """
    files = trex_files(path)
    common = _common_prefix([f.stem for f in files])
    frames, xys, names, periods = [], [], [], []
    for f in files:
        try:
            check_npz(f)
            with np.load(f, allow_pickle=False) as z:
                keys = set(z.files)
                need = {"X", "Y"}
                if not need <= keys or not ({"frame", "time"} & keys):
                    raise TrajectoryError(
                        f"{f}: not a TRex export (needs X, Y and frame or time; "
                        f"has {sorted(keys)[:12]}...)"
                    )
                x = np.asarray(z["X"], np.float64).ravel()
                y = np.asarray(z["Y"], np.float64).ravel()
                t = np.asarray(z["time"], np.float64).ravel() if "time" in keys else None
                fr = np.asarray(z["frame"], np.float64).ravel() if "frame" in keys else None
                miss = np.asarray(z["missing"]).ravel() if "missing" in keys else None
        except TrajectoryError:
            raise
        except (OSError, ValueError, EOFError) as exc:
            raise TrajectoryError(f"{f}: cannot read as .npz ({exc})") from exc
        lengths = {"X": x.size, "Y": y.size}
        if fr is not None:
            lengths["frame"] = fr.size
        if t is not None:
            lengths["time"] = t.size
        if miss is not None:
            lengths["missing"] = miss.size
        if len(set(lengths.values())) != 1:
            raise TrajectoryError(f"{f}: columns have different lengths {lengths}")
        if fr is not None:
            fr_idx = fr.astype(np.int64)
        else:
            assert t is not None
            period = float(np.median(np.diff(t))) if t.size > 1 else float("nan")
            fr_idx = (np.round((t - t[0]) / period) if period > 0 else np.arange(t.size)).astype(
                np.int64
            )
        if t is not None and t.size > 1:
            dt = np.diff(t) / np.maximum(np.diff(fr_idx), 1)
            periods.append(float(np.median(dt)))
        xy = np.stack([x, y], axis=1)
        if miss is not None:
            xy[miss.astype(bool)] = np.nan
        frames.append(fr_idx)
        xys.append(xy)
        names.append(_individual_name(f, common))
    for f, fr_idx in zip(files, frames, strict=True):
        if fr_idx.size > 1 and np.any(np.diff(fr_idx) <= 0):
            raise TrajectoryError(f"{f}: frame indices are not strictly increasing")
    frame, pos = align_by_frame(frames, xys)
    fps_source = "given" if fps else ""
    if fps is None and periods and np.isfinite(np.median(periods)) and np.median(periods) > 0:
        fps = float(round(1.0 / float(np.median(periods)), 6))
        fps_source = "inferred from TRex 'time' (playback rate)"
        warnings.warn(
            f"{files[0].parent}: frame rate {fps:g} fps inferred from the 'time' column, "
            "which TRex writes at the video's playback rate; pass fps if the recording "
            "rate differs",
            TrajectoryWarning,
            stacklevel=2,
        )
    return make_trajectories(
        pos,
        fps=fps,
        individuals=names,
        frames=frame,
        space_unit="cm (TRex calibration)",
        source_software="TRex",
        source_file=[str(f) for f in files],
        fps_source=fps_source,
    )


def _common_prefix(stems: Sequence[str]) -> str:
    if not stems:
        return ""
    prefix = stems[0]
    for s in stems[1:]:
        while not s.startswith(prefix):
            prefix = prefix[:-1]
    # never cut into a trailing number or word: back up to the last separator
    cut = max(prefix.rfind("_"), prefix.rfind("-"))
    return prefix[: cut + 1] if cut >= 0 else ""
