"""The report's section of effective exponents (:mod:`cascadesweep.analysis.effective`)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from cascadesweep.analysis.effective import effective_exponents

__all__ = ["effective_section"]


def effective_section(
    by_selection: Mapping[str, Any], save: Callable[[Any, str], str], lines: list[str]
) -> list[dict[str, Any]]:
    """A table of D_eff and z_eff per pair of successive sizes, and one figure per cell.

    ``by_selection`` maps a selection to its
    :class:`~cascadesweep.jobs.report_stats.SelectionData`; ``save(fig, name)``
    writes a figure and returns its file name. Returns the table's rows.
    """
    from cascadesweep.plots.effective import plot_effective_exponents

    rows: list[dict[str, Any]] = []
    out = [
        "## Effective exponents",
        "",
        "Local exponents between successive sizes (moments of the pair; errors: bootstrap over",
        "runs) and their drift per ln L; |drift| above 3 errors: one exponent does not",
        "describe these sizes (docs/avalanche_definitions.md).",
        "",
        "| variant | selection | η | rule | exponent | L pair | local value | drift (z) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for selection, data in by_selection.items():
        for cell in data.cells:
            for res in (cell.sizes, cell.durations):
                if res is None or np.asarray(res.L).size < 3:
                    continue
                eff = effective_exponents(res)
                tag = f"{cell.variant}_eta{cell.eta:g}_{cell.rule}_{selection}_{res.quantity}"
                fig, _ = plot_effective_exponents(eff, res.slope)
                name = save(fig, f"effective_{tag}")
                pairs = eff.kind == "pair"
                for lo, hi, s, e in zip(
                    eff.L_lo[pairs],
                    eff.L_hi[pairs],
                    eff.slope[pairs],
                    eff.slope_err[pairs],
                    strict=True,
                ):
                    rows.append(
                        {
                            "variant": cell.variant,
                            "selection": selection,
                            "eta": cell.eta,
                            "rule": cell.rule,
                            "exponent": eff.names[0],
                            "L_lo": float(lo),
                            "L_hi": float(hi),
                            "value": float(s),
                            "err": float(e),
                            "drift": eff.drift,
                            "drift_z": eff.drift_z,
                        }
                    )
                    out.append(
                        f"| {cell.variant} | {selection} | {cell.eta:g} | {cell.rule} | "
                        f"{eff.names[0]} | {lo:g}-{hi:g} | {s:.3f} ± {e:.3f} | "
                        f"{eff.drift:.3f} ({eff.drift_z:.1f}) |"
                    )
                out += ["", f"![effective {eff.names[0]}]({name})", ""]
    if rows:
        lines += [*out, ""]
    return rows
