"""Leases: a claim, kept in the store, on computing one run key.

Two clients that submit the same sweep (or a resubmitted task beside its first
copy) would otherwise compute the same run twice. A lease is a small file
``.leases/<key>`` created exclusively; its holder renews it while it computes
and removes it when the run is stored. A lease is stale, and may be taken
over, when it was not renewed for :data:`LEASE_TTL_S` seconds or when its
holder's process is gone on this host.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import socket
import time
import uuid
from pathlib import Path

__all__ = ["LEASE_TTL_S", "Lease", "claim_lease", "clean_trash", "lease_is_stale"]

#: A lease not renewed for this long is stale (its holder is presumed dead).
LEASE_TTL_S = 600.0

#: An unreadable lease younger than this is a holder still writing it, not a dead one.
UNREADABLE_GRACE_S = 30.0
#: Files a lease leaves in the trash folder while it is taken (stray after a crash or a full disk).
STRAY_FILES = ("lease-new-", "lease-")


class Lease:
    """A claim on computing one run key (see :meth:`RunStore.claim`)."""

    def __init__(self, path: Path | None, token: str):
        self.path = path
        self.token = token

    def renew(self) -> None:
        """Tell waiters the holder is alive (touches the lease)."""
        if self.path is not None:
            with contextlib.suppress(OSError):
                os.utime(self.path)

    def release(self) -> None:
        """Give the claim up (only if it is still ours)."""
        if self.path is None:
            return
        with contextlib.suppress(OSError, ValueError, KeyError):
            if json.loads(self.path.read_text())["token"] == self.token:
                self.path.unlink()


def lease_is_stale(path: Path, ttl_s: float) -> bool:
    """True when the lease at ``path`` may be taken over (see the module docstring)."""
    try:
        age = time.time() - path.stat().st_mtime
        holder = json.loads(path.read_text())
    except FileNotFoundError:
        return False  # released meanwhile: try again later
    except (OSError, ValueError):
        # Unreadable: a writer killed mid-write (leases are written before they are
        # linked into place, so this is only a store from an older version or a torn disk).
        return age_or_inf(path) > UNREADABLE_GRACE_S
    if age > ttl_s:
        return True
    if holder.get("host") == socket.gethostname():
        try:
            os.kill(int(holder.get("pid", -1)), 0)
        except ProcessLookupError:
            return True
        except (PermissionError, ValueError, OverflowError):
            return False
    return False


def age_or_inf(path: Path) -> float:
    """Seconds since ``path`` was modified (infinite when it cannot be stat'ed)."""
    try:
        return time.time() - path.stat().st_mtime
    except OSError:
        return float("inf")


def _holder_token(path: Path) -> str | None:
    try:
        return json.loads(path.read_text()).get("token")
    except (OSError, ValueError, AttributeError):
        return None


def _create_exclusive(path: Path, content: str, scratch: Path) -> bool:
    """Create ``path`` holding ``content`` in one step; False if it exists.

    The content is written to a private file first and hard-linked into place, so
    a waiter never reads a lease that exists but is still empty.
    """
    tmp = scratch / f"lease-new-{uuid.uuid4().hex}"
    try:
        tmp.write_text(content)  # inside the try: a full disk must not leave it behind
        os.link(tmp, path)
        return True
    except FileExistsError:
        return False
    except OSError:  # a file system without hard links: exclusive create, then write
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            return False
        with os.fdopen(fd, "w") as fh:
            fh.write(content)
        return True
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink()


def claim_lease(folder: Path, key: str, ttl_s: float, trash: Path) -> Lease | None:
    """Create ``folder/key`` exclusively, taking over a stale lease; ``None`` if one is live.

    A stale lease is renamed into ``trash`` (atomic: of two takers, one wins).
    """
    folder.mkdir(parents=True, exist_ok=True)
    trash.mkdir(parents=True, exist_ok=True)
    path = folder / key
    token = uuid.uuid4().hex
    me = {"token": token, "host": socket.gethostname(), "pid": os.getpid()}
    for _ in range(2):
        if _create_exclusive(path, json.dumps(me), trash):
            return Lease(path, token)
        judged = _holder_token(path)
        if not lease_is_stale(path, ttl_s):
            return None
        aside = trash / f"lease-{key}-{token}"
        try:
            os.rename(path, aside)
        except FileNotFoundError:
            continue
        if _holder_token(aside) != judged:
            # Another taker replaced the stale lease between our look and our rename:
            # what we moved is its live lease. Put it back (if the place is still free).
            with contextlib.suppress(OSError):
                os.link(aside, path)
            with contextlib.suppress(OSError):
                aside.unlink()
            return None
        with contextlib.suppress(OSError):
            aside.unlink()
    return None


def clean_trash(folder: Path, older_than_s: float) -> int:
    """Delete a store's temporaries in ``folder``: folders older than ``older_than_s``, and
    the lease files a taker left (``lease-new-*``, ``lease-*``) older than a few seconds.

    A lease file lives there for the milliseconds it takes to link or rename it, so one
    older than :data:`UNREADABLE_GRACE_S` is stray (a crash or a full disk). Returns the
    number of entries removed.
    """
    if not folder.is_dir():
        return 0
    now = time.time()
    n = 0
    for entry in os.scandir(folder):
        with contextlib.suppress(OSError):  # removed meanwhile
            age = now - entry.stat(follow_symlinks=False).st_mtime
            if entry.is_dir(follow_symlinks=False) and age > older_than_s:
                shutil.rmtree(entry.path, ignore_errors=True)
                n += 1
            elif entry.name.startswith(STRAY_FILES) and age > UNREADABLE_GRACE_S:
                os.unlink(entry.path)
                n += 1
    return n
