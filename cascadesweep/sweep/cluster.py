"""Dask clients for sweeps: a local cluster (default), a scheduler address, or SLURM/PBS.

* ``local``: :class:`distributed.LocalCluster` of ``workers`` process workers
  with one thread each, scheduler and dashboard on 127.0.0.1;
* ``address`` (or ``--scheduler tcp://HOST:PORT``): joins a running scheduler
  (docker-compose, a lab server); its reachability is checked first so a bad
  address fails before anything is written or submitted;
* ``slurm`` / ``pbs``: a dask-jobqueue cluster from the ``cluster.jobqueue``
  block, one single-threaded worker per job, ``workers`` jobs.

Every worker must import the same ``cascadesweep`` and reach the store path.
"""

from __future__ import annotations

import contextlib
import socket
import sys
from collections.abc import Callable, Iterator
from typing import Any
from urllib.parse import urlsplit

from cascadesweep.errors import InputError
from cascadesweep.sweep.config import ClusterKind, ClusterSettings, SweepConfig


class SchedulerUnreachable(InputError):
    """The scheduler address given does not accept connections."""


def check_scheduler(address: str, timeout: float = 3.0) -> None:
    """Raise :class:`SchedulerUnreachable` unless a TCP connection to ``address`` opens."""
    parts = urlsplit(address)
    host, port = parts.hostname, parts.port
    if host is None or port is None:
        raise SchedulerUnreachable(f"scheduler address {address!r} has no host:port")
    try:
        with socket.create_connection((host, port), timeout=timeout):
            pass
    except OSError as exc:
        raise SchedulerUnreachable(
            f"scheduler {address} is unreachable ({exc.strerror or exc}); "
            "start it (dask scheduler / docker-compose up) or fix cluster.address / --scheduler"
        ) from None


def jobqueue_cluster(settings: ClusterSettings, **overrides: Any) -> Any:
    """A SLURMCluster / PBSCluster built from the ``cluster.jobqueue`` block (not scaled)."""
    jq = settings.jobqueue
    kwargs: dict[str, Any] = {
        "cores": jq.cores,
        "processes": jq.cores,  # one single-threaded worker process per core
        "memory": jq.memory,
        "walltime": jq.walltime,
        "job_extra_directives": list(jq.job_extra_directives),
        "job_script_prologue": list(jq.job_script_prologue),
        "python": jq.python or sys.executable,
    }
    for name in ("queue", "account", "local_directory", "interface"):
        value = getattr(jq, name)
        if value is not None:
            kwargs[name] = value
    kwargs.update(overrides)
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
def open_client(cfg: SweepConfig, echo: Callable[[str], None] | None = None) -> Iterator[Any]:
    """A :class:`distributed.Client` for the sweep's cluster; the cluster closes on exit.

    The Dask dashboard address is printed through ``echo``.

    Raises
    ------
    SchedulerUnreachable
        For ``kind: address`` when the scheduler does not answer.
    """
    from distributed import Client, LocalCluster

    say = echo or (lambda msg: print(msg, file=sys.stderr, flush=True))
    settings = cfg.cluster
    cluster: Any = None
    if settings.kind is ClusterKind.ADDRESS:
        assert settings.address is not None
        check_scheduler(settings.address)
        client = Client(settings.address, timeout="20s")
        where = f"scheduler {settings.address}"
    elif settings.kind is ClusterKind.LOCAL:
        cluster = LocalCluster(
            n_workers=settings.workers,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address="127.0.0.1:0",
        )
        client = Client(cluster)
        where = f"local cluster, {settings.workers} workers x 1 thread"
    else:
        cluster = jobqueue_cluster(settings)
        cluster.scale(jobs=settings.workers)
        client = Client(cluster)
        where = f"{settings.kind.value} cluster, {settings.workers} jobs"
    try:
        say(f"Dask: {where}; dashboard {client.dashboard_link}")
        yield client
    finally:
        with contextlib.suppress(Exception):
            client.close(timeout=10)
        if cluster is not None:
            with contextlib.suppress(Exception):
                cluster.close(timeout=10)
