"""The documentation's build helpers (docs/_hooks): reST in docstrings as Markdown, the CLI walk."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

pytest.importorskip("griffe", reason="griffe comes with the docs extra: pip install -e '.[docs]'")

HOOKS = Path(__file__).resolve().parents[2] / "docs" / "_hooks"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(f"docs_hooks_{name}", HOOKS / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


roles = _load("griffe_roles")
cli = _load("cli_reference")


def test_roles_become_optional_cross_references():
    text = "See :func:`simulate` and :class:`~cascadesweep.analysis.problems.Problem`."
    out = roles.convert_roles(text, "cascadesweep.model")
    assert '<autoref identifier="cascadesweep.model.simulate" optional><code>simulate</code>' in out
    assert (
        '<autoref identifier="cascadesweep.analysis.problems.Problem" optional>'
        "<code>Problem</code></autoref>"
    ) in out
    assert ":func:" not in out and ":class:" not in out


def test_a_simple_table_becomes_a_markdown_table_with_continuation_lines():
    text = "\n".join([
        "Formats:",
        "",
        "=======  ==================",
        "format   what",
        "=======  ==================",
        "``a``    first, and",
        "         its second line",
        "``b``    :mod:`cascadesweep.io`",
        "=======  ==================",
        "after",
    ])  # fmt: skip
    out = roles.convert_roles(text, "cascadesweep.io")
    lines = out.splitlines()
    assert "| format | what |" in lines
    assert "| ``a`` | first, and its second line |" in lines
    assert any(line.startswith("| ``b`` | <autoref") for line in lines)
    assert lines[-1] == "after" and "=====" not in out


def test_a_literal_block_marker_becomes_a_colon():
    assert roles.convert_roles("An example::\n\n    x = 1", "m") == "An example:\n\n    x = 1"


def test_the_cli_walk_finds_group_commands_and_hidden_ones():
    paths = {" ".join(path): command for path, command in cli.cli_commands()}
    assert "cascadesweep tracks analyse" in paths and "cascadesweep submit" in paths
    assert paths["cascadesweep track"].hidden  # the old name of sync
    help_text = cli.command_help(("cascadesweep", "submit"))
    assert help_text.lstrip().startswith("Usage: cascadesweep submit")
    assert max(len(line) for line in help_text.splitlines()) <= cli.WIDTH
