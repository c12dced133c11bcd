"""How the submitting client lives through a tracking outage, without MLflow itself.

Bounded requests
    MLflow's HTTP client retries a failed request for minutes by default
    (7 retries, backoff factor 2, 120 s timeout). :func:`bound_http_requests`
    sets :data:`HTTP_LIMITS` in the client's own environment, where MLflow
    reads them at every request (values the user set there are kept), and
    :func:`request_give_up_seconds` is the longest one request can then take.
Who holds a parent run
    The submitting client tags the sweep's parent run with
    :func:`client_identity` and a heartbeat every :data:`HEARTBEAT_S`
    seconds; :func:`client_is_gone` tells a parent left ``RUNNING`` by a dead
    client (then marked ``KILLED``) from one a live client still holds.
"""

from __future__ import annotations

import os
import socket
import time
from collections.abc import Mapping

__all__ = [
    "HEARTBEAT_S",
    "HTTP_LIMITS",
    "STALE_AFTER_S",
    "bound_http_requests",
    "client_identity",
    "client_is_gone",
    "http_settings",
    "request_give_up_seconds",
]

#: Seconds between heartbeats of the submitting client on its parent run.
HEARTBEAT_S = 60.0
#: A parent run whose client is on another host is stale after this long without a heartbeat.
STALE_AFTER_S = 600.0

#: MLflow's HTTP client settings for the submitting client: seconds per request (connect and
#: read each), retries, backoff factor (sleeps 0, 2f, 4f, ... s) and jitter (s). MLflow reads
#: them from the environment at every request; values already set there are kept.
HTTP_LIMITS: dict[str, float] = {
    "MLFLOW_HTTP_REQUEST_TIMEOUT": 5,
    "MLFLOW_HTTP_REQUEST_MAX_RETRIES": 2,
    "MLFLOW_HTTP_REQUEST_BACKOFF_FACTOR": 1,
    "MLFLOW_HTTP_REQUEST_BACKOFF_JITTER": 0.5,
}


def bound_http_requests() -> dict[str, float]:
    """Set :data:`HTTP_LIMITS` in this process's environment (keeping values set there).

    Called when a client for an HTTP tracking server is made, so only the
    process that tracks is affected. Returns the settings now in effect.
    """
    for name, value in HTTP_LIMITS.items():
        os.environ.setdefault(name, f"{value:g}")
    return http_settings()


def http_settings() -> dict[str, float]:
    """The MLflow HTTP settings in effect (environment, else :data:`HTTP_LIMITS`)."""
    out = {}
    for name, default in HTTP_LIMITS.items():
        try:
            out[name] = float(os.environ.get(name, default))
        except ValueError:
            out[name] = float(default)
    return out


def request_give_up_seconds(settings: Mapping[str, float] | None = None) -> float:
    """Longest one MLflow HTTP request can take before it fails, under ``settings``.

    Every attempt may wait the timeout twice (connect, then read), and
    urllib3 sleeps ``factor * 2**(k-1)`` (at most 120 s) plus up to the
    jitter before the k-th retry, k >= 2.
    """
    st = dict(settings or http_settings())
    timeout = st["MLFLOW_HTTP_REQUEST_TIMEOUT"]
    retries = int(st["MLFLOW_HTTP_REQUEST_MAX_RETRIES"])
    factor = st["MLFLOW_HTTP_REQUEST_BACKOFF_FACTOR"]
    jitter = st["MLFLOW_HTTP_REQUEST_BACKOFF_JITTER"]
    sleeps = sum(min(120.0, factor * 2 ** (k - 1) + jitter) for k in range(2, retries + 1))
    return (retries + 1) * 2 * timeout + sleeps


def client_identity() -> str:
    """``host|pid|start time`` of this process, as recorded on the parent run it holds."""
    import psutil

    me = psutil.Process()
    return f"{socket.gethostname()}|{me.pid}|{me.create_time():.3f}"


def client_is_gone(identity: str, heartbeat: str | None, now: float | None = None) -> bool:
    """True when the client named by ``identity`` no longer runs.

    On this host: its PID is not running, or runs a process started at
    another time (a reused PID). On another host: no heartbeat for
    :data:`STALE_AFTER_S` seconds.
    """
    import psutil

    host, _, rest = identity.partition("|")
    pid_text, _, started = rest.partition("|")
    if host == socket.gethostname():
        try:
            proc = psutil.Process(int(pid_text))
            return abs(proc.create_time() - float(started)) > 1.0
        except (psutil.NoSuchProcess, ValueError):
            return True
    try:
        beat = float(heartbeat) if heartbeat is not None else 0.0
    except ValueError:
        beat = 0.0
    return (now if now is not None else time.time()) - beat > STALE_AFTER_S
