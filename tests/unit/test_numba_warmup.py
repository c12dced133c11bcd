"""The xdist controller compiles the kernels only when the shared cache lacks them."""

from __future__ import annotations

import os
from pathlib import Path

from numba_warmup import cache_is_warm

KERNELS = Path(__file__).resolve().parents[2] / "cascadesweep" / "kernels"


def _index_every_module(cache: Path, mtime: float) -> None:
    folder = cache / "kernels_0123"
    folder.mkdir(parents=True)
    for source in KERNELS.glob("*.py"):
        if source.name != "__init__.py":
            index = folder / f"{source.stem}.some_kernel-10.py311.nbi"
            index.write_bytes(b"")
            os.utime(index, (mtime, mtime))


def test_an_empty_cache_is_cold(tmp_path):
    assert not cache_is_warm(tmp_path)


def test_an_index_newer_than_every_kernel_source_is_warm(tmp_path):
    newest = max(p.stat().st_mtime for p in KERNELS.glob("*.py"))
    _index_every_module(tmp_path, newest + 60)
    assert cache_is_warm(tmp_path)


def test_an_index_older_than_its_source_or_missing_is_cold(tmp_path):
    oldest = min(p.stat().st_mtime for p in KERNELS.glob("*.py"))
    _index_every_module(tmp_path / "old", oldest - 60)
    assert not cache_is_warm(tmp_path / "old")
    newest = max(p.stat().st_mtime for p in KERNELS.glob("*.py"))
    _index_every_module(tmp_path / "partial", newest + 60)
    next((tmp_path / "partial").rglob("vicsek.*.nbi")).unlink()
    assert not cache_is_warm(tmp_path / "partial")
