"""The pre-commit hooks run the quality tier's checks with the project's own tools."""

from __future__ import annotations

import shlex
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[2]


def _hooks() -> dict[str, dict]:
    config = yaml.safe_load((ROOT / ".pre-commit-config.yaml").read_text())
    repos = config["repos"]
    assert [r["repo"] for r in repos] == ["local"], "hooks must not download tools"
    return {h["id"]: h for r in repos for h in r["hooks"]}


def test_precommit_runs_ruff_and_mypy_from_the_venv():
    hooks = _hooks()
    assert set(hooks) == {"ruff-check", "ruff-format", "mypy"}
    commands = {name: shlex.split(h["entry"]) for name, h in hooks.items()}
    assert commands["ruff-check"][:2] == [".venv/bin/ruff", "check"]
    assert commands["ruff-format"][:3] == [".venv/bin/ruff", "format", "--check"]
    assert commands["mypy"] == [".venv/bin/python", "-m", "mypy"]
    assert hooks["mypy"]["pass_filenames"] is False  # pyproject's [tool.mypy] files, as CI
    assert all(h["language"] == "system" for h in hooks.values())
