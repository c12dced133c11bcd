"""Command-line overrides of a sweep file's fields: ``--set grid.eta=[0.2]``.

An override is ``KEY=VALUE``: ``KEY`` is a dotted field path of the sweep file
(``grid.eta``, ``model.perturbations``, ``analysis.selection``; a number
indexes a list already in the file, ``grid.thresholds.0.factor``), ``VALUE``
is read as YAML (``[0.2, 0.3]``, ``40``, ``induced``, ``null``), with the
same safe loader and limits as the file. Overrides are merged into the
document after ``--scale``, in the order given, and the result is validated
exactly like a file: a bad value or an unknown key is an error that names the
override (``grid.eta.0 (--set grid.eta=[2]): ...``), before any work.

A relative ``store`` (or ``tracking.uri`` path) given on the command line is
relative to the current directory, as a shell user expects; in the file it is
relative to the file.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from cascadesweep.errors import InputError
from cascadesweep.locations import is_url

__all__ = ["MAX_SET_LENGTH", "Override", "apply_overrides", "name_overrides", "parse_override"]

#: Longest ``--set`` accepted (characters); a sweep's field fits in far less.
MAX_SET_LENGTH = 10_000

_KEY_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.([A-Za-z_][A-Za-z0-9_.-]*|[0-9]+))*$")


class OverrideError(InputError):
    """A ``--set`` is malformed or cannot be applied to the sweep file."""


@dataclass(frozen=True)
class Override:
    """One ``--set KEY=VALUE``: the field path, the value read as YAML, the text given."""

    path: tuple[str, ...]
    value: Any
    text: str

    @property
    def key(self) -> str:
        """The dotted field path, as validation errors name it."""
        return ".".join(self.path)


def parse_override(text: str) -> Override:
    """Read one ``KEY=VALUE`` (the value as YAML).

    Raises
    ------
    OverrideError
        No ``=``, an empty or malformed key, a value that is not valid YAML
        (or uses anchors, tags or several documents), or a text too long.
    """
    if len(text) > MAX_SET_LENGTH:
        raise OverrideError(f"--set: {len(text)} characters is longer than {MAX_SET_LENGTH}")
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise OverrideError(f"--set {text!r}: expected KEY=VALUE, e.g. --set grid.eta=[0.2]")
    if not _KEY_RE.match(key):
        raise OverrideError(
            f"--set {text!r}: {key!r} is not a field path (dotted names, e.g. model.warmup)"
        )
    if key.split(".")[0] == "scales":
        raise OverrideError(f"--set {text!r}: choose a scale with --scale NAME instead")
    if any(ch in raw for ch in "&*!") and re.search(r"(^|[\s\[{,])[&*!]", raw):
        raise OverrideError(f"--set {text!r}: anchors, aliases and tags are not accepted")
    try:
        value = yaml.safe_load(raw) if raw.strip() else None
    except yaml.YAMLError as exc:
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise OverrideError(f"--set {text!r}: the value is not valid YAML ({problem})") from None
    return Override(tuple(key.split(".")), value, text)


def _local(value: Any) -> Any:
    if isinstance(value, str) and value and not is_url(value) and not value.startswith("~"):
        path = Path(value)
        if not path.is_absolute():
            return str((Path.cwd() / path).resolve())
    return value


def _cwd_relative(override: Override) -> Any:
    value = override.value
    if override.path == ("store",):
        return _local(value)
    if override.path == ("tracking", "uri") and isinstance(value, str):
        if value.startswith("sqlite:///") and not value.startswith("sqlite:////"):
            return f"sqlite:///{_local(value[len('sqlite:///') :])}"
        if value.startswith(("./", "../")):
            return _local(value)
    return value


def apply_overrides(data: Any, overrides: Sequence[Override]) -> Any:
    """The document with every override merged in (a copy; ``data`` is not changed).

    Missing mappings on the way are created, so ``--set analysis.selection=induced``
    works on a file without an ``analysis`` section; unknown keys are left for
    the schema to refuse with a suggestion.

    Raises
    ------
    OverrideError
        A path goes through a value that is neither a mapping nor a list, or
        indexes past the end of a list.
    """
    if not overrides:
        return data
    import copy

    out = copy.deepcopy(data) if isinstance(data, dict) else {}
    for ov in overrides:
        node: Any = out
        for depth, part in enumerate(ov.path[:-1]):
            where = ".".join(ov.path[: depth + 1])
            if isinstance(node, list):
                node = _item(node, part, ov, where)
                continue
            if not isinstance(node, dict):
                raise OverrideError(f"--set {ov.text!r}: {where} is not a mapping")
            child = node.get(part)
            if child is None:
                child = node[part] = {}
            node = child
        last = ov.path[-1]
        value = _cwd_relative(ov)
        if isinstance(node, list):
            index = _index(node, last, ov)
            node[index] = value
        elif isinstance(node, dict):
            node[last] = value
        else:
            parent = ".".join(ov.path[:-1])
            raise OverrideError(f"--set {ov.text!r}: {parent} is not a mapping")
    return out


def _index(node: list[Any], part: str, ov: Override) -> int:
    if not part.isdigit() or int(part) >= len(node):
        raise OverrideError(
            f"--set {ov.text!r}: {part!r} is not an index of the list {ov.key.rpartition('.')[0]} "
            f"({len(node)} items; replace the whole list instead)"
        )
    return int(part)


def _item(node: list[Any], part: str, ov: Override, where: str) -> Any:
    return node[_index(node, part, ov)]


def name_overrides(message: str, overrides: Sequence[Override]) -> str:
    """Name the override behind each problem line of a validation message.

    ``  grid.eta.0: ...`` becomes ``  grid.eta.0 (--set grid.eta=[2]): ...``
    when an override set ``grid.eta``; the last override of a path wins.
    """
    if not overrides:
        return message
    lines = []
    for line in message.splitlines():
        stripped = line.lstrip()
        field, sep, rest = stripped.partition(": ")
        if sep and line.startswith("  "):
            for ov in reversed(overrides):
                if field == ov.key or field.startswith(ov.key + "."):
                    line = f"{line[: len(line) - len(stripped)]}{field} (--set {ov.text}): {rest}"
                    break
        lines.append(line)
    return "\n".join(lines)
