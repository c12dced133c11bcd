"""The service sections of a sweep file: where the store, tracking and cluster live.

:class:`TrackingSettings` and :class:`ClusterSettings` (with its batch-system
:class:`JobqueueSettings` and the TLS :class:`SecuritySettings`) validate the
*form* of what they name: a tracking URI MLflow understands, a scheduler
address with a port in range, certificate files that exist. :data:`StoreOptions`
are the fsspec options of a URL store (an S3 endpoint, ...), kept out of dumps
and digests. Whether the places answer, accept their credentials or can be
written is checked later, by the submit pre-flight
(:func:`cascadesweep.sweep.preflight.check_submit_ready`).
"""

from __future__ import annotations

import re
from enum import StrEnum
from pathlib import Path
from typing import Annotated, Any

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    StrictBool,
    StrictInt,
    field_validator,
    model_validator,
)

__all__ = [
    "ClusterKind",
    "ClusterSettings",
    "JobqueueSettings",
    "SecuritySettings",
    "StoreOptions",
    "TrackingSettings",
    "check_scheduler_address",
    "check_tracking_uri",
    "credential_warnings",
]

_ADDRESS_RE = re.compile(r"^(tcp|tls)://[A-Za-z0-9_.\-\[\]:]+:\d+$")


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


_TRACKING_SCHEMES = (
    "sqlite",
    "file",
    "http",
    "https",
    "postgresql",
    "mysql",
    "mssql",
    "databricks",
)
_TRACKING_HELP = (
    "use sqlite:///FILE, file:///DIR, http(s)://HOST[:PORT], postgresql://USER@HOST/DB, "
    "databricks[://PROFILE], or a local folder written as /abs/path, ./rel/path or ~/path"
)


def check_tracking_uri(uri: str) -> str:
    """Validate the form of an MLflow tracking URI (nothing is contacted).

    Accepted: the schemes MLflow's tracking stores understand (``sqlite:``,
    ``file:``, ``http(s):``, SQLAlchemy database URLs such as
    ``postgresql+psycopg2://``, ``databricks``), and local folders written
    unambiguously (absolute, ``./``, ``../`` or ``~``).

    Raises
    ------
    ValueError
        Naming the URI and the accepted forms.
    """
    from urllib.parse import urlsplit

    if uri == "databricks" or uri.startswith(("/", "./", "../", "~")):
        return uri
    scheme = uri.split(":", 1)[0].lower() if ":" in uri else ""
    if (
        not scheme
        or scheme.split("+", 1)[0] not in _TRACKING_SCHEMES
        or any(c.isspace() for c in uri)
    ):
        raise ValueError(f"not a tracking URI (got {uri!r}); {_TRACKING_HELP}")
    base = scheme.split("+", 1)[0]
    parts = urlsplit(uri)
    if base in ("http", "https") and not parts.hostname:
        raise ValueError(f"{base} tracking URI without a host (got {uri!r}); {_TRACKING_HELP}")
    if base == "sqlite" and not uri.startswith("sqlite:///"):
        raise ValueError(f"SQLite tracking URI must be sqlite:///FILE (got {uri!r})")
    if base == "sqlite" and len(uri) == len("sqlite:///"):
        raise ValueError(f"SQLite tracking URI without a file (got {uri!r})")
    try:
        parts.port  # noqa: B018 - raises for a port out of range
    except ValueError:
        raise ValueError(f"port out of range 1-65535 (got {uri!r})") from None
    return uri


class TrackingSettings(_Section):
    """Where MLflow lives; ``uri: null`` selects the local SQLite default."""

    uri: str | None = None
    enabled: StrictBool = True

    @field_validator("uri")
    @classmethod
    def _uri(cls, value: str | None) -> str | None:
        return None if value is None else check_tracking_uri(value)


class ClusterKind(StrEnum):
    LOCAL = "local"
    ADDRESS = "address"
    SLURM = "slurm"
    PBS = "pbs"


class JobqueueSettings(_Section):
    """Batch-system job settings for dask-jobqueue (one single-threaded worker per job)."""

    queue: str | None = None
    account: str | None = None
    cores: StrictInt = Field(
        default=1, ge=1, description="cores per job = worker processes per job"
    )
    memory: str = "4GB"
    walltime: str = "01:00:00"
    job_extra_directives: list[str] = Field(default_factory=list)
    job_script_prologue: list[str] = Field(default_factory=list)
    local_directory: str | None = None
    log_directory: str | None = Field(
        default=None, description="where the batch jobs' stdout/stderr go (default: cwd)"
    )
    python: str | None = None
    interface: str | None = Field(
        default=None, description="network interface of the workers (ib0, eth0, ...)"
    )


