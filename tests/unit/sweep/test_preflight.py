"""Pre-flight checks of submit that need no running component (the rest: tests/integration)."""

from __future__ import annotations

import json
import socket
from pathlib import Path

import pytest
import yaml

from cascadesweep.credentials import redact
from cascadesweep.sweep.config import load_sweep, parse_sweep
from cascadesweep.sweep.document import SweepConfigError
from cascadesweep.sweep.preflight import (
    PreflightError,
    check_cluster,
    check_store,
    check_submit_ready,
    check_tracking_database,
)

BASE = {
    "name": "pf",
    "grid": {"L": [8], "eta": [0.1], "thresholds": [{"factor": 2.5}]},
    "store": "data/pf.zarr",
}


def _cfg(tmp_path: Path, **changes) -> object:
    doc = {**json.loads(json.dumps(BASE)), **changes}
    path = tmp_path / "pf.yaml"
    path.write_text(yaml.safe_dump(doc))
    return load_sweep(path)


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_redact_hides_passwords_only():
    assert redact("postgresql://u:secret@h:5432/db") == "postgresql://u:***@h:5432/db"
    assert redact("postgresql+psycopg://u:p%40ss@h/db") == "postgresql+psycopg://u:***@h/db"
    assert redact("http://127.0.0.1:5000") == "http://127.0.0.1:5000"


def test_a_database_that_does_not_answer_is_an_outage_not_bad_input():
    uri = f"postgresql+psycopg://u:p@127.0.0.1:{_closed_port()}/db"
    assert check_tracking_database(uri) == []
    assert check_tracking_database("http://127.0.0.1:1") == []  # HTTP: the tracker's business
    assert check_tracking_database("sqlite:////tmp/x.db") == []


def test_a_local_store_that_cannot_be_created_is_refused(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    cfg = _cfg(tmp_path, store=str(blocker / "sub" / "pf.zarr"))
    assert check_store(cfg) == [
        f"store: cannot create {cfg.store!r}: {str(blocker)!r} is a file, not a folder"
    ]
    assert check_store(_cfg(tmp_path)) == []  # a store that does not exist yet is fine


def test_a_store_protocol_that_is_not_usable_here_is_reported(tmp_path, monkeypatch):
    import fsspec

    def unusable(protocol):
        raise ImportError(f"Install s3fs to access {protocol}")

    cfg = _cfg(tmp_path, store="s3://bucket/x.zarr")
    monkeypatch.setattr(fsspec, "get_filesystem_class", unusable)
    (problem,) = check_store(cfg)
    assert problem.startswith("store: protocol 's3' of 's3://bucket/x.zarr' is not usable")


def test_slurm_without_its_commands_and_every_problem_at_once(tmp_path, monkeypatch):
    monkeypatch.setenv("PATH", str(tmp_path))  # no sinfo, no sbatch
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    cfg = _cfg(
        tmp_path,
        store=str(blocker / "pf.zarr"),
        tracking={"uri": f"sqlite:///{blocker}/sub/mlflow.db"},
        cluster={"kind": "slurm", "jobqueue": {"queue": "debug"}},
    )
    assert check_cluster(cfg) == [
        "cluster.kind: slurm needs sinfo, sbatch on PATH (run submit on a login node of the "
        "cluster)"
    ]
    with pytest.raises(PreflightError) as err:
        check_submit_ready(cfg)
    text = str(err.value)
    assert "'pf' cannot be submitted (3 problems; nothing was submitted)" in text
    assert "\n  store: cannot create" in text and "\n  cluster.kind: slurm needs" in text
    assert "\n  tracking.uri: cannot create" in text


def test_more_local_workers_than_cpus_unless_forced(tmp_path):
    from cascadesweep.sweep.cluster import usable_cpus

    cfg = _cfg(tmp_path, cluster={"kind": "local", "workers": usable_cpus() + 1})
    (problem,) = check_cluster(cfg)
    assert problem.startswith(f"cluster.workers: {usable_cpus() + 1} local workers")
    assert check_cluster(cfg, force=True) == []


def test_an_address_that_does_not_answer(tmp_path):
    address = f"tcp://127.0.0.1:{_closed_port()}"
    (problem,) = check_cluster(_cfg(tmp_path, cluster={"kind": "address", "address": address}))
    assert problem.startswith(f"cluster.address: scheduler {address} is unreachable")
    assert check_cluster(_cfg(tmp_path)) == []  # local: nothing to check


def test_store_options_stay_out_of_dumps_digests_and_mlflow(tmp_path):
    opts = {"endpoint_url": "http://127.0.0.1:9000", "secret": "s3cr3t"}
    cfg = _cfg(tmp_path, store="s3://bucket/pf.zarr", store_options=opts)
    assert cfg.store_options == opts
    assert "store_options" not in cfg.model_dump() and "s3cr3t" not in cfg.model_dump_json()
    plain = _cfg(tmp_path, store="s3://bucket/pf.zarr")
    assert cfg.digest == plain.digest  # where the bytes live does not change the sweep
    again = cfg.with_overrides(workers=3)
    assert again.store_options == opts  # survives command-line overrides
    (warning,) = [w for w in cfg.warnings() if "store_options" in w]
    assert warning.startswith("store_options.secret: a credential in the sweep file")


def test_store_options_need_a_url_store():
    with pytest.raises(SweepConfigError, match="store_options: only URL stores"):
        parse_sweep(yaml.safe_dump({**BASE, "store_options": {"anon": True}}))


@pytest.mark.parametrize("command", ["validate", "submit"])
def test_the_cli_lists_every_preflight_problem_in_one_error(tmp_path, command):
    """Local and service checks together: one message, exit 2, nothing written or submitted."""
    import os
    import sys

    from sweep_helpers import cli

    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    path = tmp_path / "pf.yaml"
    doc = {
        **BASE,
        "store": str(blocker / "pf.zarr"),
        "cluster": {"kind": "slurm", "jobqueue": {"queue": "debug"}},
    }
    path.write_text(yaml.safe_dump(doc))
    env = {**os.environ, "PATH": str(Path(sys.executable).parent)}  # no sinfo, no sbatch
    # validate checks the default tracking file beside the store too; submit --no-track does not
    args = ["--no-track", "--no-progress"] if command == "submit" else []
    proc = cli(command, str(path), *args, env=env)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("error:") == 1
    n = 2 if command == "submit" else 3
    assert f"'pf' cannot be submitted ({n} problems; nothing was submitted)" in proc.stderr
    assert "store: cannot create" in proc.stderr
    assert ("tracking.uri: cannot create" in proc.stderr) == (command == "validate")
    assert "cluster.kind: slurm needs sinfo, sbatch on PATH" in proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a-file", "pf.yaml"]
