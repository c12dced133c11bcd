"""MkDocs hook: the CLI reference, generated from the typer app at build time.

``docs/reference/cli.md`` holds the hand-written conventions and the line
``<!-- cli-reference -->``; this hook replaces that line with one section per
visible command of :data:`cascadesweep.cli.app` (groups and their commands,
walked recursively), each with its summary and its ``--help`` exactly as the
terminal prints it (rendered in-process at a fixed width). Hidden commands
(old names kept for a release) are listed at the end as aliases. A new command
appears in the site without editing any page.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

MARKER = "<!-- cli-reference -->"
PAGE = "reference/cli.md"
WIDTH = 100


def walk_commands(command: Any, path: tuple[str, ...]) -> Iterator[tuple[tuple[str, ...], Any]]:
    """Every command below ``command`` (itself first), depth first, in the app's order."""
    yield path, command
    commands = getattr(command, "commands", None)
    if commands:
        for name, sub in commands.items():
            yield from walk_commands(sub, (*path, name))


def cli_commands() -> list[tuple[tuple[str, ...], Any]]:
    """``(path, command)`` of the app and every command, hidden ones included."""
    import typer

    from cascadesweep.cli import app

    return list(walk_commands(typer.main.get_command(app), ("cascadesweep",)))


def command_help(path: tuple[str, ...]) -> str:
    """What ``cascadesweep ... --help`` prints, at :data:`WIDTH` columns, trailing spaces cut."""
    from typer.testing import CliRunner

    from cascadesweep.cli import app

    env = {"COLUMNS": str(WIDTH), "TERMINAL_WIDTH": str(WIDTH), "NO_COLOR": "1"}
    result = CliRunner().invoke(app, [*path[1:], "--help"], env=env, color=False)
    if result.exit_code != 0:
        raise RuntimeError(f"{' '.join(path)} --help exited {result.exit_code}: {result.output}")
    return "\n".join(line.rstrip() for line in result.output.splitlines()).strip("\n")


def _summary(command: Any) -> str:
    text = (getattr(command, "help", None) or "").strip()
    return text.split("\n\n", 1)[0].replace("\n", " ")


def _anchor(path: tuple[str, ...]) -> str:
    return "-".join(path)


def cli_reference_markdown() -> str:
    """The generated part of the CLI reference page (Markdown)."""
    commands = cli_commands()
    visible = [(p, c) for p, c in commands if not getattr(c, "hidden", False)]
    hidden = [(p, c) for p, c in commands if getattr(c, "hidden", False)]
    lines = ["## Commands", "", "| command | what it does |", "|---|---|"]
    for path, command in visible[1:]:
        lines.append(f"| [`{' '.join(path)}`](#{_anchor(path)}) | {_summary(command)} |")
    lines.append("")
    for path, command in visible:
        depth = min(len(path) + 1, 4)  # cascadesweep: ##, a command: ###, a group's: ####
        lines += [f"{'#' * depth} `{' '.join(path)}` {{#{_anchor(path)}}}", ""]
        if summary := _summary(command):
            lines += [summary, ""]
        lines += ["```text", command_help(path), "```", ""]
    if hidden:
        lines += ["## Old names", ""]
        for path, command in hidden:
            lines.append(f"- `{' '.join(path)}`: {_summary(command)} (hidden from `--help`)")
        lines.append("")
    return "\n".join(lines)


def on_page_markdown(markdown: str, page: Any, config: Any, files: Any) -> str:
    """MkDocs event: fill the CLI reference page; other pages pass unchanged."""
    if page.file.src_uri != PAGE:
        return markdown
    if MARKER not in markdown:
        raise RuntimeError(f"docs/{PAGE} lost its {MARKER} line")
    return markdown.replace(MARKER, cli_reference_markdown())
