"""A warm-up chosen from the run's own stationarity (``warmup_auto``, ``warmup: auto``)."""

from __future__ import annotations

import numpy as np
import pytest

from cascadesweep.drift import drift
from cascadesweep.model import ParameterError, Simulation, make_params, simulate
from cascadesweep.sweep.plan import run_key

BASE = dict(L=16, eta=0.2, position_update="new", steps=1500, perturb_every=250,
            threshold_factors=(2.5,), seed=3)  # fmt: skip
AUTO = dict(cap=20_000, block=1000, window=5)


def _same(a, b) -> bool:
    return all(np.array_equal(a[v].values, b[v].values) for v in a.data_vars)


@pytest.fixture(scope="module")
def chosen():
    params = make_params(**BASE, warmup=1000, warmup_auto=AUTO)
    return params, simulate(params, chunk_steps=777)


def test_the_chosen_warmup_is_the_first_block_end_without_drift(chosen):
    params, ds = chosen
    w = int(ds.attrs["warmup_steps"])
    assert ds.attrs["warmup_reached"] == 1
    assert 1000 + 5 * 1000 <= w < AUTO["cap"] and (w - 1000) % 1000 == 0
    # recompute the criterion from the probes of a fresh run, in plain code
    sim = Simulation(params)
    sim.advance(w)
    probes = np.asarray(sim.warmup_probes)
    assert probes.shape == ((w - 1000) // 100, 3)
    means = probes[:, 1:].reshape(-1, 10, 2).mean(axis=1)  # one mean per block
    for end in range(5, means.shape[0] + 1):
        quiet = not any(drift(means[end - 5 : end, j]).drifts for j in (0, 1))
        assert quiet == (end == means.shape[0]), end  # quiet first at the chosen block
    # the probe is the kernel's neighbour count (the kernel's own samples agree later)
    assert np.all((probes[:, 1] > 2.0) & (probes[:, 1] < 10.0))


def test_a_chosen_warmup_is_a_fixed_warmup_of_that_length(chosen):
    params, ds = chosen
    w = int(ds.attrs["warmup_steps"])
    fixed = simulate(make_params(**BASE, warmup=w))
    assert _same(ds, fixed)
    assert _same(ds, simulate(params, chunk_steps=5000))  # however it is chunked


def test_a_chosen_warmup_resumes_from_a_checkpoint(chosen):
    params, ds = chosen
    sim = Simulation(params)
    sim.advance(3300)  # mid warm-up, between probes
    resumed = Simulation.from_state(params, sim.state())
    while not resumed.complete:
        resumed.advance(1111)
    out = resumed.catalogue()
    assert _same(ds, out) and out.attrs["warmup_steps"] == ds.attrs["warmup_steps"]


def test_the_cap_ends_a_warmup_that_never_settles():
    # the first block end at which the test could run is the cap itself: the cap wins
    params = make_params(**BASE, warmup=0, warmup_auto=dict(cap=5000, block=1000, window=5))
    ds = simulate(params)
    assert ds.attrs["warmup_steps"] == 5000 and ds.attrs["warmup_reached"] == 0


def test_keys_and_bad_settings():
    plain = make_params(**BASE, warmup=1000)
    auto = make_params(**BASE, warmup=1000, warmup_auto=AUTO)
    assert "warmup_auto" not in plain.canonical() and run_key(auto) != run_key(plain)
    with pytest.raises(ParameterError, match="could never run"):
        make_params(**BASE, warmup=1000, warmup_auto=dict(cap=3000, block=1000, window=5))
    with pytest.raises(ParameterError, match="multiples of perturb_every"):
        make_params(**BASE, warmup=0, warmup_auto=dict(cap=20_000, block=1100, window=5))


def test_sweep_files_ask_for_it_and_an_impossible_cap_is_refused(tmp_path):
    from cascadesweep.errors import InputError
    from cascadesweep.sweep.config import load_sweep

    def sweep(model: str):
        path = tmp_path / "s.yaml"
        path.write_text(
            "name: t\ngrid: {L: [16], eta: [0.2], seeds: 1, thresholds: [{factor: 2.5}]}\n"
            f"model: {model}\nstore: {tmp_path / 's.zarr'}\n"
        )
        return path

    cfg = load_sweep(sweep("{warmup: auto, perturbations: 2}"))
    p = cfg.simulation_params(16, 0.2, 0)
    assert p.warmup == 0 and p.warmup_auto is not None and p.warmup_auto.cap == 200_000
    with pytest.raises(InputError, match="warmup_auto: cap=1000"):
        load_sweep(sweep("{warmup: auto, warmup_auto: {cap: 1000}, perturbations: 2}"))
    with pytest.raises(InputError, match="warmup must be auto or a step count"):
        load_sweep(sweep("{warmup: -5}"))
