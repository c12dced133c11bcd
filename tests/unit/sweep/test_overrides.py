"""`--set KEY=VALUE` overrides: merged into the sweep file, validated like it, named in errors;
did-you-mean for unknown keys, options and file names; one error style; `status` on a new sweep."""

from __future__ import annotations

import pytest
from cli_helpers import run_main
from sweep_helpers import write_sweep
from typer.testing import CliRunner

from cascadesweep.cli import app
from cascadesweep.errors import InputError
from cascadesweep.sweep.config import load_sweep
from cascadesweep.sweep.overrides import apply_overrides, parse_override
from cascadesweep.sweep.plan import plan_runs


def test_values_are_read_as_yaml_and_merged_after_the_file(tmp_path):
    path = write_sweep(tmp_path)
    cfg = load_sweep(
        path,
        sets=["grid.eta=[0.3]", "model.perturbations=2", "analysis.selection=induced",
              "grid.thresholds.1.absolute=1.2", "description=from the command line"],
    )  # fmt: skip
    assert cfg.grid.eta == [0.3] and cfg.grid.L == [8, 12]  # the rest of the file stays
    assert cfg.model.perturbations == 2 and cfg.model.warmup == 200
    assert cfg.analysis.selection.value == "induced"
    assert [r.label for r in cfg.grid.thresholds][1] == "abs1.2"
    assert cfg.sets[0] == "grid.eta=[0.3]" and cfg.description == "from the command line"
    assert len(plan_runs(cfg)) == 2 * 1 * 3
    assert cfg.digest != load_sweep(path).digest  # the override changes the sweep's meaning


def test_a_relative_store_on_the_command_line_is_relative_to_the_current_directory(
    tmp_path, monkeypatch
):
    path = write_sweep(tmp_path)
    work = tmp_path / "elsewhere"
    work.mkdir()
    monkeypatch.chdir(work)
    cfg = load_sweep(path, sets=["store=out/s.zarr"])
    assert cfg.store == str(work / "out" / "s.zarr")


def test_the_last_override_of_a_field_wins_and_the_file_is_not_changed(tmp_path):
    path = write_sweep(tmp_path)
    text = path.read_text()
    cfg = load_sweep(path, sets=["grid.seeds=2", "grid.seeds=5"])
    assert cfg.grid.seeds == 5 and path.read_text() == text


@pytest.mark.parametrize(
    "sets,expected",
    [
        (["grid.eta=[2]"], "grid.eta.0 (--set grid.eta=[2]): Input should be less than or equal"),
        (["model.warmp=3"], "model.warmp (--set model.warmp=3): unknown key (did you mean"),
        (["grid.seeds=true"], "grid.seeds (--set grid.seeds=true)"),
        (["analysis.selection=some"], "analysis.selection (--set analysis.selection=some)"),
        (["grid.thresholds.5.factor=2"], "'5' is not an index of the list grid.thresholds"),
        (["grid.L.x=3"], "--set 'grid.L.x=3'"),
        (["grid.eta"], "expected KEY=VALUE"),
        (["=3"], "expected KEY=VALUE"),
        (["grid.eta=[0.2"], "the value is not valid YAML"),
        (["grid.eta=*a"], "anchors, aliases and tags are not accepted"),
        (["scales.paper.grid=1"], "--scale NAME"),
        (["name.x=1"], "name is not a mapping"),
    ],
)  # fmt: skip
def test_a_bad_override_exits_2_naming_it_before_anything_is_written(
    monkeypatch, capsys, tmp_path, sets, expected
):
    path = write_sweep(tmp_path)
    for command in ("validate", "status", "submit"):
        args = [command, str(path)] + [a for s in sets for a in ("--set", s)]
        code, out = run_main(monkeypatch, capsys, *args)
        assert code == 2, (command, out)
        assert expected in out, (command, out)
        assert "Traceback" not in out and "╭" not in out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tiny.yaml"]  # no store, no tracking


