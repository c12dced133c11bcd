"""A sweep file as a document: UTF-8 text, one YAML mapping with no key twice, a scale merged in.

YAML lets a mapping give a key twice and keeps the last value, so a file with
``L: [8]`` and later ``L: [12]`` would silently run only L = 12; such files
are refused here, each duplicate named with its field path and both lines.
The safe loader constructs no Python objects (``!!python/...`` tags are
errors), and the file is read with bounds, so that no sweep file can cost more
than its size: at most :data:`MAX_SWEEP_BYTES`, no anchors or aliases (``&a``,
``*a``, ``<<: *a``; a "billion laughs" file of 1 KB expands 9 times per
level, and an alias can refer to itself), nesting at most :data:`MAX_DEPTH`
levels, every string at most :data:`MAX_SCALAR_CHARS` characters and every
integer a 64-bit one. Each refusal names the field path and the line.
:func:`apply_scale` merges one entry of the file's ``scales`` section into the
document; the schema is :mod:`cascadesweep.sweep.config`'s.
:func:`format_errors` writes a schema error as one line per problem, each with
its field path and the value given.
"""

from __future__ import annotations

import difflib
import re
import typing
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ValidationError

from cascadesweep.credentials import redact
from cascadesweep.errors import InputError

__all__ = [
    "MAX_DEPTH",
    "MAX_SCALAR_CHARS",
    "MAX_SWEEP_BYTES",
    "SweepConfigError",
    "apply_scale",
    "did_you_mean",
    "format_errors",
    "read_sweep_text",
    "read_yaml",
]

#: Largest sweep file read (the largest shipped one is under 3 KB).
MAX_SWEEP_BYTES = 256 * 1024
#: Deepest nesting of mappings and lists (a sweep file needs 4).
MAX_DEPTH = 32
#: Longest string (a path can be at most 4096 bytes on Linux).
MAX_SCALAR_CHARS = 4096
_INT64 = 2**63


class SweepConfigError(InputError):
    """A sweep file is invalid; the message lists every problem with its field path."""


def read_sweep_text(path: Path) -> str:
    """The text of a sweep file, which must be UTF-8 (a byte-order mark is allowed)."""
    try:
        with path.open("rb") as fh:
            raw = fh.read(MAX_SWEEP_BYTES + 1)
    except OSError as exc:
        hint = ""
        if isinstance(exc, FileNotFoundError) and path.parent.is_dir():
            names = [p.name for p in path.parent.iterdir() if p.suffix in (".yaml", ".yml")]
            hint = did_you_mean(path.name, names)
        raise SweepConfigError(f"cannot read sweep file {path}: {exc.strerror}{hint}") from None
    if len(raw) > MAX_SWEEP_BYTES:
        raise SweepConfigError(
            f"sweep file {path} is larger than {MAX_SWEEP_BYTES // 1024} KiB; "
            "a sweep file is a few KB of YAML"
        )
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise SweepConfigError(
            f"sweep file {path} is not UTF-8 text (byte {exc.start}: {exc.reason}); "
            "a sweep file is YAML"
        ) from None


class _Refused(Exception):
    """A bound of :class:`_BoundedLoader` was hit (field path, line, what)."""

    def __init__(self, field: str, line: int, what: str):
        super().__init__(f"{field or 'sweep'}: {what} (line {line})")


def _component(parent: yaml.Node | None, index: Any) -> str:
    if isinstance(index, yaml.ScalarNode):
        return str(index.value)[:80]
    if isinstance(index, int) and not isinstance(index, bool):
        return str(index)
    return "<key>" if isinstance(parent, yaml.MappingNode) else ""


