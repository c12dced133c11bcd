"""Nothing listens beyond loopback, and a TLS scheduler works with the sweep file's certificates.

* the local cluster of a sweep (scheduler and dashboard in the client, each
  worker and its nanny in their own processes): every listening socket of
  every one of those processes is on 127.0.0.1 / ::1, read from the kernel
  (psutil's view of /proc/net);
* the ``dask scheduler`` / ``dask worker`` processes the tests start the same
  way docker-compose does;
* a ``tls://`` scheduler and worker with certificates made here (a CA and a
  node certificate from ``cryptography``): a plain client is turned away, and
  ``cascadesweep submit`` with ``cluster.security`` stores every run.
"""

from __future__ import annotations

import datetime as dt
import ipaddress
import time
from pathlib import Path

import dask
import psutil
import pytest
from sweep_helpers import (
    HOST,
    cli,
    free_port,
    running,
    scheduler_cmd,
    wait_for_port,
    worker_cmd,
    write_sweep,
)

from cascadesweep.sweep.config import load_sweep
from cascadesweep.sweep.plan import plan_runs

pytestmark = pytest.mark.integration

LOOPBACK = {"127.0.0.1", "::1"}


def _listening(procs: list[psutil.Process]) -> list[tuple[int, str, int]]:
    """(pid, ip, port) of every listening TCP socket of ``procs``."""
    out = []
    for p in procs:
        for conn in p.net_connections(kind="inet"):
            if conn.status == psutil.CONN_LISTEN:
                out.append((p.pid, conn.laddr.ip, conn.laddr.port))
    return out


def _cluster_processes(root: psutil.Process, expected: int, timeout: float = 60) -> list:
    deadline = time.monotonic() + timeout
    while True:
        kids = root.children(recursive=True)
        if len(kids) >= expected or time.monotonic() > deadline:
            return [root, *kids]
        time.sleep(0.2)


def test_local_cluster_listens_on_loopback_only(tmp_path: Path) -> None:
    from cascadesweep.sweep.cluster import open_client

    cfg = load_sweep(write_sweep(tmp_path, cluster={"kind": "local", "workers": 2}))
    with open_client(cfg, echo=lambda m: None) as client:
        info = client.scheduler_info(n_workers=-1)
        assert len(info["workers"]) == 2
        procs = _cluster_processes(psutil.Process(), expected=2)
        sockets = _listening(procs)
        worker_ports = {int(a.rsplit(":", 1)[1]) for a in info["workers"]}
        dashboard = int(client.dashboard_link.split(":")[2].split("/")[0])
    listening_ports = {port for _, _, port in sockets}
    # the scheduler, its dashboard and both workers are among what was found ...
    assert worker_ports | {dashboard} <= listening_ports, (sockets, worker_ports, dashboard)
    # ... and nothing listens beyond loopback
    exposed = [s for s in sockets if s[1] not in LOOPBACK]
    assert not exposed, exposed


def test_helper_scheduler_and_worker_listen_on_loopback_only(tmp_path: Path) -> None:
    port = free_port()
    with running(scheduler_cmd(port), tmp_path / "scheduler.log") as sched:
        wait_for_port(port, sched)
        with running(worker_cmd(port, "w1"), tmp_path / "w1.log") as worker:
            procs = _cluster_processes(psutil.Process(worker.pid), expected=1)
            deadline = time.monotonic() + 60
            sockets = _listening([psutil.Process(sched.pid), *procs])
            while len({s[0] for s in sockets}) < 2 and time.monotonic() < deadline:
                time.sleep(0.3)  # the worker process opens its listener after it starts
                sockets = _listening([psutil.Process(sched.pid), *procs])
    assert any(p == port for _, _, p in sockets)
    assert len({pid for pid, _, _ in sockets}) >= 2, sockets  # the scheduler and the worker
    exposed = [s for s in sockets if s[1] not in LOOPBACK]
    assert not exposed, exposed


# -- TLS ---------------------------------------------------------------------------------------


