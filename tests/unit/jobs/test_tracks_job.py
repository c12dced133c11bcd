"""The tracks job's output folder: complete or absent, readable back, permissions by the umask."""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from tracks_helpers import TRACKS_FIGURES, planted_leader_group

from cascadesweep.analysis.tracks import TrackSettings
from cascadesweep.errors import StoreError
from cascadesweep.jobs import tracks as tracks_job
from cascadesweep.jobs.track_pipeline import analyse_tracks
from cascadesweep.jobs.tracks import write_track_analysis

SMALL = TrackSettings(thresholds=(0.2, 0.3, 0.4), min_avalanches=20, trace_frames=50)


@pytest.fixture(scope="module")
def leader_result():
    return analyse_tracks(planted_leader_group(), SMALL)


def test_write_is_all_or_nothing(leader_result, tmp_path: Path, monkeypatch):
    out = tmp_path / "analysis"
    write_track_analysis(leader_result, out, figures=False)
    cat = xr.open_zarr(out / "catalogue.zarr", consolidated=False).load()
    xr.testing.assert_identical(cat, leader_result.catalogue)
    summary = json.loads((out / "exponents.json").read_text())
    assert summary["individuals"] == leader_result.individuals
    assert "f0" in summary["outside_null_interval"]
    lead = xr.open_zarr(out / "analysis.zarr", consolidated=False)
    np.testing.assert_array_equal(lead["chi"].values, leader_result.leadership["chi"].values)
    with pytest.raises(StoreError, match="already exists"):
        write_track_analysis(leader_result, out)
    # movement's layout and names: individuals as a coordinate of names, time, fps/time_unit
    phi = xr.open_zarr(out / "turning_angles.zarr", consolidated=False)
    assert phi["turning_angle"].dims == ("time", "individuals")
    assert list(phi["individuals"].values) == leader_result.individuals
    assert {"fps", "time_unit", "source_software"} <= set(phi.attrs)
    assert phi["turning_angle"].attrs["units"] == "rad"
    # --overwrite: the complete new folder replaces the old one, nothing else is left
    (out / "stale.txt").write_text("old")
    write_track_analysis(leader_result, out, figures=False, overwrite=True)
    assert not (out / "stale.txt").exists() and (out / "exponents.json").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["analysis"]

    def crash(*args, **kwargs):
        raise RuntimeError("disk full while plotting")

    monkeypatch.setattr(tracks_job, "save_figures", crash)
    with pytest.raises(RuntimeError, match="disk full"):
        write_track_analysis(leader_result, tmp_path / "second")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["analysis"]  # no partial folder


def test_output_folder_and_figures_follow_the_umask(leader_result, tmp_path: Path):
    old = os.umask(0o027)
    try:
        out = write_track_analysis(leader_result, tmp_path / "analysis", figures=True)
    finally:
        os.umask(old)
    assert stat.S_IMODE(out.stat().st_mode) == 0o750  # not mkdtemp's 0o700
    assert stat.S_IMODE((out / "figures").stat().st_mode) == 0o750
    for name in ("exponents.json", "leadership.csv", "figures/leadership.png"):
        assert stat.S_IMODE((out / name).stat().st_mode) == 0o640, name
    figs = sorted(p.name for p in (out / "figures").iterdir())
    assert figs == TRACKS_FIGURES  # and no temporaries left beside them
