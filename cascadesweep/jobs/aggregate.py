"""Aggregation job: finite-size exponents and collapses for every (eta, threshold rule) of a sweep.

``cascadesweep aggregate FILE`` (:func:`run_aggregate`):

1. loads the sweep file and reads **only complete runs** from its store
   (:meth:`cascadesweep.storage.store.RunStore.load_catalogue`), keeping runs on
   the sweep's grid of ``L`` and ``eta``;
2. analyses every ``eta`` and threshold rule (a *cell* across sizes) with
   :func:`cascadesweep.analysis.finite_size.aggregate_catalogue`: moments of
   sizes and durations, ``<s>(t)``, the scaling relations and the finite-size
   collapses, with bootstrap errors over runs;
   after the avalanche selection (``all``, ``induced``, ``first`` or
   ``response``: the sweep file's ``analysis`` section, or ``--selection``)
   under its avalanche definition (``analysis.min_active``, ``merge_gap``:
   :mod:`cascadesweep.analysis.definitions`);
3. writes the exponents table ``<store>_exponents_<selection>[_k<k>g<g>].csv`` and
   ``.json`` next to the store (replaced atomically on every run,
   :mod:`cascadesweep.jobs.output`), one pair per selection;
4. logs one MLflow child run per (eta, rule, selection) under the sweep's
   parent run (role ``aggregate``, key ``eta=<eta>,rule=<rule>,selection=<s>``
   and, for a definition other than the kernel's, ``,min_active=<k>,merge_gap=<g>``;
   params ``selection``, ``min_active``, ``merge_gap`` and tag ``selection``),
   with the exponents and their statistical (``_err``) and systematic
   (``_sys``) errors as metrics, problems as a tag, and the figures (``P_c`` per ``L``,
   both collapses, ``sigma(q)``, ``<s>(t)``) as artifacts; the table goes to
   the parent run. Child runs are found by their tags, so re-running updates
   them instead of adding new ones.

A cell that cannot be analysed (too few sizes, empty) gets a row with its
``status`` and no numbers; problems are written with their codes and
messages (columns ``problem_codes`` and ``problems``); a tracking failure
leaves the files written.
"""

from __future__ import annotations

import json
import math
import tempfile
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cascadesweep.analysis.finite_size import Bootstrap, CellAnalysis, aggregate_catalogue
from cascadesweep.analysis.problems import unreliable_reasons
from cascadesweep.analysis.verdicts import RULE_TEXT, statuses_text
from cascadesweep.choices import Selection
from cascadesweep.credentials import redact
from cascadesweep.errors import InputError
from cascadesweep.jobs.output import atomic_path, to_jsonable, write_text
from cascadesweep.jobs.views import RunsView, SweepView
from cascadesweep.locations import is_url
from cascadesweep.sweep.cluster import Compute
from cascadesweep.sweep.plan import short_run_name

if TYPE_CHECKING:
    from cascadesweep.storage.store import RunStore
    from cascadesweep.sweep.config import SweepConfig

__all__ = [
    "ROLE_AGGREGATE",
    "AggregateReport",
    "exponents_paths",
    "run_aggregate",
    "write_exponents",
]

ROLE_AGGREGATE = "aggregate"
Echo = Callable[[str], None]


def exponents_paths(store: str, selection: str = "all", suffix: str = "") -> tuple[str, str]:
    """``(<store>_exponents_<selection><suffix>.csv, ... .json)``: the table next to the store.

    ``suffix`` names a non-default avalanche definition (``_k2g5``,
    :meth:`~cascadesweep.analysis.definitions.AvalancheDefinition.file_suffix`).
    """
    base = store.rstrip("/")
    if base.endswith(".zarr"):
        base = base[: -len(".zarr")]
    name = f"{base}_exponents_{selection}{suffix}"
    return f"{name}.csv", f"{name}.json"


def _csv_value(v: Any) -> str:
    if isinstance(v, bool | np.bool_):
        return str(int(v))
    if isinstance(v, float | np.floating):
        return "" if not math.isfinite(float(v)) else repr(float(v))
    text = str(v)
    return '"' + text.replace('"', '""') + '"' if any(c in text for c in ',"\n') else text