def _certificates(folder: Path) -> dict[str, Path]:
    """A CA and a certificate it signs for 127.0.0.1 (server and client use), as PEM files."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    now = dt.datetime.now(dt.UTC)

    def name(cn: str) -> x509.Name:
        return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, cn)])

    ca_usage = x509.KeyUsage(
        digital_signature=True, key_cert_sign=True, crl_sign=True, content_commitment=False,
        key_encipherment=False, data_encipherment=False, key_agreement=False,
        encipher_only=False, decipher_only=False,
    )  # fmt: skip
    eku = ExtendedKeyUsageOID
    usage = x509.ExtendedKeyUsage([eku.SERVER_AUTH, eku.CLIENT_AUTH])
    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca = (
        x509.CertificateBuilder()
        .subject_name(name("cascadesweep test CA"))
        .issuer_name(name("cascadesweep test CA"))
        .public_key(ca_key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(minutes=5))
        .not_valid_after(now + dt.timedelta(days=1))
        .add_extension(x509.BasicConstraints(ca=True, path_length=None), critical=True)
        .add_extension(ca_usage, critical=True)
        .sign(ca_key, hashes.SHA256())
    )
    key = ec.generate_private_key(ec.SECP256R1())
    cert = (
        x509.CertificateBuilder()
        .subject_name(name("127.0.0.1"))
        .issuer_name(ca.subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(minutes=5))
        .not_valid_after(now + dt.timedelta(days=1))
        .add_extension(
            x509.SubjectAlternativeName(
                [x509.DNSName("localhost"), x509.IPAddress(ipaddress.ip_address(HOST))]
            ),
            critical=False,
        )
        .add_extension(usage, critical=False)
        .sign(ca_key, hashes.SHA256())
    )
    pem = serialization.Encoding.PEM
    files = {"ca": folder / "ca.pem", "cert": folder / "node.pem", "key": folder / "node.key"}
    files["ca"].write_bytes(ca.public_bytes(pem))
    files["cert"].write_bytes(cert.public_bytes(pem))
    files["key"].write_bytes(
        key.private_bytes(pem, serialization.PrivateFormat.PKCS8, serialization.NoEncryption())
    )
    return files


def test_tls_scheduler_with_the_sweep_files_certificates(tmp_path: Path) -> None:
    from distributed import Client

    certs = _certificates(tmp_path)
    tls = ["--tls-ca-file", str(certs["ca"]), "--tls-cert", str(certs["cert"]),
           "--tls-key", str(certs["key"])]  # fmt: skip
    port = free_port()
    address = f"tls://{HOST}:{port}"
    sched_cmd = [*scheduler_cmd(port), "--protocol", "tls", *tls]
    with running(sched_cmd, tmp_path / "scheduler.log") as sched:
        wait_for_port(port, sched)
        work_cmd = [*worker_cmd(port, "w1"), "--protocol", "tls", *tls]
        work_cmd[work_cmd.index(f"tcp://{HOST}:{port}")] = address
        with running(work_cmd, tmp_path / "w1.log"):
            # without certificates a client is turned away
            with pytest.raises(Exception):  # noqa: B017 - distributed raises several kinds
                # not the process's default: a refused client may stay registered and set
                # (distributed's clean-up of a failed start depends on where it failed)
                Client(address, timeout="5s", set_as_default=False)
            path = write_sweep(
                tmp_path,
                name="tls",
                cluster={
                    "kind": "address",
                    "address": address,
                    "security": {
                        "tls_ca_file": "ca.pem",  # relative to the sweep file
                        "tls_client_cert": "node.pem",
                        "tls_client_key": "node.key",
                    },
                },
            )
            valid = cli("validate", str(path))
            assert valid.returncode == 0, valid.stderr
            proc = cli("submit", str(path), "--no-track", "--no-progress", timeout=600)
    assert proc.returncode == 0, proc.stderr
    cfg = load_sweep(path)
    planned = len(plan_runs(cfg))
    assert f"{planned}/{planned} runs stored" in proc.stdout
    assert f"scheduler {address}" in proc.stderr
    stored = list((Path(cfg.store) / "complete").glob("*/zarr.json"))
    assert len(stored) == planned
    # the sweep's client (cascadesweep.sweep.cluster.open_client) leaves no distributed
    # scheduler in this process's dask config (later in-process computations would ask for it)
    assert dask.config.get("scheduler", None) is None
