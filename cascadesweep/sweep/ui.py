"""The MLflow UI of a sweep: the server command, the URL of its runs table, the server's life.

MLflow 3 opens an experiment on its GenAI page ("Send your first trace"); the
runs table of a training workflow is the ``runs`` tab with
``workflowType=machine_learning``. :func:`runs_url` adds the experiment's saved
view (``viewStateShareKey``, see :data:`cascadesweep.sweep.tracking.VIEW_KEY`):
every run listed flat (cell and aggregate runs, not folded under the sweep's
run), aggregate runs first, and the columns that carry the science (variant, L,
selection, D, tau_s, z, tau_t, m, runs done, avalanches).
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any
from urllib.parse import urlencode

from cascadesweep.credentials import redact
from cascadesweep.sweep.config import SweepConfig

__all__ = [
    "run_ui",
    "runs_url",
    "serve_ui",
    "stop_process_tree",
    "ui_command",
    "wait_until_serving",
]


def runs_url(base: str, experiment_id: str | None, view: str | None = None) -> str:
    """The UI address that lands on an experiment's runs table (the experiments list if none).

    Parameters
    ----------
    base
        The server, e.g. ``http://127.0.0.1:5000``.
    experiment_id
        The sweep's experiment; ``None`` when it has no runs yet.
    view
        The experiment's saved view (``viewStateShareKey``), if it has one.
    """
    root = base.rstrip("/") + "/#/experiments"
    if experiment_id is None:
        return root
    query = {"workflowType": "machine_learning"}
    if view:
        query["viewStateShareKey"] = view
    return f"{root}/{experiment_id}/runs?{urlencode(query)}"


def ui_command(cfg: SweepConfig, port: int = 5000) -> list[str] | None:
    """The ``mlflow server`` command serving a sweep's local tracking store on 127.0.0.1.

    Returns ``None`` when the tracking URI is already a server (nothing to start).
    A URI with a password is left out of the command (which every user sees in
    ``ps``): :func:`serve_ui` gives it to the server in its environment
    (``MLFLOW_BACKEND_STORE_URI``, read by ``mlflow server``).
    """
    from cascadesweep.sweep.tracking import artifact_root, is_http

    uri = cfg.tracking_uri
    if is_http(uri):
        return None
    cmd = [sys.executable, "-m", "mlflow", "server"]
    if redact(uri) == uri:
        cmd += ["--backend-store-uri", uri]
    root = artifact_root(cfg)
    if root is not None:
        cmd += ["--default-artifact-root", str(Path(root.removeprefix("file://")).parent)]
    return [*cmd, "--host", "127.0.0.1", "--port", str(port), "--workers", "1"]


def wait_until_serving(url: str, proc: Any | None = None, timeout: float = 120.0) -> bool:
    """Poll ``url``'s ``/health`` until it answers 200; False on timeout or if ``proc`` exits."""
    health = url.split("#", 1)[0].rstrip("/") + "/health"
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc is not None and proc.poll() is not None:
            return False
        with contextlib.suppress(urllib.error.URLError, OSError, ValueError):
            with urllib.request.urlopen(health, timeout=2) as resp:
                if resp.status == 200:
                    return True
        time.sleep(0.25)
    return False


def stop_process_tree(proc: Any, timeout: float = 10.0) -> None:
    """Stop a child process we started and every process under it: SIGTERM, then SIGKILL."""
    import psutil

    try:
        parent = psutil.Process(proc.pid)
        targets = [*parent.children(recursive=True), parent]
    except psutil.NoSuchProcess:
        targets = []
    for p in targets:
        with contextlib.suppress(psutil.NoSuchProcess):
            p.terminate()
    _, alive = psutil.wait_procs(targets, timeout=timeout)
    for p in alive:
        with contextlib.suppress(psutil.NoSuchProcess):
            p.kill()
    psutil.wait_procs(alive, timeout=timeout)
    with contextlib.suppress(Exception):
        proc.wait(timeout=timeout)


def serve_ui(
    cmd: Sequence[str],
    on_ready: Callable[[Any], None] | None = None,
    env: Mapping[str, str] | None = None,
) -> int:
    """Run the MLflow server ``cmd`` until it exits, Ctrl-C, SIGTERM or SIGHUP; its exit code.

    ``on_ready(server)`` runs on a background thread once the server is
    started (e.g. to wait for it and open a browser). On a signal the server
    and every process under it are stopped before returning (130 for Ctrl-C,
    128 + the signal number otherwise), so nothing is left holding the port.
    """
    received: list[int] = []

    def on_signal(signum: int, frame: Any) -> None:
        received.append(signum)
        raise KeyboardInterrupt

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGTERM, signal.SIGHUP)}
    server = subprocess.Popen(list(cmd), env={**os.environ, **env} if env else None)
    if on_ready is not None:
        threading.Thread(target=on_ready, args=(server,), daemon=True).start()
    try:
        return server.wait()
    except KeyboardInterrupt:
        for sig in previous:  # stopping: further signals must not cut it short
            signal.signal(sig, signal.SIG_IGN)
        stop_process_tree(server, timeout=10)
        return 128 + received[0] if received else 130
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def run_ui(
    cfg: SweepConfig, port: int = 5000, *, open_browser: bool = False, echo: Callable[[str], None]
) -> int:
    """``cascadesweep ui``: serve a sweep's local tracking store, print (and open) its runs table.

    For a tracking server (``http(s)://``) nothing is started: the address on
    that server is printed. Returns the exit code (0, or 128 + signal).
    """
    import webbrowser

    from cascadesweep.sweep.tracking import find_experiment

    cmd = ui_command(cfg, port)
    base = cfg.tracking_uri if cmd is None else f"http://127.0.0.1:{port}"
    exp_id, view = find_experiment(cfg)
    url = runs_url(base, exp_id, view)
    note = "" if exp_id is not None else " (nothing tracked yet: submit first)"
    if cmd is None:
        echo(f"runs of {cfg.name} on {redact(cfg.tracking_uri)}: {redact(url)}{note}")
        if open_browser:
            webbrowser.open(url)
        return 0
    echo(f"MLflow UI, runs of {cfg.name}: {url}{note}  (Ctrl-C stops it)")

    def ready(server: Any) -> None:
        if wait_until_serving(url, server) and open_browser:
            webbrowser.open(url)

    hidden = "--backend-store-uri" not in cmd
    env = {"MLFLOW_BACKEND_STORE_URI": cfg.tracking_uri} if hidden else None
    return serve_ui(cmd, on_ready=ready, env=env)
