"""Leases: a lease being written is live; a dead or stale one is taken over exactly once."""

import json
import os
import time

from cascadesweep.storage.lease import UNREADABLE_GRACE_S, claim_lease, lease_is_stale


def test_a_lease_is_created_with_its_content(tmp_path):
    lease = claim_lease(tmp_path / "leases", "k", 600.0, trash=tmp_path / "trash")
    assert lease is not None
    holder = json.loads((tmp_path / "leases" / "k").read_text())
    assert holder["token"] == lease.token and holder["pid"] == os.getpid()
    assert list((tmp_path / "trash").iterdir()) == []  # the scratch copy is gone


def test_an_empty_fresh_lease_is_live_and_an_old_one_stale(tmp_path):
    """The race CI caught: a waiter reading a lease its holder had not yet written."""
    path = tmp_path / "k"
    path.write_text("")
    assert not lease_is_stale(path, 600.0)
    assert claim_lease(tmp_path, "k", 600.0, trash=tmp_path / "trash") is None
    old = time.time() - UNREADABLE_GRACE_S - 5
    os.utime(path, (old, old))
    assert lease_is_stale(path, 600.0)
    assert claim_lease(tmp_path, "k", 600.0, trash=tmp_path / "trash") is not None


def test_a_dead_holder_lease_is_taken_over_and_a_live_one_kept(tmp_path):
    folder = tmp_path / "leases"
    folder.mkdir()
    dead = {"token": "x", "host": os.uname().nodename, "pid": 2**22 + 7}
    (folder / "k").write_text(json.dumps(dead))
    taken = claim_lease(folder, "k", 600.0, trash=tmp_path / "trash")
    assert taken is not None and json.loads((folder / "k").read_text())["token"] == taken.token
    assert claim_lease(folder, "k", 600.0, trash=tmp_path / "trash") is None  # ours, live
    taken.release()
    assert not (folder / "k").exists()
