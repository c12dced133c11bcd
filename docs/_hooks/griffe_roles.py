"""Griffe extension: the docstrings' reST (Sphinx roles, tables) as Markdown for mkdocstrings.

The code's numpydoc docstrings name other objects the Sphinx way
(``:func:`simulate```, ``:class:`~cascadesweep.analysis.problems.Problem```).
Markdown has no roles, so each becomes an *optional* autorefs link: a link
when the target is documented in the site, plain code when it is not (no
warning either way, so ``mkdocs build --strict`` stays quiet about
cross-references to private or undocumented objects). A leading ``~`` shows
the last component only, as in Sphinx. Relative targets are looked up in the
object's module. reST simple tables become Markdown tables, and a paragraph ending in
``::`` ends in ``:``.
"""

from __future__ import annotations

import re
from typing import Any

import griffe

ROLE = re.compile(r":(?:py:)?(?:func|class|mod|meth|attr|data|exc|obj|const):`(~?)([^`<>]+)`")


def _link(match: re.Match[str], module: str) -> str:
    short, target = match.group(1), match.group(2).strip().removesuffix("()")
    identifier = target.lstrip(".~")
    if not identifier.startswith("cascadesweep"):
        identifier = f"{module}.{identifier}"
    shown = target.rsplit(".", 1)[-1] if short else target
    return f'<autoref identifier="{identifier}" optional><code>{shown}</code></autoref>'


LITERAL = re.compile(r"(?<=\S)::$", flags=re.M)  # "An example::" before an indented block


BORDER = re.compile(r"^(\s*)=+(?: +=+)+\s*$")


def _columns(border: str) -> list[tuple[int, int | None]]:
    starts = [m.start() for m in re.finditer(r"=+", border)]
    return [(a, b) for a, b in zip(starts, [*starts[1:], None], strict=True)]


def convert_simple_tables(text: str) -> str:
    """reST simple tables (``===  ===`` borders, a header row) as Markdown tables."""
    lines, out, i = text.splitlines(), [], 0
    while i < len(lines):
        if not BORDER.match(lines[i]) or i + 2 >= len(lines) or not BORDER.match(lines[i + 2]):
            out.append(lines[i])
            i += 1
            continue
        cols = _columns(lines[i])
        rows: list[list[str]] = []
        j = i + 3
        while j < len(lines) and not BORDER.match(lines[j]):
            cells = [lines[j][a:b].strip() for a, b in cols]
            if rows and not cells[0]:  # a continuation line of the row above
                pairs = zip(rows[-1], cells, strict=True)
                rows[-1] = [f"{old} {new}".strip() for old, new in pairs]
            elif any(cells):
                rows.append(cells)
            j += 1
        header = [lines[i + 1][a:b].strip() for a, b in cols]
        out += ["", "| " + " | ".join(header) + " |", "|" + "---|" * len(cols)]
        out += ["| " + " | ".join(row) + " |" for row in rows] + [""]
        i = j + 1
    return "\n".join(out)


def convert_roles(text: str, module: str) -> str:
    """``text`` with every Sphinx role replaced by an optional cross-reference.

    A paragraph ending in ``::`` (reST's literal block) ends in ``:``; the indented block
    after it is a code block in Markdown already.
    """
    tables = convert_simple_tables(text)  # first: the columns are cut by position
    return LITERAL.sub(":", ROLE.sub(lambda m: _link(m, module), tables))


class SphinxRoles(griffe.Extension):
    """Rewrite Sphinx roles in every docstring once the object tree is complete."""

    def on_object(self, *, obj: griffe.Object, loader: Any, **kwargs: Any) -> None:
        if obj.docstring is not None and ":" in obj.docstring.value:
            obj.docstring.value = convert_roles(obj.docstring.value, obj.module.path)
