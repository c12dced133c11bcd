"""``cascadesweep report``: every figure of a sweep, from its store, and a Markdown summary.

The report looks at what the store holds and draws each of the paper's model
figures that the runs allow, labelled like the paper's panels:

==============================  =========================================  ==============
section                         needs                                      paper
==============================  =========================================  ==============
turning-angle distributions     fixed and perturbed leaders at one (L,eta)  Fig. 4a
activity traces                 a leader variant                            Fig. 4b
P_c(s), P_c(t) across eta       a leader variant                            Fig. 4c-d
finite-size scaling             >= 3 sizes at one (variant, eta, rule)      Fig. 5, SF3,
                                                                            SF5, SF6,
                                                                            Table I
order parameter against eta     >= 3 eta at one (variant, L)               SF2
standard-model avalanches       the standard variant                        SF4
==============================  =========================================  ==============

Figures go to ``DIR`` as PNG and PDF; ``DIR/summary.md`` holds the measured
numbers (with bootstrap errors over runs) beside the paper's, and
``DIR/summary.json`` the same numbers for scripts. Every file is written
atomically (:mod:`cascadesweep.jobs.output`); the fits are
:mod:`cascadesweep.analysis`'s, the figures :mod:`cascadesweep.plots`'.

The avalanche sections draw from per-run sufficient statistics
(:mod:`cascadesweep.jobs.report_stats`), computed next to the runs and cached
in the store's ``stats/`` beside them as ``cascadesweep aggregate`` does: the
client's memory does not grow with the number of avalanches. Distributions are
drawn at the points of the runs' log-binned histograms (10 per decade). That
cache is the only thing written to the store; nothing goes to MLflow.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import xarray as xr

from cascadesweep.analysis.cell_stats import ccdf_points, pooled_quantile
from cascadesweep.analysis.finite_size import Bootstrap, CellAnalysis
from cascadesweep.analysis.turning import (
    estimate_turning_cutoff,
    order_parameter_table,
    turning_angle_density,
)
from cascadesweep.choices import Selection
from cascadesweep.credentials import redact
from cascadesweep.errors import CascadesweepError, InputError, StoreError
from cascadesweep.jobs.output import atomic_path, to_jsonable, write_text
from cascadesweep.jobs.report_stats import SelectionData, StatsRequest, gather, load_runs
from cascadesweep.jobs.run_stats import prune_cache
from cascadesweep.jobs.stationarity import stationarity_section
from cascadesweep.jobs.views import RunsView
from cascadesweep.messages import with_progress
from cascadesweep.sweep.cluster import Compute

if TYPE_CHECKING:
    from cascadesweep.analysis.definitions import AvalancheDefinition
    from cascadesweep.sweep.config import SweepConfig

__all__ = ["PAPER_PHI_C_FACTOR", "PAPER_TABLE_I", "ReportResult", "build_report"]

#: Table I of the paper: (eta, rule) -> exponent -> (value, error).
PAPER_TABLE_I: dict[tuple[float, str], dict[str, tuple[float, float]]] = {
    cell: dict(zip(("tau_s", "D", "tau_t", "z"), row, strict=True))
    for cell, row in {  # tau_s, D, tau_t, z: (value, error) each
        (0.2, "c2.5"): ((1.73, 0.05), (2.01, 0.02), (4.03, 0.05), (0.39, 0.05)),
        (0.3, "c2.5"): ((1.69, 0.05), (2.01, 0.02), (3.49, 0.05), (0.42, 0.05)),
        (0.2, "c2.8"): ((0.99, 0.05), (2.06, 0.02), (0.26, 0.04), (0.50, 0.05)),
        (0.3, "c2.8"): ((1.04, 0.05), (2.03, 0.02), (0.57, 0.05), (0.52, 0.05)),
    }.items()
}
#: Fig. 4a: phi_c(eta) ~= 2.4 pi eta.
PAPER_PHI_C_FACTOR = 2.4
LEADER_VARIANTS = ("perturbed_leader", "switching_leader", "short_range_leader")
Echo = Callable[[str], None]


@dataclass
class ReportResult:
    """What :func:`build_report` wrote and measured."""

    out: Path
    figures: list[Path] = field(default_factory=list)
    numbers: dict[str, Any] = field(default_factory=dict)
    markdown: str = ""


def _save(
    fig: Any, out: Path, name: str, result: ReportResult, numbers: tuple[str, Any] | None = None
) -> str:
    """Write a figure as PNG and PDF (and its section's ``numbers``: (name, value)); its link."""
    if numbers is not None:
        result.numbers[numbers[0]] = numbers[1]
    for ext in ("png", "pdf"):
        path = out / f"{name}.{ext}"
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=130)
        result.figures.append(path)
    return f"{name}.png"


