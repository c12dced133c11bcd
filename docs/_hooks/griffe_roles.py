"""Griffe extension: the docstrings' Sphinx roles as mkdocstrings cross-references.

The code's numpydoc docstrings name other objects the Sphinx way
(``:func:`simulate```, ``:class:`~cascadesweep.analysis.problems.Problem```).
Markdown has no roles, so each becomes an *optional* autorefs link: a link
when the target is documented in the site, plain code when it is not (no
warning either way, so ``mkdocs build --strict`` stays quiet about
cross-references to private or undocumented objects). A leading ``~`` shows
the last component only, as in Sphinx. Relative targets are looked up in the
object's module.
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


def convert_roles(text: str, module: str) -> str:
    """``text`` with every Sphinx role replaced by an optional cross-reference.

    A paragraph ending in ``::`` (reST's literal block) ends in ``:``; the indented block
    after it is a code block in Markdown already.
    """
    return LITERAL.sub(":", ROLE.sub(lambda m: _link(m, module), text))


class SphinxRoles(griffe.Extension):
    """Rewrite Sphinx roles in every docstring once the object tree is complete."""

    def on_object(self, *, obj: griffe.Object, loader: Any, **kwargs: Any) -> None:
        if obj.docstring is not None and ":" in obj.docstring.value:
            obj.docstring.value = convert_roles(obj.docstring.value, obj.module.path)
