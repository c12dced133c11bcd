"""The command line's parsing and help conventions (see :mod:`cascadesweep.cli`).

Flags are shown without a value type (no ``<bool>``), ``--version`` prints the
package version, usage errors name the value given, and ``--window`` takes a
number of frames or ``auto``.
"""

from __future__ import annotations

from typing import Any

import typer

__all__ = [
    "Command",
    "Group",
    "check_bootstraps",
    "print_version",
    "show_usage_error",
    "window_value",
]


class Command(typer.core.TyperCommand):
    """Help without a type for flags: ``--force`` takes no value, so no ``<bool>`` beside it."""

    def format_help(self, ctx: Any, formatter: Any) -> None:
        _untyped_flags(self, ctx)
        super().format_help(ctx, formatter)


class Group(typer.core.TyperGroup):
    def format_help(self, ctx: Any, formatter: Any) -> None:
        _untyped_flags(self, ctx)
        super().format_help(ctx, formatter)


#: The help's notation, said once under every command's help (typer's conventions).
NOTATION = (
    "Usage lines: {file} is a required argument, \\[x] an optional one; <str>, <int>, <float> the "
    "type of an option's value, <a|b|c> its choices. Terms (cell, rule c2.5, induced, window, "
    "scales, control 16...): docs/glossary.md."
)


def _untyped_flags(command: Any, ctx: Any) -> None:
    if not command.epilog:
        command.epilog = NOTATION
    for param in command.get_params(ctx):
        if getattr(param, "is_flag", False) and param.metavar is None:
            param.metavar = ""


def print_version(value: bool) -> None:
    if value:
        from cascadesweep import __version__

        typer.echo(f"cascadesweep {__version__}")
        raise typer.Exit()


def window_value(window: str | None) -> int | str | None:
    """``--window``: a whole number of frames or ``auto``; a clear error otherwise."""
    from cascadesweep.errors import InputError

    if window is None or window == "auto":
        return window
    try:
        value = int(window)
    except ValueError:
        raise InputError(f"--window: {window!r} is not a number of frames or 'auto'") from None
    if value < 1:
        raise InputError(f"--window: {value} frames must be at least 1")
    return value


def check_bootstraps(n_boot: int, collapse_boot: int) -> None:
    """``--n-boot`` and ``--collapse-boot``: at least 2 and at least 0, else a clear error."""
    from cascadesweep.errors import InputError

    if n_boot < 2 or collapse_boot < 0:
        raise InputError(
            f"need --n-boot >= 2 and --collapse-boot >= 0, got {n_boot}, {collapse_boot}"
        )


def show_usage_error(exc: typer.TyperException) -> int:
    """Show a usage error in the project's one error style: ``error: ...`` and where to look.

    The value given is named when the parser left it out, an unknown option or
    command names the closest known one, and there is no boxed panel: a usage
    error reads like every other error of the command line.
    """
    import difflib

    errors = getattr(exc.__cause__, "errors", None)  # typer parses options with pydantic
    first: dict[str, object] = next(iter(errors()), {}) if callable(errors) else {}
    message = exc.format_message().replace("Value error, ", "")
    if isinstance(exc, typer.BadParameter) and "input" in first:
        if repr(first["input"]) not in message:
            message = f"{message} (got {first['input']!r})"
    option = getattr(exc, "option_name", None)  # NoSuchOption (typer vendors click)
    if option is not None and hasattr(exc, "possibilities"):
        close = difflib.get_close_matches(option, exc.possibilities or [], n=1)
        message = f"no such option {option}" + (f"; did you mean {close[0]}?" if close else "")
    ctx = getattr(exc, "ctx", None)
    typer.secho(f"error: {message}", err=True, fg=typer.colors.RED)
    if ctx is not None:
        typer.echo(f"usage: {ctx.get_usage().removeprefix('Usage: ')}", err=True)
        typer.echo(f"(`{ctx.command_path} --help` lists every option)", err=True)
    return int(getattr(exc, "exit_code", 2))
