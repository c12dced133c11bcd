"""The position-update option: keys, catalogue, sweep files and the command line.

The kernel's two updates are checked against the O(N^2) oracle in
tests/unit/kernels/test_vicsek.py and their reference hashes in
tests/unit/kernels/test_results_version.py.
"""

from __future__ import annotations

import sys
import textwrap

import pytest
from typer.testing import CliRunner

from cascadesweep.cli import app, main
from cascadesweep.errors import InputError
from cascadesweep.model import ParameterError, make_params, simulate
from cascadesweep.sweep.config import load_sweep
from cascadesweep.sweep.plan import run_key

SMALL = dict(L=8, eta=0.2, steps=300, warmup=50, perturb_every=100, sample_every=30)


def test_the_default_keeps_every_stored_key_and_new_gets_its_own():
    current = make_params(**SMALL)
    assert current.position_update == "current"
    assert "position_update" not in current.canonical()  # keys of runs stored before it
    explicit = make_params(**SMALL, position_update="current")
    new = make_params(**SMALL, position_update="new")
    assert run_key(explicit) == run_key(current)
    assert run_key(new) != run_key(current)
    assert new.canonical()["position_update"] == "new"


def test_the_catalogue_says_which_update_made_it():
    for update in ("current", "new"):
        ds = simulate(make_params(**SMALL, position_update=update))
        assert ds.attrs["position_update"] == update
        assert ds["neighbours"].dims == ("sample",)
        assert ds["neighbours"].sizes["sample"] == ds["polarization"].sizes["sample"] == 10
        assert ds["neighbours"].attrs["units"] == "particles"


def test_an_unknown_update_is_refused_by_name():
    with pytest.raises(ParameterError, match="position_update"):
        make_params(**SMALL, position_update="sideways")


def _sweep(tmp_path, update: str):
    path = tmp_path / "s.yaml"
    path.write_text(
        textwrap.dedent(
            f"""\
            name: t
            grid: {{L: [8], eta: [0.2], seeds: 1, thresholds: [{{factor: 2.5}}]}}
            model: {{position_update: {update}, perturbations: 2, warmup: 10}}
            store: {tmp_path / "s.zarr"}
            """
        )
    )
    return path


def test_sweep_files_take_the_update(tmp_path):
    cfg = load_sweep(_sweep(tmp_path, "new"))
    assert cfg.simulation_params(8, 0.2, 0).position_update == "new"
    with pytest.raises(InputError, match=r"model\.position_update"):
        load_sweep(_sweep(tmp_path, "sideways"))


def test_command_line_refuses_an_unknown_update_before_any_compute(tmp_path, monkeypatch, capsys):
    out = tmp_path / "run.zarr"
    res = CliRunner().invoke(
        app, ["simulate", "--L", "8", "--steps", "100", "--position-update", "sideways",
              "--out", str(out)],
    )  # fmt: skip
    assert res.exit_code == 2
    assert "position-update" in res.output and "sideways" in res.output
    assert not out.exists()
    # the console script turns the error into one line and exit 2 (cascadesweep.cli.main)
    monkeypatch.setattr(sys, "argv", ["cascadesweep", "validate", str(_sweep(tmp_path, "x"))])
    with pytest.raises(SystemExit) as exit_info:
        main()
    assert exit_info.value.code == 2
    assert "model.position_update: Input should be 'current' or 'new'" in capsys.readouterr().err
