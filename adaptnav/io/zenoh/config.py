"""Explicit Zenoh configurations for the daemon (a router, the hub) and its clients.

``zenoh.Config()`` with no settings listens on every interface and scouts over UDP multicast, so
every session adaptnav opens is built here: multicast and gossip scouting off (and no scouting
delay at open), only the endpoints named, a 1000 ms link lease (a hung sensor's liveliness token
goes within about a second), timestamping on, the admin space off. The topology is a star: the
daemon runs in router mode and listens on ``tcp/127.0.0.1:PORT``; sensor publishers and tools
connect to it as clients (leaf peers with gossip off would not reach each other). Clients retry a
lost connection every 100 ms to 1 s, so a restarted daemon gets its sensors back at once. Several
daemons sharing a fleet connect their routers to each other (``connect``).

Where the daemon may listen (:func:`check_endpoints`): on loopback (``tcp/127.0.0.1``,
``tcp/[::1]``) always; anywhere else only with TLS (a ``tls/`` endpoint) and/or user/password
authentication configured (:mod:`adaptnav.io.zenoh.security`). That is a deliberate, documented
choice of the operator, never a default.
"""

from __future__ import annotations

import ipaddress
import json
import re
from collections.abc import Sequence
from typing import Any, Literal, NamedTuple

import zenoh

from adaptnav.io.zenoh.security import SecuritySettings

LINK_LEASE_MS = 1000
"""Link lease: how long a silent link (a hung process) lives before its tokens are dropped."""

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"

Mode = Literal["router", "peer", "client"]

_ENDPOINT = re.compile(r"^(?P<protocol>tcp|tls)/(?P<host>\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9.-]+):(?P<port>\d{1,5})$")
_RETRY = {"period_init_ms": 100, "period_max_ms": 1000, "period_increase_factor": 2.0}
_logging_initialised = False


class Endpoint(NamedTuple):
    """A Zenoh locator taken apart: ``tcp`` or ``tls``, host (no brackets), port."""

    protocol: str
    host: str
    port: int

    @property
    def loopback(self) -> bool:
        """Whether the host is a loopback address (``localhost`` counts only when connecting)."""
        try:
            return ipaddress.ip_address(self.host).is_loopback
        except ValueError:
            return False


def parse_endpoint(endpoint: str) -> Endpoint:
    """``tcp/HOST:PORT`` or ``tls/HOST:PORT`` taken apart; ValueError for anything else."""
    match = _ENDPOINT.match(endpoint)
    if match is None or not 0 <= int(match["port"]) <= 65535:
        raise ValueError(f"Zenoh endpoint {endpoint!r} is not of the form tcp/HOST:PORT or tls/HOST:PORT")
    return Endpoint(match["protocol"], match["host"].strip("[]"), int(match["port"]))


def check_loopback_endpoint(endpoint: str) -> str:
    """Return ``endpoint`` if it is ``tcp/<loopback address>:<port>``, else raise ``ValueError``."""
    try:
        parsed = parse_endpoint(endpoint)
    except ValueError:
        raise ValueError(f"Zenoh endpoint {endpoint!r} is not of the form tcp/127.0.0.1:PORT") from None
    if parsed.protocol != "tcp" or not parsed.loopback:
        raise ValueError(f"Zenoh endpoint {endpoint!r} is not a loopback TCP endpoint")
    return endpoint


def check_endpoints(listen: Sequence[str], connect: Sequence[str] = (),
                    security: SecuritySettings | None = None) -> None:
    """Raise ValueError unless the endpoints are allowed with these security settings.

    Listening off loopback needs TLS or user/password authentication; a ``tls/`` endpoint (listen
    or connect) needs TLS settings: a certificate to listen, a CA to verify the other side."""
    security = security or SecuritySettings()
    for endpoint in listen:
        parsed = parse_endpoint(endpoint)
        if parsed.protocol == "tls" and (security.tls is None or security.tls.certificate is None):
            raise ValueError(f"Zenoh endpoint {endpoint!r}: a tls listener needs [security.tls] certificate "
                             "and private_key")
        if parsed.protocol == "tcp" and not parsed.loopback and not security.authenticates:
            raise ValueError(f"Zenoh endpoint {endpoint!r} is not a loopback TCP endpoint: listening off "
                             "loopback needs tls/ endpoints or [security.auth] users_file")
    for endpoint in connect:
        parsed = parse_endpoint(endpoint)
        if parsed.protocol == "tls" and (security.tls is None or security.tls.root_ca is None):
            raise ValueError(f"Zenoh endpoint {endpoint!r}: connecting with tls needs [security.tls] root_ca")


def _merge(base: dict[str, Any], extra: dict[str, Any]) -> dict[str, Any]:
    for key, value in extra.items():
        if isinstance(value, dict) and isinstance(base.get(key), dict):
            _merge(base[key], value)
        else:
            base[key] = value
    return base


