"""MLflow tracking on a real SQLite store: parent run by tag, child runs upserted, failures."""

from __future__ import annotations

import pytest
from sweep_helpers import free_port, write_sweep

from cascadesweep.errors import TrackingUnavailable
from cascadesweep.sweep.config import load_sweep
from cascadesweep.sweep.plan import plan_runs
from cascadesweep.sweep.tracking import TAG_CELL, SweepTracker, get_sweep_run_id
from cascadesweep.sweep.ui import ui_command
from cascadesweep.tracking.client import (
    TAG_ROLE,
    TAG_SWEEP,
    check_tracking,
    tracking_client,
    upsert_child_run,
)


def _fake_summaries(specs, per_rule):
    out = {}
    for spec in specs:
        rules = sorted(spec.cell["rules"], key=spec.cell["rules"].get)
        values = [spec.cell["rules"][r] for r in rules]
        out[spec.key] = {
            "key": spec.key,
            "L": spec.cell["L"],
            "eta": spec.cell["eta"],
            "seed": spec.seed,
            "thresholds": values,
            "rules": rules,
            "n_avalanches": [per_rule] * len(values),
            "dropped": [0] * len(values),
            "kernel_seconds": 2.0,
            "particle_updates": 1e6,
        }
    return out


@pytest.fixture(scope="module")
def tracked(tmp_path_factory):
    d = tmp_path_factory.mktemp("track")
    cfg = load_sweep(write_sweep(d, grid={"L": [8], "eta": [0.1, 0.2], "seeds": 2}))
    return cfg


def test_tracker_logs_parent_and_cells_idempotently(tracked):
    cfg = tracked
    specs = plan_runs(cfg)
    half = _fake_summaries(specs[::2], 5)
    tracker = SweepTracker(cfg)
    assert tracker.start()
    tracker.sync(specs, half)
    tracker.finish("KILLED")
    client = tracking_client(cfg.tracking_uri)
    exp = client.get_experiment_by_name(cfg.name)
    runs = client.search_runs([exp.experiment_id])
    parents = [r for r in runs if r.data.tags.get(TAG_ROLE) == "sweep"]
    cells = [r for r in runs if r.data.tags.get(TAG_ROLE) == "cell"]
    assert len(parents) == 1 and parents[0].info.status == "KILLED"
    assert parents[0].data.tags[TAG_SWEEP] == cfg.name
    assert len(cells) == 1 * 2 * 2  # L x eta x rules
    assert {r.data.tags["mlflow.parentRunId"] for r in cells} == {parents[0].info.run_id}
    assert all(
        r.data.metrics["runs_done"] == 1 and r.data.metrics["runs_planned"] == 2 for r in cells
    )
    assert all(r.data.metrics["avalanches"] == 5 for r in cells)
    artifacts = {a.path for a in client.list_artifacts(parents[0].info.run_id, "config")}
    assert artifacts == {
        f"config/{cfg.source_path.name}", "config/resolved.json", "config/overrides.txt"
    }  # fmt: skip

    # a second session finds the same parent and children and completes them
    full = _fake_summaries(specs, 5)
    again = SweepTracker(cfg)
    assert again.start() and again.parent_run_id == parents[0].info.run_id
    again.sync(specs, full)
    again.finish()
    runs = client.search_runs([exp.experiment_id])
    assert len(runs) == 1 + 4
    cells = [r for r in runs if r.data.tags.get(TAG_ROLE) == "cell"]
    assert all(
        r.data.metrics["runs_done"] == 2
        and r.data.metrics["avalanches"] == 10
        and r.info.status == "FINISHED"
        for r in cells
    )
    one = cells[0]
    history = client.get_metric_history(one.info.run_id, "runs_done")
    assert [(m.step, m.value) for m in history] == [(1, 1.0), (2, 2.0)]
    # re-syncing unchanged counts logs nothing new
    third = SweepTracker(cfg)
    assert third.start()
    third.sync(specs, full)
    assert len(client.get_metric_history(one.info.run_id, "runs_done")) == 2
    assert one.data.tags[TAG_CELL].startswith("L=8,eta=")


def test_reusable_functions_for_other_jobs(tracked):
    cfg = tracked
    client = tracking_client(cfg.tracking_uri)
    parent = get_sweep_run_id(client, cfg)
    assert parent == get_sweep_run_id(client, cfg, create=False)
    exp_id = client.get_run(parent).info.experiment_id
    cell = {"role": "aggregate", "key": "eta=0.1,rule=c2.5", "params": {"eta": 0.1}}
    a = upsert_child_run(client, exp_id, parent, **cell, metrics={"D": 2.1})
    b = upsert_child_run(client, exp_id, parent, **cell, metrics={"D": 2.2}, step=1)  # same run
    assert a == b
    assert client.get_run(a).data.metrics["D"] == 2.2
    assert client.get_run(a).data.params == {"eta": "0.1"}


def test_unreachable_server_disables_tracking_without_raising(tmp_path):
    port = free_port()
    cfg = load_sweep(write_sweep(tmp_path, tracking={"uri": f"http://127.0.0.1:{port}"}))
    with pytest.raises(TrackingUnavailable, match="unreachable"):
        check_tracking(cfg.tracking_uri, timeout=1)
    notes: list[str] = []
    tracker = SweepTracker(cfg, echo=notes.append)
    assert not tracker.start()
    assert not tracker.active and "unreachable" in (tracker.error or "")
    tracker.sync(plan_runs(cfg), {})  # no-op, no exception
    tracker.finish()
    assert len(notes) == 1 and "cascadesweep sync" in notes[0]


def test_ui_command_serves_the_sqlite_store_on_loopback(tracked):
    cmd = ui_command(tracked, port=5123)
    assert cmd is not None
    assert cmd[cmd.index("--backend-store-uri") + 1] == tracked.tracking_uri
    assert cmd[cmd.index("--host") + 1] == "127.0.0.1"
    assert cmd[cmd.index("--port") + 1] == "5123"
    http = tracked.with_overrides(tracking_uri="http://127.0.0.1:5000")
    assert ui_command(http) is None
