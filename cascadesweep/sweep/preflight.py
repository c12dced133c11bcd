"""The pre-flight of ``validate`` and ``submit``: bad settings fail before anything runs.

A sweep that cannot run should fail at once, with every reason, not after its
first runs. :func:`check_submit_ready` is the one pre-flight of a submission
(``cascadesweep validate`` runs the same): it checks, leaving nothing behind,

* where the results go (:func:`check_store`): a local store's folder can be
  created or written; a URL store's protocol is usable here and one probe
  object is written and removed (the endpoint, the bucket, the credentials);
* where they are tracked (:func:`check_tracking`): the SQLite file's or the
  tracking folder's place can be written; a database tracking URI
  (``postgresql://...``) accepts its credentials;
* where they run (:func:`check_cluster`): at most one local worker per CPU
  (unless forced); a scheduler address answers; for SLURM, ``sinfo`` and
  ``sbatch`` exist, the partition exists, and ``sbatch --test-only`` (which
  submits nothing) accepts the very job script dask-jobqueue would submit; for
  PBS, ``qsub``/``qstat`` exist and the queue is known,

and raises one :class:`PreflightError` listing every problem with its field
path. The CLI turns it into exit code 2.

A tracking server or database that does not answer at all is an outage, not
bad input: the sweep runs without tracking (see
:mod:`cascadesweep.sweep.tracking`) and ``cascadesweep track`` catches up
later. One that answers and refuses the credentials is bad input.
"""

from __future__ import annotations

import shutil
import socket
import subprocess
import tempfile
from pathlib import Path
from urllib.parse import urlsplit

from cascadesweep.credentials import redact
from cascadesweep.errors import InputError
from cascadesweep.locations import is_url
from cascadesweep.preflight import check_output_file, check_output_location
from cascadesweep.sweep.cluster import check_local_workers, check_scheduler, job_kwargs
from cascadesweep.sweep.config import SweepConfig
from cascadesweep.sweep.settings import ClusterKind, ClusterSettings

__all__ = [
    "PreflightError",
    "check_cluster",
    "check_store",
    "check_submit_ready",
    "check_tracking",
    "check_tracking_database",
]

#: URI schemes of SQLAlchemy databases MLflow can track to directly.
DATABASE_SCHEMES = ("postgresql", "postgres", "mysql", "mssql")


class PreflightError(InputError):
    """The sweep cannot be submitted as configured; the message lists every problem."""


def check_submit_ready(cfg: SweepConfig, *, force: bool = False) -> None:
    """Everything a submission needs that a sweep file's schema cannot check, at once.

    Parameters
    ----------
    cfg
        The sweep, with its command-line overrides.
    force
        Accept more local workers than CPUs.

    Raises
    ------
    PreflightError
        Listing every problem found, each naming its field and value; nothing
        has been written or submitted.
    """
    problems = [*check_store(cfg), *check_tracking(cfg), *check_cluster(cfg, force=force)]
    if problems:
        n = len(problems)
        raise PreflightError(
            f"sweep {cfg.name!r} cannot be submitted ({n} problem{'s' * (n > 1)}; nothing "
            "was submitted):\n  " + "\n  ".join(problems)
        )


def check_tracking(cfg: SweepConfig) -> list[str]:
    """The tracking file's place can be written; a tracking database accepts its credentials."""
    if not cfg.tracking.enabled:
        return []
    uri = cfg.tracking_uri
    local = _tracking_path(uri)
    try:
        if local is not None and local[1]:
            check_output_file(local[0], "tracking.uri")
        elif local is not None:
            check_output_location(local[0], "tracking.uri", exists_ok=True)
    except InputError as exc:
        return [str(exc)]
    return check_tracking_database(uri)


def _tracking_path(uri: str) -> tuple[str, bool] | None:
    """(local path, is a file) of a tracking URI stored on this machine, else None."""
    if uri.startswith("sqlite:///"):
        return uri[len("sqlite:///") :], True
    if uri.startswith("file:"):
        return urlsplit(uri).path, False
    if uri.startswith(("/", "./", "../", "~")):
        return uri, False
    return None


def check_cluster(cfg: SweepConfig, *, force: bool = False, timeout: float = 30.0) -> list[str]:
    """Problems that would keep the sweep's cluster from running, found before any submission.

    * ``local``: at most one worker per usable CPU, unless ``force``;
    * ``address``: the scheduler must accept a TCP connection;
    * ``slurm``: ``sinfo`` and ``sbatch`` on ``PATH``, the controller answers,
      ``jobqueue.queue`` names an existing partition, and ``sbatch --test-only``
      (which submits nothing) accepts the worker job script dask-jobqueue would
      submit (account, memory, walltime, extra directives);
    * ``pbs``: ``qsub`` and ``qstat`` on ``PATH`` and ``jobqueue.queue`` known to ``qstat -Q``.

    Returns
    -------
    list of str
        One line per problem, each starting with its field path; empty when
        the cluster can be used.
    """
    settings = cfg.cluster
    try:
        if settings.kind is ClusterKind.LOCAL:
            check_local_workers(settings, force=force)
        elif settings.kind is ClusterKind.ADDRESS:
            assert settings.address is not None
            check_scheduler(settings.address)
    except InputError as exc:
        return [str(exc)]
    if settings.kind is ClusterKind.SLURM:
        return _check_slurm(settings, timeout)
    if settings.kind is ClusterKind.PBS:
        return _check_pbs(settings, timeout)
    return []


