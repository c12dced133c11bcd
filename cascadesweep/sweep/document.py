"""A sweep file as a document: UTF-8 text, one YAML mapping with no key twice, a scale merged in.

YAML lets a mapping give a key twice and keeps the last value, so a file with
``L: [8]`` and later ``L: [12]`` would silently run only L = 12; such files
are refused here, each duplicate named with its field path and both lines.
The safe loader constructs no Python objects (``!!python/...`` tags are
errors). :func:`apply_scale` merges one entry of the file's ``scales``
section into the document; the schema is :mod:`cascadesweep.sweep.config`'s.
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

from cascadesweep.errors import InputError

__all__ = [
    "SweepConfigError",
    "apply_scale",
    "did_you_mean",
    "format_errors",
    "read_sweep_text",
    "read_yaml",
]


class SweepConfigError(InputError):
    """A sweep file is invalid; the message lists every problem with its field path."""


def read_sweep_text(path: Path) -> str:
    """The text of a sweep file, which must be UTF-8 (a byte-order mark is allowed)."""
    try:
        raw = path.read_bytes()
    except OSError as exc:
        hint = ""
        if isinstance(exc, FileNotFoundError) and path.parent.is_dir():
            names = [p.name for p in path.parent.iterdir() if p.suffix in (".yaml", ".yml")]
            hint = did_you_mean(path.name, names)
        raise SweepConfigError(f"cannot read sweep file {path}: {exc.strerror}{hint}") from None
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise SweepConfigError(
            f"sweep file {path} is not UTF-8 text (byte {exc.start}: {exc.reason}); "
            "a sweep file is YAML"
        ) from None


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
    """Parse one YAML document with the safe loader, refusing duplicate keys.

    Raises
    ------
    SweepConfigError
        For invalid YAML (with its line), several documents, tags the safe
        loader does not construct (``!!python/...``), or a key given twice in
        one mapping (each one named with its field path and lines).
    """
    name = str(source) if source is not None else "<text>"
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
        if node is not None:
            dups = _duplicate_keys(node)
            if dups:
                raise SweepConfigError(f"invalid sweep file {name}:\n  " + "\n  ".join(dups))
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise SweepConfigError(f"sweep file {name} is not valid YAML: {exc}") from None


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
        line = f"{loc}: {msg}{got}"
        if line not in seen:
            seen.add(line)
            lines.append(line)
    return lines
