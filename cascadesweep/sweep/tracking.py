"""What a sweep records in MLflow: the one writer, on the client side.

Workers never touch MLflow; the submitting client (and the aggregation job)
write through the functions here. The store is the source of truth: every
MLflow record can be rebuilt from it (:meth:`SweepTracker.sync`, the
``cascadesweep sync`` command), and a tracking failure never stops a sweep.

Layout in MLflow
----------------
* one **experiment** per sweep, named after the sweep (``cfg.name``);
* one **parent run** per sweep, tags ``cascadesweep.sweep=<name>`` and
  ``cascadesweep.role=sweep``; the sweep file is its artifact
  ``config/<file name>``, the resolved config ``config/resolved.json`` (and the ``--set``
  overrides, ``config/overrides.txt``);
* one **child run** per sweep cell (L, eta, threshold rule), tags
  ``mlflow.parentRunId``, ``cascadesweep.role=cell`` and
  ``cascadesweep.cell=L=8,eta=0.1,rule=c2.5``; params L, eta, rule,
  threshold_rad, variant; metrics runs_done, runs_planned, avalanches,
  dropped, kernel_seconds, particle_updates_per_second (logged with
  ``step = runs_done`` and only when they change); artifact ``runs.json``
  with the run keys of the cell.

Tags that other jobs may rely on: those of :mod:`cascadesweep.tracking.client`
(:data:`~cascadesweep.tracking.client.TAG_SWEEP`, ``TAG_ROLE``, ``TAG_KEY``,
``TAG_STORE``, ``TAG_RUN_KEY``) and, here, :data:`TAG_CELL` and
:data:`TAG_CONFIG_DIGEST`.

Reusable pieces (for ``cascadesweep aggregate``), with the general helpers of
:mod:`cascadesweep.tracking.client` (``tr``)::

    client = tr.tracking_client(cfg.tracking_uri)
    exp_id = ensure_experiment(client, cfg)
    parent = get_sweep_run_id(client, cfg)                 # get or create, by tag
    child = tr.upsert_child_run(client, exp_id, parent, role="aggregate",
                                key="eta=0.1,rule=c2.5", params={...}, metrics={...})

Default tracking is a SQLite file (``cfg.tracking_uri``, see
:mod:`cascadesweep.sweep.config`) with artifacts in ``mlartifacts/`` beside it.

Outages
-------
MLflow's HTTP client retries a failed request for minutes by default. The
submitting client bounds every request instead (:mod:`cascadesweep.tracking.outage`:
``HTTP_LIMITS``, set in its own environment unless the user set them there): a
dead or mute server costs at most ``request_give_up_seconds()`` once, after
which tracking is off for the session and ``cascadesweep sync`` catches up.

The parent run records which client holds it (tag :data:`TAG_CLIENT`, host,
PID and process start time) and a heartbeat (:data:`TAG_HEARTBEAT`, every
``HEARTBEAT_S`` seconds). A parent left ``RUNNING`` by a client that is gone
(its PID no longer runs on this host, or no heartbeat for ``STALE_AFTER_S``
seconds from another host) is marked ``KILLED`` with the store's true counts
by the next ``submit`` or ``track``.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cascadesweep.credentials import redact
from cascadesweep.errors import TrackingUnavailable
from cascadesweep.sweep.config import SweepConfig
from cascadesweep.sweep.plan import CellStatus, RunSpec, short_run_name, summarize_cells
from cascadesweep.tracking.client import (
    TAG_ROLE,
    TAG_STORE,
    TAG_SWEEP,
    check_tracking,
    child_runs,
    find_run,
    log_batch,
    log_text_artifact,
    provenance_tags,
    tracking_client,
    upsert_child_run,
)
from cascadesweep.tracking.outage import client_identity, client_is_gone

if TYPE_CHECKING:
    from cascadesweep.tracking.client import TrackingClient

TAG_CELL = "cascadesweep.cell"
TAG_CONFIG_DIGEST = "cascadesweep.config_sha256"
TAG_CLIENT = "cascadesweep.client"
TAG_HEARTBEAT = "cascadesweep.heartbeat"
TAG_STALE = "cascadesweep.stale_client"
ROLE_SWEEP = "sweep"
ROLE_CELL = "cell"
#: the experiment's saved runs-table view (``mlflow.sharedViewState.<VIEW_KEY>``), see
#: :func:`cascadesweep.sweep.ui.runs_url`
VIEW_KEY = "cascadesweep-runs"
_EXPONENT_COLUMNS = tuple(
    f"{x}{e}" for x in ("D", "tau_s", "z", "tau_t", "m") for e in ("", "_err", "_sys")
)
VIEW_COLUMNS = (
    ("params", ("variant", "L_values", "selection", "merge_gap", "min_active", "size_q_range")),
    ("metrics", (*_EXPONENT_COLUMNS, "runs_done", "avalanches")),
)


Echo = Callable[[str], None]


def artifact_root(cfg: SweepConfig) -> str | None:
    """Artifact location for a new experiment: local dir for SQLite, server default otherwise."""
    if cfg.tracking_uri.startswith("sqlite:///"):
        db = Path(cfg.tracking_uri[len("sqlite:///") :])
        return (db.parent / "mlartifacts" / cfg.name).as_uri()
    return None


def runs_view_state() -> str:
    """The saved view of the runs table (JSON): every run flat, aggregates first, science columns.

    Sorting by a metric (not by date) makes the MLflow UI list child runs as
    rows of their own instead of folding them under the sweep's run.
    """
    cols = [f"{kind}.`{name}`" for kind, names in VIEW_COLUMNS for name in names]
    order = ["attributes.`Run Name`", *cols]
    view = {"orderByKey": "metrics.`tau_s`", "orderByAsc": False, "selectedColumns": cols}
    return json.dumps({**view, "columnOrder": order})


def ensure_experiment(client: TrackingClient, cfg: SweepConfig) -> str:
    """Id of the sweep's experiment (named ``cfg.name``), created if missing, with its view."""
    exp = client.get_experiment_by_name(cfg.name)
    if exp is not None:
        if exp.lifecycle_stage == "deleted":
            client.restore_experiment(exp.experiment_id)
        exp_id = str(exp.experiment_id)
        if exp.tags.get(f"mlflow.sharedViewState.{VIEW_KEY}") != runs_view_state():
            client.set_experiment_tag(
                exp_id, f"mlflow.sharedViewState.{VIEW_KEY}", runs_view_state()
            )
        return exp_id
    tags = {TAG_SWEEP: cfg.name, f"mlflow.sharedViewState.{VIEW_KEY}": runs_view_state()}
    try:
        return str(
            client.create_experiment(cfg.name, artifact_location=artifact_root(cfg), tags=tags)
        )
    except Exception:
        exp = client.get_experiment_by_name(cfg.name)  # created concurrently
        if exp is None:
            raise
        return str(exp.experiment_id)


