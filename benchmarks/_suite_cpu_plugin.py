"""pytest plugin of ``suite_cpu.py``: each test's CPU, one JSON line per test in ``$SUITE_CPU_DIR``.

A test's CPU is that of its process, of the children it waited for and of its live
descendants during the test (a server a session fixture started counts in the tests that ran
while it worked). One file per process: the xdist workers write side by side.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

import psutil
import pytest

_ME = psutil.Process()


def _cpu() -> float:
    t = _ME.cpu_times()
    total = t.user + t.system + t.children_user + t.children_system
    try:
        kids = _ME.children(recursive=True)
    except psutil.Error:
        return total
    for kid in kids:
        try:
            c = kid.cpu_times()
        except psutil.Error:
            continue
        total += c.user + c.system
    return total


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None) -> Any:
    folder = os.environ.get("SUITE_CPU_DIR")
    if not folder:
        yield
        return
    cpu, wall = _cpu(), time.perf_counter()
    yield
    line = {"id": item.nodeid, "cpu": _cpu() - cpu, "wall": time.perf_counter() - wall}
    name = os.environ.get("PYTEST_XDIST_WORKER", "main")
    with (Path(folder) / f"{name}.jsonl").open("a") as out:
        out.write(json.dumps(line) + "\n")
