"""The report's convergence section: exponents against the smallest and largest size fitted.

For every finite-size cell of the report with at least
:data:`MIN_SIZES_FOR_CONVERGENCE` sizes, the moment analysis is refitted on
rising windows of sizes (:func:`cascadesweep.analysis.convergence.exponent_convergence`);
the section holds one table and one figure per cell, the paper's value as a
band where Table I has one.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

from cascadesweep.analysis.convergence import convergence_rows, exponent_convergence_stats
from cascadesweep.analysis.finite_size import Bootstrap
from cascadesweep.jobs.report_stats import SelectionData
from cascadesweep.messages import with_progress

__all__ = ["MIN_SIZES_FOR_CONVERGENCE", "convergence_section"]

#: Cells with fewer sizes have no windows worth showing (3 sizes per window).
MIN_SIZES_FOR_CONVERGENCE = 5


def _cell(value: float, err: float, sys: float) -> str:
    if not math.isfinite(value):
        return "n/a"
    text = f"{value:.2f} ± {err:.2f}"
    return text + (f" ± {sys:.2f}" if math.isfinite(sys) else "")


def convergence_section(
    by_selection: Mapping[str, SelectionData],
    variants: tuple[str, ...],
    paper_table: Mapping[tuple[float, str], Mapping[str, tuple[float, float]]],
    save: Callable[[Any, str], str],
    lines: list[str],
    *,
    boot: Bootstrap,
    echo: Callable[[str], None],
) -> list[dict[str, Any]]:
    """Append the section to ``lines``; return its rows (for summary.json).

    ``by_selection`` maps a selection to its finite-size cells and per-run
    statistics (:class:`~cascadesweep.jobs.report_stats.SelectionData`);
    ``save`` writes a figure under a name and returns the file to link;
    the refits draw ``boot.n_boot`` replicates with ``boot.seed``.
    """
    from cascadesweep.plots.scaling import plot_convergence

    rows: list[dict[str, Any]] = []
    body: list[str] = []
    for selection, data in by_selection.items():
        cells = sorted(data.cells, key=lambda c: (variants.index(c.variant), c.rule, c.eta))
        for cell in with_progress(cells, f"convergence {selection}", unit="cell"):
            variant, lab, eta = cell.variant, cell.rule, cell.eta
            if cell.L.size < MIN_SIZES_FOR_CONVERGENCE:
                continue
            echo(f"convergence: {variant} η={eta:g} {lab} {selection}")
            points = exponent_convergence_stats(
                data.of(variant, eta, lab), n_boot=boot.n_boot, seed=boot.seed
            )
            paper = paper_table.get((round(eta, 6), lab)) if variant == "perturbed_leader" else None
            tag = f"{variant}_eta{eta:g}_{lab}_{selection}"
            fig = plot_convergence(
                points, paper, title=f"{variant}, η = {eta:g}, {lab}, {selection}"
            )
            name = save(fig, f"convergence_{tag}")
            body += [
                f"### {variant}, η = {eta:g}, rule {lab}, selection {selection}",
                "",
                f"![convergence {tag}]({name})",
                "",
                "| window | L | D | τ_s | z | τ_t |",
                "|---|---|---|---|---|---|",
            ]
            for p in points:
                v = p.values
                body.append(
                    f"| {p.kind} | {p.L_min:g}-{p.L_max:g} | "
                    + " | ".join(
                        _cell(v[n], v[f"{n}_err"], v[f"{n}_sys"])
                        for n in ("D", "tau_s", "z", "tau_t")
                    )
                    + " |"
                )
            body.append("")
            for r in convergence_rows(points):
                rows.append(
                    {"variant": variant, "selection": selection, "eta": eta, "rule": lab, **r}
                )
    if rows:
        lines += [
            "## Convergence with the range of system sizes",
            "",
            "The moment analysis refitted on windows of sizes: the smallest size rising with",
            "the largest fixed (`L_min`), and the largest rising with the smallest fixed",
            "(`L_max`). Values ± statistical ± systematic; the figures draw total errors and",
            "the paper's value (Table I) as a grey band.",
            "",
            *body,
        ]
    return rows
