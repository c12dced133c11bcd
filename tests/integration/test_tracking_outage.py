"""A real MLflow server dies (or goes mute) in the middle of a sweep.

The sweep is submitted with ``cascadesweep submit`` as a separate process,
tracking to an ``mlflow server`` on 127.0.0.1; once the first run is in the
store the server is killed with SIGKILL (connections refused) or stopped with
SIGSTOP (connections accepted, never answered). Every run must still be
stored, the client must exit within a bound derived from its MLflow HTTP
settings after the last run was stored, print the ``cascadesweep sync``
hint, and report its true wall time.
"""

from __future__ import annotations

import contextlib
import os
import re
import subprocess
import time
from pathlib import Path

import psutil
import pytest
from sweep_helpers import (
    BIN,
    completion_markers,
    free_port,
    mlflow_cmd,
    start,
    stop,
    wait_for_http,
    write_sweep,
)

from cascadesweep.sweep.config import load_sweep
from cascadesweep.sweep.plan import plan_runs
from cascadesweep.tracking.outage import HTTP_LIMITS, request_give_up_seconds

pytestmark = pytest.mark.integration

# runs of ~1 s each on one worker: the outage happens with most of the sweep still to go
OUTAGE_SWEEP = {
    "grid": {"L": [32], "eta": [0.1, 0.2], "thresholds": [{"factor": 2.5}], "seeds": 4},
    "model": {"perturbations": 60, "warmup": 200, "trace_frames": 100, "sample_every": 50},
    "cluster": {"kind": "local", "workers": 1},
}
#: Dask's shutdown, the final health probe and interpreter exit on a loaded 2-core machine.
SHUTDOWN_SLACK_S = 30.0


def _tree(pid: int) -> list[psutil.Process]:
    parent = psutil.Process(pid)
    return [parent, *parent.children(recursive=True)]


@pytest.mark.parametrize("outage", ["killed", "mute"])
def test_client_exits_in_bounded_time_with_every_run_stored(tmp_path: Path, outage: str) -> None:
    root = tmp_path / "mlflow"
    root.mkdir()
    port = free_port()
    server = start(mlflow_cmd(port, root), root / "server.log")
    suspended: list[psutil.Process] = []
    try:
        uri = f"http://127.0.0.1:{port}"
        wait_for_http(f"{uri}/health", server)
        path = write_sweep(tmp_path, name="outage", **OUTAGE_SWEEP)
        cfg = load_sweep(path)
        planned = len(plan_runs(cfg))
        store = Path(cfg.store)
        env = {k: v for k, v in os.environ.items() if not k.startswith("MLFLOW_HTTP_")}
        env.update({k: f"{v:g}" for k, v in HTTP_LIMITS.items()})
        bound = request_give_up_seconds(HTTP_LIMITS) + SHUTDOWN_SLACK_S
        t_start = time.time()
        client = subprocess.Popen(
            [str(BIN / "cascadesweep"), "submit", str(path), "--tracking-uri", uri,
             "--no-progress"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
        )  # fmt: skip
        try:
            deadline = time.monotonic() + 240
            while not completion_markers(store) and client.poll() is None:
                assert time.monotonic() < deadline, "no run stored after 240 s"
                time.sleep(0.05)
            assert client.poll() is None, "the sweep ended before the outage"
            if outage == "killed":
                stop(server, sig_kill=True)
            else:
                suspended = _tree(server.pid)
                for p in suspended:
                    p.suspend()
            t_outage = time.time()
            out, err = client.communicate(timeout=600)
        finally:
            if client.poll() is None:
                stop(client, sig_kill=True)
        t_exit = time.time()
    finally:
        for p in suspended:
            with contextlib.suppress(psutil.NoSuchProcess):
                p.resume()
        stop(server, sig_kill=True)

    assert client.returncode == 0, err
    markers = completion_markers(store)
    assert len(markers) == planned, (len(markers), planned)
    stored_before_outage = sum(1 for m in markers if m.stat().st_mtime <= t_outage)
    assert stored_before_outage < planned, "the outage came after the last run"
    last_stored = max(m.stat().st_mtime for m in markers)
    after_last = t_exit - last_stored
    print(f"{outage}: exit {after_last:.1f} s after the last run was stored (bound {bound:.1f} s)")
    assert after_last <= bound, err
    assert f"{planned}/{planned} runs stored" in out
    assert "cascadesweep sync" in err
    # the summary gives the command's whole wall time: the process lifetime, less its teardown
    reported = float(re.search(r"avalanches, ([0-9.]+) s", out).group(1))  # type: ignore[union-attr]
    assert t_exit - t_start - 5 <= reported <= t_exit - t_start + 1, (reported, t_exit - t_start)
