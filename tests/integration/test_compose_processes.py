"""docker-compose.yml without Docker: its services as plain processes on 127.0.0.1.

tests/fixtures/compose_helpers.py reads the compose file and starts PostgreSQL, MLflow,
the Dask scheduler and the workers (``deploy.replicas`` of them, sharing the
``data`` volume) with the file's commands and environment, then runs the
``submit`` service's command, as ``docker-compose up -d`` and ``docker-compose
run --rm submit`` would. The quickstart is shrunk to the same shape (same file,
same store, same rules; smaller grid and runs) in the ``configs`` volume, which
starts as a copy of the repository's ``configs/``.
"""

from __future__ import annotations

import pytest
import yaml
from process_helpers import wait_until
from sweep_helpers import mlflow_search, n_workers, rest_metrics, rest_tags

from cascadesweep.storage.store import RunStore
from cascadesweep.sweep.config import load_sweep
from cascadesweep.sweep.plan import plan_runs

pytestmark = [pytest.mark.integration, pytest.mark.compose, pytest.mark.timeout(900)]

SMALL = {
    "grid": {"L": [8, 12], "eta": [0.1, 0.2], "seeds": 2},
    "model": {"perturbations": 4, "warmup": 200, "trace_frames": 100, "sample_every": 50},
}


def test_quickstart_through_the_compose_services(compose_stack):
    stack = compose_stack
    assert stack.replicas("worker") == 2
    quickstart = stack.root / "configs" / "quickstart.yaml"
    doc = yaml.safe_load(quickstart.read_text())
    for section, values in SMALL.items():
        doc[section].update(values)
    quickstart.write_text(yaml.safe_dump(doc, sort_keys=False))

    stack.start("scheduler")
    stack.start("worker")
    try:
        port = int(stack.address("scheduler", 8786).split(":")[1])
        wait_until(lambda: n_workers(port) == 2, 180, "the two workers did not connect", 0.5)
        assert all(a.startswith("127.0.0.1:") for a in stack.listening()), stack.listening()
        proc = stack.run("submit")
        assert proc.returncode == 0, proc.stderr
    finally:
        stack.stop("worker")
        stack.stop("scheduler")

    # the store is in the data volume, where the compose file puts it
    cfg = load_sweep(quickstart)
    assert cfg.store == str(stack.root / "data" / "quickstart.zarr")
    specs = plan_runs(cfg)
    assert len(specs) == 8
    assert f"{len(specs)}/{len(specs)} runs stored ({len(specs)} computed now)" in proc.stdout
    assert RunStore(cfg.store).complete_keys() == {s.key for s in specs}
    # the submit service reached the scheduler and MLflow by their service names
    assert f"scheduler tcp://{stack.address('scheduler', 8786)}" in proc.stderr
    runs = mlflow_search(f"http://{stack.address('mlflow', 5000)}", "quickstart")
    roles = [rest_tags(r).get("cascadesweep.role") for r in runs]
    assert roles.count("sweep") == 1 and roles.count("cell") == 8
    for run in runs:
        if rest_tags(run).get("cascadesweep.role") == "cell":
            assert rest_metrics(run)["runs_done"] == 2 and run["info"]["status"] == "FINISHED"
    # MLflow's artifacts landed in the mlartifacts volume, its records in PostgreSQL
    assert list((stack.root / "mlartifacts").rglob("quickstart.yaml"))
    names = {r[0] for r in stack.postgres.query("SELECT name FROM experiments")}
    assert "quickstart" in names


def test_compose_translation_is_only_network_and_volumes(compose_stack):
    """Every command differs from the file only by the documented translation."""
    stack = compose_stack
    raw = yaml.safe_load((stack._compose_dir / "docker-compose.yml").read_text())["services"]
    for name, svc in stack.services.items():
        if "command" not in svc:
            continue
        ran, written = stack.command(name), raw[name]["command"]
        assert len(ran) == len(written), name
        for got, want in zip(ran, written, strict=True):
            want = str(want)
            if got != want:  # a translated argument names an address, a port or a path
                assert "127.0.0.1" in got or got.isdigit() or got.startswith(str(stack.root)), (
                    name,
                    want,
                    got,
                )
