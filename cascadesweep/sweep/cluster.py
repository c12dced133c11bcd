"""Dask clients for sweeps: a local cluster (default), a scheduler address, or SLURM/PBS.

* ``local``: :class:`distributed.LocalCluster` of ``workers`` process workers
  with one thread each, scheduler and dashboard on 127.0.0.1;
* ``address`` (or ``--scheduler tcp://HOST:PORT``): joins a running scheduler
  (docker-compose, a lab server); its reachability is checked first so a bad
  address fails before anything is written or submitted. A ``tls://`` address
  uses the ``cluster.security`` block (CA, client certificate and key) as a
  :class:`distributed.security.Security`;
* ``slurm`` / ``pbs``: a dask-jobqueue cluster from the ``cluster.jobqueue``
  block, one single-threaded worker per job, ``workers`` jobs; a job that
  leaves (``scancel``, walltime, a failed node) is replaced, so the sweep keeps
  its ``workers`` jobs. Dashboards (scheduler and workers) listen on 127.0.0.1.

Every worker must import the same ``cascadesweep`` and reach the store path.
What a submission needs (the scheduler answers, the SLURM partition exists, the
worker job would be accepted, ...) is checked before anything is submitted by
:func:`cascadesweep.sweep.preflight.check_submit_ready`.

Nothing here adds authentication: the Dask scheduler runs whatever a client
that reaches it sends. Local clusters bind scheduler, workers and dashboard
to 127.0.0.1; a shared scheduler belongs on loopback, behind the site's
access control, or on ``tls://`` with certificates.
"""

from __future__ import annotations

import contextlib
import logging
import os
import socket
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from enum import StrEnum
from typing import TYPE_CHECKING, Any
from urllib.parse import urlsplit

from cascadesweep.errors import InputError
from cascadesweep.sweep.config import SweepConfig
from cascadesweep.sweep.settings import ClusterKind, ClusterSettings

if TYPE_CHECKING:
    from distributed import Client

#: Interface every locally started Dask process binds to.
LOOPBACK = "127.0.0.1"


class SchedulerUnreachable(InputError):
    """The scheduler address given does not accept connections."""


def check_scheduler(address: str, timeout: float = 3.0) -> None:
    """Raise :class:`SchedulerUnreachable` unless a TCP connection to ``address`` opens."""
    parts = urlsplit(address)
    try:
        host, port = parts.hostname, parts.port
    except ValueError:
        host = port = None
    if host is None or port is None:
        raise SchedulerUnreachable(
            f"cluster.address: scheduler address {address!r} has no valid host:port"
        )
    try:
        with socket.create_connection((host, port), timeout=timeout):
            pass
    except OSError as exc:
        raise SchedulerUnreachable(
            f"cluster.address: scheduler {address} is unreachable ({exc.strerror or exc}); "
            "start it (dask scheduler / docker-compose up) or fix cluster.address / --scheduler"
        ) from None


