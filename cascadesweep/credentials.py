"""Credentials in URIs: never on disk, never on screen.

A tracking URI or a store URL may carry a password (``postgresql://user:pw@host/db``,
``http://user:pw@host:5000``) or a token in its query (``?password=...``,
``?token=...``). Everything cascadesweep writes or prints that may hold one
(messages, log lines, MLflow tags and params, the artifacts ``config/*``) goes
through :func:`redact` (text) or :func:`redact_data` (a JSON-like structure):
the secret becomes ``***``, the user name, host, port and path stay readable.

:func:`split_userinfo` separates an http(s) URI's ``user:password@`` from its
host, for the clients (``urllib``) that would otherwise read
``password@host`` as a port. The ways to give credentials without writing them
into a URI are in ``docs/credentials.md``.
"""

from __future__ import annotations

import base64
import os
import re
from typing import Any
from urllib.parse import unquote, urlsplit, urlunsplit

__all__ = ["MASK", "http_auth", "redact", "redact_data", "split_userinfo"]

MASK = "***"

# scheme://user:PASSWORD@ -- the password runs to the last '@' of the token (an unencoded
# '@' in a password is common; SQLAlchemy and urllib disagree on which '@' ends it)
_USERINFO = re.compile(r"(?P<head>\b[A-Za-z][A-Za-z0-9+.\-]*://[^\s:/?#@'\"]*:)[^\s'\"]*@")
_QUERY_SECRET = re.compile(
    r"(?P<head>[?&;][A-Za-z0-9_.\-]*(?:password|passwd|pwd|token|secret|signature|credential|"
    r"api[_-]?key|access[_-]?key)[A-Za-z0-9_.\-]*=)[^&;#\s'\"]*",
    re.IGNORECASE,
)


def redact(text: str) -> str:
    """``text`` with every URI password and query-string secret replaced by ``***``.

    >>> redact("postgresql://mlflow:hunter2@db:5432/mlflow")
    'postgresql://mlflow:***@db:5432/mlflow'
    >>> redact("tracking http://u:p@ss@127.0.0.1:5000 is down")
    'tracking http://u:***@127.0.0.1:5000 is down'
    >>> redact("s3://bucket/run?X-Amz-Signature=abc&x=1")
    's3://bucket/run?X-Amz-Signature=***&x=1'
    """
    if "://" not in text and "=" not in text:
        return text
    text = _USERINFO.sub(lambda m: f"{m['head']}{MASK}@", text)
    return _QUERY_SECRET.sub(lambda m: f"{m['head']}{MASK}", text)


def redact_data(data: Any) -> Any:
    """A copy of a JSON-like structure with :func:`redact` applied to every string."""
    if isinstance(data, str):
        return redact(data)
    if isinstance(data, dict):
        return {k: redact_data(v) for k, v in data.items()}
    if isinstance(data, list | tuple):
        return [redact_data(v) for v in data]
    return data


def split_userinfo(uri: str) -> tuple[str, tuple[str, str] | None]:
    """``(uri without user:password@, (user, password) or None)`` of an http(s) URI.

    The password runs to the last ``@`` before the host, as ``urllib.parse``
    reads it; both parts are percent-decoded.

    >>> split_userinfo("http://alice:s%40cret@127.0.0.1:5000/x")
    ('http://127.0.0.1:5000/x', ('alice', 's@cret'))
    """
    parts = urlsplit(uri)
    if "@" not in parts.netloc:
        return uri, None
    userinfo, _, host = parts.netloc.rpartition("@")
    user, _, password = userinfo.partition(":")
    bare = urlunsplit((parts.scheme, host, parts.path, parts.query, parts.fragment))
    return bare, (unquote(user), unquote(password))


def http_auth(uri: str) -> tuple[str, dict[str, str]]:
    """``(uri without user:password@, headers)`` to reach an http(s) server as MLflow does.

    The credentials come from the URI's ``user:password@``, else from the
    environment variables MLflow's client reads (``MLFLOW_TRACKING_TOKEN``, a
    bearer token; ``MLFLOW_TRACKING_USERNAME`` and ``MLFLOW_TRACKING_PASSWORD``),
    else from ``~/.netrc`` (which MLflow's HTTP library reads too).
    """
    bare, userinfo = split_userinfo(uri)
    if userinfo is None and os.environ.get("MLFLOW_TRACKING_TOKEN"):
        return bare, {"Authorization": f"Bearer {os.environ['MLFLOW_TRACKING_TOKEN']}"}
    if userinfo is None and os.environ.get("MLFLOW_TRACKING_USERNAME"):
        userinfo = (
            os.environ["MLFLOW_TRACKING_USERNAME"],
            os.environ.get("MLFLOW_TRACKING_PASSWORD", ""),
        )
    if userinfo is None:
        userinfo = _netrc_login(urlsplit(bare).hostname or "")
    if userinfo is None:
        return bare, {}
    token = base64.b64encode(f"{userinfo[0]}:{userinfo[1]}".encode()).decode()
    return bare, {"Authorization": f"Basic {token}"}


def _netrc_login(host: str) -> tuple[str, str] | None:
    import netrc

    try:
        found = netrc.netrc(os.environ.get("NETRC")).authenticators(host)
    except (OSError, netrc.NetrcParseError):
        return None
    return (found[0], found[2] or "") if found else None
