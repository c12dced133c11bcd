"""The documentation's examples run: the sweep file of the how-to is a valid sweep.

The YAML block of docs/how-to/own-sweep.md is written to a temporary folder and checked with
``cascadesweep validate`` in-process; what the command prints is what the page says it prints.
"""

from __future__ import annotations

import re
from pathlib import Path

from typer.testing import CliRunner

from cascadesweep.cli import app

PAGE = Path(__file__).resolve().parents[2] / "docs" / "how-to" / "own-sweep.md"


def _blocks(language: str) -> list[str]:
    return [body for lang, body in re.findall(r"```(\w+)\n(.*?)```", PAGE.read_text(), re.S)
            if lang == language]  # fmt: skip


def test_the_how_to_sweep_file_is_valid_and_validate_prints_what_the_page_says(tmp_path):
    (sweep,) = _blocks("yaml")
    path = tmp_path / "my-sweep.yaml"
    path.write_text(sweep)
    result = CliRunner().invoke(app, ["validate", str(path)])
    assert result.exit_code == 0, result.output
    promised = next(
        line.split("# ", 1)[1].removesuffix("; store ...").strip()
        for block in _blocks("bash")
        for line in block.splitlines()
        if line.startswith("cascadesweep validate my-sweep.yaml")
    )
    assert promised.startswith("my-sweep.yaml: valid sweep 'my-sweep'")
    assert promised.split(": ", 1)[1] in result.output  # the counts: 12 runs planned, ...
    assert not (tmp_path / "data").exists()  # validate writes nothing
