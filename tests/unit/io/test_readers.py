"""Readers: real files (shared TRex export, trajectorytools' bundled arrays) and small files."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from tracks_helpers import tracks_seeded_rng  # noqa: F401 (rng: the tracked-data seed)

from cascadesweep.io import (
    TrajectoryError,
    TrajectoryWarning,
    detect_format,
    load_trajectories,
)


def _positions(rng: np.random.Generator, t: int = 50, n: int = 3) -> np.ndarray:
    return rng.uniform(0, 100, (t, n, 2))


def _check_layout(ds: xr.Dataset, shape: tuple[int, int]) -> None:
    assert ds["position"].dims == ("time", "individual", "space")
    assert ds["position"].shape == (*shape, 2)
    assert list(ds["space"].values) == ["x", "y"]
    assert "frame" in ds.coords
    for key in ("fps", "time_unit", "space_unit", "source_software", "source_file"):
        assert key in ds.attrs


# --- real data ----------------------------------------------------------------------


def test_trex_shared_locusts(trex_locusts: Path):
    ds = load_trajectories(trex_locusts, fps=5)
    _check_layout(ds, (4545, 15))
    assert ds.attrs["fps"] == 5 and ds.attrs["source_software"] == "TRex"
    assert sorted(ds["individual"].values, key=lambda s: int(s[4:])) == [
        f"fish{i}" for i in range(15)
    ]
    # compare one individual with the raw file: missing rows (flag or inf) are NaN
    raw = np.load(trex_locusts / "locusts_20250117_15_5fps_fish11.npz")
    x = ds["position"].sel(individual="fish11", space="x").values
    n = raw["X"].size  # fish11 has fewer frames than the others
    assert n < 4545 and np.isnan(x[n:]).all()
    lost = (raw["missing"] == 1) | ~np.isfinite(raw["X"])
    np.testing.assert_array_equal(np.isnan(x[:n]), lost)
    np.testing.assert_allclose(x[:n][~lost], raw["X"][~lost].astype(np.float64))
    np.testing.assert_allclose(ds["time"].values[:3], [0.0, 0.2, 0.4])


def test_trex_fps_inferred_with_warning(trex_locusts: Path):
    files = sorted(trex_locusts.glob("*fish1[0-2].npz"))
    with pytest.warns(TrajectoryWarning, match="playback"):
        ds = load_trajectories(files)
    assert ds.sizes["individual"] == 3
    assert ds.attrs["fps"] == pytest.approx(30.0, rel=1e-3)  # TRex 'time' is at playback rate


def test_trajectorytools_idtrackerai_dict(trajectorytools_data: Path):
    path = trajectorytools_data / "test_trajectories_idtrackerai.npy"
    assert detect_format(path) == "idtrackerai"
    ds = load_trajectories(path, allow_pickle=True)  # a file we trust: trajectorytools' own
    raw = np.load(path, allow_pickle=True).item()
    _check_layout(ds, raw["trajectories"].shape[:2])
    assert ds.attrs["fps"] == raw["frames_per_second"]
    np.testing.assert_array_equal(ds["position"].values, raw["trajectories"])
    assert "confidence" in ds
    assert load_trajectories(path, fps=10.0, allow_pickle=True).attrs["fps"] == 10.0  # override


def test_trajectorytools_plain_array(trajectorytools_data: Path):
    path = trajectorytools_data / "test_trajectories.npy"
    assert detect_format(path) == "array"
    ds = load_trajectories(path, fps=32)
    raw = np.load(path)
    _check_layout(ds, raw.shape[:2])
    np.testing.assert_array_equal(ds["position"].values, raw)


# --- small files, every format ------------------------------------------------------


def test_idtrackerai_npy_written(tmp_path: Path, rng: np.random.Generator):
    pos = _positions(rng)
    pos[5, 1] = np.nan
    path = tmp_path / "trajectories.npy"
    content = {
        "trajectories": pos,
        "frames_per_second": 20,
        "id_probabilities": np.ones((50, 3, 1)),
    }
    np.save(path, np.array(content, dtype=object), allow_pickle=True)
    ds = load_trajectories(tmp_path, allow_pickle=True)  # the session folder works too
    np.testing.assert_array_equal(ds["position"].values, pos)
    assert ds.attrs["fps"] == 20 and list(ds["individual"].values) == ["id1", "id2", "id3"]


def test_idtrackerai_txt(tmp_path: Path, rng: np.random.Generator):
    pos = np.round(_positions(rng, 10, 2), 2)
    pos[3, 0] = np.nan
    header = "X1\tY1\tProbId1\tX2\tY2\tProbId2"
    rows = [
        "\t".join(f"{v:.2f}" if np.isfinite(v) else "NaN" for v in (*p[0], 0.9, *p[1], 0.8))
        for p in pos
    ]
    path = tmp_path / "trajectories.txt"
    path.write_text("\n".join([header, *rows]) + "\n")
    assert detect_format(path) == "idtrackerai"
    ds = load_trajectories(path, fps=25)
    np.testing.assert_allclose(ds["position"].values, pos)
    np.testing.assert_allclose(ds["confidence"].values, np.tile([0.9, 0.8], (10, 1)))


def test_idtrackerai_txt_missing_column(tmp_path: Path):
    path = tmp_path / "trajectories.txt"
    path.write_text("X1\tY1\tX2\n1\t2\t3\n")
    with pytest.raises(TrajectoryError, match=r"Y2"):
        load_trajectories(path)


def _write_trex(folder: Path, frames: list[np.ndarray], xs: list[np.ndarray]) -> None:
    folder.mkdir()
    for i, (f, x) in enumerate(zip(frames, xs, strict=True)):
        missing = ~np.isfinite(x)
        np.savez(
            folder / f"exp_3_20fps_fish{i}.npz",
            X=x.astype(np.float32),
            Y=(2 * x).astype(np.float32),
            frame=f.astype(np.float32),
            time=(f / 20.0).astype(np.float32),
            missing=missing.astype(np.float32),
        )


def test_trex_written_alignment_and_missing(tmp_path: Path):
    f0, f1 = np.arange(0, 10), np.arange(3, 12)
    x0 = np.arange(10.0)
    x1 = np.arange(9.0) + 100
    x1[2] = np.inf  # TRex writes inf for lost positions
    _write_trex(tmp_path / "trex", [f0, f1], [x0, x1])
    ds = load_trajectories(tmp_path / "trex", fps=20)
    assert list(ds["individual"].values) == ["fish0", "fish1"]
    np.testing.assert_array_equal(ds["frame"].values, np.arange(12))
    x = ds["position"].sel(space="x").values
    assert np.isnan(x[:3, 1]).all() and np.isnan(x[10:, 0]).all()
    assert np.isnan(x[5, 1])  # the inf row
    assert x[6, 1] == 103 and x[4, 0] == 4
    np.testing.assert_array_equal(
        ds["position"].sel(space="y").values[4], [8, 202]
    )  # frame 4 is fish1 row 1


def test_trex_inconsistent_columns(tmp_path: Path):
    folder = tmp_path / "bad"
    folder.mkdir()
    np.savez(folder / "a_fish0.npz", X=np.zeros(5), Y=np.zeros(4), frame=np.arange(5.0))
    with pytest.raises(TrajectoryError, match="different lengths"):
        load_trajectories(folder)


def test_plain_array_and_bad_shape(tmp_path: Path, rng: np.random.Generator):
    pos = _positions(rng)
    np.save(tmp_path / "pos.npy", pos)
    ds = load_trajectories(tmp_path / "pos.npy")
    np.testing.assert_array_equal(ds["position"].values, pos)
    assert ds.attrs["time_unit"] == "frames"
    np.save(tmp_path / "bad.npy", np.zeros((10, 3, 3)))
    with pytest.raises(TrajectoryError, match=r"\(10, 3, 3\)"):
        load_trajectories(tmp_path / "bad.npy")


def test_csv_long(tmp_path: Path, rng: np.random.Generator):
    pos = _positions(rng, 6, 2)
    lines = ["frame,individual,x,y,likelihood"]
    for i, name in enumerate(["ant", "bee"]):
        for t in range(6):
            if (name, t) == ("bee", 2):
                continue  # a missing row
            lines.append(f"{t},{name},{pos[t, i, 0]:.17g},{pos[t, i, 1]:.17g},0.9")
    path = tmp_path / "long.csv"
    path.write_text("\n".join(lines[:1] + lines[1:][::-1]))  # rows in any order
    assert detect_format(path) == "csv"
    ds = load_trajectories(path, fps=10)
    assert list(ds["individual"].values) == ["bee", "ant"]  # order of appearance
    expect = pos[:, ::-1].copy()
    expect[2, 0] = np.nan
    np.testing.assert_allclose(ds["position"].values, expect)


def test_csv_long_duplicate_frame(tmp_path: Path):
    path = tmp_path / "dup.csv"
    path.write_text("frame,id,x,y\n0,a,1,1\n0,a,2,2\n")
    with pytest.raises(TrajectoryError, match="several rows"):
        load_trajectories(path)


def test_csv_wide(tmp_path: Path, rng: np.random.Generator):
    pos = _positions(rng, 5, 2)
    lines = ["frame,x_a,y_a,b_x,b_y"]
    lines += [f"{t + 10}," + ",".join(f"{v:.17g}" for v in pos[t].ravel()) for t in range(5)]
    path = tmp_path / "wide.csv"
    path.write_text("\n".join(lines))
    ds = load_trajectories(path)
    assert list(ds["individual"].values) == ["a", "b"]
    np.testing.assert_array_equal(ds["frame"].values, np.arange(10, 15))
    np.testing.assert_allclose(ds["position"].values, pos)


def test_csv_wide_unpaired(tmp_path: Path):
    path = tmp_path / "wide.csv"
    path.write_text("x_a,y_a,x_b\n1,2,3\n")
    with pytest.raises(TrajectoryError, match="incomplete pairs"):
        load_trajectories(path)


def _movement_ds(pos: np.ndarray, keypoints: bool) -> xr.Dataset:
    # movement's layout: position (time, space, keypoints, individuals), attrs fps, time_unit
    t, n, _ = pos.shape
    arr = np.transpose(pos, (0, 2, 1))  # time, space, individuals
    dims: tuple[str, ...] = ("time", "space", "individuals")
    coords: dict[str, object] = {
        "time": np.arange(t) / 30.0,
        "space": ["x", "y"],
        "individuals": [f"mouse{i}" for i in range(n)],
    }
    if keypoints:
        arr = np.stack([arr - 1.0, arr + 1.0], axis=2)  # nose/tail around the centroid
        dims = ("time", "space", "keypoints", "individuals")
        coords["keypoints"] = ["nose", "tail"]
    return xr.Dataset(
        {"position": (dims, arr)},
        coords=coords,
        attrs={"fps": 30.0, "time_unit": "seconds", "source_software": "SLEAP"},
    )


@pytest.mark.parametrize("container", ["nc", "zarr"])
def test_movement_netcdf_and_zarr(tmp_path: Path, rng: np.random.Generator, container: str):
    pos = _positions(rng, 8, 2)
    src = _movement_ds(pos, keypoints=True)
    path = tmp_path / f"poses.{container}"
    if container == "nc":
        src.to_netcdf(path)
    else:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # zarr's warning about unspecified string dtypes
            src.to_zarr(path, zarr_format=2, consolidated=True)
    assert detect_format(path) == "movement"
    ds = load_trajectories(path)
    np.testing.assert_allclose(ds["position"].values, pos)  # centroid of the keypoints
    np.testing.assert_array_equal(ds["frame"].values, np.arange(8))
    assert ds.attrs["fps"] == 30.0 and list(ds["individual"].values) == ["mouse0", "mouse1"]


def test_movement_without_keypoints(tmp_path: Path, rng: np.random.Generator):
    pos = _positions(rng, 8, 3)
    path = tmp_path / "boxes.nc"
    _movement_ds(pos, keypoints=False).to_netcdf(path)
    np.testing.assert_allclose(load_trajectories(path)["position"].values, pos)


def test_format_override_and_unknown(tmp_path: Path, rng: np.random.Generator):
    pos = _positions(rng)
    np.save(tmp_path / "pos.dat.npy", pos)
    with pytest.raises(TrajectoryError, match=r"not an idtracker\.ai dictionary"):
        load_trajectories(tmp_path / "pos.dat.npy", format="idtrackerai")
    (tmp_path / "x.weird").write_text("hello")
    with pytest.raises(TrajectoryError, match="cannot tell the format"):
        load_trajectories(tmp_path / "x.weird")
    with pytest.raises(TrajectoryError, match="format must be one of"):
        load_trajectories(tmp_path / "pos.dat.npy", format="excel")


def test_unreadable_and_absent_files(tmp_path: Path):
    with pytest.raises(TrajectoryError, match="do not exist"):
        load_trajectories(tmp_path / "nope.npy")
    (tmp_path / "broken.npy").write_bytes(b"not a numpy file at all")
    with pytest.raises(TrajectoryError, match=r"broken\.npy"):
        load_trajectories(tmp_path / "broken.npy")
    (tmp_path / "broken.npz").write_bytes(b"PK garbage")
    with pytest.raises(TrajectoryError, match=r"broken\.npz"):
        load_trajectories(tmp_path / "broken.npz")
    (tmp_path / "empty.csv").write_text("")
    with pytest.raises(TrajectoryError, match=r"empty\.csv"):
        load_trajectories(tmp_path / "empty.csv")
