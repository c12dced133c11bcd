"""MLflow, the general helpers: a bounded client, batches, child runs found by their tags.

The one module through which the sweep service (:mod:`cascadesweep.sweep.tracking`, the
sweep's records) and the jobs (``aggregate``, ``tracks``) reach MLflow; it knows no
sweep file. A client for an HTTP server has its requests bounded first
(:mod:`cascadesweep.tracking.outage`); a SQLite file is created and migrated once,
atomically (:func:`create_sqlite_once`). Runs are found by tags, never by name:
:func:`find_run`, :func:`child_runs` and :func:`upsert_child_run` (get or create the
child run ``(role, key)`` of a parent). Params and tags are logged with credentials
redacted (:func:`log_batch`, :func:`log_text_artifact`).

Tags (constants below) that records rely on: :data:`TAG_SWEEP` (the sweep's name),
:data:`TAG_ROLE`, :data:`TAG_KEY` (the key a child run is upserted by, for any role),
:data:`TAG_STORE` (the store URL), :data:`TAG_RUN_KEY` (for records about one stored
run), :data:`TAG_NOTE` (a run's description in the MLflow UI).
"""

from __future__ import annotations

import os
import tempfile
import time
import urllib.error
import urllib.request
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeAlias

from cascadesweep.credentials import http_auth, redact, split_userinfo
from cascadesweep.errors import TrackingUnavailable
from cascadesweep.tracking.outage import bound_http_requests

if TYPE_CHECKING:
    from mlflow import MlflowClient
    from mlflow.entities import Run

__all__ = [
    "PARENT_TAG",
    "RUN_NAME_TAG",
    "TAG_GIT_COMMIT",
    "TAG_KEY",
    "TAG_NOTE",
    "TAG_ROLE",
    "TAG_RUN_KEY",
    "TAG_STORE",
    "TAG_SWEEP",
    "TAG_VERSION",
    "TrackingClient",
    "check_tracking",
    "child_runs",
    "create_sqlite_once",
    "find_run",
    "is_http",
    "log_batch",
    "log_text_artifact",
    "provenance_tags",
    "tracking_client",
    "upsert_child_run",
]

#: the client every helper here takes, an :class:`mlflow.MlflowClient`
#: (:func:`tracking_client`); its name for the modules that may not import ``mlflow``
TrackingClient: TypeAlias = "MlflowClient"

TAG_SWEEP = "cascadesweep.sweep"
TAG_ROLE = "cascadesweep.role"
TAG_KEY = "cascadesweep.key"
TAG_STORE = "cascadesweep.store"
TAG_RUN_KEY = "cascadesweep.run_key"
TAG_VERSION = "cascadesweep.version"
TAG_GIT_COMMIT = "mlflow.source.git.commit"
TAG_NOTE = "mlflow.note.content"  # the run's description in the MLflow UI (Markdown)
PARENT_TAG = "mlflow.parentRunId"
RUN_NAME_TAG = "mlflow.runName"


def is_http(uri: str) -> bool:
    """Whether a tracking URI is an HTTP(S) server."""
    return uri.startswith(("http://", "https://"))


def check_tracking(uri: str, timeout: float = 3.0) -> None:
    """Raise :class:`TrackingUnavailable` unless ``uri`` answers quickly.

    HTTP servers must answer ``/health``; SQLite files must have a writable
    directory. Other schemes (databricks, ...) are not probed.
    """
    if is_http(uri):
        bare, headers = http_auth(uri)  # user:password@ is basic auth, not part of the host
        request = urllib.request.Request(bare.rstrip("/") + "/health", headers=headers)
        try:
            with urllib.request.urlopen(request, timeout=timeout) as resp:
                if resp.status != 200:
                    raise TrackingUnavailable(f"{redact(uri)} answered HTTP {resp.status}")
        except (urllib.error.URLError, OSError, ValueError) as exc:
            raise TrackingUnavailable(
                f"tracking server {redact(uri)} is unreachable: {redact(str(exc))}"
            ) from None
    elif uri.startswith("sqlite:///"):
        path = Path(uri[len("sqlite:///") :])
        parent = path.parent
        if not (parent.is_dir() and os.access(parent, os.W_OK)) and parent.exists():
            raise TrackingUnavailable(f"cannot write the tracking file {path}")


