"""Cluster settings: SLURM/PBS job scripts from the sweep file, scheduler reachability."""

from __future__ import annotations

import socket

import pytest
from sweep_helpers import free_port, write_sweep

from cascadesweep.sweep.cluster import SchedulerUnreachable, check_scheduler, jobqueue_cluster
from cascadesweep.sweep.config import load_sweep

JOBQUEUE = {
    "queue": "short",
    "account": "physics",
    "cores": 4,
    "memory": "8GB",
    "walltime": "02:30:00",
    "job_extra_directives": ["--constraint=avx2"],
    "job_script_prologue": ["module load python/3.11"],
}


@pytest.mark.parametrize("kind", ["slurm", "pbs"])
def test_batch_block_gives_a_valid_job_script(tmp_path, kind):
    cfg = load_sweep(
        write_sweep(tmp_path, cluster={"kind": kind, "workers": 3, "jobqueue": JOBQUEUE})
    )
    cluster = jobqueue_cluster(cfg.cluster, scheduler_options={"host": "127.0.0.1"})
    try:
        script = cluster.job_script()
        # the scheduler options given add to the dashboard's: loopback, a free port (not 8787,
        # which another cluster on the machine may hold)
        assert cluster.dashboard_link.startswith("http://127.0.0.1:"), cluster.dashboard_link
    finally:
        cluster.close()
    lines = script.splitlines()
    assert lines[0].startswith("#!")
    if kind == "slurm":
        for directive in (
            "#SBATCH -p short",
            "#SBATCH -A physics",
            "#SBATCH -t 02:30:00",
            "#SBATCH --constraint=avx2",
            "#SBATCH -n 1",
            "#SBATCH --cpus-per-task=4",
        ):
            assert directive in lines, (directive, script)
    else:
        for directive in (
            "#PBS -q short",
            "#PBS -A physics",
            "#PBS -l walltime=02:30:00",
            "#PBS --constraint=avx2",
        ):
            assert directive in lines, (directive, script)
    assert "module load python/3.11" in lines
    launch = next(line for line in lines if "distributed.cli.dask_worker" in line)
    # 4 cores -> 4 worker processes of one thread each
    assert "--nthreads 1" in launch and "--nworkers 4" in launch
    assert "tcp://127.0.0.1:" in launch


def test_check_scheduler_accepts_a_listening_port_and_names_a_dead_one():
    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen()
        check_scheduler(f"tcp://127.0.0.1:{server.getsockname()[1]}")
    port = free_port()
    with pytest.raises(SchedulerUnreachable, match=f"tcp://127.0.0.1:{port} is unreachable"):
        check_scheduler(f"tcp://127.0.0.1:{port}", timeout=1)