class _BoundedLoader(yaml.SafeLoader):
    """The safe loader without anchors and aliases, with a depth, string and integer bound.

    The bounds are checked as the document is composed, event by event, so
    refusing costs no more than reading the file up to the offending node.
    """

    def __init__(self, stream: str):
        super().__init__(stream)
        self._fields: list[str] = []

    def _field(self) -> str:
        parts = [p for p in self._fields if p]
        if len(parts) > 8:  # a path 5,000 levels deep is not worth printing
            return ".".join(parts[:6]) + f"...({len(parts)} levels)"
        return ".".join(parts)

    def compose_node(self, parent: yaml.Node | None, index: Any) -> yaml.Node:
        self._fields.append(_component(parent, index))
        try:
            event = self.peek_event()
            line = event.start_mark.line + 1
            if isinstance(event, yaml.AliasEvent):
                raise _Refused(
                    self._field(),
                    line,
                    f"YAML alias *{event.anchor} refused: a sweep file may not use anchors "
                    "or aliases (they can expand a small file without bound); write the "
                    "values out",
                )
            if getattr(event, "anchor", None) is not None:
                raise _Refused(
                    self._field(),
                    line,
                    f"YAML anchor &{event.anchor} refused: a sweep file may not use anchors "
                    "or aliases (they can expand a small file without bound); write the "
                    "values out",
                )
            if len(self._fields) > MAX_DEPTH + 1:
                raise _Refused(
                    self._field(),
                    line,
                    f"nested more than {MAX_DEPTH} levels deep; a sweep file needs a few",
                )
            if isinstance(event, yaml.ScalarEvent) and len(event.value) > MAX_SCALAR_CHARS:
                raise _Refused(
                    self._field(),
                    line,
                    f"a string of {len(event.value)} characters, longer than the "
                    f"{MAX_SCALAR_CHARS} allowed (starts {event.value[:40]!r})",
                )
            node = super().compose_node(parent, index)
            if isinstance(node, yaml.ScalarNode) and node.tag == "tag:yaml.org,2002:int":
                value = self.construct_object(node)
                if isinstance(value, int) and not -_INT64 <= value < _INT64:
                    raise _Refused(
                        self._field(),
                        line,
                        f"integer {node.value} is out of the 64-bit range "
                        f"[-2**63, 2**63) (got {value})",
                    )
            return node
        finally:
            self._fields.pop()


def _duplicate_keys(node: yaml.Node, path: str = "") -> list[str]:
    """Every key given twice in one mapping of a composed YAML document, with its lines."""
    out: list[str] = []
    if isinstance(node, yaml.MappingNode):
        first: dict[str, int] = {}
        for key_node, value_node in node.value:
            key = str(key_node.value) if isinstance(key_node, yaml.ScalarNode) else "?"
            line = key_node.start_mark.line + 1
            field = f"{path}.{key}" if path else key
            if key in first:
                out.append(
                    f"{field}: duplicate key at line {line} (first given at line {first[key]}); "
                    "YAML keeps only the last value, so the file is refused"
                )
            else:
                first[key] = line
            out.extend(_duplicate_keys(value_node, field))
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            out.extend(_duplicate_keys(item, f"{path}.{i}" if path else str(i)))
    return out


def read_yaml(text: str, source: Path | None = None) -> Any:
    """Parse one YAML document with the bounded safe loader, refusing duplicate keys.

    Raises
    ------
    SweepConfigError
        For invalid YAML (with its line), several documents, tags the safe
        loader does not construct (``!!python/...``), a key given twice in
        one mapping (each one named with its field path and lines), or a
        bound of the loader (anchors and aliases, depth, string length,
        integers beyond 64 bits, size; see the module docstring).
    """
    name = str(source) if source is not None else "<text>"
    if len(text) > MAX_SWEEP_BYTES:
        raise SweepConfigError(
            f"sweep file {name} is larger than {MAX_SWEEP_BYTES // 1024} KiB; "
            "a sweep file is a few KB of YAML"
        )
    loader = _BoundedLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        dups = _duplicate_keys(node)
        if dups:
            raise SweepConfigError(f"invalid sweep file {name}:\n  " + "\n  ".join(dups))
        return loader.construct_document(node)
    except _Refused as exc:
        raise SweepConfigError(f"invalid sweep file {name}:\n  {exc}") from None
    except yaml.YAMLError as exc:
        raise SweepConfigError(f"sweep file {name} is not valid YAML: {exc}") from None
    finally:
        loader.dispose()


