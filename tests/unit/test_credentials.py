"""Credentials in URIs are redacted everywhere they could be shown, and http basic auth works.

:func:`cascadesweep.credentials.redact` on the URI forms people write
(PostgreSQL, MySQL, http basic auth, passwords with ``@`` ``:`` ``/`` in them,
query-string tokens); the tracking probe against a real HTTP server on
127.0.0.1 that demands basic auth (the ``user:pass@host`` form was misread
as an unreachable host); ``validate`` and the schema's errors through the
real CLI entry point, grepped for the password.
"""

from __future__ import annotations

import base64
import http.server
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest
import yaml
from bad_input import invoke

from cascadesweep.credentials import MASK, redact, redact_data, split_userinfo
from cascadesweep.errors import TrackingUnavailable
from cascadesweep.sweep.tracking import SweepTracker
from cascadesweep.tracking.client import check_tracking

SECRET = "Zq7hunter2"


@pytest.mark.parametrize(
    ("uri", "expected"),
    [
        (f"postgresql://mlflow:{SECRET}@db:5432/mlflow", "postgresql://mlflow:***@db:5432/mlflow"),
        (f"postgresql+psycopg://u:{SECRET}@127.0.0.1/db", "postgresql+psycopg://u:***@127.0.0.1/db"),
        (f"mysql+pymysql://root:{SECRET}@h/db?charset=utf8", "mysql+pymysql://root:***@h/db?charset=utf8"),
        (f"http://alice:{SECRET}@127.0.0.1:5000", "http://alice:***@127.0.0.1:5000"),
        (f"https://alice:{SECRET}@mlflow.lab.org/", "https://alice:***@mlflow.lab.org/"),
        (f"http://alice:{SECRET}@x@127.0.0.1:5000", "http://alice:***@127.0.0.1:5000"),  # raw '@'
        (f"postgresql://u:a/{SECRET}:b@h/db", "postgresql://u:***@h/db"),  # raw '/' and ':'
        (f"postgresql://u:p%40{SECRET}@h/db", "postgresql://u:***@h/db"),  # percent-encoded
        (f"postgresql://u@h/db?password={SECRET}&sslmode=require",
         "postgresql://u@h/db?password=***&sslmode=require"),
        (f"s3://bucket/x?X-Amz-Signature={SECRET}", "s3://bucket/x?X-Amz-Signature=***"),
        (f"https://h/api?access_token={SECRET}", "https://h/api?access_token=***"),
    ],
)  # fmt: skip
def test_redact_hides_the_secret_and_keeps_the_rest(uri: str, expected: str) -> None:
    assert redact(uri) == expected
    assert SECRET not in redact(uri)


@pytest.mark.parametrize(
    "text",
    [
        "sqlite:////tmp/x/mlflow.db",
        "http://127.0.0.1:5000/health",
        "postgresql://mlflow@db/mlflow",
        "file:///tmp/mlruns",
        "s3://bucket/prefix/sweep.zarr",
        "contact alice@example.org, port 5000",
        "grid.L.1: Input should be a valid integer (got 'a=b')",
    ],
)
def test_redact_leaves_text_without_secrets_alone(text: str) -> None:
    assert redact(text) == text


def test_redact_in_messages_quoted_and_in_json() -> None:
    text = (
        f"tracking.uri: port out of range (got 'postgresql://u:{SECRET}@h:99999/db'); "
        f'"uri": "http://a:{SECRET}@h:5000" and again http://b:{SECRET}@h2'
    )
    out = redact(text)
    assert SECRET not in out
    assert out.count(f":{MASK}@") == 3
    assert "h:99999/db" in out and "h2" in out
    data = {"tracking": {"uri": f"http://a:{SECRET}@h"}, "seeds": [1, 2], "store": "/x"}
    assert redact_data(data) == {
        "tracking": {"uri": "http://a:***@h"},
        "seeds": [1, 2],
        "store": "/x",
    }


def test_split_userinfo() -> None:
    assert split_userinfo(f"http://alice:{SECRET}@127.0.0.1:5000/p") == (
        "http://127.0.0.1:5000/p",
        ("alice", SECRET),
    )
    assert split_userinfo("http://u:p%40ss@h") == ("http://h", ("u", "p@ss"))
    assert split_userinfo("http://127.0.0.1:5000") == ("http://127.0.0.1:5000", None)


@pytest.fixture
def basic_auth_server() -> Iterator[tuple[int, list[str]]]:
    """A real HTTP server on 127.0.0.1 whose /health demands basic auth alice:SECRET."""
    seen: list[str] = []
    good = "Basic " + base64.b64encode(f"alice:{SECRET}".encode()).decode()

    class Handler(http.server.BaseHTTPRequestHandler):
        def do_GET(self) -> None:
            seen.append(self.headers.get("Authorization", ""))
            ok = self.path == "/health" and self.headers.get("Authorization") == good
            self.send_response(200 if ok else 401)
            self.end_headers()
            self.wfile.write(b"OK" if ok else b"unauthorized")

        def log_message(self, *args: object) -> None:
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield int(server.server_address[1]), seen
    finally:
        server.shutdown()
        server.server_close()
        thread.join(timeout=5)


def test_http_user_password_form_is_basic_auth_not_a_host(basic_auth_server) -> None:
    port, seen = basic_auth_server
    check_tracking(f"http://alice:{SECRET}@127.0.0.1:{port}")  # answers: no exception
    assert seen == ["Basic " + base64.b64encode(f"alice:{SECRET}".encode()).decode()]
    with pytest.raises(TrackingUnavailable) as info:
        check_tracking(f"http://alice:wrong{SECRET}@127.0.0.1:{port}")
    assert "401" in str(info.value) and SECRET not in str(info.value)
    assert "alice:***@127.0.0.1" in str(info.value)


