"""Sweeps on a real single-node SLURM (tests/fixtures/slurm_helpers.py) through dask-jobqueue.

The cluster block and the commands come from the SLURM how-to (docs/how-to/slurm.md), so the
documentation is what runs. Worker jobs are seen in ``squeue``; the store they
write equals, run for run and byte for byte (timings aside), the store of the
same sweep on the local cluster.
"""

from __future__ import annotations

import re
import subprocess
import time
from pathlib import Path

import pytest
import yaml
from process_helpers import listening_addresses, tree_pids, wait_until
from sweep_helpers import BIN, assert_same_run, cli, reference_store, stored_keys, write_sweep

from cascadesweep.storage.store import RunStore
from cascadesweep.sweep.config import load_sweep
from cascadesweep.sweep.plan import plan_runs

pytestmark = [pytest.mark.integration, pytest.mark.slurm, pytest.mark.timeout(600)]

SLURM_PAGE = Path(__file__).resolve().parents[2] / "docs" / "how-to" / "slurm.md"
# Heavier runs (about 0.3-1 s each) so that a cancelled job lands mid-sweep.
FAULT_MODEL = {"perturbations": 60, "warmup": 500, "trace_frames": 100, "sample_every": 50}


def readme_slurm_section() -> tuple[dict, list[str]]:
    """The cluster block (yaml) and the commands (bash) of the SLURM how-to page."""
    section = SLURM_PAGE.read_text()
    blocks = re.findall(r"```(\w+)\n(.*?)```", section, flags=re.S)
    block = next(body for lang, body in blocks if lang == "yaml")
    commands = next(body for lang, body in blocks if lang == "bash")
    lines = [line.split("#", 1)[0].strip() for line in commands.splitlines()]
    return yaml.safe_load(block), [line for line in lines if line]


def _sweep(directory: Path, cluster: dict | None, **changes) -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    extra = {"cluster": cluster} if cluster is not None else {}
    return write_sweep(directory, name="sweep", tracking={"enabled": False}, **extra, **changes)


def _run_readme_command(line: str, path: Path, cwd: Path, **kw) -> subprocess.Popen[str]:
    words = line.split()
    assert words[0] == "cascadesweep", line
    args = [str(path) if w == "sweep.yaml" else w for w in words[1:]]
    return subprocess.Popen(
        [str(BIN / "cascadesweep"), *args], cwd=cwd, text=True,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, **kw,
    )  # fmt: skip


def test_readme_sweep_on_slurm_equals_the_local_cluster_store(tmp_path, slurm):
    block, commands = readme_slurm_section()
    assert block["cluster"]["kind"] == "slurm" and block["cluster"]["jobqueue"]["queue"] == "debug"
    assert [c.split()[1] for c in commands] == ["validate", "submit", "status"]
    path = _sweep(tmp_path / "slurm", block["cluster"])
    # the daemons listen on loopback only
    assert slurm.listening() and all(a.startswith("127.0.0.1:") for a in slurm.listening())

    seen_jobs: dict[str, set[str]] = {}
    outputs = {}
    bound: set[str] = set()
    for line in commands:
        proc = _run_readme_command(line, path, tmp_path / "slurm")
        if line.split()[1] == "submit":
            while proc.poll() is None:
                for job in slurm.jobs():
                    seen_jobs.setdefault(job["id"], set()).add(job["state"])
                # the scheduler (in the client), its dashboard, the workers and theirs
                pids = [*tree_pids(proc), *(p.pid for p in slurm.job_processes())]
                bound.update(listening_addresses(pids))
                time.sleep(0.3)
        out, err = proc.communicate(timeout=600)
        assert proc.returncode == 0, f"{line}:\n{err}\n{slurm.log('slurmctld')}"
        outputs[line.split()[1]] = (out, err)
    # the workers were SLURM jobs, two of them running at once
    running = [j for j, states in seen_jobs.items() if "RUNNING" in states]
    assert len(running) >= 2, seen_jobs
    assert len(bound) >= 4 and all(a.startswith("127.0.0.1:") for a in bound), bound
    submit_out, submit_err = outputs["submit"]
    assert "slurm cluster, 2 jobs" in submit_err
    assert "12/12 runs stored (12 computed now)" in submit_out
    assert "runs: 12/12 complete" in outputs["status"][0]
    logs = list((tmp_path / "slurm" / "slurm-logs").glob("*.err"))
    assert len(logs) >= 2  # the jobs' output landed where the how-to says

    # the same file on the local cluster: the same runs, the same bytes
    local = _sweep(tmp_path / "local", None)
    proc = cli("submit", str(local), "--no-progress")
    assert proc.returncode == 0, proc.stderr
    cfg = load_sweep(path)
    keys = sorted(s.key for s in plan_runs(cfg))
    slurm_store, local_store = Path(cfg.store), Path(load_sweep(local).store)
    assert stored_keys(slurm_store) == stored_keys(local_store) == keys
    for key in keys:
        assert_same_run(slurm_store, local_store, key)


