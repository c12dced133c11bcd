"""Model trajectories: recorded positions -> netCDF (movement layout) -> reader, unchanged."""

from __future__ import annotations

import json
from functools import partial

import numpy as np
import pytest
import xarray as xr

from cascadesweep.io import TrajectoryError, detect_format, load_trajectories
from cascadesweep.io.export import to_movement_poses, write_netcdf
from cascadesweep.model import Simulation, make_params, simulate
from cascadesweep.recording import (
    RecordingError,
    TrajectoryRecording,
    individual_name,
    record_trajectories,
)

BASE = dict(L=5, eta=0.15, steps=700, warmup=120, perturb_every=60, threshold_factors=(2.5,))


params = partial(make_params, **BASE)  # keywords override BASE


def positions(traj: xr.Dataset) -> np.ndarray:
    """(time, individual, space) from the movement layout."""
    return traj["position"].isel(keypoints=0).transpose("time", "individuals", "space").values


def by_id(sim: Simulation) -> np.ndarray:
    out = np.empty((sim.params.n_particles, 2))
    out[sim.ids, 0] = sim.x
    out[sim.ids, 1] = sim.y
    return out


@pytest.mark.parametrize("variant", ["perturbed_leader", "switching_leader", "standard"])
def test_file_round_trip_is_exact(tmp_path, variant):
    p = params(variant=variant, seed=3)
    run = record_trajectories(p, TrajectoryRecording(frames=151, every=3, start=40))
    path = write_netcdf(run.trajectories, tmp_path / "school.nc")
    assert detect_format(path) == "movement"
    back = load_trajectories(path)  # the reader behind `cascadesweep tracks analyse`
    assert back["position"].dtype == np.float64  # stored as float64: identical, not close
    assert np.array_equal(back["position"].values, positions(run.trajectories))
    names = [individual_name(i) for i in range(p.n_particles)]
    assert [str(n) for n in back["individual"].values] == names
    assert back["frame"].values.tolist() == list(range(151))
    assert back.attrs["time_unit"] == "frames" and not np.isfinite(back.attrs["fps"])
    raw = xr.open_dataset(path)
    assert raw.attrs["source_software"] == "cascadesweep" and raw.attrs["ds_type"] == "poses"
    assert "fps" not in raw.attrs  # movement leaves it out when there is no frame rate
    assert raw["confidence"].dims == ("time", "keypoints", "individuals")
    assert json.loads(raw.attrs["model_parameters"])["variant"] == variant
    assert ("leader" in raw) == (variant != "standard")
    raw.close()


def test_positions_are_the_models_unwrapped():
    p = params(variant="perturbed_leader", seed=5)
    every, start, frames = 4, 25, 120
    run = record_trajectories(p, TrajectoryRecording(frames=frames, every=every, start=start))
    pos = positions(run.trajectories)
    sim = Simulation(p)
    sim.advance(p.warmup + start)
    for j in range(frames):
        if j:
            sim.advance(every)
        d = np.mod(pos[j], p.L) - by_id(sim)
        d -= p.L * np.round(d / p.L)
        assert np.max(np.abs(d)) < 1e-9, j
    # continuous tracks: each frame moves every * v0 at most (exactly v0 per step)
    step = np.linalg.norm(np.diff(pos, axis=0), axis=2)
    assert step.max() <= every * p.v0 * (1 + 1e-9)
    assert np.ptp(pos) > p.L  # some particle crossed the box: unwrapping was exercised


def test_recording_does_not_change_the_catalogue():
    p = params(variant="switching_leader", seed=9)
    run = record_trajectories(p, TrajectoryRecording(frames=300, every=1, start=10))
    ref = simulate(p)
    for name in ref.data_vars:
        assert np.array_equal(ref[name].values, run.catalogue[name].values), name
    assert run.catalogue.attrs["leader_id_final"] == ref.attrs["leader_id_final"]


