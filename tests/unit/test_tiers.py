"""Every test has exactly one tier (tests/fixtures/tiers.py, docs/testing.md)."""

from __future__ import annotations

from pathlib import Path

import pytest
from tiers import ALL_TIERS, FOLDERS, TIERS, resolve_tier

TESTS = Path(__file__).resolve().parents[1]
ROOT = TESTS.parent


def test_every_collected_test_has_exactly_one_tier(collected_tiers):
    # `pytest` collects the whole suite before `-m default` deselects: this sees every test
    assert collected_tiers, "no test was recorded by tests/conftest.py"
    wrong = {node: tiers for node, tiers in collected_tiers.items() if len(tiers) != 1}
    assert not wrong, "tests without exactly one tier (docs/testing.md, 'Tiers'):\n" + "\n".join(
        f"  {node}: {', '.join(tiers) or 'none'}" for node, tiers in sorted(wrong.items())
    )


def test_every_test_file_sits_in_a_tier_folder_or_was_collected(collected_tiers):
    """A test file outside the tier folders must carry a tier marker: collected, it has one."""
    files = {node.split("::", 1)[0] for node in collected_tiers}
    outside = [
        path.relative_to(ROOT).as_posix()
        for path in sorted(TESTS.rglob("test_*.py"))
        if path.relative_to(TESTS).parts[0] not in FOLDERS
    ]
    whole_suite = any(f.startswith("tests/unit/") for f in files) and any(
        f.startswith("tests/integration/") for f in files
    )
    if not whole_suite:
        pytest.skip("only part of the suite was collected; `pytest` collects it all")
    assert not [f for f in outside if f not in files], outside


@pytest.mark.parametrize(
    ("parts", "markers", "tier"),
    [
        (("unit", "sweep", "test_store.py"), [], "default"),
        (("unit", "jobs", "test_aggregate.py"), ["integration"], "integration"),
        (("unit", "model", "test_physics.py"), ["slow", "parametrize"], "slow"),
        (("integration", "test_signals.py"), ["integration", "timeout"], "integration"),
        (("integration", "test_signals.py"), [], "integration"),
        (("integration", "test_leadership_ground_truth.py"), ["slow"], "slow"),
        (("integration", "test_s3_store.py"), ["integration", "s3", "timeout"], "distributed"),
        (("integration", "test_slurm.py"), ["integration", "slurm"], "distributed"),
        (("integration", "test_mlflow_postgres.py"), ["integration", "postgres"], "distributed"),
        (("integration", "test_compose_processes.py"), ["compose"], "distributed"),
        (("integration", "test_s3_long.py"), ["s3", "slow"], "distributed"),
        (("integration", "test_ui_browser.py"), ["integration", "browser"], "integration"),
        (("distributed", "test_x.py"), [], "distributed"),
        (("slow", "test_x.py"), [], "slow"),
        (("quality", "test_quality.py"), [], "quality"),
        (("test_top_level.py",), ["slow"], "slow"),
    ],
)
def test_a_tier_from_markers_then_folder(parts, markers, tier):
    assert resolve_tier(parts, markers) == (tier,)


@pytest.mark.parametrize(
    ("parts", "markers", "tiers"),
    [
        (("test_top_level.py",), [], ()),  # outside the tier folders, no marker
        (("fixtures", "test_helper.py"), ["parametrize"], ()),
        (("unit", "test_x.py"), ["quality", "slow"], ("slow", "quality")),
        (("unit", "test_x.py"), ["default", "integration"], ("default", "integration")),
        (("quality", "test_x.py"), ["quality", "postgres"], ("distributed", "quality")),
    ],
)
def test_no_tier_or_two_tiers_are_reported(parts, markers, tiers):
    assert resolve_tier(parts, markers) == tiers


def test_the_tiers_are_the_markers_pyproject_declares(pytestconfig):
    declared = {line.split(":", 1)[0] for line in pytestconfig.getini("markers")}
    assert set(TIERS) <= declared
    assert ALL_TIERS == "default or integration or distributed or slow or quality"


def test_a_selected_test_carries_only_its_own_tier_marker(request, collected_tiers):
    (tier,) = collected_tiers[request.node.nodeid]
    assert tier == "default"
    assert [m.name for m in request.node.iter_markers() if m.name in TIERS] == ["default"]


def test_ci_runs_the_readme_test_command_and_it_runs_every_tier():
    readme = (ROOT / "README.md").read_text()
    command = next(line for line in readme.splitlines() if "pip install -q -e '.[test]'" in line)
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert command in ci, "the README's test command is not .ci/run's"
    assert command.endswith("python -m pytest --all"), command


def test_pytest_runs_the_default_tier_on_every_core(pytestconfig):
    addopts = pytestconfig.getini("addopts")
    assert "-m" in addopts and addopts[addopts.index("-m") + 1] == "default"
    assert addopts[addopts.index("-n") + 1] == "auto" and "loadfile" in addopts
