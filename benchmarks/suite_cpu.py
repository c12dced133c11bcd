"""Where the test suite's CPU goes: per test, and per kind of process it starts.

Runs pytest with the arguments given (after ``--``) and, beside it:

* a plugin (:mod:`_suite_cpu_plugin`, loaded into pytest and its xdist workers) that records
  each test's CPU: its own process, the children it waited for and the CPU its live
  descendants spent during the test;
* a poller that samples every process under pytest every 0.3 s and keeps, per process, its
  last CPU time and command line (a process shorter than one sample is missed).

It prints the CPU by kind of process (Dask workers, MLflow servers, ``cascadesweep``
subprocesses, ...) and the tests that cost most, with the machine's CPU model::

    .venv/bin/python benchmarks/suite_cpu.py --top 25 -- --all
    .venv/bin/python benchmarks/suite_cpu.py -- -m integration tests/integration/test_s3_store.py

Figures depend on the load: polling loops and heartbeats run longer on a loaded machine.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import psutil
from _common import cpu_model

#: Command-line fragments that name a kind of process, first match wins.
KINDS = (
    ("spawn_main", "local clusters' Dask workers"),
    ("exec(eval(sys.stdin.readline()))", "xdist workers"),
    ("moto_server", "moto (S3)"),
    ("uvicorn", "MLflow servers"),
    ("mlflow", "MLflow servers"),
    ("dask scheduler", "dask scheduler/worker programs"),
    ("dask worker", "dask scheduler/worker programs"),
    ("bin/cascadesweep", "cascadesweep subprocesses"),
    ("postgres", "PostgreSQL"),
    ("slurm", "SLURM"),
    ("chromium", "Chromium"),
    ("mypy", "mypy"),
    ("ruff", "ruff"),
    ("pytest", "pytest"),
)


def kind(cmdline: str) -> str:
    """The kind of process a command line is (:data:`KINDS`), else its program's name."""
    for fragment, name in KINDS:
        if fragment in cmdline:
            return name
    program = cmdline.split(" ", 1)[0]
    return program.rsplit("/", 1)[-1] or "?"


def poll(root: subprocess.Popen[bytes]) -> dict[tuple[int, float], tuple[str, float]]:
    """(pid, start) -> (command line, CPU seconds) of every process under ``root`` until it ends."""
    seen: dict[tuple[int, float], tuple[str, float]] = {}
    parent = psutil.Process(root.pid)
    while root.poll() is None:
        try:
            procs = [parent, *parent.children(recursive=True)]
        except psutil.Error:
            break
        for p in procs:
            try:
                with p.oneshot():
                    t = p.cpu_times()
                    seen[p.pid, p.create_time()] = (" ".join(p.cmdline()), t.user + t.system)
            except psutil.Error:
                continue
        time.sleep(0.3)
    return seen


def report(seen: dict, tests: list[dict], top: int, wall: float) -> None:
    """Print the CPU per kind of process and the ``top`` tests by CPU."""
    by_kind: Counter[str] = Counter()
    count: Counter[str] = Counter()
    for cmdline, cpu in seen.values():
        name = kind(cmdline)
        by_kind[name] += cpu
        count[name] += 1
    print(f"machine: {cpu_model()}, {os.cpu_count()} CPUs; wall {wall:.0f} s")
    print(f"CPU of every process sampled: {sum(by_kind.values()):.0f} s")
    print(f"{'CPU-s':>8} {'procs':>6}  kind")
    for name, cpu in by_kind.most_common():
        print(f"{cpu:8.1f} {count[name]:6d}  {name}")
    print(f"\nper test (sum {sum(t['cpu'] for t in tests):.0f} CPU-s over {len(tests)} tests)")
    print(f"{'CPU-s':>8} {'wall-s':>7}  test")
    for t in sorted(tests, key=lambda t: -t["cpu"])[:top]:
        print(f"{t['cpu']:8.1f} {t['wall']:7.1f}  {t['id']}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--top", type=int, default=25, help="tests to list (most CPU first)")
    p.add_argument("pytest_args", nargs="*", help="arguments of pytest (after --)")
    args = p.parse_args()
    here = Path(__file__).resolve().parent
    with tempfile.TemporaryDirectory() as tmp:
        path = os.pathsep.join(filter(None, [str(here), os.environ.get("PYTHONPATH")]))
        env = {**os.environ, "PYTHONPATH": path, "SUITE_CPU_DIR": tmp}
        cmd = [sys.executable, "-m", "pytest", "-p", "_suite_cpu_plugin", *args.pytest_args]
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, env=env)
        seen = poll(proc)
        proc.wait()
        wall = time.perf_counter() - t0
        tests = [json.loads(line) for f in Path(tmp).glob("*.jsonl") for line in f.open()]
    report(seen, tests, args.top, wall)
    sys.exit(proc.returncode)


if __name__ == "__main__":
    main()