def test_switching_leader_is_named_per_frame():
    p = params(variant="switching_leader", seed=2, perturb_every=30)
    every = 2
    run = record_trajectories(p, TrajectoryRecording(frames=200, every=every))
    traj = run.trajectories
    assert traj.attrs["leader_role"] == "switching" and traj.attrs["leader_name"] == ""
    sim = Simulation(p)
    sim.advance(p.warmup)
    want = []
    for j in range(200):
        if j:
            sim.advance(every)
        want.append(individual_name(sim.leader_id))
    assert [str(v) for v in traj["leader"].values] == want
    flagged = np.flatnonzero(traj["perturbation"].values)
    # perturbations fall on the steps warmup + k * 30; frame j holds the positions at step
    # warmup + 2 j, so the first frame after each (j = 15 k + 1) is flagged
    assert flagged.tolist() == list(range(1, 200, 15))
    changes = np.flatnonzero(traj["leader"].values[1:] != traj["leader"].values[:-1]) + 1
    assert set(changes) <= set(flagged)
    assert len(set(want)) > 3


def test_fixed_identity_leader_is_named():
    run = record_trajectories(params(variant="fixed_leader"), TrajectoryRecording(frames=20))
    assert run.trajectories.attrs["leader_name"] == "individual_0"
    assert set(map(str, run.trajectories["leader"].values)) == {"individual_0"}
    assert not run.trajectories["perturbation"].values.any()  # never perturbed


def test_singular_dimension_names_of_newer_movement_are_read(tmp_path):
    run = record_trajectories(params(), TrajectoryRecording(frames=30))
    newer = run.trajectories.rename({"keypoints": "keypoint", "individuals": "individual"})
    path = tmp_path / "newer.nc"
    newer.to_netcdf(path)
    back = load_trajectories(path)
    assert np.array_equal(back["position"].values, positions(run.trajectories))


@pytest.mark.parametrize(
    "kw,match",
    [
        (dict(frames=0), "frames: must be an integer >= 1, got 0"),
        (dict(frames=-3), "frames: must be an integer >= 1, got -3"),
        (dict(frames=2.5), "frames: must be an integer >= 1, got 2.5"),
        (dict(frames=True), "frames: must be an integer >= 1, got True"),
        (dict(frames=10, every=0), "every: must be an integer >= 1, got 0"),
        (dict(frames=10, start=-1), "start: must be an integer >= 0, got -1"),
        (dict(frames=702), "reach frame 701, beyond the run's 700 recorded steps; at most 701"),
        (dict(frames=10, every=90), r"every: 90 steps of v0=0.03 reach half the box"),
        (dict(frames=700, max_bytes=10_000), r"need 0\.3 MiB .* above the limit"),
    ],
)
def test_bad_recordings_are_refused_before_compute(monkeypatch, kw, match):
    def no_compute(*a, **k):
        raise AssertionError("computed before checking the recording")

    monkeypatch.setattr(Simulation, "advance", no_compute)
    with pytest.raises(RecordingError, match=match):
        record_trajectories(params(), TrajectoryRecording(**kw))


def test_memory_bound_is_the_stated_size():
    rec = TrajectoryRecording(frames=1000, max_bytes=1000 * 25 * 2 * 8)
    assert rec.nbytes(25) == 400_000
    assert rec.problems(params(steps=2000)) == []  # exactly at the bound: allowed
    tight = TrajectoryRecording(frames=1000, max_bytes=1000 * 25 * 2 * 8 - 1)
    assert any("record at most 999 frames" in m for m in tight.problems(params(steps=2000)))


def test_writer_refuses_to_overwrite_and_other_suffixes(tmp_path):
    ds = to_movement_poses(np.zeros((3, 2, 2)), ["a", "b"])
    path = write_netcdf(ds, tmp_path / "a.nc")
    with pytest.raises(TrajectoryError, match="already exists"):
        write_netcdf(ds, path)
    with pytest.raises(TrajectoryError, match="netCDF file name"):
        write_netcdf(ds, tmp_path / "a.csv")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.nc"]  # no temporary left