def find_experiment(cfg: SweepConfig) -> tuple[str | None, str | None]:
    """``(experiment id, saved view key)`` of a sweep in its tracking store, without creating it.

    ``(None, None)`` when the experiment does not exist (nothing tracked yet) or
    the store cannot be read.
    """
    if cfg.tracking_uri.startswith("sqlite:///") and not Path(cfg.tracking_uri[10:]).is_file():
        return None, None
    try:
        exp = tracking_client(cfg.tracking_uri).get_experiment_by_name(cfg.name)
    except Exception:
        return None, None
    if exp is None or exp.lifecycle_stage == "deleted":
        return None, None
    view = VIEW_KEY if f"mlflow.sharedViewState.{VIEW_KEY}" in exp.tags else None
    return str(exp.experiment_id), view


def get_sweep_run_id(
    client: TrackingClient,
    cfg: SweepConfig,
    create: bool = True,
    tags: Mapping[str, str] | None = None,
) -> str | None:
    """The parent run id of a sweep (tags ``cascadesweep.sweep``, ``cascadesweep.role=sweep``).

    Creates the run (with the sweep file as an artifact and ``tags``) when
    missing and ``create`` is true; otherwise returns ``None``.
    """
    exp_id = ensure_experiment(client, cfg)
    found = find_run(client, exp_id, {TAG_SWEEP: cfg.name, TAG_ROLE: ROLE_SWEEP})
    if found is not None:
        return str(found.info.run_id)
    if not create:
        return None
    run = client.create_run(
        exp_id,
        run_name=f"sweep {cfg.name}",
        tags={
            **(tags or {}),
            **provenance_tags(),
            TAG_SWEEP: cfg.name,
            TAG_ROLE: ROLE_SWEEP,
            TAG_STORE: redact(cfg.store),
        },
    )
    run_id = str(run.info.run_id)
    g, m = cfg.grid, cfg.model
    params = {
        "L": json.dumps(g.L),
        "eta": json.dumps(g.eta),
        "thresholds": json.dumps([r.label for r in g.thresholds]),
        "seeds": json.dumps(g.seeds),
        "target_avalanches": str(g.target_avalanches),
        "variant": ",".join(v.value for v in cfg.variants),
        "position_update": m.position_update.value,
        "perturbations_per_run": str(m.perturbations),
        "perturb_every": str(m.perturb_every),
        "warmup": str(m.warmup),
    }
    log_batch(client, run_id, params=params)
    return run_id