def write_exponents(
    cells: Sequence[CellAnalysis], store: str, selection: str = "all", suffix: str = ""
) -> tuple[str, str]:
    """Write the exponents table (CSV and JSON) next to the store, replacing earlier ones."""
    rows = [c.row() for c in cells]
    columns: list[str] = []
    for r in rows:
        columns.extend(k for k in r if k not in columns)
    lines = [",".join(columns)]
    lines.extend(",".join(_csv_value(r.get(k, "")) for k in columns) for r in rows)
    csv_path, json_path = exponents_paths(store, selection, suffix)
    write_text(csv_path, "\n".join(lines) + "\n")
    doc = {"columns": columns, "rows": [to_jsonable(r) for r in rows]}
    write_text(json_path, json.dumps(doc, indent=1) + "\n")
    return csv_path, json_path


def _figures(cell: CellAnalysis, folder: Path) -> list[Path]:
    from cascadesweep.plots.distributions import plot_ccdf_points, plot_ccdfs
    from cascadesweep.plots.scaling import plot_average_size, plot_collapse, plot_sigma_q

    out: list[Path] = []

    def save(fig: Any, name: str) -> None:
        with atomic_path(folder / name) as tmp:
            fig.savefig(tmp, dpi=120)
        out.append(folder / name)

    d = cell.data
    if cell.n_avalanches and "L" in d:  # the catalogue path: every avalanche
        Lf = np.asarray(d["L"], dtype=np.float64)
        for var in ("size", "duration"):
            fig, _ = plot_ccdfs([d[var][Lf == x] for x in cell.L], list(cell.L), xlabel=var[0])
            save(fig, f"ccdf_{var}.png")
    elif cell.n_avalanches:  # the statistics path: P_c at the log-binned histograms' points
        for var in ("size", "duration"):
            fig, _ = plot_ccdf_points(d[f"ccdf_{var}"], list(cell.L), xlabel=var[0])
            save(fig, f"ccdf_{var}.png")
    for name, res, xl in (
        ("collapse_size.png", cell.collapse_size, "s"),
        ("collapse_duration.png", cell.collapse_duration, "t"),
    ):
        if res is not None:
            fig, _ = plot_collapse(res, xlabel=xl)
            save(fig, name)
    for name, mom in (("sigma_q_size.png", cell.sizes), ("sigma_q_duration.png", cell.durations)):
        if mom is not None:
            save(plot_sigma_q(mom), name)
    if cell.average is not None:
        fig, _ = plot_average_size(cell.average)
        save(fig, "average_size.png")
    return out


def _metrics(row: Mapping[str, Any]) -> dict[str, float]:
    out = {}
    for k, v in row.items():
        if isinstance(v, bool | np.bool_):
            out[k] = float(v)
        elif isinstance(v, int | float | np.integer | np.floating) and math.isfinite(float(v)):
            out[k] = float(v)
    return out


EXPONENTS = (
    ("D", "D", "fractal dimension (s_c ~ L^D)"),
    ("tau_s", "tau_s", "size exponent"),
    ("z", "z", "dynamic exponent (t_c ~ L^z)"),
    ("tau_t", "tau_t", "duration exponent"),
    ("m", "m", "<s>(t) ~ t^m"),
)


def _pm(row: Mapping[str, Any], name: str) -> str:
    value = row.get(name)
    if not isinstance(value, float | int | np.floating) or not math.isfinite(float(value)):
        return "-"
    text = f"{float(value):.3f} ± {float(row.get(name + '_err', float('nan'))):.3f}"
    sys_err = row.get(name + "_sys")
    return text + (f" ± {float(sys_err):.3f}" if sys_err is not None and sys_err == sys_err else "")