def test_unreachable_tracking_message_has_no_password(tmp_path: Path) -> None:
    import socket

    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(TrackingUnavailable) as info:
        check_tracking(f"http://alice:{SECRET}@127.0.0.1:{port}", timeout=2)
    assert SECRET not in str(info.value)
    assert f"alice:***@127.0.0.1:{port}" in str(info.value)


def test_tracking_disabled_note_has_no_password(tmp_path: Path) -> None:
    import socket

    from cascadesweep.sweep.config import parse_sweep

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    text = yaml.safe_dump({**_sweep(), "tracking": {"uri": f"http://a:{SECRET}@127.0.0.1:{port}"}})
    notes: list[str] = []
    tracker = SweepTracker(parse_sweep(text, tmp_path / "s.yaml"), echo=notes.append)
    assert tracker.start() is False
    assert len(notes) == 1 and "tracking disabled" in notes[0]
    assert SECRET not in notes[0] and SECRET not in str(tracker.error)
    assert f"a:***@127.0.0.1:{port}" in notes[0]


def _sweep() -> dict[str, object]:
    return {
        "name": "sec",
        "grid": {"L": [8], "eta": [0.2], "thresholds": [{"factor": 2.5}], "seeds": 1},
        "model": {"perturbations": 2, "warmup": 10, "trace_frames": 10, "sample_every": 10},
        "store": "data/sec.zarr",
        "cluster": {"kind": "local", "workers": 1},
    }


def _files_with_secret(root: Path) -> list[str]:
    return [
        str(p.relative_to(root))
        for p in root.rglob("*")
        if p.is_file() and p.name != "sweep.yaml" and SECRET.encode() in p.read_bytes()
    ]


@pytest.mark.parametrize(
    "uri",
    [
        f"http://alice:{SECRET}@127.0.0.1:5999",
        f"postgresql://mlflow:{SECRET}@127.0.0.1:1/mlflow",  # nothing listens: not probed
        f"https://alice:{SECRET}@mlflow.invalid:443/",
    ],
)
def test_validate_prints_no_password(uri: str, tmp_path: Path) -> None:
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump(_sweep()))
    code, out, tb = invoke(["validate", str(path), "--tracking-uri", uri], tmp_path)
    assert tb is None and code == 0, out
    assert SECRET not in out
    assert f":{MASK}@" in out
    assert _files_with_secret(tmp_path) == []


@pytest.mark.parametrize(
    ("uri", "field"),
    [
        (f"postgresql://u:{SECRET}@h:99999/db", "port out of range"),
        (f"gopher://u:{SECRET}@h/db", "not a tracking URI"),
        (f"http://u:{SECRET}@:5000", "without a host"),
    ],
)
def test_schema_errors_print_no_password(uri: str, field: str, tmp_path: Path) -> None:
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump({**_sweep(), "tracking": {"uri": uri}}))
    for args in (["validate", str(path)], ["validate", str(path), "--tracking-uri", uri]):
        code, out, tb = invoke(args, tmp_path)
        assert tb is None and code == 2, out
        assert field in out and "tracking.uri" in out
        assert SECRET not in out


def test_the_probe_takes_mlflows_environment_variables(basic_auth_server, monkeypatch) -> None:
    port, seen = basic_auth_server
    monkeypatch.setenv("MLFLOW_TRACKING_USERNAME", "alice")
    monkeypatch.setenv("MLFLOW_TRACKING_PASSWORD", SECRET)
    check_tracking(f"http://127.0.0.1:{port}")
    assert seen == ["Basic " + base64.b64encode(f"alice:{SECRET}".encode()).decode()]


def test_the_probe_takes_a_netrc(basic_auth_server, monkeypatch, tmp_path: Path) -> None:
    port, seen = basic_auth_server
    netrc = tmp_path / "netrc"
    netrc.write_text(f"machine 127.0.0.1 login alice password {SECRET}\n")
    netrc.chmod(0o600)
    monkeypatch.delenv("MLFLOW_TRACKING_USERNAME", raising=False)
    monkeypatch.delenv("MLFLOW_TRACKING_TOKEN", raising=False)
    monkeypatch.setenv("NETRC", str(netrc))
    check_tracking(f"http://127.0.0.1:{port}")
    assert len(seen) == 1 and seen[0].startswith("Basic ")
    monkeypatch.setenv("NETRC", str(tmp_path / "none"))
    with pytest.raises(TrackingUnavailable, match="401"):
        check_tracking(f"http://127.0.0.1:{port}")


def test_ui_keeps_a_database_password_off_the_server_command_line(tmp_path: Path) -> None:
    from cascadesweep.sweep.config import parse_sweep
    from cascadesweep.sweep.ui import ui_command

    uri = f"postgresql://mlflow:{SECRET}@127.0.0.1:5432/mlflow"
    cfg = parse_sweep(yaml.safe_dump({**_sweep(), "tracking": {"uri": uri}}), tmp_path / "s.yaml")
    cmd = ui_command(cfg, port=5123)
    assert cmd is not None and "--backend-store-uri" not in cmd
    assert not any(SECRET in part for part in cmd)
    plain = ui_command(cfg.with_overrides(tracking_uri="postgresql://mlflow@127.0.0.1/mlflow"))
    assert plain is not None
    assert plain[plain.index("--backend-store-uri") + 1] == "postgresql://mlflow@127.0.0.1/mlflow"