def check_store(cfg: SweepConfig) -> list[str]:
    """The store can be written.

    A local store: its folder can be created or written (one empty folder
    created and removed in the nearest existing ancestor). A URL store: its
    protocol is usable here, then one empty probe object is written and removed
    under its root, which proves the endpoint, the bucket and the credentials.
    """
    from cascadesweep.storage.store import RunStore

    try:
        check_output_location(cfg.store, "store", exists_ok=True)
    except InputError as exc:
        return [str(exc)]
    if not is_url(cfg.store):
        return []
    try:
        RunStore(cfg.store, cfg.store_options).probe_write()
    except FileNotFoundError as exc:
        reason = f"not found ({_first_line(exc)}): does the bucket exist?"
    except PermissionError as exc:
        reason = f"access denied ({_first_line(exc)}): check the credentials"
    except Exception as exc:  # endpoint unreachable, unknown protocol, bad options, ...
        reason = f"{type(exc).__name__}: {_first_line(exc)}"
    else:
        return []
    hint = ""
    if cfg.store.startswith("s3://"):
        hint = (
            " (S3 settings: AWS_ACCESS_KEY_ID, AWS_SECRET_ACCESS_KEY, AWS_ENDPOINT_URL "
            "or store_options.endpoint_url)"
        )
    return [f"store: cannot write {cfg.store}: {reason}{hint}"]


def check_tracking_database(uri: str, timeout: float = 10.0) -> list[str]:
    """A database tracking URI (``postgresql://...``) accepts its credentials.

    Returns no problem when the database does not answer at all (an outage,
    handled by the tracker) or the URI is not a database URI.
    """
    parts = urlsplit(uri)
    scheme = parts.scheme.split("+", 1)[0]
    if scheme not in DATABASE_SCHEMES:
        return []
    default_port = {"postgresql": 5432, "postgres": 5432, "mysql": 3306, "mssql": 1433}[scheme]
    host, port = parts.hostname, parts.port or default_port
    if host:
        try:
            with socket.create_connection((host, port), timeout=timeout):
                pass
        except OSError:
            return []  # not answering: an outage, tracking is disabled for the session
    import sqlalchemy

    connect_args = {"connect_timeout": int(timeout)} if scheme.startswith("postgres") else {}
    try:
        engine = sqlalchemy.create_engine(uri, connect_args=connect_args)
    except Exception as exc:  # unknown dialect, driver not installed
        return [f"tracking.uri: {redact(uri)}: {type(exc).__name__}: {_first_line(exc)}"]
    try:
        with engine.connect():
            pass
    except Exception as exc:
        orig = getattr(exc, "orig", None) or exc
        return [f"tracking.uri: {redact(uri)} refuses the connection: {_first_line(orig)}"]
    finally:
        engine.dispose()
    return []


def _first_line(exc: BaseException) -> str:
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    # psycopg2: 'connection to server at "127.0.0.1", port 5432 failed: FATAL:  password ...'
    return (lines[0] if lines else type(exc).__name__)[:300]


def _run(cmd: list[str], timeout: float) -> tuple[int, str]:
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return 124, f"{cmd[0]} did not answer within {timeout:.0f} s"
    except OSError as exc:
        return 127, f"{cmd[0]}: {exc.strerror or exc}"
    return proc.returncode, (proc.stdout + proc.stderr).strip()


def _missing_commands(names: tuple[str, ...], kind: str) -> list[str]:
    missing = [n for n in names if shutil.which(n) is None]
    if not missing:
        return []
    return [
        f"cluster.kind: {kind} needs {', '.join(missing)} on PATH (run submit on a login "
        "node of the cluster)"
    ]


def _check_slurm(settings: ClusterSettings, timeout: float) -> list[str]:
    problems = _missing_commands(("sinfo", "sbatch"), "slurm")
    if problems:
        return problems
    rc, out = _run(["sinfo", "--noheader", "--format=%R"], timeout)
    if rc != 0:
        return [f"cluster.kind: the SLURM controller does not answer (sinfo: {out})"]
    partitions = sorted({line.strip() for line in out.splitlines() if line.strip()})
    queue = settings.jobqueue.queue
    if queue is not None and queue not in partitions:
        return [
            f"cluster.jobqueue.queue: partition {queue!r} does not exist on this SLURM "
            f"cluster (partitions: {', '.join(partitions) or 'none'})"
        ]
    try:
        script = _worker_job_script(settings)
    except ImportError:
        return [
            "cluster.kind: slurm needs dask-jobqueue on this machine: "
            "pip install 'cascadesweep[slurm]'"
        ]
    except Exception as exc:  # dask-jobqueue rejects the settings themselves
        return [f"cluster.jobqueue: {type(exc).__name__}: {exc}"]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "cascadesweep-preflight.sh"
        path.write_text(script)
        rc, out = _run(["sbatch", "--test-only", str(path)], timeout)
    if rc != 0:
        lines = [line for line in out.splitlines() if line.strip()]
        reason = lines[-1] if lines else f"exit {rc}"
        return [f"cluster.jobqueue: SLURM refuses the worker job ({reason})"]
    return []


def _worker_job_script(settings: ClusterSettings) -> str:
    """The job script dask-jobqueue would submit for one worker job (nothing is started)."""
    from dask_jobqueue.pbs import PBSJob
    from dask_jobqueue.slurm import SLURMJob

    job_cls = SLURMJob if settings.kind is ClusterKind.SLURM else PBSJob
    job = job_cls(
        scheduler="tcp://127.0.0.1:8786", name="cascadesweep-preflight", **job_kwargs(settings)
    )
    return str(job.job_script())


def _check_pbs(settings: ClusterSettings, timeout: float) -> list[str]:
    problems = _missing_commands(("qsub", "qstat"), "pbs")
    if problems:
        return problems
    queue = settings.jobqueue.queue
    if queue is not None:
        rc, out = _run(["qstat", "-Q", queue], timeout)
        if rc != 0:
            return [f"cluster.jobqueue.queue: PBS does not know the queue {queue!r} ({out})"]
    return []
