"""Whether a sample or a query reply comes from a daemon: the clients' own check, in every configuration.

Every daemon holds the liveliness token ``<prefix>/_daemon/<name>``, and its Zenoh id follows from its
name (:func:`~adaptnav.io.zenoh.security.daemon_zenoh_id`). :class:`DaemonOrigins` asks for those
tokens when it starts and follows them after, so it knows the Zenoh ids of the daemons; the router
the client is connected to counts too (adaptnav clients connect to a daemon, whose router it is;
with TLS its certificate says which). Then

* a **reply** is a daemon's when Zenoh's ``replier_id`` is a daemon's id;
* a **sample** is a daemon's when the id in its timestamp is: a daemon's session stamps everything it
  publishes with its own id, and another session's puts carry that session's id.

Samples on keys only a daemon publishes (``<prefix>/*/estimate|params|event`` and
``<prefix>/_daemon/...``) that fail the check are dropped and counted (``forged``); replies that fail
it are ignored and counted.

This check identifies the sender, it does not authenticate it: a session that stamps its puts with a
daemon's id by hand, or claims a daemon's token on a router that lets it, passes. What stops forgers
is the daemon's router, which lets nobody else publish outputs, declare queryables or hold a
daemon's token (:mod:`adaptnav.io.zenoh.acl`). The check catches what reaches a client some other
way (a router without that access control, a peer link).
"""

from __future__ import annotations

import threading

import zenoh

from adaptnav.io.zenoh.security import OUTPUT_KINDS, SERVICE_CHUNK, daemon_zenoh_id
from adaptnav.types import is_name


class DaemonOrigins:
    """The daemons' Zenoh ids as their liveliness tokens tell them, and the checks (module docstring).

    Thread-safe: Zenoh calls the checks from several threads. ``timeout`` bounds the first liveliness
    query (it returns as soon as the router has answered). It follows the tokens until the session
    closes."""

    def __init__(self, session: zenoh.Session, prefix: str, timeout: float = 1.0) -> None:
        self.prefix = prefix
        self._forged = 0
        self._zids: set[str] = set()
        self._lock = threading.Lock()
        self._service = f"{prefix}/{SERVICE_CHUNK}/"
        self._spaces = [zenoh.KeyExpr(f"{prefix}/*/{kind}") for kind in OUTPUT_KINDS]
        self._spaces.append(zenoh.KeyExpr(f"{prefix}/{SERVICE_CHUNK}/**"))
        tokens = f"{prefix}/{SERVICE_CHUNK}/*"
        self._zids.update(str(zid) for zid in session.info.routers_zid())
        self._subscriber = session.liveliness().declare_subscriber(tokens, self._on_token, history=True)
        for reply in session.liveliness().get(tokens, timeout=timeout):
            if reply.ok is not None:
                self._on_token(reply.ok)

    @property
    def forged(self) -> int:
        """Samples dropped and replies ignored because no daemon sent them."""
        with self._lock:
            return self._forged

    @property
    def daemons(self) -> frozenset[str]:
        """The Zenoh ids of the daemons seen (a daemon that left keeps its id: it comes back with it)."""
        with self._lock:
            return frozenset(self._zids)

    def _on_token(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        name = key[len(self._service):] if key.startswith(self._service) else ""
        if sample.kind == zenoh.SampleKind.PUT and is_name(name):
            with self._lock:
                self._zids.add(daemon_zenoh_id(name))

    def daemon_only(self, key: str) -> bool:
        """Whether only a daemon publishes on ``key`` (an output or a ``_daemon`` key of the prefix);
        a key with wildcards is when it intersects one of those (``**`` reaches an estimate)."""
        if "*" in key:
            wild = zenoh.KeyExpr(key)
            return any(wild.intersects(space) for space in self._spaces)
        if key.startswith(self._service):
            return True
        if not key.startswith(self.prefix + "/"):
            return False
        parts = key[len(self.prefix) + 1:].split("/")
        return len(parts) == 2 and parts[1] in OUTPUT_KINDS

    def _vouch(self, zid: str | None) -> bool:
        with self._lock:
            if zid is not None and zid in self._zids:
                return True
            self._forged += 1
            return False

    def accepts(self, sample: zenoh.Sample) -> bool:
        """False (and counted) for a sample on a daemon-only key that no daemon sent; True otherwise."""
        if not self.daemon_only(str(sample.key_expr)):
            return True
        stamp = sample.timestamp
        return self._vouch(None if stamp is None else str(stamp).rpartition("/")[2])

    def from_daemon(self, reply: zenoh.Reply) -> bool:
        """Whether a daemon sent this reply (counted when not)."""
        replier = reply.replier_id
        return self._vouch(None if replier is None else str(replier.zid))