def test_every_problem_of_file_and_overrides_at_once(tmp_path):
    path = write_sweep(tmp_path, grid={"seeds": 0})
    with pytest.raises(InputError) as exc:
        load_sweep(path, sets=["grid.eta=[-1]", "model.rho=0"])
    text = str(exc.value)
    assert "3 problems" in text, text
    assert "grid.seeds: " in text  # the file's own problem, without an override named
    assert "grid.eta.0 (--set grid.eta=[-1])" in text and "model.rho (--set model.rho=0)" in text


def test_apply_overrides_creates_missing_sections_and_copies():
    data = {"grid": {"L": [8]}}
    out = apply_overrides(data, [parse_override("analysis.window=20")])
    assert out == {"grid": {"L": [8]}, "analysis": {"window": 20}}
    assert data == {"grid": {"L": [8]}}


def test_validate_shows_the_override(tmp_path):
    path = write_sweep(tmp_path)
    res = CliRunner().invoke(app, ["validate", str(path), "--set", "grid.L=[8]"])
    assert res.exit_code == 0, res.output
    assert "1 L x 2 eta x 2 thresholds, 6 runs planned" in res.output


def test_unknown_keys_in_the_file_suggest_the_closest(tmp_path):
    path = write_sweep(tmp_path, model={"perturbation": 3})
    path.write_text(path.read_text().replace("factor: 2.5", "factr: 2.5"))
    with pytest.raises(InputError) as exc:
        load_sweep(path)
    text = str(exc.value)
    assert "model.perturbation: unknown key (did you mean 'perturbations'?)" in text
    assert "grid.thresholds.0.factr: unknown key (did you mean 'factor'?)" in text


def test_unknown_key_far_from_any_suggests_nothing(tmp_path):
    path = write_sweep(tmp_path, model={"zzzzzz": 3})
    with pytest.raises(InputError) as exc:
        load_sweep(path)
    assert "model.zzzzzz: unknown key (got 3)" in str(exc.value)


def test_a_missing_sweep_file_suggests_its_neighbour(monkeypatch, capsys, tmp_path):
    write_sweep(tmp_path, name="quickstart")
    code, out = run_main(monkeypatch, capsys, "validate", str(tmp_path / "quickstart.yml"))
    assert code == 2 and "did you mean 'quickstart.yaml'?" in out, out


@pytest.mark.parametrize(
    "args,expected",
    [
        (["status", "s", "--selction", "all"], "option --selction; did you mean --selection"),
        (["status", "s.yaml", "--selection", "some"], "'some' is not one of 'all', 'induced'"),
        (["statu", "s.yaml"], "Did you mean 'status'?"),
    ],
)  # fmt: skip
def test_usage_errors_in_the_one_error_style(monkeypatch, capsys, tmp_path, args, expected):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("COLUMNS", "200")
    code, out = run_main(monkeypatch, capsys, *args)
    assert code == 2, out
    lines = out.splitlines()
    assert lines[0].startswith("error: ") and expected in lines[0], out
    assert not any(ch in out for ch in "╭│╰"), out  # no boxed panel
    assert "--help" in out


def test_status_of_a_sweep_never_run_says_to_submit(tmp_path):
    path = write_sweep(tmp_path)
    res = CliRunner().invoke(app, ["status", str(path), "--set", "grid.L=[8]"])
    assert res.exit_code == 0, res.output
    assert "runs: 0/6 complete" in res.output
    assert f"nothing stored yet: `cascadesweep submit {path}`" in res.output
    assert not (tmp_path / "data").exists()


def test_an_unknown_scale_suggests_the_closest(tmp_path):
    path = write_sweep(tmp_path, scales={"paper": {"grid": {"L": [16]}}})
    with pytest.raises(InputError) as exc:
        load_sweep(path, "papr")
    assert "unknown scale 'papr'" in str(exc.value) and "(did you mean 'paper'?)" in str(exc.value)
