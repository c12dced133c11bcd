"""How messages name many things: the first few, then "and N more"; warnings as one line;
progress bars (with an ETA, on stderr, only when stderr is a terminal)."""

from __future__ import annotations

import warnings
from collections.abc import Iterable, Iterator
from typing import Any, TypeVar

__all__ = [
    "format_warning_line",
    "name_some",
    "note",
    "one_line_warnings",
    "progress_bar",
    "with_progress",
]

T = TypeVar("T")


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


#: every bar's look: shown only on a terminal (``disable=None``), gone when done, its width
#: following the terminal's, its rate smoothed over recent items
_BAR_STYLE: dict[str, Any] = {
    "disable": None,
    "leave": False,
    "dynamic_ncols": True,
    "smoothing": 0.1,
}


def progress_bar(total: int | None, desc: str, unit: str = "run", **kw: Any) -> Any:
    """A tqdm bar with an ETA on stderr, shown only when stderr is a terminal.

    The bar goes when done (``leave=False``), so that the command's own lines
    are what stays on the screen; :func:`note` prints a line above it.
    """
    import sys

    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, **_BAR_STYLE, **kw)


def with_progress(
    items: Iterable[T], desc: str, unit: str = "run", total: int | None = None
) -> Iterator[T]:
    """``items``, one by one, behind a :func:`progress_bar` (its length, when it has one)."""
    if total is None and hasattr(items, "__len__"):
        total = len(items)  # type: ignore[arg-type]
    with progress_bar(total, desc, unit) as bar:
        for item in items:
            yield item
            bar.update(1)


def note(message: str) -> None:
    """A line on stderr that leaves a progress bar in place (tqdm's ``write``)."""
    import sys

    from tqdm import tqdm

    tqdm.write(message, file=sys.stderr)
