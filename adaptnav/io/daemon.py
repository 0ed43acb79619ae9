"""The estimator as a Zenoh service: the hub every sensor publisher and tool connects to.

:class:`Daemon` runs a router session on one loopback endpoint and

* subscribes ``<prefix>/*/sensor/*`` and ``<prefix>/*/command``;
* follows the liveliness tokens ``<prefix>/*/alive/*`` (with history, so sensors that were up
  before the daemon count too) and tells the engine when a sensor appears or disappears;
* publishes every output on ``<prefix>/<vehicle>/estimate|params|event`` (congestion control
  BLOCK, encoding ``application/json``);
* answers queries on ``<prefix>/*/state`` with the engine's current state of each vehicle.

Zenoh runs callbacks of different subscribers concurrently on several threads, so the callbacks
only stamp the receive time and push into ONE bounded queue; ONE worker thread drains it and is
the only code that touches the engine, the Rerun logger and the recorder (DESIGN principle 7).
A full queue blocks the callbacks, which, with BLOCK congestion control, slows the publishers
instead of losing data. A bad payload becomes an ``input_rejected`` event; an unexpected error
while handling one message is logged and counted, and the worker carries on.
"""

from __future__ import annotations

import json
import logging
import queue
import signal
import sys
import threading
import time
from argparse import Namespace
from contextlib import ExitStack
from dataclasses import dataclass
from types import FrameType

import zenoh

from adaptnav.config import EngineConfig
from adaptnav.engine import Engine
from adaptnav.io import messages
from adaptnav.io.mcap_io import RecordingWriter, seconds_to_ns
from adaptnav.io.rerun_log import RerunLogger
from adaptnav.io.zenoh_config import check_loopback_endpoint, open_session, router_config
from adaptnav.types import Estimate, Output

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
    rejected: int = 0
    outputs: int = 0
    queries: int = 0
    errors: int = 0


class Daemon:
    """Serve ``engine`` on Zenoh: a router listening on ``listen`` (``tcp/127.0.0.1:PORT``).

    ``rerun`` (a :class:`RerunLogger`) and ``recorder`` (a ``RecordingWriter``) are optional and
    stay owned by the caller, who closes them after :meth:`stop`. Use as a context manager or
    call :meth:`start` and :meth:`stop`; always stop it: while a Zenoh entity with a Python
    callback is declared, zenoh-python keeps a non-daemon thread alive and the interpreter waits
    for it at exit.
    """

    def __init__(
        self,
        engine: Engine,
        listen: str,
        prefix: str = "adaptnav",
        rerun: RerunLogger | None = None,
        recorder: RecordingWriter | None = None,
        queue_size: int = 10_000,
    ) -> None:
        self.engine = engine
        self.listen = check_loopback_endpoint(listen)
        messages.topic(prefix, "v", "state")  # ValueError on a bad prefix
        self.prefix = prefix
        self.rerun = rerun
        self.recorder = recorder
        self.stats = DaemonStats()
        self._queue: queue.Queue[object] = queue.Queue(maxsize=queue_size)
        self._session: zenoh.Session | None = None
        self._declared: list[zenoh.Subscriber | zenoh.Queryable] = []
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._vehicles: set[str] = set()
        self._worker: threading.Thread | None = None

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
            self._handle_liveliness(item)
        elif isinstance(item, zenoh.Query):
            self._handle_query(item)
        else:
            raise TypeError(f"unexpected queue item {item!r}")

    def _handle_input(self, item: _Input) -> None:
        self.stats.inputs += 1
        parts = messages.parse_topic(item.key)
        if parts is None:
            self.stats.rejected += 1
            log.warning("ignored input on %s: not a wire-v1 key expression", item.key)
            return
        _prefix, vehicle, kind, sensor = parts
        self._vehicles.add(vehicle)
        if kind == "sensor":
            assert sensor is not None
            parsed = messages.parse_sample(item.data)
            if isinstance(parsed, messages.Rejection):
                outputs = self._reject(vehicle, sensor, parsed)
                publish_ns = item.receive_ns
            else:
                outputs = self.engine.feed(vehicle, sensor, parsed)
                publish_ns = _mcap_time_ns(parsed.t, item.receive_ns)
                if self.rerun is not None and any(isinstance(out, Estimate) for out in outputs):
                    self.rerun.log_sample(vehicle, sensor, parsed)
        else:
            command = messages.parse_command(item.data)
            if isinstance(command, messages.Rejection):
                outputs = self._reject(vehicle, None, command)
                publish_ns = item.receive_ns
            else:
                outputs = self.engine.command(vehicle, command)
                publish_ns = _mcap_time_ns(command.t, item.receive_ns)
        self._publish(outputs)
        if self.recorder is not None:
            self.recorder.write(item.key, item.data, item.receive_ns, publish_ns)

    def _reject(self, vehicle: str, sensor: str | None, rejection: messages.Rejection) -> list[Output]:
        self.stats.rejected += 1
        return self.engine.reject(vehicle, sensor, rejection.t, rejection.reason)

    def _handle_liveliness(self, item: _Liveliness) -> None:
        parts = messages.parse_topic(item.key)
        if parts is None or parts[3] is None:
            log.warning("ignored liveliness token %s: not a wire-v1 key expression", item.key)
            return
        _prefix, vehicle, _kind, sensor = parts
        self._vehicles.add(vehicle)
        self._publish(self.engine.sensor_alive(vehicle, sensor, item.alive, None))

    def _handle_query(self, query: zenoh.Query) -> None:
        """Reply with the state of each vehicle the query names.

        A query for one vehicle (``<prefix>/v1/state``) always gets one reply, ``"known": false``
        for a vehicle never heard of; a wildcard query gets one reply per known vehicle.
        """
        self.stats.queries += 1
        try:
            parts = messages.parse_topic(str(query.key_expr))
            vehicles = [parts.vehicle] if parts is not None and parts.prefix == self.prefix else sorted(self._vehicles)
            for vehicle in vehicles:
                key = zenoh.KeyExpr(messages.topic(self.prefix, vehicle, "state"))
                if key.intersects(query.key_expr):
                    state = json.dumps(self.engine.state(vehicle), allow_nan=False)
                    query.reply(key, state, encoding=zenoh.Encoding.APPLICATION_JSON)
        finally:
            query.drop()

    def _publish(self, outputs: list[Output]) -> None:
        published = []
        for output in outputs:
            try:
                kind, data = messages.encode_output(output)
            except ValueError:  # NaN or a negative variance: never put on the wire
                self.stats.errors += 1
                log.exception("output not published: %r", output)
                continue
            key = messages.topic(self.prefix, output.vehicle, kind)
            self._publisher(key).put(data)
            published.append(output)
            self.stats.outputs += 1
            if self.recorder is not None:
                now_ns = time.time_ns()
                self.recorder.write(key, data, now_ns, _mcap_time_ns(output.t, now_ns))
        if self.rerun is not None:
            self.rerun.log_outputs(published)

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


