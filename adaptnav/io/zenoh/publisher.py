"""Put wire-v1 messages on Zenoh as sensors do: congestion control BLOCK, liveliness per sensor.

:class:`WirePublisher` is a Zenoh client that puts raw payloads on key expressions (a publisher
declared per key, encoding ``application/json``, congestion control BLOCK: DROP loses bursts) and
holds a liveliness token ``<prefix>/<vehicle>/alive/<sensor>`` per sensor that is up.
:class:`Pacer` spaces messages by their times scaled by a real-time factor. On top of them,
:class:`SimPublisher` puts a simulation's messages (sensor samples, truth, commands): each sensor's
token is declared before its first sample, dropped after a ``sensor_off`` command for it and
(optionally) once it has been silent for more than ``silence_periods`` of its own sample intervals
(a dropout: the sensor process died), declared again with its next sample.
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any, Protocol

import zenoh

from adaptnav.io.zenoh.config import client_config, open_session
from adaptnav.io.zenoh.security import SecuritySettings
from adaptnav.types import Command, SensorSample, Truth
from adaptnav.wire.encode import encode_command, encode_sample, encode_truth
from adaptnav.wire.keys import topic


class SimMessageLike(Protocol):
    """What :func:`adaptnav.sim.simulate` yields: one timed message of one vehicle."""

    @property
    def t(self) -> float: ...
    @property
    def vehicle(self) -> str: ...
    @property
    def topic_kind(self) -> str: ...
    @property
    def sensor(self) -> str | None: ...
    @property
    def payload(self) -> SensorSample | Truth | Command: ...


class Pacer:
    """Waits until ``(t - t_first) / speed`` of wall time has passed since the first message;
    ``speed`` 0 never waits (as fast as the link allows)."""

    def __init__(self, speed: float) -> None:
        if not speed >= 0:
            raise ValueError(f"speed must be >= 0 (0 = as fast as possible), got {speed}")
        self.speed = speed
        self._start: float | None = None
        self._first_t = 0.0

    def wait(self, t: float) -> None:
        if self._start is None:
            self._start, self._first_t = time.monotonic(), t
            return
        if self.speed > 0:
            delay = self._start + (t - self._first_t) / self.speed - time.monotonic()
            if delay > 0:
                time.sleep(delay)


class WirePublisher:
    """A Zenoh client putting payloads on wire-v1 keys and holding sensor liveliness tokens."""

    def __init__(self, connect: str, prefix: str = "adaptnav", security: SecuritySettings | None = None) -> None:
        self.prefix = prefix
        self.session = open_session(client_config(connect, security))
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._tokens: dict[tuple[str, str], zenoh.LivelinessToken] = {}

    def __enter__(self) -> WirePublisher:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    def put(self, key_expr: str, data: bytes) -> None:
        """Put one payload (BLOCK: waits rather than drops when the link is congested)."""
        publisher = self._publishers.get(key_expr)
        if publisher is None:
            publisher = self.session.declare_publisher(
                key_expr, encoding=zenoh.Encoding.APPLICATION_JSON,
                congestion_control=zenoh.CongestionControl.BLOCK)
            self._publishers[key_expr] = publisher
        publisher.put(data)

    def set_alive(self, vehicle: str, sensor: str, alive: bool) -> bool:
        """Declare or drop the liveliness token of one sensor; whether that changed anything."""
        key = (vehicle, sensor)
        if alive and key not in self._tokens:
            self._tokens[key] = self.session.liveliness().declare_token(topic(self.prefix, vehicle, "alive", sensor))
            return True
        if not alive and key in self._tokens:
            self._tokens.pop(key).undeclare()
            return True
        return False

    def alive(self, vehicle: str, sensor: str) -> bool:
        return (vehicle, sensor) in self._tokens

    def close(self) -> None:
        """Drop every token and publisher and close the session."""
        for token in self._tokens.values():
            token.undeclare()
        self._tokens.clear()
        for publisher in self._publishers.values():
            publisher.undeclare()
        self._publishers.clear()
        self.session.close()


@dataclass
class PublishStats:
    """What one :meth:`SimPublisher.publish` call sent."""

    samples: int = 0
    truths: int = 0
    commands: int = 0
    tokens_dropped: int = 0
    wall_s: float = 0.0
    per_sensor: dict[tuple[str, str], int] = field(default_factory=dict)


class SimPublisher(WirePublisher):
    """A Zenoh client that replays simulated messages onto the wire, with sensor liveliness."""

    def __init__(
        self,
        connect: str,
        prefix: str = "adaptnav",
        speed: float = 0.0,
        silence_periods: float | None = None,
        security: SecuritySettings | None = None,
    ) -> None:
        if speed < 0:
            raise ValueError(f"speed must be >= 0 (0 = as fast as possible), got {speed}")
        if silence_periods is not None and silence_periods <= 1:
            raise ValueError(f"silence_periods must be > 1, got {silence_periods}")
        super().__init__(connect, prefix, security)
        self.speed = speed
        self.silence_periods = silence_periods
        self._last_sample_t: dict[tuple[str, str], float] = {}
        self._interval: dict[tuple[str, str], float] = {}

    def __enter__(self) -> SimPublisher:
        return self

    def publish(self, sim_messages: Iterable[SimMessageLike]) -> PublishStats:
        """Put every message on the wire in order, paced by ``speed``; returns what was sent."""
        stats = PublishStats()
        start_wall = time.monotonic()
        pacer = Pacer(self.speed)
        for message in sim_messages:
            pacer.wait(message.t)
            if self.silence_periods is not None:
                stats.tokens_dropped += self._drop_silent(message.t, self.silence_periods)
            self._publish_one(message, stats)
        stats.wall_s = time.monotonic() - start_wall
        return stats

    def _publish_one(self, message: SimMessageLike, stats: PublishStats) -> None:
        payload: Any = message.payload
        vehicle = message.vehicle
        if message.topic_kind == "sensor":
            if message.sensor is None:
                raise ValueError(f"sensor message at t={message.t} has no sensor name")
            key = (vehicle, message.sensor)
            if self.alive(*key) and key in self._last_sample_t:  # not across a dropout
                self._interval[key] = payload.t - self._last_sample_t[key]
            self._last_sample_t[key] = payload.t
            self.set_alive(vehicle, message.sensor, True)
            self.put(topic(self.prefix, vehicle, "sensor", message.sensor), encode_sample(payload))
            stats.samples += 1
            stats.per_sensor[key] = stats.per_sensor.get(key, 0) + 1
        elif message.topic_kind == "truth":
            self.put(topic(self.prefix, vehicle, "truth"), encode_truth(payload))
            stats.truths += 1
        elif message.topic_kind == "command":
            self.put(topic(self.prefix, vehicle, "command"), encode_command(payload))
            stats.commands += 1
            if payload.type == "sensor_off" and payload.sensor is not None:
                self.set_alive(vehicle, payload.sensor, False)
        else:
            raise ValueError(f"unknown topic kind {message.topic_kind!r} at t={message.t}")

    def _drop_silent(self, now: float, periods: float) -> int:
        """Drop the tokens of sensors silent for more than ``periods`` of their last sample interval."""
        silent = [
            key
            for key, interval in self._interval.items()
            if self.alive(*key) and now - self._last_sample_t[key] > periods * interval
        ]
        for vehicle, sensor in silent:
            self.set_alive(vehicle, sensor, False)
        return len(silent)
