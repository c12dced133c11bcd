"""MLflow on PostgreSQL: docker-compose.yml's ``postgres`` and ``mlflow`` services, for real.

PostgreSQL (Debian's ``initdb`` + ``postgres``, a throwaway data directory, a
loopback port, a random password through ``POSTGRES_PASSWORD``) and ``mlflow
server`` with exactly the compose file's flags (``--backend-store-uri
postgresql://...``, ``--artifacts-destination``, ``--workers 2``,
``--allowed-hosts``), see tests/fixtures/compose_helpers.py. A sweep and its
aggregation log over HTTP; everything is read back through MLflow's REST API
and, as an independent oracle, straight from PostgreSQL's tables and the
artifact directory.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import urllib.parse
import urllib.request
from pathlib import Path

import pytest
from process_helpers import wait_until
from sweep_helpers import (
    BIN,
    cli,
    count_avalanches,
    mlflow_search,
    rest_metrics,
    rest_tags,
    write_sweep,
)

from cascadesweep.jobs.aggregate import exponents_paths
from cascadesweep.storage.store import RunStore
from cascadesweep.sweep.config import load_sweep
from cascadesweep.sweep.plan import plan_runs
from cascadesweep.sweep.preflight import check_tracking_database

pytestmark = [pytest.mark.integration, pytest.mark.postgres, pytest.mark.timeout(900)]

# 3 sizes so that the aggregation fits exponents (9 runs, ~200 avalanches)
AGG_GRID = {"L": [8, 12, 16], "eta": [0.2], "thresholds": [{"factor": 2.5}], "seeds": 3}
AGG_MODEL = {"perturbations": 40, "warmup": 200, "trace_frames": 100, "sample_every": 50}
# 6 (L, eta) groups of runs of ~0.3-1 s: groups complete while the server is down
RESTART_GRID = {"L": [8, 12], "eta": [0.1, 0.2, 0.3], "seeds": 3}
RESTART_MODEL = {"perturbations": 60, "warmup": 500, "trace_frames": 100, "sample_every": 50}


@pytest.fixture
def stack(compose_stack):
    return compose_stack


def _url(stack) -> str:
    return f"http://{stack.address('mlflow', 5000)}"


def _get(url: str) -> bytes:
    with urllib.request.urlopen(url, timeout=30) as resp:
        return bytes(resp.read())


def _artifacts(base: str, run_id: str, path: str = "") -> list[dict]:
    q = urllib.parse.urlencode({"run_id": run_id, "path": path})
    return json.loads(_get(f"{base}/api/2.0/mlflow/artifacts/list?{q}")).get("files", [])


def _artifact(base: str, run_id: str, path: str) -> bytes:
    q = urllib.parse.urlencode({"run_uuid": run_id, "path": path})
    return _get(f"{base}/get-artifact?{q}")


def test_services_bind_loopback_and_store_in_postgres(stack):
    assert stack.listening() and all(a.startswith("127.0.0.1:") for a in stack.listening())
    tables = {r[0] for r in stack.postgres.query("SELECT tablename FROM pg_tables")}
    assert {"experiments", "runs", "metrics", "params", "tags"} <= tables  # MLflow's schema


def test_sweep_and_aggregation_read_back_through_the_rest_api(tmp_path, stack):
    base = _url(stack)
    path = write_sweep(tmp_path, name="pgagg", grid=AGG_GRID, model=AGG_MODEL)
    proc = cli("submit", str(path), "--tracking-uri", base, "--no-progress", timeout=600)
    assert proc.returncode == 0, proc.stderr
    if "tracking was not updated" in proc.stderr:
        # The tracker's first /health probe has 3 s: on a loaded machine (two workers starting
        # beside a 2-worker MLflow server on 2 cores) it can time out, which disables tracking
        # for the session; the documented recovery then brings MLflow up to date.
        caught_up = cli("track", str(path), "--tracking-uri", base)
        assert caught_up.returncode == 0, caught_up.stderr
    agg = cli("aggregate", str(path), "--tracking-uri", base, "--n-boot", "10",
              "--collapse-boot", "2", timeout=600)  # fmt: skip
    assert agg.returncode == 0, agg.stderr
    cfg = load_sweep(path)
    specs = plan_runs(cfg)

    runs = mlflow_search(base, "pgagg")
    by_role: dict[str, list[dict]] = {}
    for run in runs:
        by_role.setdefault(rest_tags(run).get("cascadesweep.role", ""), []).append(run)
    (parent,) = by_role["sweep"]
    assert parent["info"]["status"] == "FINISHED", proc.stderr + agg.stderr
    assert rest_metrics(parent)["runs_done"] == len(specs) == 9
    cells = by_role["cell"]
    assert len(cells) == 3
    for run in cells:
        L = int(next(p["value"] for p in run["data"]["params"] if p["key"] == "L"))
        keys = sorted(s.key for s in specs if s.cell["L"] == L)
        assert rest_metrics(run)["runs_done"] == 3
        value = 2.5 * math.pi * 0.2
        assert rest_metrics(run)["avalanches"] == count_avalanches(Path(cfg.store), keys, value)
        # artifacts through the server (proxied to --artifacts-destination)
        assert json.loads(_artifact(base, run["info"]["run_id"], "runs.json")) == keys
    # the sweep file as its parent's artifact, byte for byte
    pid = parent["info"]["run_id"]
    names = {f["path"] for f in _artifacts(base, pid, "config")}
    assert names == {"config/pgagg.yaml", "config/resolved.json", "config/overrides.txt"}
    assert _artifact(base, pid, "config/pgagg.yaml") == path.read_bytes()
    # the aggregation: one child per (eta, rule), its exponents those of the table it wrote
    (child,) = by_role["aggregate"]
    table = json.loads(
        Path(exponents_paths(cfg.store, cfg.analysis.selection.value)[1]).read_text()
    )
    row = table["rows"][0]
    metrics = rest_metrics(child)
    for name in ("D", "D_err", "tau_s", "tau_s_err", "n_runs", "n_avalanches"):
        assert metrics[name] == pytest.approx(float(row[name]), rel=1e-12), name
    figures = {f["path"] for f in _artifacts(base, child["info"]["run_id"], "figures")}
    assert "figures/ccdf_size.png" in figures
    png = _artifact(base, child["info"]["run_id"], "figures/ccdf_size.png")
    assert png[:8] == b"\x89PNG\r\n\x1a\n"

    # the same records straight from PostgreSQL and the artifact directory
    (exp_id,) = stack.postgres.query("SELECT experiment_id FROM experiments WHERE name='pgagg'")
    n_runs = stack.postgres.query(f"SELECT count(*) FROM runs WHERE experiment_id={exp_id[0]}")
    assert n_runs[0][0] == len(runs)
    on_disk = list((stack.root / "mlartifacts").rglob("ccdf_size.png"))
    assert len(on_disk) == 1 and on_disk[0].read_bytes() == png


def test_server_restarted_mid_sweep_and_track_catches_up(tmp_path, stack):
    base = _url(stack)
    path = write_sweep(tmp_path, name="pgrestart", grid=RESTART_GRID, model=RESTART_MODEL)
    cfg = load_sweep(path)
    specs = plan_runs(cfg)
    err_log = tmp_path / "submit.err"
    # no client-side retries: the outage is felt at the first call that meets it
    env = {
        **os.environ,
        "MLFLOW_HTTP_REQUEST_MAX_RETRIES": "0",
        "MLFLOW_HTTP_REQUEST_TIMEOUT": "10",
    }
    with open(err_log, "w") as err:
        proc = subprocess.Popen(
            [str(BIN / "cascadesweep"), "submit", str(path), "--tracking-uri", base,
             "--no-progress"],
            stdout=subprocess.PIPE, stderr=err, text=True, env=env,
        )  # fmt: skip
        store = RunStore(cfg.store)

        def tracked_and_some_runs() -> list[dict]:
            assert proc.poll() is None, err_log.read_text()
            try:
                runs = mlflow_search(base, "pgrestart")
            except OSError:
                return []
            cells = [r for r in runs if rest_tags(r).get("cascadesweep.role") == "cell"]
            return runs if cells and len(store.complete_keys()) < len(specs) else []

        before = wait_until(tracked_and_some_runs, 300, "no cell was tracked mid-sweep", 0.2)
        stack.stop("mlflow")
        wait_until(
            lambda: "tracking disabled" in err_log.read_text() or proc.poll() is not None,
            600, "the client never met the outage", 0.2,
        )  # fmt: skip
        stack.start("mlflow")  # same port, same database, same artifacts
        out, _ = proc.communicate(timeout=600)
    err = err_log.read_text()
    assert proc.returncode == 0, err
    assert f"{len(specs)}/{len(specs)} runs stored" in out
    assert "tracking disabled" in err and "cascadesweep sync" in err

    def cells_done(runs: list[dict]) -> dict[str, float]:
        return {
            rest_tags(r)["cascadesweep.cell"]: rest_metrics(r).get("runs_done", 0.0)
            for r in runs
            if rest_tags(r).get("cascadesweep.role") == "cell"
        }

    behind = cells_done(mlflow_search(base, "pgrestart"))
    assert len(behind) < 12 or min(behind.values()) < 3  # MLflow missed what the store holds
    track = cli("track", str(path), "--tracking-uri", base)
    assert track.returncode == 0, track.stderr
    after = mlflow_search(base, "pgrestart")
    assert cells_done(after) == {c: 3.0 for c in cells_done(after)} and len(cells_done(after)) == 12
    # nothing logged before the restart was lost or duplicated
    ids_before = {r["info"]["run_id"] for r in before}
    ids_after = {r["info"]["run_id"] for r in after}
    assert ids_before <= ids_after
    parents = [r for r in after if rest_tags(r).get("cascadesweep.role") == "sweep"]
    assert len(parents) == 1 and parents[0]["info"]["status"] == "FINISHED"
    assert rest_metrics(parents[0])["runs_done"] == len(specs)
    for run in after:
        tags = rest_tags(run)
        if tags.get("cascadesweep.role") != "cell":
            continue
        L, eta, rule = (part.split("=")[1] for part in tags["cascadesweep.cell"].split(","))
        keys = [s.key for s in specs if s.cell["L"] == int(L) and s.cell["eta"] == float(eta)]
        value = 1.4 if rule == "abs1.4" else 2.5 * math.pi * float(eta)
        assert rest_metrics(run)["avalanches"] == count_avalanches(Path(cfg.store), keys, value)


def test_a_wrong_postgres_password_fails_before_any_run(tmp_path, stack):
    pg = stack.postgres
    assert check_tracking_database(pg.uri()) == []
    wrong = pg.uri(password="not-the-password")
    path = write_sweep(tmp_path, name="pgwrong", tracking={"uri": wrong})
    proc = cli("submit", str(path), "--no-progress")
    assert proc.returncode == 2, proc.stderr
    assert "tracking.uri: postgresql+psycopg://mlflow:***@127.0.0.1:" in proc.stderr
    assert f'password authentication failed for user "{pg.user}"' in proc.stderr
    assert "not-the-password" not in proc.stderr and "nothing was submitted" in proc.stderr
    assert not Path(load_sweep(path).store).exists()
    # an unknown database is refused the same way
    problems = check_tracking_database(pg.uri(database="nosuchdb"))
    assert len(problems) == 1 and 'database "nosuchdb" does not exist' in problems[0]
