"""CSV tables of positions, long (one row per frame and individual) or wide (one row per frame).

Long layout
    columns ``frame`` (or ``time``), ``individual`` (or ``id``, ``track``,
    ``track_id``), ``x``, ``y``; any order, case-insensitive, extra columns
    ignored.
Wide layout
    optional ``frame`` (or ``time``) column, then one ``x``/``y`` pair per
    individual named ``x_<name>``/``y_<name>``, ``<name>_x``/``<name>_y`` or
    ``x<name>``/``y<name>`` (idtracker.ai's ``X1``/``Y1`` included).
"""

from __future__ import annotations

import csv
import re
from pathlib import Path

import numpy as np
import pandas as pd
import xarray as xr

from cascadesweep.io._dataset import TrajectoryError, align_by_frame, make_trajectories

_ID_COLUMNS = ("individual", "individuals", "id", "track", "track_id", "identity")
_FRAME_COLUMNS = ("frame", "frame_idx", "frames")
_TIME_COLUMNS = ("time", "t", "seconds")
_WIDE = (
    re.compile(r"^(?P<axis>[xy])[_\-\s]?(?P<name>.+)$", re.IGNORECASE),
    re.compile(r"^(?P<name>.+?)[_\-\s](?P<axis>[xy])$", re.IGNORECASE),
)


def _read(path: str | Path) -> pd.DataFrame:
    try:
        df = pd.read_csv(path, sep=None, engine="python")
    except (
        OSError,
        UnicodeDecodeError,
        csv.Error,
        pd.errors.ParserError,
        pd.errors.EmptyDataError,
    ) as exc:
        raise TrajectoryError(f"{path}: cannot read as CSV ({exc})") from exc
    if df.empty:
        raise TrajectoryError(f"{path}: no rows")
    return df


def _find(columns: dict[str, str], names: tuple[str, ...]) -> str | None:
    for n in names:
        if n in columns:
            return columns[n]
    return None


def is_long_table(columns: list[str]) -> bool:
    """True when the columns name an individual, x and y (the long layout)."""
    low = {c.lower().strip(): c for c in columns}
    return _find(low, _ID_COLUMNS) is not None and "x" in low and "y" in low


def _frames_from(df: pd.DataFrame, low: dict[str, str], fps: float | None) -> np.ndarray | None:
    col = _find(low, _FRAME_COLUMNS)
    if col is not None:
        return df[col].to_numpy()
    col = _find(low, _TIME_COLUMNS)
    if col is not None:
        t = df[col].to_numpy(np.float64)
        if fps is None:
            raise TrajectoryError(
                f"the table has a time column {col!r} but no frame column: pass fps"
            )
        return np.round(t * fps)
    return None


def load_csv(path: str | Path, *, fps: float | None = None, layout: str = "auto") -> xr.Dataset:
    """Read a CSV of positions (long or wide layout, detected from the header)."""
    df = _read(path)
    cols = [str(c) for c in df.columns]
    if layout == "auto":
        layout = "long" if is_long_table(cols) else "wide"
    low = {c.lower().strip(): c for c in cols}
    if layout == "long":
        return _load_long(df, low, path, fps)
    if layout == "wide":
        return _load_wide(df, low, path, fps)
    raise TrajectoryError(f"layout must be 'auto', 'long' or 'wide', got {layout!r}")


def _numeric(df: pd.DataFrame, col: str, path: str | Path) -> np.ndarray:
    try:
        return pd.to_numeric(df[col], errors="raise").to_numpy(np.float64)
    except (ValueError, TypeError) as exc:
        raise TrajectoryError(f"{path}: column {col!r} is not numeric ({exc})") from exc


def _load_long(
    df: pd.DataFrame, low: dict[str, str], path: str | Path, fps: float | None
) -> xr.Dataset:
    id_col = _find(low, _ID_COLUMNS)
    if id_col is None or "x" not in low or "y" not in low:
        raise TrajectoryError(f"{path}: a long table needs individual, x and y columns")
    frame = _frames_from(df, low, fps)
    if frame is None:
        raise TrajectoryError(f"{path}: a long table needs a frame (or time) column")
    frame = np.asarray(frame, np.float64)
    if not np.isfinite(frame).all():
        raise TrajectoryError(f"{path}: the frame column has missing values")
    x, y = _numeric(df, low["x"], path), _numeric(df, low["y"], path)
    ids = df[id_col].astype(str).to_numpy()
    names = list(dict.fromkeys(ids))
    frames, xys = [], []
    for name in names:
        sel = ids == name
        f = frame[sel].astype(np.int64)
        order = np.argsort(f, kind="stable")
        f = f[order]
        dup = f[1:][np.diff(f) == 0]
        if dup.size:
            raise TrajectoryError(
                f"{path}: individual {name!r} has several rows for frame(s) {dup[:5].tolist()}"
            )
        frames.append(f)
        xys.append(np.stack([x[sel][order], y[sel][order]], axis=1))
    all_frames, pos = align_by_frame(frames, xys)
    return make_trajectories(
        pos,
        fps=fps,
        individuals=names,
        frames=all_frames,
        space_unit="unknown",
        source_software="csv (long)",
        source_file=str(path),
    )


def _load_wide(
    df: pd.DataFrame, low: dict[str, str], path: str | Path, fps: float | None
) -> xr.Dataset:
    frame = _frames_from(df, low, fps)
    skip = {low[c] for c in (*_FRAME_COLUMNS, *_TIME_COLUMNS) if c in low}
    pairs: dict[str, dict[str, str]] = {}
    for col in df.columns:
        col = str(col)
        if col in skip:
            continue
        for pattern in _WIDE:
            m = pattern.match(col.strip())
            if m:
                pairs.setdefault(m.group("name"), {})[m.group("axis").lower()] = col
                break
    incomplete = {name: sorted(p) for name, p in pairs.items() if set(p) != {"x", "y"}}
    if not pairs or incomplete:
        raise TrajectoryError(
            f"{path}: a wide table needs x/y column pairs per individual (x_<name>, y_<name>); "
            + (f"incomplete pairs: {incomplete}" if incomplete else f"columns: {list(df.columns)}")
        )
    names = list(pairs)
    pos = np.stack(
        [
            np.stack([_numeric(df, pairs[n]["x"], path), _numeric(df, pairs[n]["y"], path)], 1)
            for n in names
        ],
        axis=1,
    )
    return make_trajectories(
        pos,
        fps=fps,
        individuals=names,
        frames=None if frame is None else np.asarray(frame, np.int64),
        space_unit="unknown",
        source_software="csv (wide)",
        source_file=str(path),
    )
