"""`cascadesweep ...`: a thin command line over the library.

Errors derived from :class:`cascadesweep.errors.CascadesweepError` become a
one-paragraph message and exit code 2; ``--debug`` re-raises them instead.
Each area keeps its commands in its own module (``simulate``, ``sweep``,
``aggregate``, ``tracks``, ``report``; shared options in ``_options``, parsing
conventions in ``_base``); commands import
the library lazily so ``cascadesweep --help`` stays fast.
"""

from __future__ import annotations

import sys

import typer

# the command modules register their commands on the app when imported
from cascadesweep.cli import aggregate, report, simulate, sweep, tracks  # noqa: F401
from cascadesweep.cli._app import STATE, app, tracks_app
from cascadesweep.cli._base import show_usage_error
from cascadesweep.credentials import redact
from cascadesweep.errors import CascadesweepError
from cascadesweep.messages import one_line_warnings

__all__ = ["app", "main", "tracks_app"]


def main() -> None:
    """Console-script entry point: project errors and usage errors exit 2 with one message."""
    one_line_warnings()
    try:
        code = app(standalone_mode=False)
    except CascadesweepError as exc:
        if STATE["debug"]:
            raise
        typer.secho(f"error: {redact(str(exc))}", err=True, fg=typer.colors.RED)
        sys.exit(2)
    except typer.Abort:
        sys.exit("Aborted.")
    except typer.TyperException as exc:
        sys.exit(show_usage_error(exc))
    sys.exit(code if isinstance(code, int) else 0)
