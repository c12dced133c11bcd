"""What an idle local cluster costs: CPU per second of the worker and of the process holding it.

A local cluster of one worker (``cascadesweep.sweep.cluster.local_cluster``) is started in a
fresh interpreter, left idle, and the CPU time of its worker process and of the interpreter
(the client, the nanny and the scheduler) is read over ``--seconds``. Dask's defaults are the
baseline, measured in the same run, against the settings the tests run Dask with
(tests/fixtures/dask_idle.py: no statistical profiler, the event-loop check and the nanny's
memory check every 1 s). Medians over ``--repeats`` clusters, alternating::

    .venv/bin/python benchmarks/bench_idle_cluster.py --seconds 20 --repeats 3
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

from _common import cpu_model, parser

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "fixtures"))
from dask_idle import QUIET_DASK

PROBE = """
import json, os, sys, time
import psutil
from distributed import Client
from cascadesweep.sweep.cluster import local_cluster

seconds = float(sys.argv[1])
cluster = local_cluster(1)
client = Client(cluster)
try:
    worker = psutil.Process(next(iter(client.run(os.getpid).values())))
    me = psutil.Process()
    time.sleep(3.0)  # past the start
    cpu = lambda p: sum(p.cpu_times()[:2])
    w0, m0 = cpu(worker), cpu(me)
    time.sleep(seconds)
    print(json.dumps({"worker": (cpu(worker) - w0) / seconds, "holder": (cpu(me) - m0) / seconds}))
finally:
    client.close()
    cluster.close()
"""


def _probe(seconds: float, env: dict[str, str]) -> dict[str, float]:
    out = subprocess.run(
        [sys.executable, "-c", PROBE, str(seconds)], env=env, capture_output=True, text=True,
        check=True, timeout=120 + seconds,
    )  # fmt: skip
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    args = parser(__doc__, seconds=20, repeats=3).parse_args()
    base = {k: v for k, v in os.environ.items() if not k.startswith("DASK_")}
    forms = {"Dask's defaults": base, "the tests' settings": {**base, **QUIET_DASK}}
    seen: dict[str, list[dict[str, float]]] = {name: [] for name in forms}
    for _ in range(int(args.repeats)):
        for name, env in forms.items():
            seen[name].append(_probe(args.seconds, env))
    print(f"machine: {cpu_model()}; one idle local worker, {args.seconds:g} s, "
          f"median of {int(args.repeats)}")  # fmt: skip
    totals = {}
    for name, rows in seen.items():
        worker = statistics.median(r["worker"] for r in rows)
        holder = statistics.median(r["holder"] for r in rows)
        totals[name] = worker + holder
        print(f"  {name:20s} worker {100 * worker:5.2f} %  client+nanny+scheduler "
              f"{100 * holder:5.2f} %  of a core")  # fmt: skip
    ratio = totals["Dask's defaults"] / totals["the tests' settings"]
    print(f"  ratio (defaults / tests' settings): {ratio:.1f}x")


if __name__ == "__main__":
    main()