def _figure_section(heading: str, alt: str, name: str) -> list[str]:
    """A section's first lines: its heading and its figure (``name``: the link of :func:`_save`)."""
    return [f"## {heading}", "", f"![{alt}]({name})", ""]


def _fmt(value: float, err: float | None = None, digits: int = 2) -> str:
    if value is None or not math.isfinite(value):
        return "n/a"
    if err is None or not math.isfinite(err):
        return f"{value:.{digits}f}"
    return f"{value:.{digits}f} ± {err:.{digits}f}"


def _fmt2(row: dict[str, Any], name: str, digits: int = 2) -> str:
    """``value ± stat ± sys`` of an exponent in a row (``_err`` statistical, ``_sys``)."""
    v, e, y = row.get(name, math.nan), row.get(f"{name}_err"), row.get(f"{name}_sys")
    text = _fmt(v, e, digits)
    if text != "n/a" and y is not None and math.isfinite(y):
        text += f" ± {y:.{digits}f}"
    return text


def _total(row: dict[str, Any], name: str) -> float:
    """Statistical and systematic errors of an exponent in quadrature (sys 0 if missing)."""
    e, y = row.get(f"{name}_err", math.nan), row.get(f"{name}_sys", math.nan)
    return math.hypot(e, y if y is not None and math.isfinite(y) else 0.0)


def _runs_table(runs: xr.Dataset) -> dict[str, np.ndarray]:
    return {
        "variant": np.asarray(runs["variant"].values).astype(str),
        "L": np.asarray(runs["L"].values, dtype=np.int64),
        "eta": np.asarray(runs["eta"].values, dtype=np.float64),
        "run_key": np.asarray(runs["run_key"].values).astype(str),
        "polarization": np.asarray(runs["polarization_mean"].values, dtype=np.float64),
    }


# --- sections ---------------------------------------------------------------------------


