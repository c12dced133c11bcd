"""An export zip read as hostile input: every name, size and digest checked before a byte is used.

:func:`open_export` reads only the zip's central directory and refuses the
whole file, naming every problem at once, unless each member is a name a
cascadesweep export writes (:data:`MEMBER_RE`: relative, normalised, no
``..``, no absolute or drive path, no backslash, run keys in the run-key
format), stored plainly or deflated, not encrypted, not a symlink or a
folder (the Unix mode in the zip's external attributes), not a duplicate, and
the declared sizes fit the caps of :class:`ImportLimits` (per member, in
total, and a compression ratio that only a bomb reaches). Then the manifest
(``zarr.json``, itself capped) is parsed and validated.

:meth:`ExportArchive.read` streams one member, never more than the size that
its run's marker (or the manifest) declares, so memory stays bounded by one
run whatever the zip claims; a member that decompresses to more, or whose
SHA-256 differs from the manifest's, is refused (:class:`MemberRefused`).
"""

from __future__ import annotations

import hashlib
import json
import re
import stat
import zipfile
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from cascadesweep.errors import InputError
from cascadesweep.messages import name_some
from cascadesweep.storage.run_meta import KEY_PATTERN

__all__ = [
    "EXPORT_ATTR",
    "MEMBER_RE",
    "ExportArchive",
    "ExportError",
    "ImportLimits",
    "MemberRefused",
    "open_export",
]

EXPORT_ATTR = "cascadesweep_export"
EXPORT_FORMAT = 1
_KEY = KEY_PATTERN.pattern
_NODE = r"[A-Za-z_][A-Za-z0-9_]{0,99}"
#: Every name an export writes: the root, the two groups, each run's files and its marker.
MEMBER_RE = re.compile(
    rf"zarr\.json|runs/zarr\.json|complete/zarr\.json|complete/(?P<marker>{_KEY})/zarr\.json"
    rf"|runs/(?P<run>{_KEY})/(?P<rel>zarr\.json|{_NODE}/zarr\.json|{_NODE}/c(?:/[0-9]{{1,12}})*)"
)
_METHODS = {zipfile.ZIP_STORED: "stored", zipfile.ZIP_DEFLATED: "deflated"}


class ExportError(InputError):
    """An export or import cannot be made as asked (the message says why, nothing written)."""


class MemberRefused(InputError):
    """One member cannot be used (too large, not its digest, unreadable); its run is refused."""


@dataclass(frozen=True)
class ImportLimits:
    """Caps on what an import reads (declared sizes are checked before reading, then enforced).

    ``member_bytes``: one file of a run; ``run_bytes``: one run's files together (the most
    an import holds in memory); ``total_bytes``: the whole zip uncompressed; ``meta_bytes``:
    the manifest; ``ratio``: uncompressed / compressed size of a member over 1 MiB.
    """

    member_bytes: int = 256 * 2**20
    run_bytes: int = 2**30
    total_bytes: int = 64 * 2**30
    meta_bytes: int = 64 * 2**20
    members: int = 2_000_000
    ratio: float = 200.0


Digest = Annotated[str, Field(strict=True, pattern=r"^[0-9a-f]{64}$")]


class _Manifest(BaseModel):
    model_config = ConfigDict(extra="allow")

    format: Annotated[int, Field(strict=True)]
    sweep: Annotated[str, Field(strict=True, max_length=200)] = ""
    package_version: Annotated[str, Field(strict=True, max_length=100)] = ""
    schema_version: Annotated[int, Field(strict=True)]
    results_version: Annotated[int, Field(strict=True)]
    runs: list[Annotated[str, Field(strict=True, pattern=f"^{_KEY}$")]]
    traces: bool = True
    sha256: dict[Annotated[str, Field(strict=True, max_length=1000)], Digest]
    provenance: dict[str, Any] | None = None


