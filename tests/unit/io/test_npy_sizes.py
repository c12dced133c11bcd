"""``.npy`` headers checked against the bytes behind them, ``.npz`` members before reading (#20)."""

from __future__ import annotations

import io
import tracemalloc
import zipfile
from pathlib import Path

import numpy as np
import pytest

from cascadesweep.io import read_npy_header
from cascadesweep.io._dataset import TrajectoryError
from cascadesweep.io._npy import check_npz


def _npy_claiming(shape: tuple[int, ...], payload: bytes) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array_header_2_0(
        buf, {"descr": "<f8", "fortran_order": False, "shape": shape}
    )
    return buf.getvalue() + payload  # the magic, the header, then the (short) payload


def test_a_header_claiming_32_gib_over_a_tiny_payload_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "forged.npy"
    path.write_bytes(_npy_claiming((2**32,), bytes(64)))
    with pytest.raises(TrajectoryError, match=r"34359738368 bytes\) but only 64 bytes"):
        read_npy_header(path)


def test_an_honest_npy_header_reads(tmp_path: Path, rng: np.random.Generator) -> None:
    path = tmp_path / "ok.npy"
    np.save(path, rng.random((5, 3)))
    assert read_npy_header(path).shape == (5, 3)


def test_npz_members_are_checked_before_numpy_reads_them(tmp_path: Path) -> None:
    forged = tmp_path / "forged.npz"
    with zipfile.ZipFile(forged, "w") as zf:
        zf.writestr("X.npy", _npy_claiming((2**28,), bytes(80)))
    tracemalloc.start()
    try:
        with pytest.raises(TrajectoryError, match=r"member X\.npy: its header claims"):
            check_npz(forged)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 2**20


def test_an_npz_bomb_is_refused_from_the_directory(tmp_path: Path) -> None:
    """70 MiB of zeros deflated to ~70 kB: refused without decompressing it."""
    bomb = tmp_path / "bomb.npz"
    with zipfile.ZipFile(bomb, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1) as zf:
        with zf.open("X.npy", "w", force_zip64=True) as fh:
            np.lib.format.write_array_header_2_0(
                fh, {"descr": "<f8", "fortran_order": False, "shape": (70 * 2**17,)}
            )
            for _ in range(70):
                fh.write(bytes(2**20))
    assert bomb.stat().st_size < 2**20
    with pytest.raises(TrajectoryError, match="refused as a zip bomb"):
        check_npz(bomb)


def test_a_real_npz_passes(tmp_path: Path, rng: np.random.Generator) -> None:
    path = tmp_path / "ok.npz"
    np.savez_compressed(path, X=rng.random(100), Y=rng.random(100), frame=np.arange(100))
    check_npz(path)
