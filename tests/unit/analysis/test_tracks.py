"""The tracked-data analysis: active counts, catalogue and members, threshold scan, bad input."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr
from tracks_helpers import (
    planted_leader_group,
    tracks_seeded_rng,  # noqa: F401 (rng: the tracked-data seed)
    walk_from_turns,
)

from cascadesweep.analysis.tracks import (
    TrackSettings,
    count_active_frames,
    select_threshold_interval,
    threshold_scan,
)
from cascadesweep.analysis.trajectories import TrajectoryWarning
from cascadesweep.catalogue import validate_catalogue
from cascadesweep.choices import NullForm
from cascadesweep.errors import InputError
from cascadesweep.io import make_trajectories
from cascadesweep.jobs.track_pipeline import analyse_tracks

SMALL = TrackSettings(thresholds=(0.2, 0.3, 0.4), min_avalanches=20, trace_frames=50)


@pytest.fixture(scope="module")
def leader_group() -> xr.Dataset:
    """12 walkers whose turns are those of a planted leader and its followers."""
    return planted_leader_group()


@pytest.fixture(scope="module")
def leader_result(leader_group: xr.Dataset):
    return analyse_tracks(leader_group, SMALL)


def test_count_active_frames_against_numpy(rng: np.random.Generator):
    phi = rng.uniform(0, np.pi, (500, 7))
    phi[rng.random(phi.shape) < 0.2] = np.nan
    thr = np.array([0.2, 1.0, 2.5])
    with np.errstate(invalid="ignore"):
        expect = (phi[:, :, None] > thr).sum(axis=1)
    np.testing.assert_array_equal(count_active_frames(phi, thr), expect)


def test_catalogue_members_match_the_turning_angles(leader_result):
    cat = leader_result.catalogue
    validate_catalogue(cat)
    phi = leader_result.phi.values
    off_i, cnt_i = cat["initiator_offset"].values, cat["initiator_count"].values
    off_p, cnt_p = cat["participant_offset"].values, cat["participant_count"].values
    ini, par = cat["initiators"].values, cat["participants"].values
    np.testing.assert_array_equal(cnt_i, cat["n_initiators"].values)
    rows = np.random.default_rng(0).choice(cat.sizes["avalanche"], 200, replace=False)
    for a in rows:
        th, s, d = float(cat["threshold"][a]), int(cat["start"][a]), int(cat["duration"][a])
        active = phi[s : s + d] > th
        assert set(ini[off_i[a] : off_i[a] + cnt_i[a]]) == set(np.flatnonzero(active[0]))
        assert set(par[off_p[a] : off_p[a] + cnt_p[a]]) == set(np.flatnonzero(active.any(0)))
        assert active.sum() == int(cat["size"][a])
        assert (np.isnan(phi[s - 1]) | (phi[s - 1] <= th)).all() if s > 0 else True


def test_planted_leader_found_through_the_whole_pipeline(leader_result):
    # positions -> smoothing -> stencils -> turning angles keep the leader one frame ahead
    assert "f0" in leader_result.flagged_individuals()
    lead = leader_result.leadership
    chi = lead["chi"].values
    assert lead["outside"].values[:, 0].all()
    assert (chi[:, 0] > lead["chi_null_high"].values[:, 0]).all()
    assert (np.nanargmax(chi, axis=1) == 0).all()


def test_scan_and_null_side_by_side(leader_result):
    scan = leader_result.scan
    for name in ("n_avalanches", "null_n_avalanches", "rel_fluct_size", "analytic_Q"):
        assert scan[name].shape == (3,)
    cat = leader_result.catalogue
    n = [int((cat["threshold"] == t).sum()) for t in scan["threshold"].values]
    np.testing.assert_array_equal(scan["n_avalanches"].values, n)
    # cascades make the data's durations longer than the shuffled data's
    assert (scan["mean_duration"] > scan["null_mean_duration"]).values.all()
    assert leader_result.null_catalogue.attrs["data"].startswith("tracked, randomised")


def test_interval_rule_by_hand():
    thr = np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    scan = xr.Dataset(
        {
            "n_avalanches": ("threshold", [50, 2000, 1500, 1200, 1100, 900]),
            "rel_fluct_size": ("threshold", [3.0, 2.0, 1.5, 0.9, 1.2, 1.1]),
            "rel_fluct_duration": ("threshold", [2.0, 1.5, 1.2, 1.1, 1.1, 1.05]),
        },
        coords={"threshold": thr},
    )
    assert select_threshold_interval(scan, 1000, 1.0) == (0.2, 0.3)
    assert select_threshold_interval(scan, 800, 1.0) == (0.2, 0.3)  # two runs of 2: the lowest
    scan["rel_fluct_size"][2] = 0.5
    assert select_threshold_interval(scan, 800, 1.0) == (0.5, 0.6)  # the longest run wins
    assert select_threshold_interval(scan, 5000, 1.0) is None


def test_threshold_scan_relative_fluctuations():
    rec = [np.array([[2, 1, 0, -1, 1], [6, 3, 5, -1, 2]])]
    scan = threshold_scan(np.array([0.5]), rec, np.array([0]))
    assert float(scan["rel_fluct_size"][0]) == pytest.approx(np.std([2, 6]) / 4)
    assert float(scan["mean_duration"][0]) == 2.0


def test_single_individual_and_too_few_frames(rng: np.random.Generator):
    one = make_trajectories(rng.uniform(0, 10, (100, 1, 2)), individuals=["solo"])
    with pytest.raises(InputError, match=r"at least 2 individuals.*'solo'"):
        analyse_tracks(one, SMALL)
    short = make_trajectories(rng.uniform(0, 10, (6, 3, 2)))
    with pytest.raises(InputError, match="too few frames: 6, need at least 8"):
        analyse_tracks(short, SMALL)


def test_all_nan_individual_is_named_and_left_out(rng: np.random.Generator):
    pos = walk_from_turns(rng, rng.uniform(0, 1, (300, 4)))
    pos[:, 2] = np.nan
    ds = make_trajectories(pos, individuals=["a", "b", "ghost", "d"])
    with pytest.warns(TrajectoryWarning, match=r"\['ghost'\] have no position"):
        res = analyse_tracks(ds, SMALL)
    assert res.individuals == ["a", "b", "d"]
    pos[:, 1] = np.nan
    pos[:, 3] = np.nan
    with pytest.warns(TrajectoryWarning), pytest.raises(InputError, match="got 1"):
        analyse_tracks(make_trajectories(pos), SMALL)


def test_settings_report_every_problem():
    bad = TrackSettings(
        thresholds=(0.5, 0.2), smooth_window=4, level=2.0, min_duration=-1, null_form="papre"
    )
    with pytest.raises(InputError) as err:
        bad.validate()
    msg = str(err.value)
    for part in ("strictly increasing", "smooth_window", "level", "min_duration"):
        assert part in msg
    assert "null_form must be one of 'exact', 'paper', got 'papre'" in msg


def test_settings_take_the_null_form_by_name():
    settings = TrackSettings(null_form="paper")  # type: ignore[arg-type]
    assert settings.null_form is NullForm.PAPER
    settings.validate()
    assert settings.as_dict()["null_form"] == "paper"
    assert type(settings.as_dict()["null_form"]) is str  # a plain JSON value for attributes
