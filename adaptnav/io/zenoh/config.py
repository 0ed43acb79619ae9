"""Explicit loopback-only Zenoh configurations for the daemon (hub) and its clients.

``zenoh.Config()`` with no settings listens on every interface and scouts over UDP multicast, so
every session adaptnav opens is built here: multicast and gossip scouting off (and no scouting
delay at open), only the endpoints named, a 1000 ms link lease (a hung sensor's liveliness token
goes within about a second) and timestamping on. The topology is a star: the daemon runs in
router mode and listens on ``tcp/127.0.0.1:PORT``; sensor publishers and tools connect to it as
clients (leaf peers with gossip off would not reach each other).
"""

from __future__ import annotations

import ipaddress
import json
import re
from typing import Literal

import zenoh

LINK_LEASE_MS = 1000
"""Link lease: how long a silent link (a hung process) lives before its tokens are dropped."""

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"

Mode = Literal["router", "peer", "client"]

_ENDPOINT = re.compile(r"^tcp/(?P<host>\[[0-9A-Fa-f:]+\]|[0-9.]+):(?P<port>\d{1,5})$")
_logging_initialised = False


def check_loopback_endpoint(endpoint: str) -> str:
    """Return ``endpoint`` if it is ``tcp/<loopback address>:<port>``, else raise ``ValueError``."""
    match = _ENDPOINT.match(endpoint)
    if match is None:
        raise ValueError(f"Zenoh endpoint {endpoint!r} is not of the form tcp/127.0.0.1:PORT")
    host = match["host"].strip("[]")
    try:
        loopback = ipaddress.ip_address(host).is_loopback
    except ValueError:
        loopback = False
    if not loopback or int(match["port"]) > 65535:
        raise ValueError(f"Zenoh endpoint {endpoint!r} is not a loopback TCP endpoint")
    return endpoint


def session_config(mode: Mode, listen: tuple[str, ...] = (), connect: tuple[str, ...] = ()) -> zenoh.Config:
    """A Zenoh config that opens no socket except the loopback ``listen`` and ``connect`` endpoints."""
    for endpoint in (*listen, *connect):
        check_loopback_endpoint(endpoint)
    return zenoh.Config.from_json5(
        json.dumps(
            {
                "mode": mode,
                "listen": {"endpoints": list(listen)},
                "connect": {"endpoints": list(connect)},
                # delay 0: with scouting off, the default 500 ms wait at open finds nothing.
                "scouting": {"delay": 0, "multicast": {"enabled": False}, "gossip": {"enabled": False}},
                "timestamping": {"enabled": {"router": True, "peer": True, "client": True}},
                "transport": {"link": {"tx": {"lease": LINK_LEASE_MS}}},
            }
        )
    )


def router_config(listen: str) -> zenoh.Config:
    """The hub: a router listening on one loopback endpoint and connecting nowhere."""
    return session_config("router", listen=(listen,))


def client_config(connect: str) -> zenoh.Config:
    """A leaf: a client connected to the hub at ``connect``; it listens on nothing."""
    return session_config("client", connect=(connect,))


def peer_config(listen: tuple[str, ...] = (), connect: tuple[str, ...] = ()) -> zenoh.Config:
    """A peer with the given loopback endpoints (gossip off: it reaches only the sessions it links to)."""
    return session_config("peer", listen=listen, connect=connect)


def open_session(config: zenoh.Config) -> zenoh.Session:
    """Open a session, routing Zenoh's own log to stderr at level ``error`` unless RUST_LOG says otherwise."""
    global _logging_initialised
    if not _logging_initialised:
        zenoh.init_log_from_env_or("error")
        _logging_initialised = True
    return zenoh.open(config)