def _merge(base: Any, overlay: Any) -> Any:
    """Mappings merge key by key (recursively); anything else in ``overlay`` replaces."""
    if isinstance(base, dict) and isinstance(overlay, dict):
        out = dict(base)
        for key, value in overlay.items():
            out[key] = _merge(base.get(key), value) if key in base else value
        return out
    return overlay


def apply_scale(data: Any, scale: str | None, source: Path | None = None) -> Any:
    """Drop the ``scales`` section, merging the chosen one into the document first.

    Raises
    ------
    SweepConfigError
        ``scales`` is not a mapping of names to mappings, or ``scale`` is not one of them.
    """
    where = f" {source}" if source is not None else ""
    if not isinstance(data, dict) or "scales" not in data:
        if scale is not None:
            raise SweepConfigError(
                f"--scale: sweep file{where} defines no scales (asked for {scale!r})"
            )
        return data
    data = dict(data)
    scales = data.pop("scales")
    if not isinstance(scales, dict):
        bad = [f"scales: expected a mapping of names to mappings, got {type(scales).__name__}"]
    else:
        bad = [
            f"scales.{name}: expected a mapping, got {type(value).__name__}"
            for name, value in scales.items()
            if not isinstance(value, dict)
        ]
        bad += [
            f"scales.{name}: a scale cannot define scales"
            for name, value in scales.items()
            if isinstance(value, dict) and "scales" in value
        ]
    if bad:
        raise SweepConfigError(f"invalid sweep file{where}:\n  " + "\n  ".join(bad))
    if scale is None:
        return data
    if scale not in scales:
        raise SweepConfigError(
            f"--scale: unknown scale {scale!r} in sweep file{where}; defined: {sorted(scales)}"
            + did_you_mean(scale, scales)
        )
    return _merge(data, scales[scale])


def _is_union_tag(part: object) -> bool:
    # pydantic names the member of a union that failed ('int', 'list[int]', ...) in the location
    return isinstance(part, str) and (
        part in ("int", "float", "str", "bool", "none") or "[" in part
    )


def _model_at(model: Any, loc: tuple[Any, ...]) -> Any:
    """The pydantic model class that holds the field at ``loc`` (``None`` if not found)."""
    for part in loc:
        if isinstance(part, int) or _is_union_tag(part):
            continue
        fields = getattr(model, "model_fields", None)
        if fields is None or part not in fields:
            return None
        model = _first_model(fields[part].annotation)
    return model


def _first_model(annotation: Any) -> Any:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in typing.get_args(annotation):
        found = _first_model(arg)
        if found is not None:
            return found
    return None


def did_you_mean(word: str, choices: Any) -> str:
    """`` (did you mean 'x'?)`` for the closest of ``choices`` (difflib), or an empty string."""
    close = difflib.get_close_matches(word, [str(c) for c in choices], n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


def format_errors(exc: ValidationError, prefix: str = "", model: Any = None) -> list[str]:
    """One line per problem of a validation error: ``field.path: message (got value)``.

    With the ``model`` class that was validated, an unknown key names the
    closest known key of its mapping (``did you mean 'perturbations'?``).
    """
    lines = []
    seen: set[str] = set()
    for err in exc.errors():
        loc = ".".join(str(p) for p in err["loc"] if not _is_union_tag(p))
        loc = f"{prefix}{loc}" if loc else (prefix.rstrip(".") or "sweep")
        msg = err["msg"]
        if err["type"] == "extra_forbidden":
            msg = "unknown key"
            holder = _model_at(model, tuple(err["loc"][:-1])) if model is not None else None
            if holder is not None:
                msg += did_you_mean(str(err["loc"][-1]), holder.model_fields)
        if err["type"] == "value_error":
            # a model-level check names its own field first ("security: ..."): join the paths
            msg = msg.removeprefix("Value error, ")
            head, sep, rest = msg.partition(": ")
            if sep and re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", head) and loc:
                loc, msg = f"{loc}.{head}", rest
        got = ""
        if "input" in err and not isinstance(err["input"], dict | list) and "(got " not in msg:
            got = f" (got {err['input']!r})"
        line = redact(f"{loc}: {msg}{got}")
        if line not in seen:
            seen.add(line)
            lines.append(line)
    return lines
