"""The estimator as a Zenoh service: the hub every sensor publisher and tool connects to.

:class:`Daemon` runs a router session on one loopback endpoint and hands everything it receives to
the one ingest (:class:`~adaptnav.wire.ingest.Ingest`) that offline replay uses too:

* subscribes ``<prefix>/*/sensor/*`` and ``<prefix>/*/command``;
* follows the liveliness tokens ``<prefix>/*/alive/*`` (with history, so sensors that were up
  before the daemon count too) and tells the engine when a sensor appears or disappears;
* publishes every output on ``<prefix>/<vehicle>/estimate|params|event`` (congestion control
  BLOCK, encoding ``application/json``);
* answers queries on ``<prefix>/*/state`` with the engine's current state of each vehicle.

Zenoh runs callbacks of different subscribers concurrently on several threads, so the callbacks
only stamp the receive time and push into ONE bounded queue; ONE worker thread drains it and is
the only code that touches the ingest and its engine, the Rerun logger and the recorder (DESIGN
principle 7). A full queue blocks the callbacks, which, with BLOCK congestion control, slows the
publishers instead of losing data. A bad payload or key becomes an ``input_rejected`` event; an
unexpected error while handling one message is logged and counted, and the worker carries on.
Publishers are declared per output key of a known vehicle and released with it when it is idle.
"""

from __future__ import annotations

import json
import logging
import queue
import threading
import time
from dataclasses import dataclass

import zenoh

from adaptnav.engine import Engine
from adaptnav.io.mcap.recording import RecordingWriter, seconds_to_ns
from adaptnav.io.rerun.log import RerunLogger
from adaptnav.io.zenoh.config import check_loopback_endpoint, open_session, router_config
from adaptnav.types import Estimate, SensorSample
from adaptnav.wire.ingest import Ingest, Published
from adaptnav.wire.keys import parse_topic, topic
from adaptnav.wire.parse import parse_sample

log = logging.getLogger(__name__)

_IDLE_POLL_S = 0.1
_MAX_MCAP_S = (2**63 - 1) / 1e9


def _mcap_time_ns(t: float | None, fallback_ns: int) -> int:
    """``t`` in ns for an MCAP time field (unsigned), or ``fallback_ns`` when there is no ``t`` that fits."""
    return seconds_to_ns(t) if t is not None and 0.0 <= t < _MAX_MCAP_S else fallback_ns


@dataclass(frozen=True, slots=True)
class _Input:
    """A sensor sample or command as it came off the wire."""

    key: str
    data: bytes
    receive_ns: int


@dataclass(frozen=True, slots=True)
class _Liveliness:
    key: str
    alive: bool


_STOP = object()


@dataclass
class DaemonStats:
    """Counts kept by the worker (read them from any thread; they only grow)."""

    inputs: int = 0
    outputs: int = 0
    queries: int = 0
    errors: int = 0
    unroutable: int = 0
    """Outputs whose key Zenoh refused (an event of a vehicle whose name is not a valid key chunk)."""


