"""Scale on paper: scheduler load of 10^4 tiny tasks and the runner's planning at 5,000 runs.

    .venv/bin/python benchmarks/bench_scheduler.py [--tasks 10000] [--plan-runs 5000]
                                                 [--store-runs 5000] [--repeats 3]

Three measurements, medians over ``--repeats``:

1. **Scheduler.** ``--tasks`` tiny tasks (a function returning a run-summary-
   sized dict) through the sweep's default cluster (a LocalCluster of 2
   process workers x 1 thread, scheduler in the client process, started by
   :func:`cascadesweep.sweep.cluster.open_client`), submitted the way the
   runner submits runs (one ``client.submit`` per task with its own key,
   ``retries=2``, ``pure=False``, consumed with ``as_completed``) and, for
   comparison, with one ``client.map``; both with Dask's default scheduler
   queuing (``worker-saturation`` 1.1: a worker holds about one task per
   thread, so tiny tasks wait for round trips) and without it (``inf``).
   Printed: tasks/s end to end, the
   submission phase alone, and the client process's peak resident memory
   above its level before the tasks (sampled every 20 ms; it holds the
   scheduler's task state too), and what is left after the futures are released.
2. **Planning.** :func:`cascadesweep.sweep.plan.plan_runs` on a sweep of
   ``--plan-runs`` runs (5 L x 10 eta x 2 rules x N/50 seeds: no simulation),
   fresh and with every run stored (summaries in memory), plus
   :func:`~cascadesweep.sweep.plan.summarize_cells` (what status and tracking
   compute) and one :func:`~cascadesweep.sweep.plan.plan_group` (what the
   runner computes each time a group completes); time and the tracemalloc peak.
   Also with ``target_avalanches`` (seeds planned from the stored counts; the
   paper's 10^5 avalanches per cell at 1,000 per run).
3. **Store listing.** :meth:`RunStore.summaries` (what ``submit``, ``status``
   and ``track`` read first) on a local store of ``--store-runs`` complete
   runs. One real run is simulated and written; the others are copies of its
   group under other keys, each with its marker naming its key and its
   summary's digest (the store's own reader validates every one: the count is
   checked), because writing
   5,000 runs for real costs ~0.5 s each here.

The CPU model, core count and load average (before and after) are printed:
timings are only comparable on an otherwise idle machine.
"""

from __future__ import annotations

import gc
import json
import os
import shutil
import statistics
import tempfile
import threading
import time
import tracemalloc
from pathlib import Path
from typing import Any

import psutil
from _common import cpu_model, parser

MiB = 2**20


class PeakRSS:
    """Peak resident memory of this process while the block runs (sampled)."""

    def __init__(self, interval: float = 0.02):
        self.interval = interval
        self.proc = psutil.Process()
        self.peak = 0
        self._stop = threading.Event()

    def __enter__(self) -> PeakRSS:
        self.start = self.proc.memory_info().rss
        self.peak = self.start
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()
        return self

    def _run(self) -> None:
        while not self._stop.is_set():
            self.peak = max(self.peak, self.proc.memory_info().rss)
            time.sleep(self.interval)

    def __exit__(self, *exc: Any) -> None:
        self._stop.set()
        self._thread.join()
        self.peak = max(self.peak, self.proc.memory_info().rss)


def _tiny(i: int) -> dict[str, Any]:
    """A task as small as it gets, returning what a run task returns (a small summary)."""
    return {"key": f"{i:024x}", "n_avalanches": [i, i], "dropped": [0, 0], "kernel_seconds": 0.0}