# the ``adaptnav serve`` command ----------------------------------------------------------------------


def run_serve(args: Namespace) -> int:
    """``adaptnav serve``: run the daemon until SIGINT or SIGTERM; exit code 0 after a clean stop."""
    try:
        listen = check_loopback_endpoint(args.listen)
        messages.topic(args.prefix, "v", "state")  # ValueError on a bad prefix
        config = EngineConfig.from_toml(args.config) if args.config else None
    except ValueError as exc:
        print(f"adaptnav serve: {exc}", file=sys.stderr)
        return 2
    stop = threading.Event()

    def request_stop(signum: int, _frame: FrameType | None) -> None:
        stop.set()

    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, request_stop)
    engine = Engine(config)
    axes = {vehicle: v.axes for vehicle, v in engine.config.vehicles.items() if v.axes}
    with ExitStack() as stack:
        try:
            rerun = _open_rerun(stack, args.rrd, args.rerun_url, axes)
            recorder = stack.enter_context(RecordingWriter(args.record, axes=axes)) if args.record else None
        except (OSError, RuntimeError) as exc:  # rerun reports a file it cannot create as RuntimeError
            print(f"adaptnav serve: {exc}", file=sys.stderr)
            return 2
        daemon = Daemon(engine, listen, args.prefix, rerun=rerun, recorder=recorder)
        try:
            daemon.start()
        except zenoh.ZError as exc:
            print(f"adaptnav serve: cannot listen on {listen}: {exc}", file=sys.stderr)
            return 1
        stack.callback(daemon.stop)
        print(f"adaptnav serve: listening on {listen}, prefix {args.prefix!r}", file=sys.stderr, flush=True)
        while not stop.wait(0.5):
            pass
        print("adaptnav serve: stopping", file=sys.stderr, flush=True)
    return 0


def _open_rerun(
    stack: ExitStack, rrd: str | None, url: str | None, axes: dict[str, tuple[str, ...]]
) -> RerunLogger | None:
    """The Rerun logger of ``--rrd`` and/or ``--rerun-url`` (closed with ``stack``), or None."""
    if not (rrd or url):
        return None
    rerun = RerunLogger(recording_id=f"adaptnavd-{time.strftime('%Y%m%dT%H%M%S')}", axes=axes)
    stack.callback(rerun.close)
    if rrd:
        rerun.save(rrd)
    if url:
        rerun.connect_grpc(url)
    return rerun
