"""How several daemons share a fleet: each serves the vehicles whose names match its key-expression
chunks, and the daemons' routers are linked so that any sensor or tool reaches all of them.

A chunk is one key-expression chunk standing for vehicle names: ``*`` (every vehicle), a name
(``v1``) or a name pattern with Zenoh's sub-chunk wildcard ``$*`` (``east-$*``: every vehicle whose
name starts with ``east-``). A daemon subscribes ``<prefix>/<chunk>/sensor/*`` and the other wire-v1
keys per chunk, so Zenoh delivers each vehicle's samples only to the daemon whose partition holds
it. Partitions must not overlap (a vehicle served twice would be estimated twice).
"""

from __future__ import annotations

import hashlib
import re
from collections.abc import Sequence

import zenoh

from adaptnav.io.zenoh.security import SERVICE_CHUNK
from adaptnav.types import is_name
from adaptnav.wire.keys import valid_prefix

_CHUNK = re.compile(r"^(\*|(?:[A-Za-z0-9_-]|\$\*)+)$")


def vehicle_chunks(prefix: str, vehicles: Sequence[str]) -> tuple[str, ...]:
    """The partition's chunks, checked; ValueError for a bad prefix or chunk."""
    if not valid_prefix(prefix):
        raise ValueError(f"bad prefix {prefix!r}: '/'-separated non-empty chunks without * $ ? #")
    if not vehicles:
        raise ValueError("a daemon serves at least one vehicle chunk (e.g. '*')")
    for chunk in vehicles:
        if not _CHUNK.match(chunk) or "$*$*" in chunk or chunk == SERVICE_CHUNK:
            raise ValueError(f"bad vehicle chunk {chunk!r}: '*', a vehicle name, or a name with $* "
                             "wildcards (e.g. east-$*)")
        try:
            zenoh.KeyExpr(f"{prefix}/{chunk}/state")
        except zenoh.ZError as exc:
            raise ValueError(f"bad vehicle chunk {chunk!r}: {exc}") from None
    if "*" in vehicles and len(vehicles) > 1:
        raise ValueError("vehicle chunk '*' already covers every vehicle")
    return tuple(dict.fromkeys(vehicles))


def serves(prefix: str, chunks: Sequence[str], vehicle: str) -> bool:
    """Whether a daemon with these chunks serves ``vehicle``."""
    key = zenoh.KeyExpr(f"{prefix}/{vehicle}/state")
    return any(zenoh.KeyExpr(f"{prefix}/{chunk}/state").intersects(key) for chunk in chunks)


def daemon_name(prefix: str, chunks: Sequence[str]) -> str:
    """The default name of a daemon: ``adaptnavd`` for the whole fleet of the default prefix, else
    ``adaptnavd-`` and a digest of the prefix and partition (the same command line, the same name)."""
    if prefix == "adaptnav" and tuple(chunks) == ("*",):
        return "adaptnavd"
    digest = hashlib.sha256("\n".join([prefix, *chunks]).encode()).hexdigest()[:10]
    return f"adaptnavd-{digest}"


def service_key(prefix: str, name: str, kind: str | None = None) -> str:
    """``<prefix>/_daemon/<name>`` (the daemon's liveliness token) or ``<prefix>/_daemon/<name>/<kind>``."""
    if not is_name(name):
        raise ValueError(f"bad daemon name {name!r}: must match [A-Za-z0-9_-]{{1,64}}")
    base = f"{prefix}/{SERVICE_CHUNK}/{name}"
    return base if kind is None else f"{base}/{kind}"
