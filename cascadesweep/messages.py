"""How messages name many things: the first few, then "and N more"; warnings as one line."""

from __future__ import annotations

import warnings
from collections.abc import Iterable
from typing import Any

__all__ = ["format_warning_line", "name_some", "one_line_warnings"]


def name_some(items: Iterable[Any], limit: int = 5, sep: str = ", ") -> str:
    """``"a, b, c and 7 more"``: at most ``limit`` items, then how many were left out.

    >>> name_some(range(8), limit=3)
    '0, 1, 2 and 5 more'
    """
    shown = [str(x) for x in items]
    if len(shown) <= limit:
        return sep.join(shown)
    return sep.join(shown[:limit]) + f" and {len(shown) - limit} more"


def format_warning_line(
    message: Warning | str,
    category: type[Warning],
    filename: str,
    lineno: int,
    line: str | None = None,
) -> str:
    """A warning as one readable terminal line: no source path, no echoed source line.

    For :data:`warnings.formatwarning` in the command line's entry point.
    """
    from cascadesweep.credentials import redact

    text = redact(" ".join(str(message).split()))
    return f"warning: {text} ({category.__name__})\n"


def one_line_warnings() -> None:
    """Show every warning of this process as one line (the CLI's entry point calls it)."""
    warnings.formatwarning = format_warning_line
