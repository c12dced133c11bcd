"""Stray lease files (a crash or a full disk between writing and linking) are cleaned (#20)."""

from __future__ import annotations

import os
import time
from pathlib import Path

from cascadesweep.storage.lease import UNREADABLE_GRACE_S
from cascadesweep.storage.store import RunStore


def test_stray_lease_files_are_removed_and_fresh_ones_kept(tmp_path: Path) -> None:
    store = RunStore(tmp_path / "s.zarr")
    store.ensure()
    old = time.time() - UNREADABLE_GRACE_S - 60
    stray = [
        store.local_backend.writes_dir / "lease-new-0123abcd",
        store.local_backend.writes_dir / "lease-k-token",
    ]
    for path in stray:
        path.write_text("{}")
        os.utime(path, (old, old))
    fresh = store.local_backend.writes_dir / "lease-new-fresh"
    fresh.write_text("{}")  # a lease being linked right now
    other = store.local_backend.writes_dir / "notes.txt"
    other.write_text("not a temporary of ours")
    os.utime(other, (old, old))
    assert store.clean_temporaries(older_than_s=3600) == 2
    assert sorted(p.name for p in store.local_backend.writes_dir.iterdir()) == [
        "lease-new-fresh",
        "notes.txt",
    ]
