"""wire-v1 key expressions: ``<prefix>/<vehicle>/<kind>[/<sensor>]``.

Vehicle and sensor names match :data:`~adaptnav.types.NAME_PATTERN`; the prefix is one or more
chunks joined by ``/`` (default ``adaptnav``).
"""

from __future__ import annotations

from typing import NamedTuple

from adaptnav.types import NAME_PATTERN, is_name

SENSOR_TOPIC_KINDS = ("sensor", "alive")
"""Key-expression kinds that end with a sensor name."""
VEHICLE_TOPIC_KINDS = ("command", "estimate", "params", "event", "truth", "state")
"""Key-expression kinds that end with the kind itself."""


class TopicParts(NamedTuple):
    """A wire-v1 key expression taken apart."""

    prefix: str
    vehicle: str
    kind: str
    sensor: str | None


_NOT_IN_A_CHUNK = frozenset("*$?#")


def valid_prefix(prefix: str) -> bool:
    """Whether ``prefix`` is ``/``-separated non-empty chunks that Zenoh takes literally (no ``*``,
    ``$``, ``?``, ``#``); the default is ``adaptnav``."""
    return all(chunk and _NOT_IN_A_CHUNK.isdisjoint(chunk) for chunk in prefix.split("/"))


def topic(prefix: str, vehicle: str, kind: str, sensor: str | None = None) -> str:
    """The key expression ``<prefix>/<vehicle>/<kind>[/<sensor>]``; ValueError on a bad name or kind."""
    if not valid_prefix(prefix):
        raise ValueError(f"bad prefix {prefix!r}: '/'-separated non-empty chunks without * $ ? #")
    if not is_name(vehicle):
        raise ValueError(f"bad vehicle name {vehicle!r}: must match {NAME_PATTERN}")
    if kind in SENSOR_TOPIC_KINDS:
        if not is_name(sensor):
            raise ValueError(f"bad sensor name {sensor!r} for a {kind} topic: must match {NAME_PATTERN}")
        return f"{prefix}/{vehicle}/{kind}/{sensor}"
    if kind not in VEHICLE_TOPIC_KINDS:
        raise ValueError(f"unknown topic kind {kind!r}")
    if sensor is not None:
        raise ValueError(f"a {kind} topic has no sensor")
    return f"{prefix}/{vehicle}/{kind}"


def parse_topic(key: str) -> TopicParts | None:
    """Take a key expression apart, or None if it is not a wire-v1 one.

    The prefix may have several segments. ``.../<vehicle>/sensor/<name>`` is read as a sensor
    topic even when ``<name>`` is also a kind, so a vehicle should not be named ``sensor`` or ``alive``.
    """
    parts = key.split("/")
    if len(parts) >= 4 and parts[-2] in SENSOR_TOPIC_KINDS:
        *head, vehicle, kind, sensor = parts
    elif len(parts) >= 3 and parts[-1] in VEHICLE_TOPIC_KINDS:
        *head, vehicle, kind = parts
        sensor = None
    else:
        return None
    prefix = "/".join(head)
    if not (valid_prefix(prefix) and is_name(vehicle) and (sensor is None or is_name(sensor))):
        return None
    return TopicParts(prefix, vehicle, kind, sensor)


def split_input_topic(key: str) -> TopicParts | None:
    """A sensor or command topic taken apart *without* checking the names, or None if its shape is
    not ``<prefix>/<vehicle>/sensor/<sensor>`` or ``<prefix>/<vehicle>/command``.

    The ingest uses it to tell a sample on a badly named topic (malformed, wire-v1) from a message
    on a topic that is not an input at all."""
    parts = key.split("/")
    if len(parts) >= 4 and parts[-2] == "sensor":
        return TopicParts("/".join(parts[:-3]), parts[-3], "sensor", parts[-1])
    if len(parts) >= 3 and parts[-1] == "command":
        return TopicParts("/".join(parts[:-2]), parts[-2], "command", None)
    return None
