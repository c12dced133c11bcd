"""Where data live: a local path or an fsspec URL, decided in one place.

Stores, exponent tables and reports are named by a *location*: a local path
(``data/sweep.zarr``, ``/abs/path``, ``file:///abs/path``) or a URL that fsspec
opens (``s3://bucket/prefix``, ``memory://name``, ``gs://...``). Every module
that must tell the two apart asks :func:`is_url`; :func:`local_path` gives the
local form (``file://`` stripped) and :func:`resolve_location` the absolute
one, refusing what the operating system cannot open (``~nosuchuser``, names
longer than 255 bytes, paths longer than 4096).
"""

from __future__ import annotations

from pathlib import Path

from cascadesweep.errors import InputError

__all__ = ["is_url", "local_path", "resolve_location"]

_FILE_SCHEME = "file://"


def is_url(location: str) -> bool:
    """True for fsspec URLs (``s3://...``, ``memory://...``), False for local paths.

    ``file://`` locations are local paths written as URLs: False.
    """
    return "://" in location and not location.startswith(_FILE_SCHEME)


def local_path(location: str) -> str:
    """The location as a local path: ``file://`` stripped, anything else unchanged.

    Raises
    ------
    InputError
        When ``location`` is a remote URL (see :func:`is_url`).
    """
    if location.startswith(_FILE_SCHEME):
        return location[len(_FILE_SCHEME) :]
    if is_url(location):
        raise InputError(f"{location!r} is a URL, not a local path")
    return location


#: Linux's limits on one file name and on a whole path (bytes).
NAME_MAX, PATH_MAX = 255, 4096


def resolve_location(location: str, base: Path | None = None) -> str:
    """A location with local paths made absolute (``~`` expanded, relative to ``base``).

    URLs are returned unchanged.

    Raises
    ------
    InputError
        For a ``~user`` that does not exist, a path that cannot be resolved
        (a loop of symbolic links), or one longer than the system allows.
    """
    if not location or is_url(location):
        return location
    raw = Path(local_path(location))
    try:
        path = raw.expanduser()
    except RuntimeError:  # ~nosuchuser, or no home directory at all
        user = raw.parts[0][1:] if raw.parts else ""
        who = f"no user {user!r}" if user else "no home directory (HOME is not set)"
        raise InputError(f"cannot expand {raw.parts[0]!r}: {who} on this machine") from None
    if not path.is_absolute():
        path = (base or Path.cwd()) / path
    try:
        resolved = str(path.resolve())
    except (RuntimeError, OSError) as exc:  # a symlink loop
        raise InputError(f"cannot resolve the path: {exc}") from None
    longest = max((len(p.encode()) for p in Path(resolved).parts), default=0)
    if longest > NAME_MAX or len(resolved.encode()) > PATH_MAX:
        raise InputError(
            f"path too long: {len(resolved.encode())} bytes with a name of {longest} "
            f"(the system allows {PATH_MAX} and {NAME_MAX})"
        )
    return resolved
