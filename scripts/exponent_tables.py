"""Table I of docs/results.md under every reading: sweeps x definitions x fitted sizes.

Runs ``cascadesweep aggregate`` (the command users run, so the numbers are the command's)
once per (sweep file, min_active, merge_gap, selection, fitted sizes), reads each exponents
table it writes next to the store, and writes ``table.csv`` and ``table.md`` into
``--out``, and ``definition_scan.png`` (z and D against merge_gap) when it scans gaps.
The definition scan (issue 22)::

    .venv/bin/python scripts/exponent_tables.py configs/paper/fss_size_range_new_update.yaml \
        --out reports/scan_new --min-active 1 2 --merge-gap 0 1 2 5 10 \
        --selection induced first response --sizes 16-220 48-220

Table I side by side, both position updates, with its convergence in L_min and L_max
(issue 21)::

    .venv/bin/python scripts/exponent_tables.py configs/paper/fss_size_range.yaml \
        configs/paper/fss_size_range_new_update.yaml --out reports/table1_updates \
        --merge-gap 0 --selection all induced first \
        --sizes 16-220 16-64 16-128 48-220 96-220 128-220

Every aggregation of one definition after the first reads the per-run statistics the
first one cached in the store, so a scan costs one statistics pass per definition.
``min_active`` >= 2 needs runs that kept every frame's active counts (``trace_frames``
equal to the recording); the command says so and stops otherwise.
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
from pathlib import Path

import yaml
from _paper import EXPONENTS, PAPER, pm


def _model(config: Path, scale: str | None) -> tuple[list[int], str]:
    """The grid's sizes and the position update (the scale's if it sets them)."""
    doc = yaml.safe_load(config.read_text())
    grid = dict(doc["grid"])
    if scale:
        grid |= (doc.get("scales") or {}).get(scale, {}).get("grid", {})
    return sorted(int(x) for x in grid["L"]), doc.get("model", {}).get("position_update", "current")


def _aggregate(
    args: argparse.Namespace, config: Path, k: int, g: int, sel: str, lo: int, hi: int
) -> list[dict]:
    """One ``cascadesweep aggregate`` call; its exponents table's rows."""
    grid, _ = _model(config, args.scale)
    sizes = [L for L in grid if lo <= L <= hi]
    if len(sizes) < 2:
        sys.exit(f"{config}: fewer than two sizes of the grid in {lo}-{hi}")
    cmd = [
        str(Path(sys.executable).with_name("cascadesweep")), "aggregate", str(config),
        "--no-track", "--selection", sel, "--min-active", str(k), "--merge-gap", str(g),
        "--n-boot", str(args.n_boot), "--collapse-boot", "0",
        "--set", f"grid.L={sizes}",
    ]  # fmt: skip
    if args.scale:
        cmd += ["--scale", args.scale]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed ({done.returncode}):\n{done.stderr[-2000:]}")
    table = next(
        line.split("exponents table: ", 1)[1].strip()
        for line in (done.stdout + done.stderr).splitlines()
        if "exponents table: " in line
    )
    return json.loads(Path(table).with_suffix(".json").read_text())["rows"]


def _figure(rows: list[dict], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cells = sorted({(r["eta"], r["rule"]) for r in rows})
    fig, axes = plt.subplots(2, len(cells), figsize=(3.2 * len(cells), 5.6), squeeze=False)
    colours = {"induced": "C0", "first": "C1", "response": "C2", "all": "C3"}
    styles = {}
    for col, (eta, rule) in enumerate(cells):
        for ax, name in zip(axes[:, col], ("z", "D"), strict=True):
            paper = PAPER.get((eta, rule), {}).get(name, (None, 0.0))[0]
            if paper is not None:
                ax.axhspan(paper - 0.05, paper + 0.05, color="0.85", zorder=0)
            keys = sorted(
                {(r["update"], r["selection"], r["sizes"], r["min_active"]) for r in rows}
            )
            for update, sel, sizes, k in keys:
                pts = sorted(
                    (
                        r["merge_gap"],
                        r.get(name),
                        r.get(f"{name}_err", 0.0),
                        r.get(f"{name}_sys", 0.0),
                    )
                    for r in rows
                    if (
                        r["eta"],
                        r["rule"],
                        r["update"],
                        r["selection"],
                        r["sizes"],
                        r["min_active"],
                    )
                    == (eta, rule, update, sel, sizes, k)
                )
                pts = [p for p in pts if p[1] is not None and p[1] == p[1]]
                if not pts:
                    continue
                g, v, e, s = zip(*pts, strict=True)
                tot = [(a * a + b * b) ** 0.5 for a, b in zip(e, s, strict=True)]
                ls = styles.setdefault((update, sizes, k), ["-", "--", ":", "-."][len(styles) % 4])
                label = f"{update}: {sel}, L {sizes}, k={k}"
                ax.errorbar(g, v, yerr=tot, color=colours.get(sel, "k"), ls=ls, marker="o",
                            ms=3, capsize=2, label=label)  # fmt: skip
            ax.set_xscale("symlog", linthresh=1)
            ax.set_xlabel("merge_gap g (quiet frames)")
            ax.set_ylabel(name)
            ax.set_title(f"η = {eta:g}, {rule}", fontsize=9)
    axes[0, -1].legend(fontsize=6, loc="best")
    fig.tight_layout()
    fig.savefig(out / "definition_scan.png", dpi=120)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("config", type=Path, nargs="+")
    p.add_argument("--scale")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--min-active", type=int, nargs="+", default=[1])
    p.add_argument("--merge-gap", type=int, nargs="+", default=[0, 1, 2, 5, 10])
    p.add_argument("--selection", nargs="+", default=["induced", "first", "response"])
    p.add_argument("--sizes", nargs="+", default=["16-220", "48-220"], help="fitted L windows")
    p.add_argument("--n-boot", type=int, default=100)
    args = p.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    windows = [tuple(int(x) for x in w.split("-")) for w in args.sizes]
    rows = []
    for config in args.config:
        update = _model(config, args.scale)[1]
        for k in args.min_active:
            for g in args.merge_gap:
                for sel in args.selection:
                    for lo, hi in windows:
                        for row in _aggregate(args, config, k, g, sel, lo, hi):
                            rows.append(row | {"update": update, "sizes": f"{lo}-{hi}"})
                        print(f"{config.name}: k={k} g={g} {sel} L {lo}-{hi}: done", flush=True)
    cols = [
        "update",
        "sizes",
        "eta",
        "rule",
        "selection",
        "min_active",
        "merge_gap",
        "n_avalanches",
    ]
    cols += [f"{e}{s}" for e in EXPONENTS for s in ("", "_err", "_sys")]
    with open(args.out / "table.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, cols, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    lines = [
        "| update | L | η | rule | selection | k | g | avalanches | τ_s | D | τ_t | z |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['update']} | {r['sizes']} | {r['eta']:g} | {r['rule']} | {r['selection']}"
            f" | {r['min_active']} | {r['merge_gap']} | {r['n_avalanches']} | "
            + " | ".join(pm(r, e) for e in EXPONENTS)
            + " |"
        )
    (args.out / "table.md").write_text("\n".join(lines) + "\n")
    if len(args.merge_gap) > 1:
        _figure(rows, args.out)
    print(f"wrote {args.out / 'table.md'} and table.csv")


if __name__ == "__main__":
    main()
