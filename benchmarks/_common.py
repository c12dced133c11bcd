"""What the benchmark scripts share: the machine's CPU, a median timing and the command line.

A benchmark runs as a script (``python benchmarks/bench_x.py``), so its folder is on
``sys.path`` and ``from _common import ...`` finds this module, in the script and in the
child processes it starts with its own path.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import subprocess
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``, else ``lscpu``, else ``platform``)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
        for line in out.splitlines():
            if line.startswith("Model name:"):
                return line.split(":", 1)[1].strip()
    except (OSError, subprocess.CalledProcessError):
        pass
    return platform.processor() or "unknown CPU"


def median_time(fn: Callable[[], Any], repeats: int) -> tuple[float, Any]:
    """The median wall time of ``repeats`` calls of ``fn`` and the last call's result."""
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def parser(doc: str, hidden: Sequence[str] = (), **numbers: float) -> argparse.ArgumentParser:
    """A benchmark's command line: its numeric options and the hidden ones of its children.

    Each keyword is an option with that default and its type (``n_boot=200`` is
    ``--n-boot``, an ``int``); each name in ``hidden`` is a string option (default None)
    left out of ``--help``, for the child processes a benchmark starts. The description is
    the first line of ``doc`` (the script's docstring); add the other options to the result.
    """
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    for name, default in numbers.items():
        ap.add_argument("--" + name.replace("_", "-"), type=type(default), default=default)
    for name in hidden:
        ap.add_argument(f"--{name}", default=None, help=argparse.SUPPRESS)
    return ap