def _name_problem(info: zipfile.ZipInfo, limits: ImportLimits) -> str | None:
    name = info.filename
    shown = repr(name if len(name) <= 120 else name[:117] + "...")
    if name.startswith(("/", "\\")) or re.match(r"[A-Za-z]:", name):
        return f"member {shown} is an absolute path"
    parts = name.replace("\\", "/").split("/")
    if ".." in parts:
        return f"member {shown} has a '..' segment (it would write outside the store)"
    if "\\" in name or "\0" in name or "" in parts[:-1] or "." in parts:
        return f"member {shown} is not a normalised relative path"
    mode = info.external_attr >> 16
    if stat.S_ISLNK(mode):
        return f"member {shown} is a symbolic link"
    if name.endswith("/") or stat.S_ISDIR(mode):
        return f"member {shown} is a folder (an export holds files only)"
    if not MEMBER_RE.fullmatch(name):
        return f"member {shown} is not a name a cascadesweep export writes"
    if info.flag_bits & 0x1:
        return f"member {shown} is encrypted"
    if info.compress_type not in _METHODS:
        return f"member {shown} uses compression method {info.compress_type} (stored or deflated)"
    if info.file_size > limits.member_bytes:
        return f"member {shown} declares {info.file_size} bytes (cap {limits.member_bytes})"
    if info.file_size > 2**20 and info.file_size > limits.ratio * max(info.compress_size, 1):
        return (
            f"member {shown} expands {info.file_size / max(info.compress_size, 1):.0f}-fold "
            f"(cap {limits.ratio:g}): a zip bomb"
        )
    return None


class ExportArchive:
    """An export zip whose names and sizes passed :func:`open_export`; read members with caps."""

    def __init__(self, path: Path, zf: zipfile.ZipFile, limits: ImportLimits):
        self.path = path
        self.limits = limits
        self._zf = zf
        self.members: dict[str, zipfile.ZipInfo] = {i.filename: i for i in zf.infolist()}
        self.manifest: dict[str, Any] = {}
        self.digests: dict[str, str] = {}

    def close(self) -> None:
        self._zf.close()

    def __enter__(self) -> ExportArchive:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def run_members(self, key: str) -> dict[str, zipfile.ZipInfo]:
        """Relative path -> member of every file of run ``key``'s group."""
        prefix = f"runs/{key}/"
        return {n[len(prefix) :]: i for n, i in self.members.items() if n.startswith(prefix)}

    def read(self, name: str, size: int | None = None) -> bytes:
        """A member's bytes, streamed: at most ``size`` (default: as declared), digest checked.

        Raises
        ------
        MemberRefused
            Declared size not ``size``, more bytes than declared, an unreadable member or a
            SHA-256 other than the manifest's.
        """
        info = self.members.get(name)
        if info is None:
            raise MemberRefused(f"{name} is missing from the zip")
        cap = info.file_size if size is None else size
        if info.file_size != cap:
            raise MemberRefused(f"{name} declares {info.file_size} bytes, its marker {cap}")
        h = hashlib.sha256()
        buf = bytearray()
        try:
            with self._zf.open(info) as fh:
                while chunk := fh.read(min(2**20, cap + 1 - len(buf))):
                    buf += chunk
                    h.update(chunk)
                    if len(buf) > cap:
                        raise MemberRefused(f"{name} holds more than the {cap} bytes it declares")
        except (zipfile.BadZipFile, OSError, EOFError, ValueError, NotImplementedError) as exc:
            if isinstance(exc, MemberRefused):
                raise
            raise MemberRefused(f"{name} cannot be read ({exc})") from None
        if len(buf) != cap:
            raise MemberRefused(f"{name} holds {len(buf)} bytes, not the {cap} it declares")
        want = self.digests.get(name)
        if want is not None and h.hexdigest() != want:
            raise MemberRefused(f"{name} does not match its digest in the manifest")
        return bytes(buf)


