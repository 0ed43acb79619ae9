"""A Zenoh client that collects what the estimator publishes (the demo's and the tests' listener)."""

from __future__ import annotations

import threading
import time

import zenoh

from adaptnav.io.zenoh.config import client_config, open_session
from adaptnav.io.zenoh.origin import DaemonOrigins
from adaptnav.types import Estimate, Event, EventType
from adaptnav.wire.schema import decode_estimate, decode_event

_STALL_S = 3.0
"""Stop waiting for estimates when none has arrived for this long after the last sample went out."""


class EstimateCollector:
    """A Zenoh client that keeps every estimate and event a daemon sent it (thread-safe); samples no
    daemon sent are dropped and counted (``origins.forged``)."""

    def __init__(self, endpoint: str, prefix: str) -> None:
        self.session = open_session(client_config(endpoint))
        self.origins = DaemonOrigins(self.session, prefix)
        self.estimates: list[Estimate] = []
        self.events: list[Event] = []
        self.params_reports = 0
        self.last_arrival = time.monotonic()
        self._lock = threading.Lock()
        self._subscribers = [
            self.session.declare_subscriber(f"{prefix}/*/estimate", self._on_estimate),
            self.session.declare_subscriber(f"{prefix}/*/event", self._on_event),
            self.session.declare_subscriber(f"{prefix}/*/params", self._on_params),
        ]
        self._prefix = prefix
        self.sync()  # the router now knows these subscriptions

    def sync(self) -> None:
        """A round trip through the daemon's worker (its state queryable): what the daemon had
        received before, and published in consequence, has reached this client afterwards."""
        list(self.session.get(f"{self._prefix}/*/state", timeout=2.0))

    def wait_for_events(self, kind: str, count: int, timeout: float) -> bool:
        """Wait until ``count`` events of type ``kind`` have arrived (liveliness changes travel on their
        own path, so a sync does not order them); False on timeout."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self._lock:
                if sum(1 for e in self.events if e.type == kind) >= count:
                    return True
            time.sleep(0.01)
        return False

    def __enter__(self) -> EstimateCollector:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.session.close()

    @staticmethod
    def _vehicle(sample: zenoh.Sample) -> str:
        return str(sample.key_expr).rsplit("/", 2)[-2]

    def _on_estimate(self, sample: zenoh.Sample) -> None:
        if not self.origins.accepts(sample):
            return
        estimate = decode_estimate(sample.payload.to_bytes(), self._vehicle(sample))
        with self._lock:
            self.estimates.append(estimate)
            self.last_arrival = time.monotonic()

    def _on_event(self, sample: zenoh.Sample) -> None:
        if not self.origins.accepts(sample):
            return
        event = decode_event(sample.payload.to_bytes(), self._vehicle(sample))
        with self._lock:
            self.events.append(event)
            self.last_arrival = time.monotonic()

    def _on_params(self, sample: zenoh.Sample) -> None:
        if not self.origins.accepts(sample):
            return
        with self._lock:
            self.params_reports += 1

    def wait(self, expected: int, timeout: float) -> None:
        """Until ``expected`` estimates and sample rejections arrived, or nothing came for a while."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self._lock:
                rejected = sum(1 for e in self.events if e.type == EventType.INPUT_REJECTED and e.sensor is not None)
                done = len(self.estimates) + rejected >= expected
                stalled = time.monotonic() - self.last_arrival > _STALL_S
            if done or stalled:
                return
            time.sleep(0.02)
