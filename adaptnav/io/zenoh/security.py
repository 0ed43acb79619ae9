"""Who may reach the daemon and what they may do: TLS, user/password authentication, access control.

The daemon is a Zenoh router. By default it listens on loopback only, and then the host's users
are the trust boundary. Listening anywhere else is an explicit choice that needs at least one of

* **TLS** (``tls/HOST:PORT`` endpoints): the daemon presents ``certificate`` / ``private_key``;
  clients verify it against ``root_ca``; with ``mutual = true`` the daemon also requires a
  client certificate signed by ``root_ca`` (mTLS);
* **user/password** (Zenoh's ``usrpwd`` authentication): ``users_file`` holds one
  ``user:password`` per line; a session that cannot authenticate is refused at connection time.

On top of that the daemon's router enforces an access-control list (Zenoh ``access_control``,
built by :func:`adaptnav.io.zenoh.acl.access_control`) for every session but its own: deny unless
allowed, so that nobody but the daemon and the peer daemons named in ``trusted_daemons`` /
``trusted_users`` publishes outputs or answers queries, whatever key expression they use; with
``command_users`` / ``sensor_users`` set, only those authenticated users may put commands / sensor
samples.

Nothing here evaluates input: settings are plain values validated by pydantic, passwords are
read from files and never logged.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, FilePath, model_validator

from adaptnav.types import NAME_PATTERN

OUTPUT_KINDS = ("estimate", "params", "event")
"""Key-expression kinds only the daemon publishes."""
SERVICE_CHUNK = "_daemon"
"""``<prefix>/_daemon/<name>/...``: the daemon's own keys (its liveliness token and health)."""


class TlsSettings(BaseModel):
    """TLS for ``tls/...`` endpoints (PEM files)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    certificate: FilePath | None = None
    """This side's certificate: the daemon's listen certificate, or a client's for mTLS."""
    private_key: FilePath | None = None
    """The private key of ``certificate``."""
    root_ca: FilePath | None = None
    """The CA that signed the other side's certificate (clients: the daemon's; the daemon: clients')."""
    mutual: bool = False
    """The daemon requires client certificates signed by ``root_ca`` (mTLS)."""
    verify_name: bool = True
    """A client checks that the daemon's certificate names the host it connects to."""

    @model_validator(mode="after")
    def _pairs(self) -> TlsSettings:
        if (self.certificate is None) != (self.private_key is None):
            raise ValueError("tls: certificate and private_key go together")
        if self.mutual and self.root_ca is None:
            raise ValueError("tls: mutual = true needs root_ca (the CA of the client certificates)")
        return self


class AuthSettings(BaseModel):
    """Zenoh user/password authentication."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    users_file: FilePath | None = None
    """The daemon's side: ``user:password`` lines; every session must authenticate as one of them."""
    user: str | None = Field(default=None, pattern=f"^{NAME_PATTERN}$")
    """This session's user name, when it connects to a router that checks users."""
    password_file: FilePath | None = None
    """A file holding this session's password (its first line)."""

    @model_validator(mode="after")
    def _pairs(self) -> AuthSettings:
        if (self.user is None) != (self.password_file is None):
            raise ValueError("auth: user and password_file go together")
        return self

    def password(self) -> str | None:
        """The password, read from ``password_file`` (None without one)."""
        if self.password_file is None:
            return None
        text = Path(self.password_file).read_text(encoding="utf-8").splitlines()
        return text[0].strip() if text else ""


class SecuritySettings(BaseModel):
    """Transport security and access control of one session (see the module docstring)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    tls: TlsSettings | None = None
    auth: AuthSettings | None = None
    command_users: tuple[str, ...] = ()
    """When non-empty, only these authenticated users may put commands (needs ``auth.users_file``)."""
    sensor_users: tuple[str, ...] = ()
    """When non-empty, only these authenticated users may put sensor samples and truth and hold sensor
    liveliness tokens (needs ``auth.users_file``)."""
    trusted_users: tuple[str, ...] = ()
    """Authenticated users allowed to publish estimates, params, events (peer daemons of a fleet)."""
    trusted_daemons: tuple[str, ...] = ()
    """Names of peer daemons (their Zenoh ids follow from the names) allowed to publish outputs. This
    identifies, it does not authenticate: combine it with TLS or user/password off loopback."""

    @model_validator(mode="after")
    def _needs_users(self) -> SecuritySettings:
        if ((self.command_users or self.sensor_users or self.trusted_users)
                and (self.auth is None or self.auth.users_file is None)):
            raise ValueError("command_users, sensor_users and trusted_users need auth.users_file (who the users are)")
        return self

    @property
    def authenticates(self) -> bool:
        """Whether the daemon checks who connects (user/password or client certificates)."""
        return (self.auth is not None and self.auth.users_file is not None) or (
            self.tls is not None and self.tls.mutual)

    def transport(self) -> dict[str, Any]:
        """The ``transport`` section of a Zenoh config for these settings (``{}`` for none)."""
        out: dict[str, Any] = {}
        if self.tls is not None:
            tls: dict[str, Any] = {}
            if self.tls.root_ca is not None:
                tls["root_ca_certificate"] = str(self.tls.root_ca)
            if self.tls.certificate is not None:
                tls["listen_certificate"] = str(self.tls.certificate)
                tls["listen_private_key"] = str(self.tls.private_key)
                tls["connect_certificate"] = str(self.tls.certificate)
                tls["connect_private_key"] = str(self.tls.private_key)
            tls["enable_mtls"] = self.tls.mutual
            tls["verify_name_on_connect"] = self.tls.verify_name
            out["link"] = {"tls": tls}
        if self.auth is not None:
            usrpwd: dict[str, Any] = {}
            if self.auth.users_file is not None:
                usrpwd["dictionary_file"] = str(self.auth.users_file)
            if self.auth.user is not None:
                usrpwd["user"] = self.auth.user
                usrpwd["password"] = self.auth.password()
            out["auth"] = {"usrpwd": usrpwd}
        return out


def daemon_zenoh_id(name: str) -> str:
    """The Zenoh id of the daemon called ``name``: 32 hex digits derived from the name, so that peer
    daemons can be named in ``trusted_daemons`` and a restarted daemon keeps its id."""
    digest = hashlib.sha256(f"adaptnav-daemon/{name}".encode()).hexdigest()[:32]
    return digest.lstrip("0") or "1"  # Zenoh refuses leading zeros
