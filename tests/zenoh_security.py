"""Test helpers for the secure configuration: certificates made with openssl, users, client sessions."""

from __future__ import annotations

import shutil
import socket
import subprocess
from pathlib import Path

import pytest
import zenoh

from adaptnav.io.zenoh.config import client_config, open_session
from adaptnav.io.zenoh.security import AuthSettings, SecuritySettings, TlsSettings

USERS = {"sensor": "sensor-secret", "operator": "op-secret"}
"""The users the daemon knows (``users.txt``); ``intruder`` has a password file but no account."""


def free_port() -> int:
    """A TCP port free on 127.0.0.1 right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def make_pki(d: Path) -> Path:
    """In ``d``: a CA, a daemon certificate for localhost / 127.0.0.1 signed by it, another CA, the
    users file and one password file per user (skips the test without openssl)."""
    if shutil.which("openssl") is None:
        pytest.skip("openssl is needed to make the test certificates")

    def run(*args: str) -> None:
        subprocess.run(["openssl", *args], cwd=d, check=True, capture_output=True)

    for ca in ("ca", "other-ca"):
        run("req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes", "-keyout",
            f"{ca}.key", "-out", f"{ca}.pem", "-days", "2", "-subj", f"/CN=adaptnav test {ca}")
    run("req", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes", "-keyout", "daemon.key",
        "-out", "daemon.csr", "-subj", "/CN=localhost")
    (d / "ext.cnf").write_text("subjectAltName=DNS:localhost,IP:127.0.0.1\nbasicConstraints=CA:FALSE\n"
                               "keyUsage=digitalSignature\nextendedKeyUsage=serverAuth\n")
    run("x509", "-req", "-in", "daemon.csr", "-CA", "ca.pem", "-CAkey", "ca.key", "-CAcreateserial", "-out",
        "daemon.pem", "-days", "2", "-extfile", "ext.cnf")
    (d / "users.txt").write_text("".join(f"{user}:{password}\n" for user, password in USERS.items()))
    for user, password in (*USERS.items(), ("intruder", "guess")):
        (d / f"{user}.password").write_text(password + "\n")
    return d


def daemon_security(pki: Path) -> SecuritySettings:
    """The daemon's side: TLS, every session authenticated, samples only from ``sensor``, commands
    only from ``operator``."""
    return SecuritySettings(tls=TlsSettings(certificate=pki / "daemon.pem", private_key=pki / "daemon.key"),
                            auth=AuthSettings(users_file=pki / "users.txt"), sensor_users=("sensor",),
                            command_users=("operator",))


def client_security(pki: Path, user: str | None, ca: str | None = "ca.pem") -> SecuritySettings:
    """A client's side: trusting ``ca`` (none: no TLS settings), authenticating as ``user`` (none: not)."""
    tls = TlsSettings(root_ca=pki / ca) if ca else None
    auth = AuthSettings(user=user, password_file=pki / f"{user}.password") if user else None
    return SecuritySettings(tls=tls, auth=auth)


def client_toml(pki: Path, user: str) -> Path:
    """The ``--security`` file of a client authenticating as ``user`` over TLS."""
    path = pki / f"{user}.toml"
    path.write_text(f'[tls]\nroot_ca = "{pki / "ca.pem"}"\n[auth]\nuser = "{user}"\n'
                    f'password_file = "{pki / f"{user}.password"}"\n')
    return path


def open_client(endpoint: str, security: SecuritySettings | None) -> zenoh.Session:
    """A client session that gives up connecting after 2 s."""
    config = client_config(endpoint, security)
    config.insert_json5("connect/timeout_ms", "2000")
    return open_session(config)
