"""Where the running code comes from: the git commit of a source checkout, if there is one."""

from __future__ import annotations

import functools
import subprocess
from pathlib import Path

__all__ = ["source_commit"]


@functools.cache
def source_commit() -> str | None:
    """The commit of the checkout this package runs from, ``<sha>-dirty`` with local changes.

    ``None`` for an installed wheel (no ``.git`` above the package) or without git.
    """
    root = Path(__file__).resolve().parent.parent
    if not (root / ".git").exists():
        return None
    try:
        sha = _git(root, "rev-parse", "HEAD")
        dirty = _git(root, "status", "--porcelain", "-uno", "--", "cascadesweep")
    except (OSError, subprocess.SubprocessError):
        return None
    return f"{sha}-dirty" if dirty else sha or None


def _git(root: Path, *args: str) -> str:
    """The stripped output of ``git -C root args...`` (raises on failure or after 10 s)."""
    out = subprocess.run(
        ["git", "-C", str(root), *args], capture_output=True, text=True, timeout=10, check=True
    )
    return out.stdout.strip()