class Daemon:
    """Serve ``engine`` on Zenoh: a router listening on ``listen`` (``tcp/127.0.0.1:PORT``).

    ``rerun`` (a :class:`RerunLogger`) and ``recorder`` (a ``RecordingWriter``) are optional and
    stay owned by the caller, who closes them after :meth:`stop`. Use as a context manager or
    call :meth:`start` and :meth:`stop`; always stop it: while a Zenoh entity with a Python
    callback is declared, zenoh-python keeps a non-daemon thread alive and the interpreter waits
    for it at exit. ``idle_release_s``: vehicles with no input for that long are released, with
    their publishers.
    """

    def __init__(
        self,
        engine: Engine,
        listen: str,
        prefix: str = "adaptnav",
        rerun: RerunLogger | None = None,
        recorder: RecordingWriter | None = None,
        queue_size: int = 10_000,
        idle_release_s: float | None = None,
    ) -> None:
        self.listen = check_loopback_endpoint(listen)
        self.ingest = Ingest(prefix=prefix, engine=engine, idle_release_s=idle_release_s)
        self.engine = engine
        self.prefix = prefix
        self.rerun = rerun
        self.recorder = recorder
        self.stats = DaemonStats()
        self._queue: queue.Queue[object] = queue.Queue(maxsize=queue_size)
        self._session: zenoh.Session | None = None
        self._declared: list[zenoh.Subscriber | zenoh.Queryable] = []
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._worker: threading.Thread | None = None
        self._next_idle_check = 0.0

    def __enter__(self) -> Daemon:
        self.start()
        return self

    def __exit__(self, *_exc: object) -> None:
        self.stop()

    # lifecycle -----------------------------------------------------------------------------------

    def start(self) -> None:
        """Open the router session, start the worker, then declare subscribers and the queryable."""
        if self._session is not None:
            raise RuntimeError("daemon already started")
        self._session = session = open_session(router_config(self.listen))
        self._worker = threading.Thread(target=self._run_worker, name="adaptnav-worker", daemon=True)
        self._worker.start()
        prefix, liveliness = self.prefix, session.liveliness()
        try:
            self._declared = [
                session.declare_subscriber(f"{prefix}/*/sensor/*", self._on_input),
                session.declare_subscriber(f"{prefix}/*/command", self._on_input),
                liveliness.declare_subscriber(f"{prefix}/*/alive/*", self._on_liveliness, history=True),
                session.declare_queryable(f"{prefix}/*/state", self._queue.put),
            ]
        except BaseException:
            self.stop()
            raise

    def stop(self) -> None:
        """Stop taking input, let the worker finish what is queued, flush the logger, close Zenoh."""
        if self._session is None:
            return
        try:
            for entity in self._declared:
                entity.undeclare()
            self._declared = []
            self._queue.put(_STOP)
            assert self._worker is not None
            self._worker.join()
            self._worker = None
            if self.rerun is not None:
                self.rerun.flush()
        finally:
            self._publishers.clear()
            self._session.close()  # also undeclares whatever is left
            self._session = None

    # callbacks (Zenoh threads): stamp and enqueue, nothing else -----------------------------------

    def _on_input(self, sample: zenoh.Sample) -> None:
        self._queue.put(_Input(str(sample.key_expr), sample.payload.to_bytes(), time.time_ns()))

    def _on_liveliness(self, sample: zenoh.Sample) -> None:
        self._queue.put(_Liveliness(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT))

    # worker --------------------------------------------------------------------------------------

    def _run_worker(self) -> None:
        while True:
            try:
                item = self._queue.get(timeout=_IDLE_POLL_S)
            except queue.Empty:
                if self.rerun is not None:
                    self.rerun.maybe_send()
                self._release_idle()
                continue
            if item is _STOP:
                return
            try:
                self._handle(item)
            except Exception:
                self.stats.errors += 1
                log.exception("error while handling %r", item)

    def _handle(self, item: object) -> None:
        if isinstance(item, _Input):
            self._handle_input(item)
        elif isinstance(item, _Liveliness):
            self._publish(self.ingest.liveliness(item.key, item.alive, time.time_ns()))
        elif isinstance(item, zenoh.Query):
            self._handle_query(item)
        else:
            raise TypeError(f"unexpected queue item {item!r}")

    def _handle_input(self, item: _Input) -> None:
        self.stats.inputs += 1
        published = self.ingest.receive(item.key, item.data, item.receive_ns)
        if self.rerun is not None and any(isinstance(p.output, Estimate) for p in published):
            parts = parse_topic(item.key)
            sample = parse_sample(item.data)
            if parts is not None and parts.sensor is not None and isinstance(sample, SensorSample):
                self.rerun.log_sample(parts.vehicle, parts.sensor, sample)
        self._publish(published)
        if self.recorder is not None:
            t = published[0].output.t if published else None
            self.recorder.write(item.key, item.data, item.receive_ns, _mcap_time_ns(t, item.receive_ns))

    def _handle_query(self, query: zenoh.Query) -> None:
        """Reply with the state of each vehicle the query names.

        A query for one vehicle (``<prefix>/v1/state``) always gets one reply, ``"known": false``
        for a vehicle never heard of; a wildcard query gets one reply per known vehicle.
        """
        self.stats.queries += 1
        try:
            parts = parse_topic(str(query.key_expr))
            known = sorted(self.engine.vehicles)
            vehicles = [parts.vehicle] if parts is not None and parts.prefix == self.prefix else known
            for vehicle in vehicles:
                key = zenoh.KeyExpr(topic(self.prefix, vehicle, "state"))
                if key.intersects(query.key_expr):
                    state = json.dumps(self.engine.state(vehicle), allow_nan=False)
                    query.reply(key, state, encoding=zenoh.Encoding.APPLICATION_JSON)
        finally:
            query.drop()

    def _publish(self, published: list[Published]) -> None:
        for p in published:
            try:
                if p.key in self._publishers or p.output.vehicle in self.engine.vehicles:
                    self._publisher(p.key).put(p.payload)
                else:  # a rejection for a vehicle that does not exist: no publisher kept for it
                    assert self._session is not None
                    self._session.put(p.key, p.payload, encoding=zenoh.Encoding.APPLICATION_JSON,
                                      congestion_control=zenoh.CongestionControl.BLOCK)
            except zenoh.ZError:
                self.stats.unroutable += 1
                continue
            self.stats.outputs += 1
            if self.recorder is not None:
                now_ns = time.time_ns()
                self.recorder.write(p.key, p.payload, now_ns, _mcap_time_ns(p.output.t, now_ns))
        if self.rerun is not None:
            self.rerun.log_outputs([p.output for p in published])

    def _publisher(self, key: str) -> zenoh.Publisher:
        publisher = self._publishers.get(key)
        if publisher is None:
            assert self._session is not None
            publisher = self._session.declare_publisher(
                key,
                encoding=zenoh.Encoding.APPLICATION_JSON,
                congestion_control=zenoh.CongestionControl.BLOCK,
            )
            self._publishers[key] = publisher
        return publisher

    def _release_idle(self) -> None:
        """Release idle vehicles and undeclare their publishers (checked about once a second)."""
        now = time.monotonic()
        if now < self._next_idle_check:
            return
        self._next_idle_check = now + 1.0
        for _prefix, vehicle in self.ingest.release_idle(time.time_ns()):
            for kind in ("estimate", "params", "event"):
                publisher = self._publishers.pop(topic(self.prefix, vehicle, kind), None)
                if publisher is not None:
                    publisher.undeclare()