def tracking_client(uri: str) -> TrackingClient:
    """An ``mlflow.MlflowClient`` for ``uri`` (creating a SQLite file's directory).

    For an HTTP server the request timeout and retries are bounded first
    (:func:`bound_http_requests`).
    """
    import logging

    from mlflow import MlflowClient

    # MLflow's INFO lines ("Creating initial MLflow database tables...") break progress bars
    for name in ("mlflow.store.db.utils", "mlflow.store.db", "alembic"):
        logging.getLogger(name).setLevel(logging.WARNING)
    if is_http(uri):
        bound_http_requests()
        if split_userinfo(uri)[1] is not None:
            # MLflow prints "View run ... at: <tracking URI>/#/..." to stdout, password included
            os.environ["MLFLOW_SUPPRESS_PRINTING_URL_TO_STDOUT"] = "true"
    if uri.startswith("sqlite:///"):
        create_sqlite_once(Path(uri[len("sqlite:///") :]))
    return MlflowClient(tracking_uri=uri)


def create_sqlite_once(db: Path) -> None:
    """Create and migrate a fresh SQLite tracking database once, atomically, under a file lock.

    MLflow creates its tables and then runs its migrations in separate
    transactions when it first opens an empty file: two clients starting at
    once (two ``submit``), or a disk that fills up in between, left a
    half-migrated database. Here the database is built in a temporary file
    beside it while ``<db>.lock`` is held and renamed into place when
    complete; a second client waits for the lock and finds it ready, a failed
    build leaves no database behind (the next client builds it again).
    """
    import fcntl

    if db.is_file() and db.stat().st_size > 0:
        return
    db.parent.mkdir(parents=True, exist_ok=True)
    with open(db.with_name(db.name + ".lock"), "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
        if db.is_file() and db.stat().st_size > 0:
            return  # another client built it while this one waited
        from mlflow.store.tracking.sqlalchemy_store import SqlAlchemyStore

        # a new name each time: MLflow caches an engine per URI, a failed one included
        tmp = db.with_name(f".{db.name}.{os.getpid()}-{time.time_ns()}.building")
        try:
            store = SqlAlchemyStore(f"sqlite:///{tmp}", (db.parent / "mlartifacts").as_uri())
            store.engine.dispose()
            os.replace(tmp, db)
        finally:
            for leftover in (tmp, tmp.with_name(tmp.name + "-journal")):
                leftover.unlink(missing_ok=True)


def provenance_tags() -> dict[str, str]:
    """Package version and, in a git checkout, the commit of the code (``-dirty`` if modified)."""
    from cascadesweep import __version__
    from cascadesweep.provenance import source_commit

    tags = {TAG_VERSION: __version__}
    commit = source_commit()
    if commit is not None:
        tags[TAG_GIT_COMMIT] = commit
    return tags


def find_run(client: TrackingClient, experiment_id: str, tags: Mapping[str, str]) -> Run | None:
    flt = " and ".join(f"tags.`{k}` = '{v}'" for k, v in tags.items())
    runs = client.search_runs(
        [experiment_id], filter_string=flt, max_results=2, order_by=["attributes.start_time ASC"]
    )
    return runs[0] if runs else None


def log_batch(
    client: TrackingClient,
    run_id: str,
    params: Mapping[str, Any] | None = None,
    metrics: Mapping[str, float] | None = None,
    tags: Mapping[str, str] | None = None,
    step: int = 0,
    synchronous: bool = True,
) -> Any:
    """Log params (as strings), metrics (at ``step``, timestamped now) and tags in one call.

    With ``synchronous=False`` MLflow queues the batch on its own logging
    thread and this returns its ``RunOperations`` (``.wait()`` for it).
    """
    from mlflow.entities import Metric, Param, RunTag

    now = int(time.time() * 1000)
    return client.log_batch(
        run_id,
        metrics=[Metric(k, float(v), now, step) for k, v in (metrics or {}).items()],
        params=[Param(k, redact(str(v))) for k, v in (params or {}).items()],
        tags=[RunTag(k, redact(str(v))) for k, v in (tags or {}).items()],
        synchronous=synchronous,
    )


_SEARCH: Any = object()


def child_runs(
    client: TrackingClient, experiment_id: str, parent_run_id: str, role: str
) -> dict[str, Run]:
    """Key (tag ``cascadesweep.key``) -> run of every child of ``parent_run_id`` with ``role``."""
    flt = f"tags.`{PARENT_TAG}` = '{parent_run_id}' and tags.`{TAG_ROLE}` = '{role}'"
    out: dict[str, Run] = {}
    token = None
    while True:
        page = client.search_runs(
            [experiment_id],
            filter_string=flt,
            max_results=1000,
            page_token=token,
            order_by=["attributes.start_time ASC"],
        )
        for run in page:
            out.setdefault(run.data.tags.get(TAG_KEY, ""), run)
        token = page.token
        if not token:
            return out


def upsert_child_run(
    client: TrackingClient,
    experiment_id: str,
    parent_run_id: str,
    *,
    role: str,
    key: str,
    params: Mapping[str, Any] | None = None,
    metrics: Mapping[str, float] | None = None,
    tags: Mapping[str, str] | None = None,
    step: int = 0,
    run_name: str | None = None,
    existing: Any = _SEARCH,
    status: str | None = None,
    pending: list[Any] | None = None,
) -> str:
    """Get or create the child run (``role``, ``key``) of a parent run and log to it.

    The child is found by its tags ``mlflow.parentRunId``, ``cascadesweep.role``
    and ``cascadesweep.key``. Params are logged when the run is created (MLflow
    params are immutable); metrics are logged at ``step`` only when they
    differ from the latest values; tags are (over)written every time.

    ``existing`` may pass the child run found beforehand (from
    :func:`child_runs`), or ``None`` to create it; by default it is searched for.
    ``status`` (``RUNNING``, ``FINISHED``, ...) is set when given and different.
    With a ``pending`` list the batch is logged asynchronously (MLflow's own
    logging thread) and its ``RunOperations`` appended there to wait on.

    Returns
    -------
    str
        The child run id.
    """
    ident = {PARENT_TAG: parent_run_id, TAG_ROLE: role, TAG_KEY: key}
    found = find_run(client, experiment_id, ident) if existing is _SEARCH else existing
    if run_name and found is not None and found.info.run_name != run_name:
        tags = {**(tags or {}), RUN_NAME_TAG: run_name}  # a run named by an older version
    if found is None:
        # every tag at creation: a run cut off by an outage right after it was created
        # still says which cell it is (and `sync` finds and completes it)
        born = {**{k: redact(str(v)) for k, v in (tags or {}).items()}, **ident}
        run = client.create_run(experiment_id, run_name=run_name or key, tags=born)
        run_id = str(run.info.run_id)
        latest: dict[str, float] = {}
        new_params = params
    else:
        run_id = str(found.info.run_id)
        latest = dict(found.data.metrics)
        # params are immutable: log only those an interrupted creation did not get to
        have = dict(found.data.params)
        new_params = {k: v for k, v in (params or {}).items() if k not in have} or None
    changed = {k: float(v) for k, v in (metrics or {}).items() if latest.get(k) != float(v)}
    operation = log_batch(
        client,
        run_id,
        params=new_params,
        metrics=changed,
        tags=tags,
        step=step,
        synchronous=pending is None,
    )
    if pending is not None and operation is not None:
        pending.append(operation)
    current = "RUNNING" if found is None else found.info.status
    if status is not None and status != current:
        if status == "RUNNING":
            client.update_run(run_id, status="RUNNING")
        else:
            client.set_terminated(run_id, status=status)
    return run_id


def log_text_artifact(
    client: TrackingClient, run_id: str, name: str, text: str, path: str = ""
) -> None:
    """Write ``text``, credentials redacted, as the artifact ``path/name`` of a run."""
    with tempfile.TemporaryDirectory() as tmp:
        file = Path(tmp) / name
        file.write_text(redact(text))
        client.log_artifact(run_id, str(file), artifact_path=path or None)
