"""Names that explain: short MLflow run names, the errors' columns in the saved runs-table view,
one meaning per option name across commands, and the help's notation explained."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from cascadesweep.cli import app
from cascadesweep.sweep.plan import short_run_name
from cascadesweep.sweep.tracking import VIEW_COLUMNS, runs_view_state


def test_run_names_are_short_and_tell_the_rules_apart():
    assert short_run_name(eta=0.2, rule="c2.5", selection="induced") == "η0.2 c2.5 induced"
    assert short_run_name(eta=0.2, rule="c2.8", selection="induced") == "η0.2 c2.8 induced"
    assert short_run_name(L=16, eta=0.3, rule="abs0.6") == "L16 η0.3 abs0.6"
    named = short_run_name(eta=0.1, rule="c2.5", selection="all", variant="switching_leader")
    assert named == "switching_leader η0.1 c2.5 all"
    assert len(short_run_name(eta=0.25, rule="c2.5", selection="induced")) <= 20


def test_the_saved_view_shows_every_exponent_with_its_two_errors():
    view = json.loads(runs_view_state())
    cols = view["selectedColumns"]
    for name in ("D", "tau_s", "z", "tau_t", "m"):
        at = cols.index(f"metrics.`{name}`")
        assert cols[at : at + 3] == [f"metrics.`{name}{p}`" for p in ("", "_err", "_sys")]
    assert view["columnOrder"][0] == "attributes.`Run Name`"
    assert dict(VIEW_COLUMNS)["params"][0] == "variant"


def _options(command: list[str]) -> dict[str, str]:
    """Option name -> its help text, for one command (hidden options left out)."""
    import typer.main

    click_app = typer.main.get_command(app)
    ctx = click_app.make_context("cascadesweep", ["--help"], resilient_parsing=True)
    cmd = click_app
    for name in command:
        cmd = cmd.get_command(ctx, name)  # type: ignore[attr-defined]
    out = {}
    for param in cmd.params:
        if getattr(param, "hidden", False):
            continue
        for opt in getattr(param, "opts", []):
            if opt.startswith("--"):
                out[opt] = param.help or ""
    return out


def test_window_means_the_induced_window_wherever_it_is_shown():
    for command in (["aggregate"], ["report"], ["status"]):
        assert "induced" in _options(command)["--window"], command
    tracks = _options(["tracks", "analyse"])
    assert "--window" not in tracks and "Savitzky-Golay" in tracks["--smooth-window"]


def test_the_old_smoothing_option_still_works_with_a_warning(tmp_path, monkeypatch, capsys):
    import sys

    from cascadesweep.cli import main

    args = ["tracks", "analyse", str(tmp_path / "none.npy"), "--out", str(tmp_path / "o")]
    monkeypatch.setattr(sys, "argv", ["cascadesweep", *args, "--window", "4"])
    with pytest.raises(SystemExit) as exc:
        main()
    err = capsys.readouterr().err
    assert exc.value.code == 2
    assert "warning: --window is the old name of --smooth-window" in err
    assert "smooth_window must be a positive odd integer, got 4" in err  # the value arrived


@pytest.mark.parametrize("command", [[], ["status"], ["submit"], ["tracks", "analyse"]])
def test_the_help_explains_its_notation_and_points_to_the_glossary(command):
    res = CliRunner().invoke(app, [*command, "--help"], env={"COLUMNS": "200"})
    assert res.exit_code == 0, res.output
    flat = " ".join(res.output.split())
    assert "{file} is a required argument" in flat or command == []
    assert "<str>, <int>, <float> the type of an option's value" in flat
    assert "docs/glossary.md" in flat