def bench_scheduler(n: int, repeats: int, saturation: str | None = None) -> dict[str, Any]:
    """``saturation``: Dask's ``distributed.scheduler.worker-saturation`` (None: its default)."""
    import dask
    from distributed import as_completed

    from cascadesweep.sweep.cluster import open_client
    from cascadesweep.sweep.config import parse_sweep

    cfg = parse_sweep(
        "name: bench\ngrid: {L: [8], eta: [0.1], thresholds: [{factor: 2.5}]}\n"
        "store: /tmp/unused.zarr\n"
    )
    out: dict[str, list[float]] = {k: [] for k in (
        "submit_tps", "submit_phase_s", "submit_peak_mib", "submit_left_mib",
        "map_tps", "map_peak_mib",
    )}  # fmt: skip
    settings = {} if saturation is None else {"distributed.scheduler.worker-saturation": saturation}
    with dask.config.set(settings), open_client(cfg, echo=lambda m: None) as client:
        client.gather(client.map(_tiny, range(100), pure=False))  # warm both workers
        for r in range(repeats):
            gc.collect()
            with PeakRSS() as mem:
                t0 = time.perf_counter()
                futures = [
                    client.submit(_tiny, i, key=f"bench-{r}-{i}", retries=2, pure=False)
                    for i in range(n)
                ]
                t_sub = time.perf_counter() - t0
                done = 0
                for fut in as_completed(futures):
                    fut.result()
                    done += 1
                wall = time.perf_counter() - t0
            assert done == n
            del futures, fut
            time.sleep(1.0)
            gc.collect()
            left = psutil.Process().memory_info().rss - mem.start
            out["submit_tps"].append(n / wall)
            out["submit_phase_s"].append(t_sub)
            out["submit_peak_mib"].append((mem.peak - mem.start) / MiB)
            out["submit_left_mib"].append(left / MiB)
            gc.collect()
            with PeakRSS() as mem:
                t0 = time.perf_counter()
                futures = client.map(_tiny, range(n), key=[f"map-{r}-{i}" for i in range(n)],
                                     retries=2, pure=False)  # fmt: skip
                for fut in as_completed(futures):
                    fut.result()
                wall = time.perf_counter() - t0
            del futures, fut
            out["map_tps"].append(n / wall)
            out["map_peak_mib"].append((mem.peak - mem.start) / MiB)
            print(
                f"  scheduler (worker-saturation {saturation or 'default'}) repeat {r}: "
                f"submit loop {out['submit_tps'][-1]:7.0f} tasks/s "
                f"(submission {t_sub:.2f} s), peak +{out['submit_peak_mib'][-1]:.0f} MiB, "
                f"left +{left / MiB:.0f} MiB; map {out['map_tps'][-1]:7.0f} tasks/s, "
                f"peak +{out['map_peak_mib'][-1]:.0f} MiB"
            )
    return {k: statistics.median(v) for k, v in out.items()}


