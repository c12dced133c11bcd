"""Issue 21's stationarity figure: both position updates, neighbours and avalanche rate in time.

Top: neighbours within R per particle against time step, from the long probes of
``benchmarks/bench_condensation.py`` (their Markdown tables, one file per run). Bottom:
early avalanches per perturbation period (rule ``--rule``) against the time of the
recording, pooled over each sweep's complete runs at the sizes asked for, one panel per η::

    .venv/bin/python scripts/stationarity_both.py \
        --probe current:0.2=probe_L64_current_0.2.md --probe new:0.2=probe_L64_new_0.2.md \
        --sweep current=configs/paper/fss_size_range.yaml \
        --sweep new=configs/paper/fss_size_range_new_update.yaml \
        --sizes 64 220 --out docs/figures/stationarity_both_updates.png
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def _probe(path: Path) -> tuple[np.ndarray, np.ndarray, str]:
    """(steps, neighbours, title line) from a bench_condensation table."""
    lines = path.read_text().splitlines()
    rows = [ln.strip("|").split("|") for ln in lines if ln.startswith("| ") and ln[2].isdigit()]
    steps = np.array([float(r[0]) for r in rows])
    neighbours = np.array([float(r[2]) for r in rows])
    return steps, neighbours, lines[0]


def _blocks(config: Path, sizes: list[int], etas: list[float]) -> dict[tuple[float, int], list]:
    """(eta, L) -> the block statistics of the sweep's complete runs there."""
    from cascadesweep.jobs.stationarity import run_blocks
    from cascadesweep.storage.store import RunStore
    from cascadesweep.sweep.config import load_sweep

    cfg = load_sweep(config)
    store = RunStore(cfg.store, cfg.store_options)
    summaries = store.summaries()
    out: dict[tuple[float, int], list] = {}
    for key, s in summaries.items():
        L, eta = int(s["L"]), float(s["eta"])
        if L in sizes and any(abs(eta - e) < 1e-9 for e in etas):
            out.setdefault((eta, L), []).append(key)
    blocks = run_blocks(store, summaries, [k for keys in out.values() for k in keys])
    return {cell: [blocks[k] for k in keys] for cell, keys in out.items()}


def main() -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from cascadesweep.analysis.stationarity import DEFAULT_BLOCKS, block_values

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--probe", action="append", default=[], help="UPDATE:ETA=FILE")
    p.add_argument("--sweep", action="append", default=[], help="UPDATE=SWEEP_FILE")
    p.add_argument("--sizes", type=int, nargs="+", default=[64, 220])
    p.add_argument("--eta", type=float, nargs="+", default=[0.2, 0.3])
    p.add_argument("--rule", default="c2.5")
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args()
    fig, axes = plt.subplots(2, len(args.eta), figsize=(4.6 * len(args.eta), 6.4), squeeze=False)
    styles = {"current": "-", "new": "--"}
    for item in args.probe:
        label, _, path = item.partition("=")
        update, _, eta = label.partition(":")
        col = [abs(float(eta) - e) < 1e-9 for e in args.eta].index(True)
        steps, nb, title = _probe(Path(path))
        L = title.split("L=", 1)[1].split()[0]
        axes[0, col].plot(steps, nb, styles.get(update, "-"), marker="o", ms=3,
                          label=f"{update}, L = {L}")  # fmt: skip
    t = (np.arange(DEFAULT_BLOCKS) + 0.5) / DEFAULT_BLOCKS
    colours = {L: f"C{i}" for i, L in enumerate(sorted(args.sizes))}
    for item in args.sweep:
        update, _, config = item.partition("=")
        for (eta, L), blocks in sorted(_blocks(Path(config), args.sizes, args.eta).items()):
            col = [abs(eta - e) < 1e-9 for e in args.eta].index(True)
            rate = block_values(blocks, "rate_early", args.rule)
            label = f"{update}, L = {L} ({len(blocks)} runs)"
            axes[1, col].plot(t, rate, styles.get(update, "-"), marker="o", ms=3,
                              color=colours[L], label=label)  # fmt: skip
    for col, eta in enumerate(args.eta):
        axes[0, col].set_title(f"η = {eta:g}")
        axes[0, col].set_xlabel("time step")
        axes[0, col].set_yscale("log")
        axes[0, col].ticklabel_format(axis="x", style="sci", scilimits=(0, 0))
        axes[0, col].set_ylabel("neighbours within R per particle")
        axes[1, col].set_xlabel("time (fraction of the recording)")
        axes[1, col].set_ylabel(f"early avalanches per period ({args.rule})")
        for ax in axes[:, col]:
            ax.legend(fontsize=7)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=120)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