class SweepTracker:
    """The submitting client's MLflow writer for one sweep; never raises.

    Every call is guarded: the first failure (server down, database locked,
    ...) disables tracking for the rest of the session and prints a note;
    the results stay in the store and ``cascadesweep sync FILE`` (or the next
    submit) catches MLflow up.

    Parameters
    ----------
    cfg
        The sweep.
    echo
        Where notes go (``print`` to stderr by default).
    """

    def __init__(self, cfg: SweepConfig, echo: Echo | None = None, enabled: bool | None = None):
        self.cfg = cfg
        self.echo = echo or _stderr
        self.enabled = cfg.tracking.enabled if enabled is None else enabled
        self.error: str | None = None
        self.client: TrackingClient | None = None
        self.experiment_id: str | None = None
        self.parent_run_id: str | None = None
        self._cell_runs: dict[str, str] = {}
        self.identity = client_identity()
        #: set by :meth:`start`: another live client holds the parent run
        self.held_by: str | None = None
        self._failed = False

    def _fail(self, exc: BaseException) -> None:
        self.error = redact(f"{type(exc).__name__}: {exc}")
        self.enabled = False
        self._failed = True
        self.echo(
            f"tracking disabled for this session ({self.error.splitlines()[0][:300]}); "
            f"every result is in the store: run `cascadesweep sync` once MLflow is back"
        )

    @property
    def active(self) -> bool:
        return self.enabled and self.parent_run_id is not None

    def start(self, counts: Mapping[str, float] | None = None, hold: bool = True) -> bool:
        """Probe the tracking URI, open the experiment and the parent run.

        A parent run left ``RUNNING`` by a client that is gone is first marked
        ``KILLED`` with ``counts`` (the store's true totals: runs_done,
        runs_planned, avalanches). With ``hold`` (a submission) the parent is
        then set ``RUNNING`` and tagged with this client; without it (``track``)
        its status is left to :meth:`finish`. A parent held by another live
        client is left alone (:attr:`held_by` names that client).
        """
        if not self.enabled:
            return False
        try:
            check_tracking(self.cfg.tracking_uri)
            self.client = tracking_client(self.cfg.tracking_uri)
            self.experiment_id = ensure_experiment(self.client, self.cfg)
            parent = get_sweep_run_id(
                self.client, self.cfg, tags=self._heartbeat_tags() if hold else None
            )
            assert parent is not None
            self.parent_run_id = parent
            run = self.client.get_run(parent)
            holder = run.data.tags.get(TAG_CLIENT)
            if run.info.status == "RUNNING" and holder and holder != self.identity:
                if client_is_gone(holder, run.data.tags.get(TAG_HEARTBEAT)):
                    self._mark_stale(holder, counts or {})
                    run = self.client.get_run(parent)
                else:
                    self.held_by = holder
            if hold and self.held_by is None:
                if run.info.status != "RUNNING":
                    self.client.update_run(parent, status="RUNNING")
                log_batch(self.client, parent, tags={**self._heartbeat_tags(), **provenance_tags()})
            if run.data.tags.get(TAG_CONFIG_DIGEST) != self.cfg.digest:
                self._log_config()
        except Exception as exc:
            self._fail(exc)
            return False
        return True

    def _heartbeat_tags(self) -> dict[str, str]:
        return {TAG_CLIENT: self.identity, TAG_HEARTBEAT: f"{time.time():.0f}"}

    def _mark_stale(self, holder: str, counts: Mapping[str, float]) -> None:
        assert self.client is not None and self.parent_run_id is not None
        host, _, rest = holder.partition("|")
        pid = rest.partition("|")[0]
        note = (
            f"client pid {pid} on {host} stopped without ending the run; marked KILLED "
            f"at {time.strftime('%Y-%m-%dT%H:%M:%S%z')}"
        )
        done = int(counts.get("runs_done", 0))
        log_batch(
            self.client,
            self.parent_run_id,
            metrics=dict(counts),
            tags={TAG_STALE: note},
            step=done,
        )
        self.client.set_terminated(self.parent_run_id, status="KILLED")
        planned = counts.get("runs_planned")
        stored = f"{done}/{int(planned)}" if planned is not None else str(done)
        self.echo(f"MLflow: the sweep's parent run was left RUNNING by a {note} ({stored} runs)")

    def heartbeat(self) -> None:
        """Record that this client still holds the parent run."""
        if not self.active or self.held_by is not None:
            return
        assert self.client is not None and self.parent_run_id is not None
        try:
            log_batch(self.client, self.parent_run_id, tags=self._heartbeat_tags())
        except Exception as exc:
            self._fail(exc)

    def _log_config(self) -> None:
        assert self.client is not None and self.parent_run_id is not None
        name = self.cfg.source_path.name if self.cfg.source_path else f"{self.cfg.name}.yaml"
        text = self.cfg.source_text or json.dumps(self.cfg.model_dump(mode="json"), indent=2)
        log_text_artifact(self.client, self.parent_run_id, name, text, "config")
        resolved = json.dumps(self.cfg.model_dump(mode="json"), indent=2)
        log_text_artifact(self.client, self.parent_run_id, "resolved.json", resolved, "config")
        overrides = overrides_text(self.cfg)  # always: a submit without --set replaces the last
        log_text_artifact(self.client, self.parent_run_id, "overrides.txt", overrides, "config")
        self.client.set_tag(self.parent_run_id, TAG_CONFIG_DIGEST, self.cfg.digest)

    def log_cells(self, cells: Sequence[CellStatus]) -> None:
        """Upsert the child run of each cell with its counts and throughput."""
        if not self.active:
            return
        assert self.client is not None
        assert self.experiment_id is not None and self.parent_run_id is not None
        try:
            known = child_runs(self.client, self.experiment_id, self.parent_run_id, ROLE_CELL)
            for c in cells:
                run_id = upsert_child_run(
                    self.client,
                    self.experiment_id,
                    self.parent_run_id,
                    role=ROLE_CELL,
                    key=c.cell_id,
                    run_name=short_run_name(L=c.L, eta=c.eta, rule=c.rule, variant=c.variant),
                    params={
                        "L": c.L,
                        "eta": c.eta,
                        "rule": c.rule,
                        "threshold_rad": c.threshold,
                        "variant": c.variant or self.cfg.variants[0].value,
                        "position_update": self.cfg.model.position_update.value,
                    },
                    metrics={
                        "runs_done": c.runs_done,
                        "runs_planned": c.runs_planned,
                        "avalanches": c.avalanches,
                        "dropped": c.dropped,
                        "kernel_seconds": c.kernel_seconds,
                        "particle_updates_per_second": c.updates_per_second,
                    },
                    tags={TAG_SWEEP: self.cfg.name, TAG_CELL: c.cell_id},
                    step=c.runs_done,
                    existing=known.get(c.cell_id),
                    status="FINISHED" if c.complete else "RUNNING",
                )
                if self._cell_runs.get(c.cell_id) != ",".join(c.keys_done):
                    log_text_artifact(
                        self.client, run_id, "runs.json", json.dumps(sorted(c.keys_done))
                    )
                    self._cell_runs[c.cell_id] = ",".join(c.keys_done)
        except Exception as exc:
            self._fail(exc)

    def sync(self, specs: Sequence[RunSpec], summaries: Mapping[str, Mapping[str, Any]]) -> None:
        """Bring every cell's child run up to date from the store's summaries."""
        if self.active:
            self.log_cells(summarize_cells(self.cfg, specs, summaries))

    def log_sweep_metrics(self, metrics: Mapping[str, float], step: int = 0) -> None:
        """Metrics of the parent run (totals, wall time, throughput)."""
        if not self.active:
            return
        assert self.client is not None and self.parent_run_id is not None
        try:
            log_batch(self.client, self.parent_run_id, metrics=metrics, step=step)
        except Exception as exc:
            self._fail(exc)

    def finish(self, status: str = "FINISHED") -> None:
        """Mark the parent run FINISHED / KILLED / FAILED.

        After a failure that disabled tracking, one more bounded attempt is
        made when the server answers its health check again, so a passing
        outage does not leave the parent ``RUNNING``. A parent held by another
        live client is left to it.
        """
        if self.parent_run_id is None or self.held_by is not None:
            return
        if not self.active:
            if not self._failed or self.client is None:
                return
            try:
                check_tracking(self.cfg.tracking_uri, timeout=2.0)
            except TrackingUnavailable:
                return
        assert self.client is not None  # it opened the parent run
        try:
            self.client.set_terminated(self.parent_run_id, status=status)
        except Exception as exc:
            if self.active:
                self._fail(exc)


def overrides_text(cfg: SweepConfig) -> str:
    """The ``--set`` overrides of a sweep, one a line, as the ``config/overrides.txt`` artifact.

    Locations (``store``, ``tracking``, ``cluster``, ``store_options``) may carry
    credentials: their values are left to ``resolved.json``.
    """
    name = cfg.source_path.name if cfg.source_path else "the sweep file"
    if not cfg.sets:
        return f"# no --set overrides: {name} as written\n"
    lines = [f"# merged into {name}, in order"]
    for text in cfg.sets:
        key = text.partition("=")[0].strip()
        hidden = key.split(".")[0] in ("store", "tracking", "cluster", "store_options")
        lines.append(f"--set {key}=<see resolved.json>" if hidden else f"--set {text}")
    return "\n".join(lines) + "\n"


def _stderr(msg: str) -> None:
    import sys

    print(msg, file=sys.stderr, flush=True)