def _turning_section(runs: xr.Dataset, out: Path, res: ReportResult, lines: list[str]) -> None:
    t = _runs_table(runs)
    hist = np.asarray(runs["turning_hist"].values)
    pairs = []
    for eta in np.unique(t["eta"]):
        for pv in LEADER_VARIANTS:
            both = [
                L
                for L in np.unique(t["L"])
                if ((t["variant"] == pv) & (t["L"] == L) & (t["eta"] == eta)).any()
                and ((t["variant"] == "fixed_leader") & (t["L"] == L) & (t["eta"] == eta)).any()
            ]
            if both:
                pairs.append((float(eta), pv, int(max(both))))
    if not pairs:
        return
    from cascadesweep.plots import panel_label
    from cascadesweep.plots.turning import TurningCurves, plot_turning_angles

    rows = []
    curves = []
    for eta, pv, L in pairs:
        sel_p = (t["variant"] == pv) & (t["L"] == L) & (t["eta"] == eta)
        sel_f = (t["variant"] == "fixed_leader") & (t["L"] == L) & (t["eta"] == eta)
        x, dp = turning_angle_density(hist[sel_p].sum(0), factor=4)
        _, df = turning_angle_density(hist[sel_f].sum(0), factor=4)
        row: dict[str, Any] = {
            "eta": eta,
            "variant": pv,
            "L": L,
            "n_runs": int(sel_p.sum()),
            "n_runs_fixed": int(sel_f.sum()),
        }
        try:
            est = estimate_turning_cutoff(hist[sel_p], hist[sel_f], eta)
            row.update(
                phi_c=est.phi_c,
                phi_c_err=est.phi_c_err,
                phi_c_sys=est.phi_c_sys,
                factor=est.in_units_of_pi_eta,
                factor_err=est.err_in_units_of_pi_eta,
                factor_sys=est.sys_in_units_of_pi_eta,
            )
        except CascadesweepError as exc:
            row.update(
                phi_c=float("nan"),
                phi_c_err=float("nan"),
                phi_c_sys=float("nan"),
                factor=float("nan"),
                factor_err=float("nan"),
                factor_sys=float("nan"),
                problem=str(exc),
            )
        rows.append(row)
        curves.append(TurningCurves(f"η={eta:g}", x, dp, df, row["phi_c"]))
    fig, ax = plot_turning_angles(curves)
    panel_label(ax, "a")
    name = _save(fig, out, "fig4a_turning_angles", res, numbers=("turning_cutoff", rows))
    lines += [
        *_figure_section(
            "Turning-angle distributions and the cut-off φ_c(η) (Fig. 4a)", "Fig. 4a", name
        ),
        "φ_c is the smallest angle from which the perturbed leader's tail P(φ' > φ) stays at",
        "least twice the fixed leader's. First error: bootstrap over runs (the bin width is a",
        "floor); second: half the change when the factor 2 becomes 1.33 or 3 (how much φ_c",
        f"depends on the definition of departure). The paper finds φ_c ≈ {PAPER_PHI_C_FACTOR} π η.",
        "",
        "| η | variant | L | runs (perturbed/fixed) | φ_c (rad) | φ_c / (π η) | paper |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['eta']:g} | {r['variant']} | {r['L']} | {r['n_runs']}/{r['n_runs_fixed']} | "
            f"{_fmt(r['phi_c'], r['phi_c_err'], 3)} ± {_fmt(r['phi_c_sys'], None, 3)} | "
            f"{_fmt(r['factor'], r['factor_err'], 3)} ± {_fmt(r['factor_sys'], None, 3)} | "
            f"{PAPER_PHI_C_FACTOR} |"
        )
    lines.append("")


def _activity_section(
    store: RunsView, runs: xr.Dataset, out: Path, res: ReportResult, lines: list[str], rule: str
) -> None:
    t = _runs_table(runs)
    lead = np.isin(t["variant"], LEADER_VARIANTS)
    if not lead.any():
        return
    from cascadesweep.plots import panel_label
    from cascadesweep.plots.model import ActivityTrace, plot_activity_traces

    variant = next(v for v in LEADER_VARIANTS if (t["variant"] == v).any())
    etas = sorted({float(e) for e in t["eta"][t["variant"] == variant]})
    traces = []
    for eta in etas:
        sel = (t["variant"] == variant) & (t["eta"] == eta)
        L = int(t["L"][sel].max())
        key = sorted(t["run_key"][sel & (t["L"] == L)])[0]
        ds = store.open_run(key)
        if "activity" not in ds:  # an import without traces
            continue
        labels = [str(r) for r in np.asarray(ds["threshold_rule"].values)]
        k = labels.index(rule) if rule in labels else 0
        act = np.asarray(ds["activity"].values)[k]
        note = f"L={L}, φ_th rule {labels[k]}"
        traces.append(ActivityTrace(f"η={eta:g}", note, act))
    if not traces:
        return
    fig = plot_activity_traces(traces)
    panel_label(fig.axes[0], "b")
    name = _save(fig, out, "fig4b_activity", res)
    lines += [
        "## Activity traces (Fig. 4b)",
        "",
        f"Active followers (turning more than φ_th, rule {rule}) per frame, {variant}.",
        "",
        f"![Fig. 4b]({name})",
        "",
    ]


