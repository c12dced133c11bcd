"""What a ``.npy`` file holds, read from its header alone (nothing is unpickled).

A ``.npy`` file starts with a magic string and a header giving the dtype,
the memory order and the shape; :func:`read_npy_header` reads only those.
An object dtype means the payload is a pickle: loading it runs whatever code
the pickle names, so readers decide from the header whether a file is
plain data (numeric array), an idtracker.ai dictionary (object dtype, shape
``()``) or something else, before calling :func:`numpy.load`.

A header is also checked against the bytes that follow it: a header claiming
32 GiB over a few bytes of payload is refused before anything is allocated.
:func:`check_npz` does the same for every member of a ``.npz`` (a zip of
``.npy`` files) from the zip's directory and each member's header, and
refuses members that only a zip bomb would decompress to.
"""

from __future__ import annotations

import math
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import IO

import numpy as np

from cascadesweep.io._dataset import TrajectoryError


class PickleRefused(TrajectoryError):
    """A file can only be read by unpickling it, and the user did not say it is trusted."""


@dataclass(frozen=True)
class NpyHeader:
    """The header of a ``.npy`` file."""

    shape: tuple[int, ...]
    fortran_order: bool
    dtype: np.dtype

    @property
    def pickled(self) -> bool:
        """True when reading the data means unpickling it (an object dtype)."""
        return bool(self.dtype.hasobject)

    @property
    def is_pickled_dict(self) -> bool:
        """True for idtracker.ai's layout: one pickled object (a dict) in a 0-d array."""
        return self.pickled and self.shape == ()

    def describe(self) -> str:
        return f"dtype {self.dtype.str}, shape {self.shape}"


#: Members of a ``.npz`` larger than this must not expand more than NPZ_RATIO-fold.
NPZ_FREE_BYTES = 64 * 2**20
NPZ_RATIO = 100.0


def _header(fh: IO[bytes]) -> NpyHeader:
    version = np.lib.format.read_magic(fh)
    if version == (1, 0):
        shape, fortran, dtype = np.lib.format.read_array_header_1_0(fh)
    else:
        shape, fortran, dtype = np.lib.format.read_array_header_2_0(fh)
    return NpyHeader(tuple(int(n) for n in shape), bool(fortran), np.dtype(dtype))


def _payload_problem(header: NpyHeader, payload: int) -> str | None:
    """Why a header does not fit the ``payload`` bytes after it (None: it fits)."""
    if header.pickled:
        return None  # a pickle's length is not the header's business
    need = math.prod(header.shape) * header.dtype.itemsize
    if need > payload:
        return (
            f"its header claims {header.describe()} ({need} bytes) but only {payload} bytes "
            "of data follow (a truncated or forged file)"
        )
    return None


def read_npy_header(path: str | Path) -> NpyHeader:
    """Read the header of a ``.npy`` file without touching its data.

    Raises
    ------
    TrajectoryError
        When the file cannot be opened, is not a ``.npy`` file, or its header claims more
        data than the file holds.
    """
    try:
        with Path(path).open("rb") as fh:
            header = _header(fh)
            payload = Path(path).stat().st_size - fh.tell()
    except (OSError, ValueError, SyntaxError, EOFError) as exc:
        raise TrajectoryError(f"{path}: not a .npy file ({exc})") from None
    problem = _payload_problem(header, payload)
    if problem:
        raise TrajectoryError(f"{path}: {problem}")
    return header


def check_npz(path: str | Path) -> None:
    """Check every member of a ``.npz`` before :func:`numpy.load` reads one.

    Each member's declared size must not be a zip bomb's (over :data:`NPZ_FREE_BYTES`
    and more than :data:`NPZ_RATIO` times its compressed size), and its ``.npy`` header
    must fit the bytes that follow it. Reads only headers.

    Raises
    ------
    TrajectoryError
        Naming the member and what is wrong.
    """
    try:
        with zipfile.ZipFile(path) as zf:
            for info in zf.infolist():
                name = info.filename
                if info.file_size > NPZ_FREE_BYTES and info.file_size > NPZ_RATIO * max(
                    info.compress_size, 1
                ):
                    raise TrajectoryError(
                        f"{path}: member {name} expands from {info.compress_size} to "
                        f"{info.file_size} bytes (over {NPZ_RATIO:g}-fold): refused as a zip bomb"
                    )
                with zf.open(info) as fh:
                    header = _header(fh)
                    problem = _payload_problem(header, info.file_size - fh.tell())
                if problem:
                    raise TrajectoryError(f"{path}: member {name}: {problem}")
    except TrajectoryError:
        raise
    except (zipfile.BadZipFile, OSError, ValueError, SyntaxError, EOFError) as exc:
        raise TrajectoryError(f"{path}: not a .npz file ({exc})") from None


def refuse_pickle(path: str | Path, what: str) -> PickleRefused:
    """The error for a file that only unpickling can read (``what`` says what it is)."""
    return PickleRefused(
        f"{path}: {what} is a pickled Python object; loading it runs any code it contains, "
        "so it is not read by default. Pass --allow-pickle (allow_pickle=True in Python) "
        "only if you trust this file and where it came from."
    )
