"""Benchmark of `cascadesweep report`'s client memory against the number of avalanches.

Two synthetic stores with the same runs (``--runs`` runs of a perturbed-leader
variant over ``L`` = 16, 32, 64, 128, one eta, one threshold rule, truncated
power laws placed after leader perturbations, with a spontaneous background of about as
many avalanches again at L = 128) differ only in their
avalanches: ``--avalanches`` and ``--factor`` times as many. On each, in a
fresh process per measurement:

* ``report``: :func:`cascadesweep.jobs.report.build_report` under ``all`` and
  ``induced`` (statistics computed in that process, one run at a time, the
  cache beside the runs deleted first, then a second time from the cache);
* ``catalogue load``: ``RunStore.load_catalogue`` alone, what the report did
  first before it drew from per-run statistics (a lower bound of that path's
  memory).

Each gives the process's peak resident memory (``ru_maxrss``), its growth
over the same process before the job (imports done) and the job's wall time.
Medians over ``--repeats``; the avalanche column counts every stored avalanche
(induced and spontaneous); small against large says how each grows with the
avalanches (the target: the report's peak independent of them). The CPU
model comes from ``lscpu``.

Usage::

    .venv/bin/python benchmarks/bench_report_memory.py [--avalanches 1000000] [--factor 4]
        [--runs 80] [--repeats 3]
"""

from __future__ import annotations

import json
import math
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml
from _common import cpu_model, parser

L_VALUES = [16, 32, 64, 128]
ETA, FACTOR, PERIOD = 0.2, 2.5, 100


def _build(store: Path, runs: int, avalanches: int) -> Path:
    """A sweep file and its store of synthetic perturbed-leader runs."""
    from cascadesweep.analysis.synthetic import (
        to_catalogues,
        truncated_power_law,
        with_perturbations,
    )
    from cascadesweep.storage.store import RunStore
    from cascadesweep.sweep.stored import store_run

    per_L = runs // len(L_VALUES)
    st = RunStore(str(store))
    for i, L in enumerate(L_VALUES):
        sample = truncated_power_law(
            [L], tau_s=1.5, D=2.0, z=1.0, n_runs=per_L, n_per_run=avalanches // runs,
            seed=i, rounding="rint", duration_noise=0.2,
        )  # fmt: skip
        sample = with_perturbations(sample, period=PERIOD, background_per_frame=0.03, seed=i)
        for ds in to_catalogues(
            sample, eta=ETA, thresholds=[FACTOR * math.pi * ETA],
            extra_attrs={"threshold_factors": [FACTOR], "steps": PERIOD * 10**6},
            key_prefix=f"b{L}", rules=[f"c{FACTOR:g}"],
        ):  # fmt: skip
            store_run(st, ds.attrs["run_key"], ds)
    doc = {
        "name": "bench-report",
        "grid": {"L": L_VALUES, "eta": [ETA], "thresholds": [{"factor": FACTOR}]},
        "store": str(store),
        "tracking": {"enabled": False},
    }
    path = store.parent / "sweep.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def _child(mode: str, config: str, out: str) -> None:
    import json as _json

    from cascadesweep.analysis.finite_size import Bootstrap
    from cascadesweep.jobs.report import build_report
    from cascadesweep.storage.store import RunStore
    from cascadesweep.sweep.config import load_sweep

    cfg = load_sweep(config)
    store = RunStore(cfg.store)
    keys = sorted(store.complete_keys())
    if mode == "report-cold":
        shutil.rmtree(Path(cfg.store) / "stats", ignore_errors=True)
    base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t0 = time.perf_counter()
    if mode == "catalogue":
        av, _ = store.load_catalogue(keys)
        n = int(av.sizes["avalanche"])
    else:
        res = build_report(
            cfg, out, keys=keys, selections=["all", "induced"], overwrite=True,
            boot=Bootstrap(n_boot=50, collapse_boot=5),
        )  # fmt: skip
        n = sum(r["n_avalanches"] for r in res.numbers["finite_size_scaling"])
    wall = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    print(_json.dumps({"wall": wall, "peak_mib": peak / 1024, "growth_mib": (peak - base) / 1024,
                       "n": n}))  # fmt: skip


def _measure(mode: str, config: Path, out: Path) -> dict:
    cmd = [sys.executable, __file__, "--child", mode, "--config", str(config), "--out", str(out)]
    done = subprocess.run(cmd, check=True, capture_output=True, text=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    hidden = ("child", "config", "out")
    args = parser(__doc__, hidden, avalanches=1e6, factor=4, runs=80, repeats=3).parse_args()
    if args.child:
        _child(args.child, args.config, args.out)
        return
    tmp = Path(tempfile.mkdtemp(prefix="bench-report-"))
    try:
        sizes = {"small": int(args.avalanches), "large": int(args.avalanches) * args.factor}
        configs = {}
        for name, n in sizes.items():
            t0 = time.perf_counter()
            (tmp / name).mkdir()
            configs[name] = _build(tmp / name / "store.zarr", args.runs, n)
            print(f"built {name}: {n:.3g} avalanches in {args.runs} runs "
                  f"({time.perf_counter() - t0:.0f} s)", flush=True)  # fmt: skip
        modes = ("report-cold", "report-warm", "catalogue")
        found: dict[tuple[str, str], list[dict]] = {}
        for _ in range(args.repeats):
            for name in sizes:
                for mode in modes:
                    m = _measure(mode, configs[name], tmp / name / "report")
                    found.setdefault((name, mode), []).append(m)
        print(f"CPU: {cpu_model()}; {args.runs} runs; medians of {args.repeats}")
        print(f"{'store':>6} {'job':>12} {'avalanches':>11} {'wall s':>8} {'peak MiB':>9} "
              f"{'growth MiB':>11}")  # fmt: skip
        med: dict[tuple[str, str], dict[str, float]] = {}
        for (name, mode), ms in found.items():
            med[(name, mode)] = {k: statistics.median(m[k] for m in ms) for k in ms[0]}
        for (name, mode), v in med.items():
            stored = med[(name, "catalogue")]["n"]  # induced and spontaneous, every run
            print(f"{name:>6} {mode:>12} {stored:>11.3g} {v['wall']:>8.1f} "
                  f"{v['peak_mib']:>9.0f} {v['growth_mib']:>11.0f}")  # fmt: skip
        for mode in modes:
            a, b = med[("small", mode)], med[("large", mode)]
            print(f"{mode}: x{args.factor} avalanches -> peak {a['peak_mib']:.0f} -> "
                  f"{b['peak_mib']:.0f} MiB (x{b['peak_mib'] / a['peak_mib']:.2f}), growth "
                  f"+{a['growth_mib']:.0f} -> +{b['growth_mib']:.0f} MiB, wall x"
                  f"{b['wall'] / a['wall']:.2f}")  # fmt: skip
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