def _distributions_section(
    data: SelectionData, out: Path, res: ReportResult, lines: list[str]
) -> None:
    from cascadesweep.plots import panel_label
    from cascadesweep.plots.distributions import plot_ccdf_groups

    for variant in LEADER_VARIANTS:
        mine = data.of(variant)
        if not mine:
            continue
        for lab in sorted({st.rule for st in mine}):
            groups = []
            for eta in sorted({st.eta for st in mine}):
                L = max(st.L for st in mine if st.eta == eta)
                cell = [st for st in mine if st.eta == eta and st.L == L and st.rule == lab]
                groups.append(
                    (
                        f"η={eta:g}, L={L:g}",
                        ccdf_points(cell, "size"),
                        ccdf_points(cell, "duration"),
                    )
                )
            if len(groups) < 2:
                continue
            fig, (ax_s, ax_t) = plot_ccdf_groups(groups)
            panel_label(ax_s, "c")
            panel_label(ax_t, "d")
            name = _save(fig, out, f"fig4cd_ccdf_{variant}_{lab}", res)
            heading = f"P_c(s), P_c(t) across η, {variant}, φ_th rule {lab} (Fig. 4c-d)"
            lines += [
                *_figure_section(heading, "Fig. 4c-d", name),
            ]


def _fss_row(cell: CellAnalysis, data: SelectionData) -> dict[str, Any]:
    """One finite-size cell's row of the summary: its fit, verdict reasons and s99 / N per L."""
    from cascadesweep.analysis.problems import unreliable_reasons
    from cascadesweep.analysis.verdicts import FITS

    row = {"variant": cell.variant, **cell.row()}
    row["reasons"] = (
        [list(r) for r in unreliable_reasons(cell.problems)] if cell.status != "ok" else []
    )
    row["fits"] = "/".join(str(cell.fits[f]) for f in FITS) if cell.fits else "-"
    # System-wide rearrangements: largest avalanches relative to N = L^2 per L.
    stats = [st for st in data.of(cell.variant, cell.eta, cell.rule) if st.n > 0]
    row["s99_over_N"] = {
        int(L): pooled_quantile([st for st in stats if st.L == L], "size", 0.99) / L**2
        for L in cell.L
    }
    return row


def _fss_figures(
    cell: CellAnalysis, tag: str, out: Path, res: ReportResult
) -> list[tuple[str, str]]:
    """A cell's finite-size figure and its sigma(q) figures: (caption, link) each."""
    from cascadesweep.plots import panel_label
    from cascadesweep.plots.scaling import plot_finite_size_scaling, plot_sigma_q

    fig = plot_finite_size_scaling(cell)
    for ax, letter in zip(fig.axes, "abcd", strict=True):
        panel_label(ax, letter)
    figs = [(tag, _save(fig, out, f"fss_{tag}", res))]
    for mom, q in ((cell.sizes, "size"), (cell.durations, "duration")):
        if mom is not None:
            name = _save(plot_sigma_q(mom), out, f"sigma_q_{tag}_{q}", res)
            figs.append((f"{tag} σ(q) {q}", name))
    return figs