def _sweep_text(n_runs: int, target: bool) -> str:
    grid = {  # 5 L x 10 eta = 50 groups of n_runs / 50 seeds; both rules share the runs
        "L": [16, 24, 32, 48, 64],
        "eta": [round(0.03 * (k + 1), 2) for k in range(10)],
        "thresholds": [{"factor": 2.5}, {"factor": 2.8}],
        "seeds": max(1, n_runs // 50),
    }
    if target:  # the paper's 10^5 avalanches per cell, at 1,000 per run: n_runs / 50 per group
        grid.update({"seeds": 10, "target_avalanches": 1000 * max(1, n_runs // 50)})
    doc = {"name": "plan", "grid": grid, "store": "/tmp/unused.zarr"}
    return json.dumps(doc)  # JSON is YAML


def _stored_summaries(cfg: Any, specs: list[Any], per_run: int) -> dict[str, dict[str, Any]]:
    """What the store would hold with every run done: one real run's summary, re-keyed.

    The summary comes from :func:`cascadesweep.summary.run_summary` of one
    short simulation with the sweep's thresholds; each run's copy carries its own
    key, L, eta and seed, and ``per_run`` avalanches under every rule.
    """
    from cascadesweep.model import simulate
    from cascadesweep.summary import run_summary

    first = specs[0]
    params = first.params.model_copy(update={"steps": 500, "warmup": 0})
    template = dict(run_summary(first.key, simulate(params, run_key=first.key)))
    out = {}
    for s in specs:
        n = len(template["rules"])
        cell = {"key": s.key, "L": s.cell["L"], "eta": s.cell["eta"], "seed": s.seed}
        out[s.key] = {**template, **cell, "n_avalanches": [per_run] * n, "dropped": [0] * n}
    return out


def _timed(fn: Any, repeats: int) -> tuple[float, float, Any]:
    """Median seconds of ``repeats`` calls, then the tracemalloc peak (MiB) of one more call.

    The peak is measured apart: tracing every allocation slows Python code down.
    """
    times = []
    for _ in range(repeats):
        gc.collect()
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    gc.collect()
    tracemalloc.start()
    result = fn()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return statistics.median(times), peak / MiB, result


def bench_planning(n_runs: int, repeats: int) -> dict[str, Any]:
    from cascadesweep.sweep.config import parse_sweep
    from cascadesweep.sweep.plan import plan_group, plan_runs, summarize_cells

    out: dict[str, Any] = {}
    cfg = parse_sweep(_sweep_text(n_runs, target=False))
    t, peak, specs = _timed(lambda: plan_runs(cfg), repeats)
    out.update(plan_runs=len(specs), plan_s=t, plan_peak_mib=peak)
    summaries = _stored_summaries(cfg, specs, per_run=1000)
    t, peak, again = _timed(lambda: plan_runs(cfg, summaries), repeats)
    assert len(again) == len(specs)
    out.update(plan_done_s=t, plan_done_peak_mib=peak)
    t, peak, cells = _timed(lambda: summarize_cells(cfg, specs, summaries), repeats)
    out.update(cells=len(cells), cells_s=t, cells_peak_mib=peak)
    L, eta = cfg.grid.L[0], cfg.grid.eta[0]
    t, _, _ = _timed(lambda: plan_group(cfg, L, eta, summaries), repeats)
    out.update(plan_group_s=t)
    # with a target: the seeds follow from the stored counts (every cell holds its target)
    tcfg = parse_sweep(_sweep_text(n_runs, target=True))
    t, peak, tspecs = _timed(lambda: plan_runs(tcfg, summaries), repeats)
    out.update(target_runs=len(tspecs), target_plan_s=t, target_peak_mib=peak)
    print(
        f"  planning: {len(specs)} runs in {out['plan_s'] * 1e3:.0f} ms "
        f"(peak {out['plan_peak_mib']:.1f} MiB), all stored {out['plan_done_s'] * 1e3:.0f} ms, "
        f"{len(cells)} cells {out['cells_s'] * 1e3:.0f} ms, one group "
        f"{out['plan_group_s'] * 1e3:.1f} ms; target_avalanches: {len(tspecs)} runs planned "
        f"in {out['target_plan_s'] * 1e3:.0f} ms (peak {out['target_peak_mib']:.1f} MiB)"
    )
    return out


def bench_store(n_runs: int, repeats: int) -> dict[str, Any]:
    from cascadesweep.model import make_params, simulate
    from cascadesweep.storage.backend import COMPLETE, MARKER_ATTR, RUNS
    from cascadesweep.storage.run_meta import summary_digest
    from cascadesweep.storage.store import RunStore
    from cascadesweep.sweep.stored import store_run

    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="bench-store-") as tmp:
        store = RunStore(Path(tmp) / "s.zarr")
        params = make_params(L=8, eta=0.2, steps=500, warmup=0, trace_frames=100,
                             sample_every=50, threshold_factors=(2.5, 2.8), seed=0)  # fmt: skip
        store_run(store, "0" * 24, simulate(params, run_key="0" * 24))
        src_group = store.root / RUNS / ("0" * 24)
        meta = json.loads((store.root / COMPLETE / ("0" * 24) / "zarr.json").read_text())
        t0 = time.perf_counter()
        for i in range(1, n_runs):
            key = f"{i:024x}"
            shutil.copytree(src_group, store.root / RUNS / key)
            marker_doc = meta["attributes"][MARKER_ATTR]
            marker_doc["key"] = key
            marker_doc["summary"]["key"] = key
            if "summary_sha256" in marker_doc:  # the store trusts a summary by its digest
                marker_doc["summary_sha256"] = summary_digest(marker_doc["summary"])
            marker = store.root / COMPLETE / key
            marker.mkdir()
            (marker / "zarr.json").write_text(json.dumps(meta))
        print(f"  store: {n_runs} runs laid out in {time.perf_counter() - t0:.0f} s")
        files = sum(1 for _ in src_group.rglob("*") if _.is_file())
        t, peak, summaries = _timed(store.summaries, repeats)
        assert len(summaries) == n_runs, len(summaries)
        out.update(store_runs=n_runs, files_per_run=files, summaries_s=t, summaries_peak_mib=peak)
        print(
            f"  store: summaries() of {n_runs} runs ({files} files each) {t:.2f} s, "
            f"peak {peak:.1f} MiB"
        )
    return out


def main() -> None:
    ap = parser(__doc__, tasks=10_000, plan_runs=5_000, store_runs=5_000, repeats=3)
    ap.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = ap.parse_args()

    load0 = os.getloadavg()
    print(f"CPU: {cpu_model()}, {os.cpu_count()} cores; load average {load0[0]:.2f} before")
    results: dict[str, Any] = {"cpu": cpu_model(), "cores": os.cpu_count(), "load_before": load0}
    if args.tasks:
        results["scheduler"] = bench_scheduler(args.tasks, args.repeats)
        # queuing off: every task is sent to a worker at once (Dask's pre-2022.11 behaviour)
        results["scheduler_no_queuing"] = bench_scheduler(args.tasks, args.repeats, "inf")
    if args.plan_runs:
        results["planning"] = bench_planning(args.plan_runs, max(args.repeats, 3))
    if args.store_runs:
        results["store"] = bench_store(args.store_runs, args.repeats)
    results["load_after"] = os.getloadavg()
    print(f"medians over {args.repeats} repeats; load average {results['load_after'][0]:.2f} after")
    for name, label in (("scheduler", "default"), ("scheduler_no_queuing", "inf")):
        if name not in results:
            continue
        s = results[name]
        print(
            f"scheduler (worker-saturation {label}), {args.tasks} tiny tasks, 2 workers: "
            f"runner-style submit loop {s['submit_tps']:.0f} tasks/s (submission alone "
            f"{s['submit_phase_s']:.2f} s), client peak +{s['submit_peak_mib']:.0f} MiB "
            f"(+{s['submit_left_mib']:.0f} MiB after release); client.map "
            f"{s['map_tps']:.0f} tasks/s, peak +{s['map_peak_mib']:.0f} MiB"
        )
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=1, default=float))


if __name__ == "__main__":
    main()