class SecuritySettings(_Section):
    """TLS for a ``tls://`` scheduler address (:class:`distributed.security.Security`).

    Dask's TLS is mutual: the client shows its own certificate (and key,
    unless the certificate file holds it) and checks the scheduler's against
    the CA. Paths are relative to the sweep file; each must exist.
    """

    tls_ca_file: str | None = None
    tls_client_cert: str | None = None
    tls_client_key: str | None = None
    require_encryption: StrictBool = True

    @field_validator("tls_ca_file", "tls_client_cert", "tls_client_key")
    @classmethod
    def _exists(cls, value: str | None) -> str | None:
        if value is not None and not Path(value).is_file():
            raise ValueError(f"file not found (got {value!r})")
        return value

    def dask_security(self) -> Any:
        """The :class:`distributed.security.Security` object for the client."""
        from distributed.security import Security

        return Security(
            tls_ca_file=self.tls_ca_file,
            tls_client_cert=self.tls_client_cert,
            tls_client_key=self.tls_client_key,
            require_encryption=self.require_encryption,
        )


def check_scheduler_address(value: str) -> str:
    """Validate ``tcp://HOST:PORT`` / ``tls://HOST:PORT`` (port 1-65535); returns it."""
    from urllib.parse import urlsplit

    if not _ADDRESS_RE.match(value):
        raise ValueError(
            f"scheduler address must look like tcp://HOST:PORT or tls://HOST:PORT (got {value!r})"
        )
    try:
        port = urlsplit(value).port
    except ValueError:
        port = None
    if port is None or not 1 <= port <= 65535:
        raise ValueError(f"port out of range 1-65535 (got {value!r})")
    return value


class ClusterSettings(_Section):
    """Which Dask cluster runs the sweep."""

    kind: ClusterKind = ClusterKind.LOCAL
    workers: StrictInt = Field(default=2, ge=1, le=4096)
    address: str | None = None
    security: SecuritySettings | None = None
    jobqueue: JobqueueSettings = Field(default_factory=JobqueueSettings)

    @field_validator("address")
    @classmethod
    def _address(cls, value: str | None) -> str | None:
        return None if value is None else check_scheduler_address(value)

    @model_validator(mode="after")
    def _address_needed(self) -> ClusterSettings:
        if self.kind is ClusterKind.ADDRESS and self.address is None:
            raise ValueError("kind 'address' needs 'address: tcp://HOST:PORT'")
        return self

    @model_validator(mode="after")
    def _tls(self) -> ClusterSettings:
        tls = self.kind is ClusterKind.ADDRESS and (self.address or "").startswith("tls://")
        if self.security is not None and not tls:
            where = f"address {self.address!r}" if self.address else f"kind {self.kind.value!r}"
            raise ValueError(
                f"security: TLS settings apply to kind 'address' with a tls:// address "
                f"(got {where})"
            )
        if tls:
            sec = self.security
            missing = [
                name
                for name in ("tls_ca_file", "tls_client_cert")
                if sec is None or getattr(sec, name) is None
            ]
            if missing:
                raise ValueError(
                    f"security: the tls:// address {self.address!r} needs "
                    f"cluster.security.{' and cluster.security.'.join(missing)}"
                )
        return self


#: fsspec options of a URL store (s3fs: ``endpoint_url``, ``client_kwargs``, ...). They may
#: hold credentials, so they are never in dumps, digests or MLflow params.
StoreOptions = Annotated[
    dict[str, Any],
    Field(
        exclude=True,
        description="fsspec options of a URL store (s3fs: endpoint_url, key, secret, ...)",
    ),
]

_SECRET_WORDS = ("secret", "password", "token", "key")


def credential_warnings(options: dict[str, Any], path: str = "store_options") -> list[str]:
    """Remarks on credentials written into the sweep file (it is logged to MLflow as written)."""
    out: list[str] = []
    for name, value in options.items():
        if isinstance(value, dict):
            out.extend(credential_warnings(value, f"{path}.{name}"))
        elif any(word in str(name).lower() for word in _SECRET_WORDS) and value:
            out.append(
                f"{path}.{name}: a credential in the sweep file is logged to MLflow with the "
                "file; give it in the environment instead (AWS_ACCESS_KEY_ID, "
                "AWS_SECRET_ACCESS_KEY for S3)"
            )
    return out