def cell_note(cell: CellAnalysis) -> str:
    """The Markdown description of a cell's aggregate run: the exponents table and its verdict."""
    row = cell.row()
    lines = [
        f"**{cell.key}**: {cell.status}; L = {row['L_values'] or 'none'}, "
        f"{cell.n_runs} runs, {cell.n_avalanches} avalanches, selection `{cell.selection}`.",
        "",
        f"Fits: {statuses_text(cell.fits) or 'none'}. {RULE_TEXT}",
        "",
        "| exponent | value ± stat ± sys | meaning |",
        "|---|---|---|",
    ]
    lines += [f"| {label} | {_pm(row, key)} | {meaning} |" for key, label, meaning in EXPONENTS]
    for res in (cell.sizes, cell.durations):
        if res is not None:
            lines.append(
                f"\n{res.quantity} moments fitted over q = {res.q_range[0]:g}-{res.q_range[1]:g}."
            )
    if row["problems"]:
        lines += ["", "Problems: " + row["problems"][:2000]]
    return "\n".join(lines)


def sweep_note(cells: Sequence[CellAnalysis]) -> str:
    """The Markdown exponents table of every cell, for the sweep's run description."""
    head = ["cell", "status", *(label for _, label, _ in EXPONENTS)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for cell in cells:
        row = cell.row()
        status = cell.status.split(":", 1)[0]
        lines.append(
            "| " + " | ".join([cell.key, status, *(_pm(row, k) for k, _, _ in EXPONENTS)]) + " |"
        )
    return (
        "Exponents (value ± statistical ± systematic), `cascadesweep aggregate`:\n\n"
        + "\n".join(lines)
    )


@dataclass
class AggregateReport:
    """What :func:`run_aggregate` did."""

    cells: list[CellAnalysis]
    csv_path: str
    json_path: str
    n_runs: int
    tracked: bool
    child_runs: dict[str, str] = field(default_factory=dict)
    tracking_error: str | None = None

    def lines(self) -> list[str]:
        """What ``cascadesweep aggregate`` prints: per cell its verdict, exponents and reasons.

        The verdict is the worst of the four fits' statuses, each shown
        (:mod:`cascadesweep.analysis.verdicts`); a cell that is not ``ok`` lists
        each reason (a problem of severity ``unreliable``) as ``source:code`` and
        one line of its message.
        """
        out = []
        for cell in self.cells:
            row = cell.row()
            verdict = cell.status.split(":", 1)[0]
            fits = f" ({statuses_text(cell.fits)})" if cell.fits else ""
            d = cell.definition
            kg = "" if d.is_default else f" min_active={d.min_active} merge_gap={d.merge_gap}"
            parts = [
                f"eta={cell.eta:g} rule={cell.rule} selection={cell.selection}{kg}: {verdict}{fits}"
            ]
            if cell.variant:
                parts[0] = f"variant={cell.variant} " + parts[0]
            parts += [f"{k}={_pm(row, k).replace(' ', '')}" for k, _, _ in EXPONENTS if k in row]
            out.append("  ".join(p for p in parts if not p.endswith("=-")))
            if cell.windows:
                out.append(
                    "    windows (frames, L:W): "
                    + " ".join(f"{w['L']:g}:{w['window']}" for w in cell.windows)
                    + f"; spontaneous left inside <= {row['spontaneous_fraction_max']:.0%}"
                )
            if cell.status != "ok":
                out += [
                    f"    reason {code}: {text}" for code, text in unreliable_reasons(cell.problems)
                ]
        return out


def _track(
    cfg: SweepConfig, cells: Sequence[CellAnalysis], csv_path: str, json_path: str
) -> dict[str, str]:
    from cascadesweep.sweep.tracking import ensure_experiment, get_sweep_run_id
    from cascadesweep.tracking import client as tr

    client = tr.tracking_client(cfg.tracking_uri)
    exp_id = ensure_experiment(client, cfg)
    parent = get_sweep_run_id(client, cfg)
    assert parent is not None
    existing = tr.child_runs(client, exp_id, parent, ROLE_AGGREGATE)
    provenance = tr.provenance_tags()
    ids = {}
    pending: list[Any] = []  # async batch logging: metrics go while the figures are drawn
    for cell in cells:
        row = cell.row()
        tags = {
            **provenance,
            tr.TAG_NOTE: cell_note(cell),
            tr.TAG_SWEEP: cfg.name,
            tr.TAG_STORE: cfg.store,
            "cascadesweep.status": cell.status,
            "cascadesweep.fits": statuses_text(cell.fits) or "none",
            "cascadesweep.selection": cell.selection,
            "cascadesweep.definition": cell.definition.label,
            "cascadesweep.problems": row["problems"][:4900] or "none",
        }
        params: dict[str, Any] = {
            "eta": cell.eta,
            "rule": cell.rule,
            "threshold_rad": cell.threshold,
            "selection": cell.selection,
            **cell.definition.as_dict(),
            "window": row.get("windows", "") or "none",
            "variant": cell.variant or cfg.variants[0].value,
            "L_values": row["L_values"] or "none",
        }
        for res in (cell.sizes, cell.durations):
            if res is not None:
                params[f"{res.quantity}_q_range"] = f"{res.q_range[0]:g}-{res.q_range[1]:g}"
        run_id = tr.upsert_child_run(
            client,
            exp_id,
            parent,
            role=ROLE_AGGREGATE,
            key=cell.key,
            params=params,
            metrics=_metrics(row),
            tags=tags,
            run_name=short_run_name(
                eta=cell.eta, rule=cell.rule, selection=cell.selection, variant=cell.variant or None
            ),
            existing=existing.get(cell.key),
            pending=pending,
        )
        with tempfile.TemporaryDirectory() as tmp:
            folder = Path(tmp)
            figs = _figures(cell, folder)
            for fig in figs:
                client.log_artifact(run_id, str(fig), artifact_path="figures")
            (folder / "exponents.json").write_text(json.dumps(to_jsonable(row), indent=1))
            client.log_artifact(run_id, str(folder / "exponents.json"))
        ids[cell.key] = run_id
    for operation in pending:
        operation.wait()
    for run_id in ids.values():
        client.set_terminated(run_id, "FINISHED")
    tr.log_batch(client, parent, tags={**provenance, tr.TAG_NOTE: sweep_note(cells)})
    for path in (csv_path, json_path):
        if not is_url(path):
            client.log_artifact(parent, path, artifact_path="aggregate")
    return ids


def _aggregate_catalogue(
    cfg: SweepView,
    store: RunsView,
    rules: list[str],
    sel: Selection,
    win: int | str | None,
    say: Echo,
    boot: Bootstrap,
) -> tuple[list[tuple[str | None, list[CellAnalysis]]], int]:
    """Every variant's cells from the whole catalogue in memory (``method="catalogue"``)."""
    avalanches, per_run = store.load_catalogue()
    n_runs = int(per_run.sizes.get("run", 0))
    say(f"aggregate {cfg.name}: {n_runs} complete runs from {redact(cfg.store)}")
    variants: list[str | None] = [v.value for v in cfg.variants] if cfg.multi_variant else [None]
    if not cfg.multi_variant and "variant" in avalanches.variables:
        # A store may hold runs of other sweeps (shared stores): keep this sweep's variant.
        variants = [cfg.variants[0].value]
    out = []
    for variant in variants:
        found = aggregate_catalogue(
            avalanches,
            rules,
            L_values=cfg.grid.L,
            eta_values=cfg.grid.eta,
            variant=variant,
            selection=sel,
            window=win,
            boot=boot,
        )
        out.append((variant, found))
    return out, n_runs


def _variants_cells(
    cfg: SweepConfig,
    store: RunStore,
    rules: list[str],
    sel: Selection,
    win: int | str | None,
    boot: Bootstrap,
    *,
    method: str,
    compute: Compute,
    say: Echo,
) -> tuple[list[tuple[str | None, list[CellAnalysis]]], int]:
    """Every variant's cells by ``method`` (the statistics path falls back to the catalogue
    when the summaries hold no full histograms), and the complete runs."""
    definition = cfg.analysis.definition
    if method == "stats":
        from cascadesweep.analysis.cell_stats import NoSummaryHistograms
        from cascadesweep.jobs.aggregate_stats import aggregate_store

        try:
            with compute.open(cfg, echo=say) as dask:
                return aggregate_store(
                    cfg, store, rules, sel, win, dask, say, boot=boot, definition=definition
                )
        except NoSummaryHistograms as exc:
            if not definition.is_default:
                raise InputError(f"{exc}: min_active and merge_gap need them") from None
            say(f"{exc}: every avalanche is loaded instead")
    return _aggregate_catalogue(cfg, store, rules, sel, win, say, boot)


def run_aggregate(
    cfg: SweepConfig,
    *,
    boot: Bootstrap = Bootstrap(),
    track: bool | None = None,
    echo: Echo | None = None,
    selection: str | None = None,
    window: int | str | None = None,
    method: str = "stats",
    compute: Compute = Compute(),
) -> AggregateReport:
    """The ``cascadesweep aggregate`` job for a loaded sweep config (see the module docstring).

    Parameters
    ----------
    cfg
        A :class:`cascadesweep.sweep.config.SweepConfig`.
    boot
        The bootstraps of every cell's fits (replicates of the moments and
        ``<s>(t)``, of each collapse, and their seed;
        :class:`~cascadesweep.analysis.finite_size.Bootstrap`).
    track
        Log to MLflow (default: the sweep's ``tracking.enabled``).
    echo
        Where progress notes go.
    selection, window
        Which avalanches count (default: the sweep file's ``analysis`` section).
    method
        ``"stats"`` (default): per-run statistics computed next to the runs and
        cached in the store (:mod:`cascadesweep.jobs.aggregate_stats`), the
        client's memory independent of the number of avalanches;
        ``"catalogue"``: every avalanche loaded into the client. Same numbers.
    compute
        Where the per-run statistics are computed
        (:class:`~cascadesweep.sweep.cluster.Compute`; default: in this process,
        one run at a time).
    """
    from cascadesweep.analysis.selection import parse_selection
    from cascadesweep.storage.store import RunStore

    say = echo or (lambda _m: None)
    store = RunStore(cfg.store, cfg.store_options)
    rules = [r.label for r in cfg.grid.thresholds]
    sel = parse_selection(selection if selection is not None else cfg.analysis.selection)
    win = window if window is not None else cfg.analysis.window
    definition = cfg.analysis.definition
    if method not in ("stats", "catalogue"):
        raise InputError(f"method must be 'stats' or 'catalogue', got {method!r}")
    if method == "catalogue" and not definition.is_default:
        raise InputError(
            f"min_active={definition.min_active}, merge_gap={definition.merge_gap}: the "
            "catalogue path knows only the kernel's avalanches (min_active 1, merge_gap 0); "
            "drop --catalogue to use the per-run statistics"
        )
    found_all, n_runs = _variants_cells(
        cfg, store, rules, sel, win, boot, method=method, compute=compute, say=say
    )
    cells = []
    for _variant, found in found_all:
        if not cfg.multi_variant:
            for cell in found:
                cell.variant = ""
        cells.extend(found)
    for cell in cells:
        if cell.n_avalanches == 0:
            cell.status = "empty: no complete runs in this cell"
    csv_path, json_path = write_exponents(cells, cfg.store, sel.value, definition.file_suffix())
    say(f"exponents table: {csv_path}")
    do_track = cfg.tracking.enabled if track is None else track
    ids: dict[str, str] = {}
    error = None
    if do_track:
        try:
            ids = _track(cfg, cells, csv_path, json_path)
        except Exception as exc:  # tracking must not lose the files already written
            error = f"{type(exc).__name__}: {exc}"
            say(f"tracking failed ({error.splitlines()[0][:300]}); the table is written")
    return AggregateReport(
        cells=cells,
        csv_path=csv_path,
        json_path=json_path,
        n_runs=n_runs,
        tracked=bool(do_track and error is None),
        child_runs=ids,
        tracking_error=error,
    )
