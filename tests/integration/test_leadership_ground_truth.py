"""The tracked-data pipeline on model trajectories, where the leader is known.

A perturbed leader in a small, quiet school must be found; a school without a
leader (the standard model) must give no more flagged recordings than the
false discovery rate allows.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from scipy.stats import binom

from cascadesweep.analysis.leadership import analyse_leadership, fdr_flags
from cascadesweep.analysis.tracks import TrackSettings
from cascadesweep.io import load_trajectories
from cascadesweep.io.export import write_netcdf
from cascadesweep.jobs.track_pipeline import analyse_tracks
from cascadesweep.jobs.tracks import run_tracks_analyse
from cascadesweep.model import NoiseFloorWarning, make_params
from cascadesweep.recording import TrajectoryRecording, record_trajectories

THRESHOLDS = tuple(float(v) for v in np.round(np.geomspace(0.02, 0.8, 12), 4))
FDR = 0.1

pytestmark = pytest.mark.slow


def school(tmp_path, variant: str, eta: float, seed: int, frames: int):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NoiseFloorWarning)
        params = make_params(L=4, eta=eta, variant=variant, steps=frames, warmup=2000, seed=seed)
    run = record_trajectories(params, TrajectoryRecording(frames=frames))
    return write_netcdf(run.trajectories, tmp_path / f"{variant}-{seed}.nc")


def paper_null(result):
    cat = result.catalogue
    sel = [np.isclose(cat["threshold"].values, t) for t in THRESHOLDS]
    return analyse_leadership(
        result.phi.values,
        np.asarray(THRESHOLDS),
        [cat["start"].values[s] for s in sel],
        [cat["duration"].values[s] for s in sel],
        form="paper",
    )


def test_perturbed_leader_of_a_small_quiet_school_is_flagged(tmp_path):
    path = school(tmp_path, "perturbed_leader", eta=0.1, seed=11, frames=6000)
    settings = TrackSettings(thresholds=THRESHOLDS, min_avalanches=10, fdr=FDR)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # interval rule and exponent fits on few avalanches
        result, _ = run_tracks_analyse(
            [path], tmp_path / "out", settings=settings, figures=False, n_boot=0, track=False
        )
    assert "individual_0" in result.flagged_individuals()  # `tracks analyse --fdr 0.1`
    lead = result.leadership
    above = lead["fdr_flag"].values[:, 0] & (
        lead["chi"].values[:, 0] > lead["chi_null_mean"].values[:, 0]
    )
    assert above.any()  # flagged for leading more, not less, than chance
    summary = json.loads((tmp_path / "out" / "exponents.json").read_text())
    assert "individual_0" in summary["outside_null_interval"]
    for lead_ds in (lead, paper_null(result)):  # both null forms, one-sided
        assert fdr_flags(lead_ds, FDR, "greater").values[:, 0].any()


def test_no_leader_flags_within_the_fdr_bound(tmp_path):
    """Standard model: every flag is false.

    With every hypothesis true, Benjamini-Hochberg's FDR is the probability
    of at least one flag in a recording, at most q (independent or positively
    dependent p-values; those of one individual across thresholds are
    positively dependent). The R recordings are independent, so the number
    with a flag is at most Binomial(R, q): the bound is its 0.999 quantile
    (a test that a correct method fails once in a thousand seeds sets).
    """
    runs = 12
    bound = int(binom.ppf(0.999, runs, FDR))
    flagged = {"exact": 0, "paper": 0}
    settings = TrackSettings(thresholds=THRESHOLDS, min_avalanches=10)
    for seed in range(100, 100 + runs):
        path = school(tmp_path, "standard", eta=0.2, seed=seed, frames=5000)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            result = analyse_tracks(load_trajectories(path), settings)
        assert int(result.leadership["n_long_avalanches"].values.sum()) > 100  # data to test
        for form, lead in (("exact", result.leadership), ("paper", paper_null(result))):
            flagged[form] += int(fdr_flags(lead, FDR, "greater").values.any())
    assert flagged["exact"] <= bound, (flagged, bound)
    assert flagged["paper"] <= bound, (flagged, bound)
