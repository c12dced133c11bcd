"""The report on a small real store: every applicable section, figures as files, paper values."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import pytest
import yaml

from cascadesweep.analysis.finite_size import Bootstrap
from cascadesweep.jobs.report import PAPER_TABLE_I, build_report
from cascadesweep.model import NoiseFloorWarning, make_params, simulate
from cascadesweep.storage.store import RunStore
from cascadesweep.sweep.config import SweepConfig, load_sweep
from cascadesweep.sweep.plan import run_key
from cascadesweep.sweep.stored import store_run


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    path = tmp_path_factory.mktemp("report") / "store.zarr"
    st = RunStore(str(path))
    specs = [
        dict(variant="perturbed_leader", L=L, eta=0.2, seed=s) for L in (8, 10, 12) for s in (0, 1)
    ]
    specs += [dict(variant="fixed_leader", L=12, eta=0.2, seed=s) for s in (0, 1)]
    specs += [
        dict(variant="standard", L=8, eta=eta, seed=0, thresholds=(3.0,), threshold_factors=())
        for eta in (0.1, 0.4, 0.8)
    ]
    for spec in specs:
        spec.setdefault("threshold_factors", (2.5, 2.8))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", NoiseFloorWarning)
            p = make_params(steps=250 * 24, warmup=1000, trace_frames=1000, **spec)
        key = run_key(p)
        store_run(st, key, simulate(p, run_key=key))
    return str(path)


def _cfg(store: str) -> SweepConfig:
    """A real sweep config on ``store`` (the store holds several sweeps' runs: the report
    reads the runs it is given, whatever the grid)."""
    doc = {
        "name": "t",
        "description": "small",
        "grid": {"L": [8], "eta": [0.2], "thresholds": [{"factor": 2.5}], "seeds": 1},
        "analysis": {"selection": "all", "window": "auto"},
        "store": store,
        "tracking": {"enabled": False},
    }
    path = Path(store).parent / "t.yaml"
    path.write_text(yaml.safe_dump(doc))
    cfg = load_sweep(path)
    assert cfg.store == store and cfg.grid.thresholds[0].label == "c2.5"
    return cfg


def test_report_writes_every_applicable_section(store, tmp_path):
    res = build_report(
        _cfg(store),
        tmp_path / "out",
        boot=Bootstrap(n_boot=20, collapse_boot=0),
        keys=RunStore(store).complete_keys(),
        selections=["all", "induced"],
    )
    md = (tmp_path / "out" / "summary.md").read_text()
    for heading in ("Fig. 4a", "Fig. 4b", "Table I", "SF2"):
        assert heading in md, heading
    names = {p.name for p in res.figures}
    for stem in (
        "fig4a_turning_angles",
        "fig4b_activity",
        "sf2_order_parameter",
        "fss_perturbed_leader_eta0.2_c2.5_all",
        "fss_perturbed_leader_eta0.2_c2.5_induced",
    ):
        assert {f"{stem}.png", f"{stem}.pdf"} <= names, stem
        assert (tmp_path / "out" / f"{stem}.png").stat().st_size > 1000
    numbers = json.loads((tmp_path / "out" / "summary.json").read_text())
    (cut,) = numbers["turning_cutoff"]
    # Fixed- and perturbed-leader tails separate beyond the noise edge 2 pi eta and
    # near the paper's 2.4 pi eta; a broken histogram or estimator lands far away.
    assert 2.0 < cut["factor"] < 2.9, cut
    fss = {(r["eta"], r["rule"], r["selection"]) for r in numbers["finite_size_scaling"]}
    # at 24 perturbations per run the c2.8 response at L=8 is not significant: that size has
    # no induced avalanches, so c2.8 keeps fewer than 3 sizes under 'induced' (if any)
    assert {(0.2, "c2.5", "all"), (0.2, "c2.8", "all"), (0.2, "c2.5", "induced")} <= fss
    assert fss <= {(0.2, r, sel) for r in ("c2.5", "c2.8") for sel in ("all", "induced")}
    assert all((eta, rule) in PAPER_TABLE_I for eta, rule, _ in fss)
    # induced keeps a subset of the avalanches, with its windows stated
    rows = {(r["rule"], r["selection"]): r for r in numbers["finite_size_scaling"]}
    assert rows[("c2.5", "induced")]["n_avalanches"] < rows[("c2.5", "all")]["n_avalanches"]
    assert rows[("c2.5", "induced")]["windows"]
    md_rows = [line for line in md.splitlines() if line.startswith("| perturbed_leader | induced")]
    assert md_rows and all(" ± " in line for line in md_rows)
    # the same folder again is refused unless asked to overwrite
    from cascadesweep.errors import InputError

    with pytest.raises(InputError, match="pass --overwrite"):
        build_report(_cfg(store), tmp_path / "out", keys=RunStore(store).complete_keys())
    # The order parameter falls with the noise in the standard model.
    pol = {r["eta"]: r["phi"] for r in numbers["order_parameter"] if r["variant"] == "standard"}
    assert pol[0.1] > pol[0.4] > pol[0.8]


def test_report_on_an_empty_store_is_a_clear_error(tmp_path):
    from cascadesweep.errors import StoreError

    with pytest.raises(StoreError, match="no complete runs"):
        build_report(_cfg(str(tmp_path / "none.zarr")), tmp_path / "out", keys=[])


def test_per_run_variables_load_without_the_avalanches(store):
    """load_runs keeps one run at a time, yet stacks what load_catalogue stacks."""
    import xarray as xr

    from cascadesweep.jobs.report_stats import load_runs

    st = RunStore(store)
    keys = sorted(st.complete_keys())
    _, runs = st.load_catalogue(keys)
    slim = load_runs(st, keys)
    xr.testing.assert_identical(slim, runs)
    assert "avalanche" not in slim.dims