def test_a_cancelled_worker_job_is_replaced_and_no_run_is_lost(tmp_path, slurm):
    block, _ = readme_slurm_section()
    grid = {"L": [8, 12], "eta": [0.1, 0.2], "seeds": 6}
    path = _sweep(tmp_path / "slurm", block["cluster"], model=FAULT_MODEL, grid=grid, retries=2)
    cfg = load_sweep(path)
    keys = sorted(s.key for s in plan_runs(cfg))
    # a lost worker is given up after 2 s (default 15 s), so the replacement comes quickly
    env_extra = {"DASK_DISTRIBUTED__DEPLOY__LOST_WORKER_TIMEOUT": "2s"}
    import os

    proc = _run_readme_command(
        "cascadesweep submit sweep.yaml --no-progress", path, tmp_path / "slurm",
        env={**os.environ, **env_extra},
    )  # fmt: skip
    store = RunStore(cfg.store)

    def two_running_and_some_runs() -> list[str]:
        assert proc.poll() is None, proc.communicate()
        jobs = [j["id"] for j in slurm.jobs() if j["state"] == "RUNNING"]
        done = len(store.complete_keys()) if store.exists() else 0
        return jobs if len(jobs) >= 2 and done >= 1 else []

    first = wait_until(two_running_and_some_runs, 300, "two worker jobs never ran", 0.1)
    victim = first[0]
    done_at_cancel = len(store.complete_keys())
    assert slurm.run("scancel", victim).returncode == 0
    seen: set[str] = set(first)
    while proc.poll() is None:
        seen.update(j["id"] for j in slurm.jobs())
        time.sleep(0.3)
    out, err = proc.communicate()
    assert proc.returncode == 0, err
    assert done_at_cancel < len(keys), "the job was cancelled after the sweep"
    assert victim not in {j["id"] for j in slurm.jobs()}
    replacements = seen - set(first)
    assert replacements, f"no replacement job was submitted (jobs seen: {sorted(seen)})\n{err}"
    assert f"batch job {victim}" in err and "submitting a replacement" in err
    assert f"{len(keys)}/{len(keys)} runs stored" in out
    # no run lost, none stored twice, every one identical to a serial computation
    assert stored_keys(Path(cfg.store)) == keys
    assert RunStore(cfg.store).complete_keys() == set(keys)
    ref = reference_store(cfg, tmp_path / "ref.zarr")
    for key in keys:
        assert_same_run(Path(cfg.store), ref, key)


def test_a_partition_that_does_not_exist_fails_before_any_job(tmp_path, slurm):
    block, _ = readme_slurm_section()
    cluster = {**block["cluster"], "jobqueue": {**block["cluster"]["jobqueue"], "queue": "nope"}}
    path = _sweep(tmp_path / "bad", cluster)
    proc = cli("submit", str(path), "--no-progress", cwd=tmp_path / "bad")
    assert proc.returncode == 2, proc.stderr
    assert "cluster.jobqueue.queue: partition 'nope' does not exist" in proc.stderr
    assert "(partitions: debug)" in proc.stderr and "nothing was submitted" in proc.stderr
    assert proc.stderr.count("error:") == 1
    assert slurm.jobs() == []
    assert not Path(load_sweep(path).store).exists()  # nothing written either


def test_a_worker_job_slurm_would_refuse_fails_before_any_job(tmp_path, slurm):
    block, _ = readme_slurm_section()
    jobqueue = {**block["cluster"]["jobqueue"], "memory": "100TB"}
    path = _sweep(tmp_path / "big", {**block["cluster"], "jobqueue": jobqueue})
    proc = cli("submit", str(path), "--no-progress", cwd=tmp_path / "big")
    assert proc.returncode == 2, proc.stderr
    assert "cluster.jobqueue: SLURM refuses the worker job" in proc.stderr
    assert slurm.jobs() == []
