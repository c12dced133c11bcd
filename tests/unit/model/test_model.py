"""Parameters, simulate(), determinism, chunking and checkpoints."""

from __future__ import annotations

import json
import math
import warnings
from functools import partial

import numpy as np
import pytest

from cascadesweep.catalogue import validate_catalogue
from cascadesweep.model import (
    NoiseFloorWarning,
    ParameterError,
    Simulation,
    SimulationStateError,
    make_params,
    simulate,
)

SMALL = dict(L=10, eta=0.2, steps=1500, warmup=300, perturb_every=50, threshold_factors=(2.5,))


small = partial(make_params, **SMALL)  # keywords override SMALL


@pytest.mark.parametrize(
    "field,value",
    [
        ("L", 1),
        ("L", 10_000),
        ("eta", 1.5),
        ("eta", -0.1),
        ("rho", 0.0),
        ("R", -1.0),
        ("R", 5.0),  # > L/3 for L = 10
        ("v0", 0.0),
        ("v0", 2.0),  # >= R
        ("steps", 0),
        ("warmup", -1),
        ("thresholds", (4.0,)),
        ("threshold_factors", (-1.0,)),
    ],
)
def test_bad_parameters_name_field_and_value(field, value):
    with pytest.raises(ParameterError) as err:
        make_params(**{**SMALL, field: value})
    msg = str(err.value)
    assert field in msg
    assert repr(value).strip("(),") in msg or str(value).strip("(),") in msg


def test_too_many_particles_refused_before_any_allocation():
    with pytest.raises(ParameterError, match=r"rho=64\.0"):
        make_params(L=4000, rho=64.0, eta=0.2)


def test_every_problem_reported_at_once():
    with pytest.raises(ParameterError) as err:
        make_params(L=10, eta=2.0, steps=0)
    assert "eta" in str(err.value) and "steps" in str(err.value)


def test_threshold_below_noise_floor_warns():
    with pytest.warns(NoiseFloorWarning, match=r"2\*pi\*eta"):
        make_params(**{**SMALL, "threshold_factors": (1.5,)})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        make_params(**SMALL)  # 2.5 pi eta is above the floor: no warning


def test_bad_arguments_of_simulate():
    with pytest.raises(ParameterError, match="chunk_steps"):
        simulate(small(), chunk_steps=0)
    with pytest.raises(ParameterError, match="params"):
        simulate({"L": 10})  # type: ignore[arg-type]


def test_catalogue_schema_and_attrs():
    params = small(thresholds=(1.4,), threshold_factors=(2.5, 2.8))
    calls = []
    ds = simulate(
        params, run_key="abc123", chunk_steps=400, progress=lambda d, t: calls.append((d, t))
    )
    validate_catalogue(ds)
    total = params.warmup + params.steps
    assert calls[-1] == (total, total)
    assert [d for d, _ in calls] == sorted(d for d, _ in calls) and len(calls) == math.ceil(
        total / 400
    )
    for key, value in params.canonical().items():
        stored = ds.attrs[key]
        expected = json.dumps(value, sort_keys=True) if isinstance(value, list | dict) else value
        if value is None:
            expected = "null"
        assert stored == expected, key
    for key in (
        "run_key",
        "seed",
        "package_version",
        "kernel_seconds",
        "particle_updates_per_second",
        "n_particles",
    ):
        assert key in ds.attrs
    assert ds.attrs["run_key"] == "abc123" and ds.attrs["n_particles"] == 100
    assert np.allclose(ds.threshold_value, sorted([1.4, 2.5 * math.pi * 0.2, 2.8 * math.pi * 0.2]))
    # every follower turn of every recorded frame is in the histogram
    assert int(ds.turning_hist.sum()) == (params.n_particles - 1) * params.steps
    assert ds.sizes["sample"] == params.steps // params.sample_every
    assert ds.activity.shape == (3, min(params.trace_frames, params.steps))
    # the activity trace and the catalogue agree: sizes of avalanches inside the trace
    act = ds.activity.values
    for k in range(3):
        sel = (ds.threshold.values == ds.threshold_value.values[k]) & (
            ds.start.values + ds.duration.values <= act.shape[1]
        )
        for start, dur, size in zip(
            ds.start.values[sel], ds.duration.values[sel], ds["size"].values[sel], strict=True
        ):
            assert act[k, start : start + dur].sum() == size
            assert (act[k, start : start + dur] > 0).all()


def _data(ds):
    return {name: ds[name].values for name in ds.variables}


def assert_same_catalogue(a, b):
    da, db = _data(a), _data(b)
    assert da.keys() == db.keys()
    for name in da:
        assert np.array_equal(da[name], db[name]), name
        assert da[name].dtype == db[name].dtype
    timing = {"kernel_seconds", "particle_updates_per_second"}
    assert {k: v for k, v in a.attrs.items() if k not in timing} == {
        k: v for k, v in b.attrs.items() if k not in timing
    }


@pytest.mark.parametrize("variant", ["perturbed_leader", "switching_leader", "standard"])
def test_deterministic_across_runs_and_chunk_sizes(variant):
    params = small(variant=variant)
    ref = simulate(params, chunk_steps=10_000)
    assert ref.sizes["avalanche"] > 0
    assert_same_catalogue(ref, simulate(params, chunk_steps=10_000))
    assert_same_catalogue(ref, simulate(params, chunk_steps=137))
    assert_same_catalogue(ref, simulate(params, chunk_steps=1))


def test_seed_changes_the_run():
    a = simulate(small(seed=1))
    b = simulate(small(seed=2))
    assert not np.array_equal(a.turning_hist.values, b.turning_hist.values)


def test_checkpoint_resume_is_bit_identical(tmp_path):
    params = small(variant="switching_leader", thresholds=(1.4,))
    ref = simulate(params)
    sim = Simulation(params)
    sim.advance(250)  # inside the warm-up
    sim.advance(333)  # across the start of recording, mid-way between list rebuilds
    path = tmp_path / "ckpt.npz"
    np.savez(path, **sim.state())
    with np.load(path, allow_pickle=False) as f:
        state = dict(f)
    resumed = Simulation.from_state(params, state)
    assert resumed.done_steps == 583
    while not resumed.complete:
        resumed.advance(401)
    assert_same_catalogue(ref, resumed.catalogue())
    # the original object goes on identically too
    sim.advance(10**6)
    assert_same_catalogue(ref, sim.catalogue())


def test_checkpoint_of_other_parameters_is_refused():
    sim = Simulation(small())
    sim.advance(10)
    with pytest.raises(SimulationStateError, match="other parameters"):
        Simulation.from_state(small(seed=5), sim.state())
    with pytest.raises(SimulationStateError, match="incomplete"):
        sim.catalogue()


def test_record_buffers_drain_without_loss(monkeypatch):
    """Tiny kernel buffers force many drains; the catalogue must not change."""
    import cascadesweep.model as model

    with warnings.catch_warnings():  # low thresholds on purpose: many avalanches
        warnings.simplefilter("ignore", NoiseFloorWarning)
        params = small(thresholds=(1.05, 1.15), threshold_factors=(2.5,))
    ref = simulate(params)
    assert (ref.n_avalanches.values > 10).all()
    monkeypatch.setattr(model, "_RECORD_BLOCK", 3)
    monkeypatch.setattr(model, "_SAMPLE_BLOCK", 2)
    assert_same_catalogue(ref, simulate(params))