def open_export(path: str | Path, limits: ImportLimits | None = None) -> ExportArchive:
    """Open an export for import: every name and size checked, the manifest validated.

    Raises
    ------
    ExportError
        Not a file, not a zip, a member no export writes (named), a duplicate, a cap
        exceeded, no valid manifest: the whole file is refused, nothing is read further.
    """
    path = Path(path)
    limits = limits or ImportLimits()
    if not path.exists():
        raise ExportError(f"import: {path} does not exist")
    if path.is_dir() or not zipfile.is_zipfile(path):
        raise ExportError(f"import: {path} is not a zip file (expected a cascadesweep export)")
    try:
        zf = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError, EOFError, ValueError) as exc:
        raise ExportError(f"import: {path} is a corrupt zip file ({exc})") from None
    try:
        archive = ExportArchive(path, zf, limits)
        _check_members(path, zf.infolist(), limits)
        archive.manifest, archive.digests = _manifest(archive)
    except BaseException:
        zf.close()
        raise
    return archive


def _check_members(path: Path, infos: list[zipfile.ZipInfo], limits: ImportLimits) -> None:
    if len(infos) > limits.members:
        raise ExportError(f"import: {path} has {len(infos)} members (cap {limits.members})")
    problems = [p for p in (_name_problem(i, limits) for i in infos) if p]
    dupes = sorted(n for n, k in Counter(i.filename for i in infos).items() if k > 1)
    if dupes:
        problems.append(f"members named twice (which copy counts?): {name_some(map(repr, dupes))}")
    total = sum(i.file_size for i in infos)
    if total > limits.total_bytes:
        problems.append(f"it declares {total} bytes uncompressed (cap {limits.total_bytes})")
    if problems:
        raise ExportError(
            f"import: {path} is refused, nothing was written: {len(problems)} problem(s): "
            + name_some(problems, limit=8, sep="; ")
        )


def _manifest(archive: ExportArchive) -> tuple[dict[str, Any], dict[str, str]]:
    path = archive.path
    not_export = ExportError(
        f"import: {path} is not a cascadesweep export (its zarr.json has no "
        f"'{EXPORT_ATTR}' manifest of format {EXPORT_FORMAT})"
    )
    info = archive.members.get("zarr.json")
    if info is None:
        raise not_export
    if info.file_size > archive.limits.meta_bytes:
        raise ExportError(
            f"import: {path}: zarr.json declares {info.file_size} bytes "
            f"(cap {archive.limits.meta_bytes})"
        )
    try:
        manifest = json.loads(archive.read("zarr.json"))["attributes"][EXPORT_ATTR]
    except MemberRefused as exc:
        raise ExportError(f"import: {path}: {exc}") from None
    except (KeyError, TypeError, ValueError, RecursionError):
        raise not_export from None
    if not isinstance(manifest, dict) or manifest.get("format") != EXPORT_FORMAT:
        raise not_export
    try:
        checked = _Manifest.model_validate(manifest)
    except ValidationError as exc:
        errs = [
            f"{'.'.join(map(str, e['loc']))}: {e['msg']} (got {str(e.get('input'))[:60]!r})"
            for e in exc.errors()[:8]
        ]
        raise ExportError(
            f"import: {path}: its manifest is invalid: {'; '.join(errs)}; nothing was written"
        ) from None
    keys = checked.runs
    problems = []
    if len(set(keys)) != len(keys):
        problems.append("it lists a run twice")
    in_zip = {
        m.group("run") or m.group("marker")
        for n in archive.members
        if (m := MEMBER_RE.fullmatch(n))
    }
    extra = sorted(k for k in in_zip - set(keys) if k)
    if extra:
        problems.append(f"the zip holds runs its manifest does not list: {name_some(extra)}")
    unlisted = sorted(set(archive.members) - set(checked.sha256) - {"zarr.json"})
    if unlisted:
        problems.append(f"members without a digest in the manifest: {name_some(unlisted)}")
    if problems:
        raise ExportError(f"import: {path}: {'; '.join(problems)}; nothing was written")
    return manifest, dict(checked.sha256)