def usable_cpus() -> int:
    """CPUs this process may run on (its affinity mask where the OS has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # pragma: no cover - macOS, Windows
        return os.cpu_count() or 1


def check_local_workers(settings: ClusterSettings, force: bool = False) -> None:
    """Refuse more local workers than CPUs (each is a single-threaded process) unless forced."""
    if settings.kind is not ClusterKind.LOCAL or force:
        return
    cpus = usable_cpus()
    if settings.workers > cpus:
        raise InputError(
            f"cluster.workers: {settings.workers} local workers, but this machine has {cpus} "
            "CPUs (one single-threaded worker process per CPU); lower cluster.workers / "
            "--workers, or pass --force to start them anyway"
        )


def job_kwargs(settings: ClusterSettings) -> dict[str, Any]:
    """The dask-jobqueue job arguments of the ``cluster.jobqueue`` block."""
    jq = settings.jobqueue
    kwargs: dict[str, Any] = {
        "cores": jq.cores,
        "processes": jq.cores,  # one single-threaded worker process per core
        "memory": jq.memory,
        "walltime": jq.walltime,
        "job_extra_directives": list(jq.job_extra_directives),
        "job_script_prologue": list(jq.job_script_prologue),
        "python": jq.python or sys.executable,
        # worker dashboards on the node's loopback (the scheduler's dashboard shows them all)
        "worker_extra_args": ["--dashboard-address", "127.0.0.1:0"],
    }
    for name in ("queue", "account", "local_directory", "interface", "log_directory"):
        value = getattr(jq, name)
        if value is not None:
            kwargs[name] = value
    return kwargs


def jobqueue_cluster(settings: ClusterSettings, **overrides: Any) -> Any:
    """A SLURMCluster / PBSCluster built from the ``cluster.jobqueue`` block (not scaled)."""
    kwargs = job_kwargs(settings)
    # the dashboard on loopback, a free port; scheduler options given here add to that
    scheduler_options = {"dashboard_address": "127.0.0.1:0"}
    scheduler_options.update(overrides.pop("scheduler_options", {}))
    kwargs.update(overrides, scheduler_options=scheduler_options)
    if settings.kind not in (ClusterKind.SLURM, ClusterKind.PBS):
        raise InputError(f"cluster.kind {settings.kind.value!r} is not a batch system")
    try:
        import dask_jobqueue
    except ImportError:
        raise InputError(
            f"cluster.kind {settings.kind.value!r} needs dask-jobqueue: "
            "pip install 'cascadesweep[slurm]'"
        ) from None
    if settings.kind is ClusterKind.SLURM:
        return dask_jobqueue.SLURMCluster(**kwargs)
    return dask_jobqueue.PBSCluster(**kwargs)


@contextlib.contextmanager
def _workers_ignore_ctrl_c() -> Iterator[None]:
    # A terminal's Ctrl-C goes to the whole process group. Worker processes started while
    # SIGINT is ignored inherit that (an ignored signal stays ignored across exec), so only
    # the client reacts and stops them in order instead of each dying with a traceback.
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def local_cluster(workers: int) -> Any:
    """A LocalCluster of single-threaded process workers, every socket on 127.0.0.1.

    The scheduler, each worker's listener and nanny, and the dashboard bind
    to loopback only (``host`` covers the scheduler and worker listeners,
    ``dashboard_address`` the dashboard, ``worker_dashboard_address`` the
    workers' own status pages). The workers ignore SIGINT: Ctrl-C is the
    client's to handle (it cancels the tasks and closes the cluster); while
    the cluster starts, Ctrl-C is ignored. Dask logs below ERROR are silenced.
    """
    from distributed import LocalCluster

    with _workers_ignore_ctrl_c():
        return LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            host=LOOPBACK,
            dashboard_address=f"{LOOPBACK}:0",
            worker_dashboard_address=f"{LOOPBACK}:0",
            # Dask's warnings (a task cancelled by Ctrl-C "ended with CancelledError", a
            # busy worker killed on close) are not the user's news; errors still show
            silence_logs=logging.ERROR,
        )


class _UnsetFutureOnInterrupt(logging.Filter):
    """Drops one traceback of distributed's ``sync`` (distributed 2026.11, ``utils.py``).

    A Ctrl-C that lands before ``sync``'s coroutine has created its future schedules
    ``cancel()``, which reads the still unset variable: tornado logs a ``NameError``
    traceback ("cannot access free variable 'future'"). There was nothing to cancel
    yet and the interrupt goes on as usual; only that record is dropped.
    """

    def filter(self, record: logging.LogRecord) -> bool:
        exc = record.exc_info[1] if record.exc_info else None
        if not isinstance(exc, NameError) or exc.__traceback__ is None:
            return True
        tb = exc.__traceback__
        while tb.tb_next is not None:
            tb = tb.tb_next
        code = tb.tb_frame.f_code
        upstream = code.co_filename.endswith(os.path.join("distributed", "utils.py"))
        return not (upstream and code.co_name == "cancel" and "'future'" in str(exc))


_TORNADO_CALLBACKS = logging.getLogger("tornado.application")


def quiet_interrupted_sync() -> None:
    """Install :class:`_UnsetFutureOnInterrupt` on tornado's callback logger (once)."""
    if not any(isinstance(f, _UnsetFutureOnInterrupt) for f in _TORNADO_CALLBACKS.filters):
        _TORNADO_CALLBACKS.addFilter(_UnsetFutureOnInterrupt())


@contextlib.contextmanager
def open_client(cfg: SweepConfig, echo: Callable[[str], None] | None = None) -> Iterator[Client]:
    """A :class:`distributed.Client` for the sweep's cluster; the cluster closes on exit.

    The Dask dashboard address is printed through ``echo``.

    Raises
    ------
    SchedulerUnreachable
        For ``kind: address`` when the scheduler does not answer.
    InputError
        For more local workers than CPUs, unless the sweep was loaded with ``force``.
    """
    from distributed import Client

    say = echo or (lambda msg: print(msg, file=sys.stderr, flush=True))
    quiet_interrupted_sync()  # Ctrl-C shows the sweep's lines, not an upstream traceback
    settings = cfg.cluster
    cluster: Any = None
    keeper: JobKeeper | None = None
    if settings.kind is ClusterKind.ADDRESS:
        assert settings.address is not None
        check_scheduler(settings.address)
        security = settings.security.dask_security() if settings.security is not None else None
        client = Client(settings.address, timeout="20s", security=security)
        where = f"scheduler {settings.address}"
    elif settings.kind is ClusterKind.LOCAL:
        check_local_workers(settings, force=cfg.forced)
        cluster = local_cluster(settings.workers)
        client = Client(cluster)
        n = settings.workers
        where = f"local cluster, {n} worker{'s' * (n != 1)} x 1 thread"
    else:
        cluster = jobqueue_cluster(settings)
        cluster.scale(jobs=settings.workers)
        client = Client(cluster)
        keeper = keep_jobs(cluster, settings.workers, echo=say)
        where = f"{settings.kind.value} cluster, {settings.workers} jobs"
    try:
        say(f"Dask: {where}; dashboard {client.dashboard_link}")
        yield client
    finally:
        if keeper is not None:
            keeper.stop()
        # Closing kills workers still inside a kernel (after Ctrl-C): Dask's notes about it
        # ("Worker process still alive after 4.0 seconds, killing") are not the user's news.
        quiet = logging.getLogger("distributed")
        level = quiet.level
        quiet.setLevel(logging.ERROR)
        try:
            with contextlib.suppress(Exception):
                client.close(timeout=10)
            if cluster is not None:
                with contextlib.suppress(Exception):
                    cluster.close(timeout=10)
        finally:
            quiet.setLevel(level)


class Where(StrEnum):
    """Where a job computes per-run work without a client of its own."""

    HERE = "here"  #: in this process, one run at a time
    CLUSTER = "cluster"  #: the sweep's own cluster, opened for the job and closed after it
    AUTO = "auto"  #: the sweep's own when it names a scheduler or a batch system, else here


@dataclass(frozen=True)
class Compute:
    """Where ``aggregate`` and ``report`` compute the per-run statistics.

    ``Compute()``: in this process; ``Compute(client=c)``: on the workers of a
    :class:`distributed.Client` the caller holds (``where`` is then unused);
    ``Compute(Where.CLUSTER)`` / ``Compute(Where.AUTO)``: see :class:`Where`.
    """

    where: Where = Where.HERE
    client: Client | None = None

    @classmethod
    def from_options(cls, scheduler: str | None, workers: int | None) -> Compute:
        """The command lines' rule: ``--scheduler`` or ``--workers`` open the sweep's cluster;
        without them the sweep's own is used only when it is not a local one."""
        given = scheduler is not None or workers is not None
        return cls(Where.CLUSTER if given else Where.AUTO)

    @contextlib.contextmanager
    def open(
        self, cfg: SweepConfig, echo: Callable[[str], None] | None = None
    ) -> Iterator[Client | None]:
        """The client to compute on (:func:`open_client` for ``cfg``, closed on exit), or
        ``None``: the work runs in this process."""
        where = self.where
        if where is Where.AUTO:
            local = cfg.cluster.kind is ClusterKind.LOCAL
            where = Where.HERE if local else Where.CLUSTER
        if self.client is not None or where is Where.HERE:
            yield self.client
        else:
            with open_client(cfg, echo=echo) as opened:
                yield opened


# -- batch jobs that leave ----------------------------------------------------------------


class JobKeeper:
    """Keeps a dask-jobqueue cluster at ``jobs`` jobs: a job whose workers all left is replaced.

    dask-jobqueue submits a job once; when the batch system ends it
    (``scancel``, walltime, a node failure) its workers leave the scheduler and
    nothing submits another. Every ``interval`` seconds, on the cluster's event
    loop, a job whose workers were connected once and have all been gone for
    ``grace`` seconds (default: Dask's ``distributed.deploy.lost-worker-timeout``
    plus two intervals, so Dask's own clean-up goes first) is closed (which
    cancels it, harmless when it is already gone) and the cluster is scaled back
    to ``jobs``, which submits a new one. Tasks of a lost worker are rescheduled
    by Dask, and a run task finding its run already stored returns it, so no run
    is lost or stored twice.
    """

    def __init__(
        self,
        cluster: Any,
        jobs: int,
        interval: float = 2.0,
        grace: float | None = None,
        echo: Callable[[str], None] | None = None,
    ):
        import dask
        from dask.utils import parse_timedelta
        from tornado.ioloop import PeriodicCallback

        self.cluster = cluster
        self.jobs = jobs
        lost = parse_timedelta(dask.config.get("distributed.deploy.lost-worker-timeout"))
        self.grace = float(grace if grace is not None else lost + 2 * interval)
        self.echo = echo or (lambda _m: None)
        self.replaced = 0
        self._seen: set[str] = set()
        self._gone_since: dict[str, float] = {}
        self._closing: set[Any] = set()
        self._job_ids: dict[str, Any] = {}
        self._callback = PeriodicCallback(self._check, interval * 1000)
        cluster.loop.add_callback(self._callback.start)

    def _job_of(self, worker_name: Any) -> str:
        name = str(worker_name)
        if name in self.cluster.workers:
            return name
        return name.rsplit("-", 1)[0]  # worker processes of a job: <job name>-<i>

    def _check(self) -> None:
        cluster = self.cluster
        if getattr(cluster.status, "name", "") in ("closing", "closed"):
            return
        connected = {
            self._job_of(w.get("name")) for w in cluster.scheduler_info.get("workers", {}).values()
        }
        now = time.monotonic()
        for name, job in cluster.workers.items():
            self._job_ids[name] = getattr(job, "job_id", None)
        for name in list(cluster.workers):
            if name in connected:
                self._seen.add(name)
                self._gone_since.pop(name, None)
                continue
            if name not in self._seen:
                continue  # queued or starting
            since = self._gone_since.setdefault(name, now)
            if now - since >= self.grace:
                job = cluster.workers.pop(name)
                self._seen.discard(name)
                self._gone_since.pop(name, None)
                self._close(job)
                self._replace(name)
        if len(cluster.workers) < len(cluster.worker_spec):
            # gone jobs that Dask itself closed (after lost-worker-timeout)
            for name in set(cluster.worker_spec) - set(cluster.workers):
                if name in self._seen:
                    self._seen.discard(name)
                    self._gone_since.pop(name, None)
                    self._replace(name)
            cluster.scale(jobs=self.jobs)

    def _close(self, job: Any) -> None:
        import asyncio

        future = asyncio.ensure_future(job.close())
        self._closing.add(future)
        future.add_done_callback(self._closing.discard)

    def _replace(self, name: str) -> None:
        self.replaced += 1
        job_id = self._job_ids.pop(name, None)
        what = f"job {job_id} ({name})" if job_id else name
        self.echo(f"batch {what} left the cluster; submitting a replacement")

    def stop(self) -> None:
        """Stop watching (before the cluster closes)."""
        self.cluster.loop.add_callback(self._callback.stop)


def keep_jobs(cluster: Any, jobs: int, echo: Callable[[str], None] | None = None) -> JobKeeper:
    """Start a :class:`JobKeeper` on a dask-jobqueue cluster; ``.stop()`` it before closing."""
    return JobKeeper(cluster, jobs, echo=echo)