def session_config(mode: Mode, listen: Sequence[str] = (), connect: Sequence[str] = (),
                   security: SecuritySettings | None = None, **options: Any) -> zenoh.Config:
    """A Zenoh config that opens no socket except the ``listen`` and ``connect`` endpoints
    (the settings of :func:`session_settings`)."""
    return zenoh.Config.from_json5(json.dumps(session_settings(mode, listen, connect, security, **options)))


def session_settings(mode: Mode, listen: Sequence[str] = (), connect: Sequence[str] = (),
                     security: SecuritySettings | None = None, *, zenoh_id: str | None = None,
                     access_control: dict[str, Any] | None = None, lease_ms: int = LINK_LEASE_MS,
                     check: bool = True) -> dict[str, Any]:
    """The Zenoh configuration as plain data (what ``zenoh.Config.from_json5`` takes).

    ``check`` (default) refuses endpoints :func:`check_endpoints` does not allow."""
    if check:
        check_endpoints(listen, connect, security)
    data: dict[str, Any] = {
        "mode": mode,
        "listen": {"endpoints": list(listen)},
        "connect": {"endpoints": list(connect), "retry": dict(_RETRY)},
        # delay 0: with scouting off, the default 500 ms wait at open finds nothing.
        "scouting": {"delay": 0, "multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "timestamping": {"enabled": {"router": True, "peer": True, "client": True}},
        "transport": {"link": {"tx": {"lease": lease_ms}}},
        "adminspace": {"enabled": False, "permissions": {"read": False, "write": False}},
    }
    if security is not None:
        _merge(data["transport"], security.transport())
    if zenoh_id is not None:
        data["id"] = zenoh_id
    if access_control is not None:
        data["access_control"] = access_control
    return data


def redacted(settings: dict[str, Any]) -> dict[str, Any]:
    """A copy of Zenoh settings with the password replaced, for printing."""
    out = json.loads(json.dumps(settings))
    usrpwd = out.get("transport", {}).get("auth", {}).get("usrpwd", {})
    if usrpwd.get("password") is not None:
        usrpwd["password"] = "***"
    return out


def router_config(listen: str | Sequence[str], connect: Sequence[str] = (),
                  security: SecuritySettings | None = None, **options: Any) -> zenoh.Config:
    """The hub: a router listening on ``listen`` and linked to the routers at ``connect``."""
    return zenoh.Config.from_json5(json.dumps(router_settings(listen, connect, security, **options)))


def router_settings(listen: str | Sequence[str], connect: Sequence[str] = (),
                    security: SecuritySettings | None = None, **options: Any) -> dict[str, Any]:
    """The plain-data settings of :func:`router_config`."""
    endpoints = (listen,) if isinstance(listen, str) else tuple(listen)
    return session_settings("router", listen=endpoints, connect=connect, security=security, **options)


def client_config(connect: str | Sequence[str], security: SecuritySettings | None = None,
                  **options: Any) -> zenoh.Config:
    """A leaf: a client connected to the hub at ``connect``; it listens on nothing."""
    endpoints = (connect,) if isinstance(connect, str) else tuple(connect)
    return session_config("client", connect=endpoints, security=security, **options)


def peer_config(listen: tuple[str, ...] = (), connect: tuple[str, ...] = ()) -> zenoh.Config:
    """A peer with the given loopback endpoints (gossip off: it reaches only the sessions it links to)."""
    for endpoint in (*listen, *connect):
        check_loopback_endpoint(endpoint)
    return session_config("peer", listen=listen, connect=connect)


def open_session(config: zenoh.Config) -> zenoh.Session:
    """Open a session, routing Zenoh's own log to stderr at level ``error`` unless RUST_LOG says otherwise."""
    global _logging_initialised
    if not _logging_initialised:
        zenoh.init_log_from_env_or("error")
        _logging_initialised = True
    return zenoh.open(config)


_RUST_LOCATION = re.compile(r"\s+at\s+\S+\.rs:\d+\.?")
_IN_USE = re.compile(r"address already in use", re.IGNORECASE)
_NO_ROUTE = re.compile(r"unable to connect to any of", re.IGNORECASE)


def zenoh_reason(exc: BaseException) -> str:
    """A Zenoh error as one line for a person: no Rust source location (``at .../foo.rs:61``),
    and the common causes said plainly (an address already in use, nothing listening)."""
    text = str(exc)
    if _IN_USE.search(text):
        return "the address is already in use"
    if _NO_ROUTE.search(text):
        return "nothing answers there"
    text = _RUST_LOCATION.sub("", text).strip()
    return (text.splitlines() or ["Zenoh error"])[0].rstrip(".")
