"""Table I side by side across reports (issue 21): e.g. the two position updates.

Reads the ``summary.json`` that ``cascadesweep report`` writes and prints Markdown: the
exponents of every (η, rule, selection) per labelled report over the whole size range and
from L = 48, the convergence of z and D in L_min and in L_max, and each report's
stationarity verdict per cell::

    .venv/bin/python scripts/side_by_side.py current=reports/fss_size_range \
        new=reports/fss_new --out reports/side_by_side.md

Every number is the report's (value ± statistical ± systematic); nothing is refitted here.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from _paper import EXPONENTS, PAPER, paper_text, pm


def _drifting(summary: dict, eta: float, rule: str) -> str:
    """How many of a cell's sizes drift (the report's stationarity verdicts)."""
    cells = {k: v for k, v in summary.get("stationarity", {}).items() if k.endswith(rule)}
    mine = [v for k, v in cells.items() if k.startswith(f"eta={eta:g},")]
    if not mine:
        return "-"
    bad = [v for v in mine if v.get("drifting")]
    return f"{len(bad)}/{len(mine)} sizes drift"


def _table(reports: dict[str, dict]) -> list[str]:
    head = "| η | rule | selection | update | L | τ_s | D | τ_t | z | stationarity |"
    out = [head, "|---" * 10 + "|"]
    keys = sorted(
        {(r["eta"], r["rule"], r["selection"]) for s in reports.values() for r in s["rows"]},
        key=lambda k: (k[0], k[1], ["all", "induced", "first", "response"].index(k[2])),
    )
    for eta, rule, sel in keys:
        paper = (eta, rule) in PAPER
        if paper and sel == "all":
            out.append(
                f"| {eta:g} | {rule} | paper (Table I) | | | "
                + " | ".join(paper_text(eta, rule, e) for e in EXPONENTS)
                + " | |"
            )
        for label, s in reports.items():
            full = [
                r for r in s["rows"] if (r["eta"], r["rule"], r["selection"]) == (eta, rule, sel)
            ]
            conv = {
                (c["L_min"], c["L_max"]): c
                for c in s["convergence"]
                if (c["eta"], c["rule"], c["selection"]) == (eta, rule, sel)
            }
            if not full:
                continue
            row = full[0]
            sizes = [float(x) for x in str(row["L_values"]).split()]
            lo, hi = min(sizes), max(sizes)
            drift = _drifting(s, eta, rule)
            out.append(
                f"| {eta:g} | {rule} | {sel} | {label} | {lo:g}-{hi:g} | "
                + " | ".join(pm(row, e) for e in EXPONENTS)
                + f" | {drift} |"
            )
            from48 = conv.get((48.0, hi)) or conv.get((48, hi))
            if from48:
                out.append(
                    f"| {eta:g} | {rule} | {sel} | {label} | 48-{hi:g} | "
                    + " | ".join(pm(from48, e) for e in EXPONENTS)
                    + " | |"
                )
    return out


def _convergence(reports: dict[str, dict], selection: str) -> list[str]:
    out = [
        f"| η | rule | update | fitted L | D | z |  (selection `{selection}`)",
        "|---|---|---|---|---|---|",
    ]
    for label, s in reports.items():
        for c in s["convergence"]:
            if c["selection"] != selection:
                continue
            out.append(
                f"| {c['eta']:g} | {c['rule']} | {label} | {c['L_min']:g}-{c['L_max']:g} | "
                f"{pm(c, 'D')} | {pm(c, 'z')} |"
            )
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("reports", nargs="+", help="LABEL=REPORT_FOLDER")
    p.add_argument("--selection", default="induced", help="the convergence tables' selection")
    p.add_argument("--out", type=Path)
    args = p.parse_args()
    reports = {}
    for item in args.reports:
        label, _, folder = item.partition("=")
        doc = json.loads((Path(folder) / "summary.json").read_text())
        reports[label] = {
            "rows": doc["finite_size_scaling"],
            "convergence": doc.get("convergence", []),
            "stationarity": doc.get("stationarity", {}),
        }
    head = ["Table I (value ± stat ± sys):", ""]
    text = "\n".join(
        [*head, *_table(reports), "", "Convergence:", "", *_convergence(reports, args.selection)]
    )
    if args.out:
        args.out.write_text(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
