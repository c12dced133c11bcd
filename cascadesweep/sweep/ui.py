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
import time
import urllib.error
import urllib.request
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any
from urllib.parse import urlencode

from cascadesweep.credentials import redact
from cascadesweep.sweep.config import SweepConfig
from cascadesweep.sweep.interrupts import deferred_from_finalizer

__all__ = [
    "SERVER_ENV",
    "port_in_use",
    "run_ui",
    "runs_url",
    "serve_ui",
    "server_env",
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
    from cascadesweep.sweep.tracking import artifact_root
    from cascadesweep.tracking.client import is_http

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


#: Environment of every MLflow server the project starts: no GenAI job consumers (the project
#: runs no MLflow jobs; docker-compose.yml and the test fixtures set the same).
SERVER_ENV = {"MLFLOW_SERVER_ENABLE_JOB_EXECUTION": "false"}


def server_env() -> dict[str, str]:
    """This process's environment with :data:`SERVER_ENV` for an ``mlflow server`` child."""

    return {**os.environ, **SERVER_ENV}


def serve_ui(
    cmd: Sequence[str],
    on_ready: Callable[[Any], None] | None = None,
    env: Mapping[str, str] | None = None,
    *,
    log: Path | None = None,
) -> int:
    """Run the MLflow server ``cmd`` until it exits, Ctrl-C, SIGTERM or SIGHUP; its exit code.

    The server's output (access logs, warnings) goes to ``log`` when given,
    never to the terminal, and it runs with :data:`SERVER_ENV` and ``env``
    (e.g. a backend URI with a password, kept off the command line).
    ``on_ready(server)`` runs once the server is started (e.g. to wait until it
    answers and print its address); a signal during it stops the server too.
    On a signal the server and every process under it are stopped before
    returning (130 for Ctrl-C, 128 + the signal number otherwise), so nothing
    is left holding the port.
    """
    received: list[int] = []

    def on_signal(signum: int, frame: Any) -> None:
        if deferred_from_finalizer(signum, frame):  # raised there, it would be dropped
            return
        received.append(signum)
        raise KeyboardInterrupt

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGTERM, signal.SIGHUP)}
    out = open(log, "ab") if log is not None else None
    try:
        server = subprocess.Popen(
            list(cmd),
            stdin=subprocess.DEVNULL,
            stdout=out,
            stderr=subprocess.STDOUT if out is not None else None,
            env={**server_env(), **(env or {})},
        )
        try:
            if on_ready is not None:
                on_ready(server)
            return server.wait()
        except KeyboardInterrupt:
            for sig in previous:  # stopping: further signals must not cut it short
                signal.signal(sig, signal.SIG_IGN)
            stop_process_tree(server, timeout=10)
            return 128 + received[0] if received else 130
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if out is not None:
            out.close()


def port_in_use(port: int, host: str = "127.0.0.1") -> str | None:
    """Why ``host:port`` cannot be served (who holds it, where psutil can tell), or None."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        try:
            sock.bind((host, port))
        except OSError as exc:
            holder = _port_holder(port)
            return (
                f"{host}:{port} is already in use"
                + (f" (by {holder})" if holder else "")
                + ("" if exc.errno in (98, 48) else f": {exc.strerror}")
            )
    return None


def _port_holder(port: int) -> str | None:
    import psutil

    with contextlib.suppress(psutil.Error, OSError):
        for conn in psutil.net_connections("inet"):
            if conn.laddr and conn.laddr.port == port and conn.status == psutil.CONN_LISTEN:
                if conn.pid:
                    with contextlib.suppress(psutil.Error):
                        return f"{psutil.Process(conn.pid).name()}, pid {conn.pid}"
                return None
    return None


def _free_port_near(port: int) -> int | None:
    for candidate in range(port + 1, min(port + 50, 65535)):
        if port_in_use(candidate) is None:
            return candidate
    return None


def run_ui(
    cfg: SweepConfig,
    port: int = 5000,
    *,
    open_browser: bool = False,
    echo: Callable[[str], None],
    note: Callable[[str], None] | None = None,
    timeout: float = 300.0,
) -> int:
    """``cascadesweep ui``: serve a sweep's local tracking store, print (and open) its runs table.

    The port is checked before anything starts (a taken one is an
    :class:`~cascadesweep.errors.InputError` naming it and suggesting
    ``--port``). While the server starts, ``note`` (stderr) shows a progress
    line; the address is printed with ``echo`` only once the server answers.
    The server's access logs and warnings go to ``mlflow-ui.log`` beside the
    tracking database, whose path is printed. For a tracking server
    (``http(s)://``) nothing is started: the address on that server is printed.

    Returns
    -------
    int
        0, 1 when the server stopped before answering (its log's last lines
        are shown), or 128 + signal / 130 after a stop.
    """
    import webbrowser

    from cascadesweep.errors import InputError
    from cascadesweep.sweep.tracking import find_experiment

    say = note or echo
    cmd = ui_command(cfg, port)
    if cmd is not None:
        taken = port_in_use(port)
        if taken:
            other = _free_port_near(port)
            hint = f"--port {other}" if other else "--port PORT"
            raise InputError(
                f"--port {port}: {taken}; the MLflow UI needs a free port: choose another "
                f"with {hint}"
            )
    base = cfg.tracking_uri if cmd is None else f"http://127.0.0.1:{port}"
    exp_id, view = find_experiment(cfg)
    url = runs_url(base, exp_id, view)
    tracked = "" if exp_id is not None else " (nothing tracked yet: submit first)"
    if cmd is None:
        echo(f"runs of {cfg.name} on {redact(cfg.tracking_uri)}: {redact(url)}{tracked}")
        if open_browser:
            webbrowser.open(url)
        return 0
    log = cfg.tracking_dir / "mlflow-ui.log"
    log.parent.mkdir(parents=True, exist_ok=True)
    failed: list[str] = []

    def ready(server: Any) -> None:
        t0 = time.monotonic()
        say(f"starting the MLflow UI on 127.0.0.1:{port} (server log: {log}) ...")
        last = t0
        while not wait_until_serving(base, server, timeout=5.0):
            if server.poll() is not None or time.monotonic() - t0 > timeout:
                failed.append(_tail(log))
                stop_process_tree(server, timeout=10)
                return
            if time.monotonic() - last >= 15:
                say(f"  still starting ({time.monotonic() - t0:.0f} s)")
                last = time.monotonic()
        say(f"MLflow UI ready after {time.monotonic() - t0:.0f} s (Ctrl-C stops it)")
        echo(f"runs of {cfg.name}: {url}{tracked}")
        if open_browser:
            webbrowser.open(url)

    hidden = "--backend-store-uri" not in cmd
    env = {"MLFLOW_BACKEND_STORE_URI": cfg.tracking_uri} if hidden else None
    code = serve_ui(cmd, on_ready=ready, env=env, log=log)
    if failed:
        say(f"error: the MLflow server stopped before answering; its log {log} ends:\n{failed[0]}")
        return 1
    return code


def _tail(path: Path, lines: int = 12) -> str:
    with contextlib.suppress(OSError):
        text = path.read_text(errors="replace").splitlines()
        return "\n".join("  " + line for line in text[-lines:])
    return "  (no log)"