def _fss_table(rows: list[dict[str, Any]]) -> list[str]:
    """The finite-size section's heading, its explanation and its table of exponents."""
    lines = [
        "## Finite-size scaling (Fig. 5, SF3, SF5, SF6) and Table I",
        "",
        "Moment analysis over L (D, τ_s from sizes; z, τ_t from durations). Each exponent is",
        "value ± statistical (bootstrap over runs) ± systematic (largest change over the",
        "sensitivity refits: q range moved both ways, smallest and largest L dropped). Rows",
        "are per avalanche selection: `all` avalanches, those `induced` by a leader",
        "perturbation (starting within the data-chosen window W after it), or the `first`",
        "per perturbation; `spont.` is the estimated fraction of spontaneous avalanches",
        "left inside the window (largest over L). The choice of selection is ours where the",
        "paper is ambiguous; its text studies avalanches induced by the perturbed leader.",
        "",
        "| variant | selection | η | rule | L | W (frames) | spont. | runs | avalanches "
        "| τ_s | D | τ_t | z | m | fits | verdict |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        spont = r.get("spontaneous_fraction_max")
        lines.append(
            f"| {r['variant']} | {r['selection']} | {r['eta']:g} | {r['rule']} | "
            f"{r['L_values']} | {r.get('windows', '-')} | "
            f"{'-' if spont is None else f'{spont:.2f}'} | {r['n_runs']} | "
            f"{r['n_avalanches']} | {_fmt2(r, 'tau_s')} | {_fmt2(r, 'D')} | "
            f"{_fmt2(r, 'tau_t')} | {_fmt2(r, 'z')} | {_fmt2(r, 'm')} | {r['fits']} | "
            f"{r['status'].split(':', 1)[0]} |"
        )
    return lines


def _fss_against_paper(rows: list[dict[str, Any]]) -> list[str]:
    """The perturbed leader's exponents beside Table I's, with |Δ|/σ on the total errors."""
    from cascadesweep.analysis.verdicts import RULE_TEXT

    lines = [
        "",
        "`fits`: the status of the moments / `<s>(t)` / size collapse / duration collapse. "
        + RULE_TEXT,
        "",
        "Against the paper (perturbed leader); |Δ|/σ uses the total errors (ours: statistical",
        "and systematic in quadrature; the paper's as published):",
        "",
        "| selection | η | rule | exponent | measured | paper | |Δ|/σ |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        paper = PAPER_TABLE_I.get((round(r["eta"], 6), r["rule"]))
        if r["variant"] != "perturbed_leader" or paper is None:
            continue
        for name, (pv, pe) in paper.items():
            v, e = r.get(name, math.nan), _total(r, name)
            dz = (
                abs(v - pv) / math.hypot(e, pe)
                if math.isfinite(v) and math.isfinite(e)
                else math.nan
            )
            lines.append(
                f"| {r['selection']} | {r['eta']:g} | {r['rule']} | {name} | {_fmt2(r, name)} | "
                f"{_fmt(pv, pe)} | {_fmt(dz, None, 1)} |"
            )
    return lines


def _fss_notes(rows: list[dict[str, Any]], by_selection: dict[str, SelectionData]) -> list[str]:
    """Why fits are not ``ok``, collapse quality, sizes left out and s99 / N, as lists."""
    lines = []
    why = [r for r in rows if r["reasons"]]
    if why:
        lines += ["", "Why a fit is not `ok` (problem code: what was found):", ""]
        for r in why:
            lines.append(f"- {r['variant']}, {r['selection']}, η={r['eta']:g}, {r['rule']}:")
            lines += [f"  - `{code}`: {text}" for code, text in r["reasons"]]
    lines += ["", "Collapse quality (normalised; about 1 is a collapse within errors):", ""]
    for r in rows:
        lines.append(
            f"- {r['variant']}, {r['selection']}, η={r['eta']:g}, {r['rule']}: sizes "
            f"{_fmt(r.get('collapse_s_quality', math.nan), None, 1)} "
            f"(D = {_fmt2(r, 'collapse_s_D')}), durations "
            f"{_fmt(r.get('collapse_t_quality', math.nan), None, 1)}"
        )
    missing = [w["problem"] for d in by_selection.values() for w in d.windows if w.get("problem")]
    if missing:
        lines += ["", "Sizes left out of the induced selections (no significant response):", ""]
        lines += [f"- {text}" for text in sorted(set(missing))]
    lines += [
        "",
        "Largest avalanches relative to N (99th percentile of s / L², per L; from the runs'",
        "log-binned histograms, 10 bins per decade, interpolated within the bin):",
        "",
    ]
    for r in rows:
        fr = ", ".join(f"L={L}: {v:.2f}" for L, v in r["s99_over_N"].items())
        lines.append(f"- {r['variant']}, {r['selection']}, η={r['eta']:g}, {r['rule']}: {fr}")
    lines.append("")
    return lines


def _fss_section(
    by_selection: dict[str, SelectionData], out: Path, res: ReportResult, lines: list[str]
) -> None:
    rows = []
    figs = []
    for selection, data in by_selection.items():
        order = sorted(data.cells, key=lambda c: (LEADER_VARIANTS.index(c.variant), c.rule, c.eta))
        for cell in with_progress(order, f"figures {selection}", unit="cell"):
            rows.append(_fss_row(cell, data))
            tag = f"{cell.variant}_eta{cell.eta:g}_{cell.rule}_{selection}"
            figs += _fss_figures(cell, tag, out, res)
    if not rows:
        return
    res.numbers["finite_size_scaling"] = rows
    lines += _fss_table(rows) + _fss_against_paper(rows) + _fss_notes(rows, by_selection)
    for tag, name in figs:
        lines += [f"![{tag}]({name})", ""]


def _order_section(runs: xr.Dataset, out: Path, res: ReportResult, lines: list[str]) -> None:
    t = _runs_table(runs)
    rows = order_parameter_table(t["variant"], t["L"], t["eta"], t["polarization"])
    curves: dict[tuple[str, int], list[dict[str, Any]]] = {}
    for r in rows:
        curves.setdefault((str(r["variant"]), int(r["L"])), []).append(r)
    curves = {k: v for k, v in curves.items() if len(v) >= 3}
    if not curves:
        return
    from cascadesweep.plots.model import plot_order_parameter

    fig, _ = plot_order_parameter(curves)
    points = [r for pts in curves.values() for r in pts]
    name = _save(fig, out, "sf2_order_parameter", res, numbers=("order_parameter", points))
    lines += [
        *_figure_section("Order parameter against η (SF2)", "SF2", name),
        "| variant | L | "
        + " | ".join(f"η={p['eta']:g}" for p in next(iter(curves.values())))
        + " |",
        "|---|---|" + "---|" * len(next(iter(curves.values()))),
    ]
    for (variant, L), pts in sorted(curves.items()):
        lines.append(
            f"| {variant} | {L} | "
            + " | ".join(_fmt(p["phi"], p["phi_err"], 3) for p in pts)
            + " |"
        )
    lines.append("")


def _standard_section(
    data: SelectionData | None, out: Path, res: ReportResult, lines: list[str]
) -> None:
    mine = [st for st in data.of("standard") if st.n > 0] if data is not None else []
    groups = []
    rows = []
    for lab, eta in sorted({(st.rule, st.eta) for st in mine}):
        for L in sorted({st.L for st in mine if st.rule == lab and st.eta == eta}):
            cell = [st for st in mine if st.rule == lab and st.eta == eta and st.L == L]
            n = sum(st.n for st in cell)
            curves = (ccdf_points(cell, "size"), ccdf_points(cell, "duration"))
            groups.append((f"η={eta:g}, {lab}, L={L:g}", *curves))
            rows.append(
                {
                    "eta": eta,
                    "rule": lab,
                    "L": int(L),
                    "n": int(n),
                    "mean_s": float(sum(st.size.sums(np.array([1.0]))[0] for st in cell) / n),
                    "mean_t": float(sum(st.duration.sums(np.array([1.0]))[0] for st in cell) / n),
                    "max_t": int(max(st.duration.top[0] for st in cell)),
                }
            )
    if not groups:
        return
    from cascadesweep.plots import panel_label
    from cascadesweep.plots.distributions import plot_ccdf_groups

    fig, (ax_s, ax_t) = plot_ccdf_groups(groups, scale="semilogy", legend_fontsize=6)
    panel_label(ax_s, "a")
    panel_label(ax_t, "b")
    name = _save(fig, out, "sf4_standard_avalanches", res, numbers=("standard_avalanches", rows))
    lines += [
        "## Avalanches in the standard Vicsek model (SF4)",
        "",
        "Semi-logarithmic axes: a straight line is an exponential, short-ranged distribution.",
        "",
        f"![SF4]({name})",
        "",
        "| η | rule | L | avalanches | <s> | <t> | max t |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['eta']:g} | {r['rule']} | {r['L']} | {r['n']} | {r['mean_s']:.2f} | "
            f"{r['mean_t']:.2f} | {r['max_t']} |"
        )
    lines.append("")


def _report_keys(
    cfg: SweepConfig, summaries: dict[str, dict[str, Any]], keys: Iterable[str] | None
) -> list[str]:
    """The complete runs to report: ``keys`` (default: those the sweep file plans) in the store."""
    from cascadesweep.sweep.plan import plan_runs

    if keys is None:
        keys = [spec.key for spec in plan_runs(cfg, summaries) if spec.key in summaries]
    chosen = sorted(set(keys) & set(summaries))
    if not chosen:
        raise StoreError(f"no complete runs of sweep {cfg.name} in {cfg.store}")
    return chosen


def _gather_selections(
    cfg: SweepConfig,
    store: RunsView,
    mine: dict[str, dict[str, Any]],
    rules: list[str],
    chosen: Sequence[Selection],
    boot: Bootstrap,
    *,
    definition: AvalancheDefinition,
    compute: Compute,
    say: Echo,
) -> dict[str, SelectionData]:
    """Per-run statistics of every selection the sections draw, where ``compute`` says."""
    from cascadesweep.analysis.cell_stats import NoSummaryHistograms

    present = {str(s.get("variant", "")) for s in mine.values()}
    leaders = [v for v in LEADER_VARIANTS if v in present]
    wanted = {name: list(leaders) for name in chosen}
    if "standard" in present:
        wanted.setdefault(Selection.ALL, []).append("standard")
    request = StatsRequest(
        wanted, fss_variants=leaders, window=cfg.analysis.window, boot=boot, definition=definition
    )
    try:
        with compute.open(cfg, echo=say) as dask:
            return gather(store, mine, rules, request, client=dask, say=say)
    except NoSummaryHistograms as exc:
        raise StoreError(
            f"{exc}: the report needs them for selection {', '.join(chosen)}; "
            "`cascadesweep aggregate --catalogue` still analyses these runs"
        ) from None


def _report_header(
    cfg: SweepConfig, mine: dict[str, dict[str, Any]], n_av: int, definition: AvalancheDefinition
) -> list[str]:
    """The summary's title, the sweep's description, the store, the definition and the scope."""
    from cascadesweep.analysis.verdicts import scope_note

    lines = [
        f"# cascadesweep report: {cfg.name}",
        "",
        f"{cfg.description}".strip(),
        "",
        f"Store `{redact(cfg.store)}`: {len(mine)} complete runs, {n_av} avalanches.",
        "",
        f"Avalanches: a frame is active when at least {definition.min_active} followers "
        f"turn, bursts at most {definition.merge_gap} quiet frames apart are one avalanche "
        "(docs/avalanche_definitions.md).",
        "",
    ]
    scope = scope_note(float(s["L"]) for s in mine.values() if "L" in s)
    return lines + ([scope, ""] if scope else [])


def _model_checks(
    store: RunsView,
    mine: dict[str, dict[str, Any]],
    rules: list[str],
    fss: dict[str, SelectionData],
    out: Path,
    res: ReportResult,
    lines: list[str],
    *,
    boot: Bootstrap,
    say: Echo,
) -> None:
    """The effective-exponent, convergence and stationarity sections, in that order."""
    from cascadesweep.jobs.convergence import convergence_section
    from cascadesweep.jobs.report_effective import effective_section

    def save(fig: Any, name: str) -> str:
        return _save(fig, out, name, res)

    eff = effective_section(fss, save, lines)
    if eff:
        res.numbers["effective_exponents"] = eff
    conv = convergence_section(
        fss, LEADER_VARIANTS, PAPER_TABLE_I, save, lines, boot=boot, echo=say
    )
    if conv:
        res.numbers["convergence"] = conv
    stat = stationarity_section(store, mine, sorted(mine), rules, save, lines, say)
    if stat:
        res.numbers["stationarity"] = stat


def build_report(
    cfg: SweepConfig,
    out: str | Path,
    *,
    boot: Bootstrap = Bootstrap(),
    echo: Echo | None = None,
    selections: Sequence[str] | None = None,
    overwrite: bool = False,
    keys: Iterable[str] | None = None,
    compute: Compute = Compute(),
) -> ReportResult:
    """Regenerate every figure the sweep's store allows and the Markdown summary.

    Parameters
    ----------
    cfg
        A loaded :class:`cascadesweep.sweep.config.SweepConfig`.
    out
        Output folder (created; existing report files are replaced).
    boot
        The bootstraps of the fits (replicates of the moments and ``<s>(t)``,
        of each collapse, and their seed;
        :class:`~cascadesweep.analysis.finite_size.Bootstrap`); the convergence
        section uses its ``n_boot`` and ``seed``.
    echo
        Where progress notes go.
    selections
        Avalanche selections of the finite-size section, side by side
        (default: the sweep file's ``analysis.selection``); the P_c panels use
        the first, SF4 (no leader) always ``all``.
    overwrite
        Replace the files of an existing report in ``out``.
    keys
        The runs to report (default: the complete runs the sweep file plans;
        a store shared by several sweep files holds others too).
    compute
        Where the per-run statistics are computed
        (:class:`~cascadesweep.sweep.cluster.Compute`; default: in this process,
        one run at a time).

    Raises
    ------
    InputError
        ``out`` is a file, or holds a report and ``overwrite`` is false.
    StoreError
        The store holds no complete run of this sweep, or its runs' summaries
        cannot give an induced selection's windows.
    """
    from cascadesweep.analysis.definitions import AvalancheDefinition
    from cascadesweep.analysis.selection import parse_selection
    from cascadesweep.storage.store import RunStore

    say = echo or (lambda _m: None)
    out = Path(out)
    chosen = [parse_selection(x) for x in (selections or [cfg.analysis.selection])]
    if out.exists() and not out.is_dir():
        raise InputError(f"--out: {out} is a file, not a folder")
    if (out / "summary.md").exists() and not overwrite:
        raise InputError(f"--out: {out} already holds a report; pass --overwrite to replace it")
    store = RunStore(cfg.store, cfg.store_options)
    # what counts as one avalanche (a config without the options: the kernel's own)
    definition = getattr(cfg.analysis, "definition", None) or AvalancheDefinition()
    summaries = store.summaries() if store.exists() else {}
    keys = _report_keys(cfg, summaries, keys)
    mine = {k: summaries[k] for k in keys}
    n_av = sum(int(sum(s["n_avalanches"])) for s in mine.values())
    rules = sorted({str(r) for s in mine.values() for r in s.get("rules", [])})
    out.mkdir(parents=True, exist_ok=True)
    res = ReportResult(out=out)
    say(f"report {cfg.name}: {len(keys)} complete runs, {n_av} avalanches")
    prune_cache(store, set(summaries), say)
    by_selection = _gather_selections(
        cfg,
        store,
        mine,
        rules,
        chosen,
        boot,
        definition=definition,
        compute=compute,
        say=say,
    )
    runs = load_runs(store, keys)
    lines = _report_header(cfg, mine, n_av, definition)
    rule = cfg.grid.thresholds[0].label
    _turning_section(runs, out, res, lines)
    _activity_section(store, runs, out, res, lines, rule)
    _distributions_section(by_selection[chosen[0].value], out, res, lines)
    fss = {sel.value: by_selection[sel.value] for sel in chosen}
    _fss_section(fss, out, res, lines)
    _model_checks(store, mine, rules, fss, out, res, lines, boot=boot, say=say)
    _order_section(runs, out, res, lines)
    _standard_section(by_selection.get("all"), out, res, lines)
    res.markdown = "\n".join(lines) + "\n"
    write_text(out / "summary.md", res.markdown)
    write_text(out / "summary.json", json.dumps(to_jsonable(res.numbers), indent=1) + "\n")
    say(f"wrote {out / 'summary.md'} and {len(res.figures)} figure files")
    return res
