"""Command-line conventions: --version, choices checked by the parser, flags shown without a
type, one overwrite policy for every --out, `sync` (and its old name), lower-case aliases,
warnings as one line, long lists cut short, the MLflow UI address."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from cli_helpers import run_main
from typer.testing import CliRunner

import cascadesweep
from cascadesweep.cli import app
from cascadesweep.messages import format_warning_line, name_some
from cascadesweep.sweep.ui import runs_url


def test_version(monkeypatch, capsys):
    code, out = run_main(monkeypatch, capsys, "--version")
    assert code == 0 and out.strip() == f"cascadesweep {cascadesweep.__version__}"


@pytest.mark.parametrize(
    "args,choices",
    [
        (["simulate", "--variant", "perturbed"], ["standard", "fixed_leader", "switching_leader"]),
        (["tracks", "analyse", "x.npy", "--out", "o", "--format", "xls"], ["trex", "movement"]),
        (["tracks", "analyse", "x.npy", "--out", "o", "--null-form", "approx"], ["exact", "paper"]),
        (["status", "s.yaml", "--selection", "some"], ["all", "induced", "first"]),
        (["report", "s.yaml", "--out", "o", "--selection", "some"], ["all", "induced", "first"]),
    ],
)
def test_bad_choice_exits_2_listing_the_choices(monkeypatch, capsys, tmp_path, args, choices):
    monkeypatch.chdir(tmp_path)
    code, out = run_main(monkeypatch, capsys, *args)
    assert code == 2, out
    flat = " ".join(out.replace("│", " ").split())
    assert all(f"'{c}'" in flat for c in choices), flat
    assert not any(tmp_path.iterdir())  # nothing written


def test_choices_are_case_insensitive_and_lower_case_aliases(tmp_path):
    args = ["simulate", "--l", "4", "--r", "1.0", "--eta", "0.2", "--steps", "200"]
    res = CliRunner().invoke(
        app, [*args, "--warmup", "10", "--variant", "STANDARD", "--no-progress"]
    )
    assert res.exit_code == 0, res.output
    assert "N=16 L=4" in res.output and "variant=standard" in res.output


@pytest.mark.parametrize("command", [[], ["submit"], ["tracks", "analyse"], ["export"]])
def test_flags_have_no_value_type_in_help(command):
    res = CliRunner().invoke(app, [*command, "--help"], env={"COLUMNS": "120"})
    assert res.exit_code == 0, res.output
    assert "<bool>" not in res.output
    assert "--help" in res.output


def test_sync_is_listed_and_track_is_a_hidden_alias():
    res = CliRunner().invoke(app, ["--help"], env={"COLUMNS": "120"})
    names = {line.split()[1] for line in res.output.splitlines() if line.startswith("│ ")}
    assert "sync" in names and "track" not in names
    res = CliRunner().invoke(app, ["track", "--help"])
    assert res.exit_code == 0 and "Old name of `sync`" in res.output


@pytest.mark.parametrize(
    "args",
    [
        ["simulate", "--L", "4", "--steps", "10", "--out", "{out}"],
        ["tracks", "analyse", "missing.npy", "--out", "{out}"],
        ["report", "missing.yaml", "--out", "{out}"],
    ],
    ids=["simulate", "tracks", "report"],
)
def test_every_out_refuses_an_existing_path_without_overwrite(monkeypatch, capsys, tmp_path, args):
    out = tmp_path / "existing"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    code, text = run_main(monkeypatch, capsys, *(a.replace("{out}", str(out)) for a in args))
    assert code == 2 and "--overwrite" in text, text
    assert (out / "keep.txt").read_text() == "mine"


def test_simulate_overwrite_replaces(tmp_path):
    out = tmp_path / "run.zarr"
    args = ["simulate", "--L", "4", "--steps", "100", "--warmup", "10", "--no-progress"]
    assert CliRunner().invoke(app, [*args, "--out", str(out)]).exit_code == 0
    res = CliRunner().invoke(app, [*args, "--seed", "3", "--out", str(out), "--overwrite"])
    assert res.exit_code == 0, res.output


def test_warnings_read_as_one_line_and_lists_say_how_many_more():
    line = format_warning_line(
        UserWarning("gaps  longer\nthan 3 frames"), UserWarning, "/a/b.py", 7
    )
    assert line == "warning: gaps longer than 3 frames (UserWarning)\n"
    assert name_some(["a", "b"]) == "a, b"
    assert name_some([f"f{i}" for i in range(12)], limit=3) == "f0, f1, f2 and 9 more"


def test_runs_url_lands_on_the_runs_table():
    url = runs_url("http://127.0.0.1:5000/", "7", "cascadesweep-runs")
    assert url == (
        "http://127.0.0.1:5000/#/experiments/7/runs?workflowType=machine_learning"
        "&viewStateShareKey=cascadesweep-runs"
    )
    assert runs_url("http://h:1", None) == "http://h:1/#/experiments"


def test_ui_prints_the_address_of_a_tracking_server(tmp_path: Path):
    sweep = tmp_path / "s.yaml"
    sweep.write_text(
        "name: s\ngrid: {L: [8], eta: [0.1], thresholds: [{factor: 2.5}], seeds: 1}\n"
        "store: data/s.zarr\ntracking: {uri: 'http://127.0.0.1:9'}\n"
    )
    before = dict(os.environ)
    try:
        res = CliRunner().invoke(app, ["ui", str(sweep)])
    finally:  # the client bounds MLflow's HTTP retries in its environment: not for other tests
        for key in set(os.environ) - set(before):
            del os.environ[key]
    assert res.exit_code == 0, res.output
    assert "http://127.0.0.1:9/#/experiments" in res.output
