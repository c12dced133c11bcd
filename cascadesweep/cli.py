"""`cascadesweep ...`: a thin command line over the library.

Errors derived from :class:`cascadesweep.errors.CascadesweepError` become a
one-paragraph message and exit code 2; ``--debug`` re-raises them instead.
Each area keeps its commands in its own section below; commands import the
library lazily so ``cascadesweep --help`` stays fast.
"""

from __future__ import annotations

import sys

import typer

from cascadesweep.errors import CascadesweepError

app = typer.Typer(
    name="cascadesweep",
    help="Behavioural cascades in collective motion: simulate, sweep, analyse, track.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
)
tracks_app = typer.Typer(help="Avalanche analysis of tracked trajectories.", no_args_is_help=True)
app.add_typer(tracks_app, name="tracks")

_state = {"debug": False}


@app.callback()
def _root(
    debug: bool = typer.Option(False, "--debug", help="Re-raise errors with a traceback."),
) -> None:
    _state["debug"] = debug


# --- simulation core (issue 2) ---------------------------------------------------------

# --- sweep service (issue 3) -----------------------------------------------------------

# --- scaling analysis (issue 4) --------------------------------------------------------

# --- tracked trajectories (issue 5) ----------------------------------------------------

# --- paper reproduction (issue 6) ------------------------------------------------------


def main() -> None:
    """Console-script entry point."""
    try:
        app()
    except CascadesweepError as exc:
        if _state["debug"]:
            raise
        typer.secho(f"error: {exc}", err=True, fg=typer.colors.RED)
        sys.exit(2)


if __name__ == "__main__":  # pragma: no cover
    main()
