"""The estimator as a Zenoh service: the hub every sensor publisher and tool connects to.

:class:`Daemon` runs a router session and hands everything it receives to the one ingest
(:class:`~adaptnav.wire.ingest.Ingest`) that offline replay uses too. For each vehicle chunk
``V`` of its partition (``vehicles``, default ``*``: the whole fleet) it

* subscribes ``<prefix>/V/sensor/*`` and the command keys (default ``<prefix>/V/command``);
* follows the liveliness tokens ``<prefix>/V/alive/*`` (with history, so sensors that were up
  before the daemon count too) and tells the engine when a sensor appears or disappears;
* answers queries on ``<prefix>/V/state`` with the engine's current state of each vehicle;

and it publishes every output on ``<prefix>/<vehicle>/estimate|params|event`` (congestion control
BLOCK, encoding ``application/json``). Its own liveliness token is ``<prefix>/_daemon/<name>``;
every ``health_interval_s`` it logs a health summary and publishes it on
``<prefix>/_daemon/<name>/health`` (also a queryable). Several daemons share a fleet by giving
each a partition (e.g. ``east-$*`` and ``west-$*``) and linking their routers (``connect``).

Zenoh runs callbacks of different subscribers concurrently on several threads, so the callbacks
only stamp the receive time and put into ONE bounded :class:`~adaptnav.io.zenoh.inbox.Inbox`
(no parsing, no estimation on Zenoh's threads); ONE worker thread takes everything waiting at once
and is the only code that touches the ingest and its engine, the Rerun logger, the recorder and the
snapshot store (docs/design.md, principle 7). Because samples and queries go through the same queue, a
``state`` query answered by the worker comes after every sample that reached the daemon before it
(a client can use one as a barrier). A Zenoh FIFO channel with a feeder thread was measured too: it
costs the same CPU per sample and loses that order. Runs of
inputs go through :meth:`Ingest.receive_many` (parse all, feed all, encode all).

Overload is shed, explicitly: a callback never waits for room. A callback that waits stalls Zenoh's
receive task, and once that lasts longer than the link lease (1 s) Zenoh closes the sensor's link:
what was in flight is lost uncounted, the sensor's liveliness token goes and comes back (measured
with the shipped configuration, learning on, 10 vehicles x 3 sensors x 100 Hz: 60,000 samples sent,
16,891 estimated, the rest lost in Zenoh while the daemon's queue itself dropped nothing). So a
sample that finds the queue full is shed: counted (``shed_samples`` in the health record), and
reported about once a second per sensor as an ``alarm`` event with code ``overload`` and the count
(evidence ``shed``); the ``seq`` gap it leaves is not counted as lost in transport. Commands,
liveliness changes and queries have a reserve beyond the capacity, and are shed (counted) only past
it. Every sample that reaches the daemon is thus estimated, rejected with a code, or shed with a
count. A bad payload or key becomes an ``input_rejected`` event; an unexpected error while handling
one message is logged and counted, and the worker carries on. Publishers are declared per output
key of a known vehicle and released with it when it is idle.

With a :class:`~adaptnav.io.statestore.SnapshotStore`, the daemon resumes at start from the
snapshot of its name (:meth:`Engine.restore`), snapshots every ``snapshot_interval_s`` and once
more when it stops.
"""

from __future__ import annotations

import json
import logging
import math
import threading
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any, NamedTuple

import zenoh

from adaptnav.engine import Engine
from adaptnav.io.mcap.recording import RecordingWriter, seconds_to_ns
from adaptnav.io.statestore import (
    FORMAT,
    VERSION,
    BackgroundWriter,
    SeqReservations,
    SnapshotStore,
    config_digest,
    encode,
)
from adaptnav.io.zenoh.acl import access_control
from adaptnav.io.zenoh.config import LINK_LEASE_MS, open_session, router_settings
from adaptnav.io.zenoh.health import HealthMonitor, health_line
from adaptnav.io.zenoh.inbox import Inbox
from adaptnav.io.zenoh.partition import daemon_name, service_key, vehicle_chunks
from adaptnav.io.zenoh.security import SecuritySettings, daemon_zenoh_id
from adaptnav.types import Code, Estimate, Event, EventType
from adaptnav.wire.ingest import Ingest, ParsedSample, Published
from adaptnav.wire.keys import parse_topic, topic
from adaptnav.wire.parse import sample_seq

if TYPE_CHECKING:  # rerun is imported only by who logs to it (it takes half a second to import)
    from adaptnav.io.rerun.log import RerunLogger

log = logging.getLogger(__name__)

_IDLE_POLL_S = 0.1
_CONTROL_RESERVE = 1024
"""Room beyond the queue's capacity for the items that are not sensor samples (commands, liveliness
changes, queries): rare, and each one matters more than a sample."""
_SHED_REPORT_S = 1.0
"""At most one ``overload`` event per sensor this often."""
_MAX_SHED_KEYS = 4096
_MAX_MCAP_S = (2**63 - 1) / 1e9
_NS = 1_000_000_000


def _last_t(envelope: dict[str, Any], vehicle: str) -> float:
    """The time of a vehicle's last estimate in a snapshot, if it can be read (else 0)."""
    try:
        t = envelope["engine"]["vehicles"][vehicle]["last_estimate"]["t"]
    except (KeyError, TypeError, IndexError):
        return 0.0
    return t if type(t) is float and math.isfinite(t) else 0.0


def _mcap_time_ns(t: float | None, fallback_ns: int) -> int:
    """``t`` in ns for an MCAP time field (unsigned), or ``fallback_ns`` when there is no ``t`` that fits."""
    return seconds_to_ns(t) if t is not None and 0.0 <= t < _MAX_MCAP_S else fallback_ns


class _Input(NamedTuple):
    """A sensor sample or command as it came off the wire: the ``(key, data, receive_ns)`` that
    :meth:`Ingest.receive_many` takes (a run of them goes to it as it is; a tuple is also made in half
    the time of a frozen dataclass on Zenoh's thread)."""

    key: str
    data: bytes
    receive_ns: int


@dataclass(frozen=True, slots=True)
class _Liveliness:
    key: str
    alive: bool


@dataclass(frozen=True, slots=True)
class _HealthQuery:
    query: zenoh.Query


_STOP = object()


def _log_seq_gaps(run: Sequence[_Input], results: list[list[Published]]) -> None:
    """A warning for each ``seq_gap`` alarm among the outputs of ``run`` (the ingest tells the gaps)."""
    for item, published in zip(run, results, strict=True):
        for p in published:
            output = p.output
            if type(output) is Event and output.code == Code.SEQ_GAP and output.evidence is not None:
                gap = output.evidence
                shed = gap.get("shed", 0)
                log.warning("%d samples lost on %s (seq %d to %d%s)", gap["lost"], item.key, gap["after_seq"],
                            gap["before_seq"], f", {shed} more shed here" if shed else "")


@dataclass
class DaemonStats:
    """Counts kept by the worker (read them from any thread; they only grow)."""

    inputs: int = 0
    outputs: int = 0
    queries: int = 0
    errors: int = 0
    unroutable: int = 0
    """Outputs whose key Zenoh refused (an event of a vehicle whose name is not a valid key chunk)."""
    shed_samples: int = 0
    """Sensor samples shed because the queue was full (each reported in an ``overload`` event)."""
    shed_other: int = 0
    """Commands, liveliness changes and queries shed because the queue and its reserve were full."""
    resumed_vehicles: int = 0
    """Vehicles restored from the snapshot at start."""
    rejected_vehicles: int = 0
    """Vehicles of the snapshot that were damaged and started afresh (``snapshot_rejected``)."""
    seq_reservation_failures: int = 0
    """Batches whose estimate ``seq`` numbers could not be reserved on disk before they went out."""


@dataclass(frozen=True)
class DaemonOptions:
    """How one daemon runs besides its engine and listen endpoints (see the module docstring)."""

    connect: tuple[str, ...] = ()
    """Other routers (daemons of the same fleet) to link to."""
    vehicles: tuple[str, ...] = ("*",)
    """The partition: key-expression chunks of the vehicles this daemon serves."""
    security: SecuritySettings | None = None
    name: str | None = None
    """Unique per daemon of a fleet; by default derived from the prefix and the partition."""
    command_keys: tuple[str, ...] | None = None
    """Key expressions whose commands are taken (default ``<prefix>/V/command`` per chunk ``V``)."""
    batch_max: int = 64
    """Inputs taken per round: the ingest is quickest on batches of about 64 (512 is a third slower),
    and a batch's first estimate waits for the whole batch."""
    health_interval_s: float | None = 10.0
    snapshots: SnapshotStore | None = None
    snapshot_interval_s: float = 5.0
    lease_ms: int = LINK_LEASE_MS


class Daemon:
    """Serve ``engine`` on Zenoh: a router listening on ``listen`` (``tcp/127.0.0.1:PORT`` by default).

    ``rerun`` (a :class:`RerunLogger`) and ``recorder`` (a ``RecordingWriter``) are optional and
    stay owned by the caller, who closes them after :meth:`stop`. Use as a context manager or
    call :meth:`start` and :meth:`stop`; always stop it: while a Zenoh entity with a Python
    callback is declared, zenoh-python keeps a non-daemon thread alive and the interpreter waits
    for it at exit. ``idle_release_s``: vehicles with no input for that long are released, with
    their publishers. ``queue_size`` bounds the inbox.
    """

    def __init__(
        self,
        engine: Engine,
        listen: str | Sequence[str],
        prefix: str = "adaptnav",
        rerun: RerunLogger | None = None,
        recorder: RecordingWriter | None = None,
        queue_size: int = 10_000,
        idle_release_s: float | None = None,
        options: DaemonOptions | None = None,
    ) -> None:
        self.options = options = options or DaemonOptions()
        self.listen = (listen,) if isinstance(listen, str) else tuple(listen)
        self.chunks = vehicle_chunks(prefix, options.vehicles)
        self.name = options.name or daemon_name(prefix, self.chunks)
        self.zenoh_settings = router_settings(
            self.listen, options.connect, options.security, zenoh_id=daemon_zenoh_id(self.name),
            access_control=access_control(prefix, options.security, options.command_keys or ()),
            lease_ms=options.lease_ms)
        """The router's Zenoh configuration, as plain data (``zenoh.Config.from_json5`` of its JSON)."""
        self._zenoh_config = zenoh.Config.from_json5(json.dumps(self.zenoh_settings))
        self.ingest = Ingest(prefix=prefix, engine=engine, idle_release_s=idle_release_s)
        self.engine = engine
        self.prefix = prefix
        self.rerun = rerun
        self.recorder = recorder
        self.stats = DaemonStats()
        self.last_health: dict[str, Any] | None = None
        self._inbox: Inbox[object] = Inbox(queue_size)
        self._shed_lock = threading.Lock()
        self._shed_report: dict[str, int] = {}
        """Input key -> inputs shed since the last ``overload`` events (Zenoh threads add, the worker takes)."""
        self._shed_excuse: dict[str, list[int]] = {}
        """Sensor key -> ``seq`` of the samples shed, not yet handed to the ingest."""
        self._next_shed_report = 0.0
        self._health = HealthMonitor(time.time_ns())
        self._session: zenoh.Session | None = None
        self._declared: list[Any] = []
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._health_publisher: zenoh.Publisher | None = None
        self._worker: threading.Thread | None = None
        self._next_idle_check = 0.0
        self._next_health = 0.0
        self._next_snapshot = 0.0
        self._started_s = time.time()
        self._writer = None if options.snapshots is None else BackgroundWriter(options.snapshots)
        self._seqs = None if options.snapshots is None else SeqReservations(
            options.snapshots.directory, options.snapshots.path.name.removesuffix(".snapshot.json"))
        self._startup_events: list[Published] = []
        """Events of the start (vehicles of the snapshot that could not be resumed), published by the worker."""
        self.final_snapshot_error: str | None = None
        """Why the snapshot at :meth:`stop` could not be written, if it could not."""
        self.snapshot_pause_s = 0.0
        """How long the worker spent on the last snapshot (taking it and encoding it)."""

    def __enter__(self) -> Daemon:
        self.start()
        return self

    def __exit__(self, *_exc: object) -> None:
        self.stop()

    @property
    def queue_depth(self) -> int:
        return len(self._inbox)

    # lifecycle -----------------------------------------------------------------------------------

    def start(self) -> None:
        """Resume from the snapshot, open the router, start the worker, then declare everything."""
        if self._session is not None:
            raise RuntimeError("daemon already started")
        self._resume()
        self._session = session = open_session(self._zenoh_config)
        now = time.monotonic()
        if self.options.health_interval_s is not None:
            self._next_health = now + self.options.health_interval_s
        self._next_snapshot = now + self.options.snapshot_interval_s
        self._worker = threading.Thread(target=self._run_worker, name="adaptnav-worker", daemon=True)
        self._worker.start()
        prefix, liveliness = self.prefix, session.liveliness()
        commands = self.options.command_keys or tuple(f"{prefix}/{c}/command" for c in self.chunks)
        try:
            for chunk in self.chunks:
                self._declared.append(session.declare_subscriber(f"{prefix}/{chunk}/sensor/*", self._on_input))
                self._declared.append(liveliness.declare_subscriber(f"{prefix}/{chunk}/alive/*",
                                                                    self._on_liveliness, history=True))
                self._declared.append(session.declare_queryable(f"{prefix}/{chunk}/state", self._on_query))
            for key in commands:
                self._declared.append(session.declare_subscriber(key, self._on_input))
            health = service_key(prefix, self.name, "health")
            self._declared.append(session.declare_queryable(health, lambda q: self._on_query(q, health=True)))
            self._health_publisher = session.declare_publisher(
                health, encoding=zenoh.Encoding.APPLICATION_JSON, congestion_control=zenoh.CongestionControl.DROP)
            self._declared.append(liveliness.declare_token(service_key(prefix, self.name)))
        except BaseException:
            self.stop()
            raise
        log.info("daemon %s serving %s on %s", self.name, ", ".join(f"{prefix}/{c}" for c in self.chunks),
                 ", ".join(self.listen))

    def stop(self) -> None:
        """Stop taking input, let the worker finish what is queued, snapshot, flush, close Zenoh."""
        if self._session is None:
            return
        try:
            for entity in self._declared:
                entity.undeclare()
            self._declared = []
            self._inbox.put(_STOP)
            assert self._worker is not None
            self._worker.join()
            self._worker = None
            if self._writer is not None:
                self._writer.wait()
            self._snapshot(background=False)
            if self._seqs is not None:  # every output is out: the next daemon goes on right after them
                self._seqs.settle({name: v.seq for name, v in self.engine.vehicles.items()})
            if self.rerun is not None:
                self.rerun.flush()
        finally:
            self._publishers.clear()
            self._health_publisher = None
            self._session.close()  # also undeclares whatever is left
            self._session = None

    # callbacks (Zenoh threads): stamp and enqueue, nothing else -----------------------------------

    # (never waiting for room: a callback that waits longer than the link lease gets its link closed)

    def _on_input(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        rest = key[len(self.prefix) + 1:].split("/")
        is_sample = len(rest) == 3 and rest[1] == "sensor"
        item = _Input(key, sample.payload.to_bytes(), time.time_ns())
        if not self._inbox.offer(item, reserve=0 if is_sample else _CONTROL_RESERVE):
            self._shed(key, sample_seq(item.data) if is_sample else None, is_sample)

    def _on_liveliness(self, sample: zenoh.Sample) -> None:
        if not self._inbox.offer(_Liveliness(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT),
                                 reserve=_CONTROL_RESERVE):
            self._shed(None, None, False)

    def _on_query(self, query: zenoh.Query, health: bool = False) -> None:
        if not self._inbox.offer(_HealthQuery(query) if health else query, reserve=_CONTROL_RESERVE):
            self._shed(None, None, False)
            query.drop()  # the querier gets no reply now rather than a timeout

    def _shed(self, key: str | None, seq: int | None, is_sample: bool) -> None:
        """Count an input refused because the queue was full (any thread)."""
        with self._shed_lock:
            if is_sample:
                self.stats.shed_samples += 1
                if seq is not None and (key in self._shed_excuse or len(self._shed_excuse) < _MAX_SHED_KEYS):
                    self._shed_excuse.setdefault(key, []).append(seq)  # type: ignore[arg-type]
            else:
                self.stats.shed_other += 1
            if key is not None and (key in self._shed_report or len(self._shed_report) < _MAX_SHED_KEYS):
                self._shed_report[key] = self._shed_report.get(key, 0) + 1

    # worker --------------------------------------------------------------------------------------

    def _run_worker(self) -> None:
        if self._startup_events:
            self._guarded(self._publish, self._startup_events)
            self._startup_events = []
        while True:
            batch = self._inbox.take(self.options.batch_max, _IDLE_POLL_S)
            stop = False
            run: list[_Input] = []
            for item in batch:
                if type(item) is _Input:
                    run.append(item)
                    continue
                if run:
                    self._guarded(self._handle_inputs, run)
                    run = []
                if item is _STOP:
                    stop = True
                    break
                self._guarded(self._handle, item)
            if run:
                self._guarded(self._handle_inputs, run)
            if stop:
                return
            self._guarded(self._periodic)

    def _guarded(self, handler: Any, *args: Any) -> None:
        try:
            handler(*args)
        except Exception:
            self.stats.errors += 1
            log.exception("error in %s", getattr(handler, "__name__", handler))

    def _handle(self, item: object) -> None:
        if isinstance(item, _Liveliness):
            self._publish(self.ingest.liveliness(item.key, item.alive, time.time_ns()))
        elif isinstance(item, zenoh.Query):
            self._handle_query(item)
        elif isinstance(item, _HealthQuery):
            self._reply_health(item.query)
        else:
            raise TypeError(f"unexpected queue item {item!r}")

    def _handle_inputs(self, run: list[_Input]) -> None:
        self.stats.inputs += len(run)
        ingest = self.ingest
        if self._shed_excuse:
            with self._shed_lock:
                excused, self._shed_excuse = self._shed_excuse, {}
            for key, seqs in excused.items():
                ingest.shed(key, seqs)
        lost_before = ingest.stats.lost_samples
        samples: list[ParsedSample | None] | None = None if self.rerun is None else []
        results = ingest.receive_many(run, samples)
        if ingest.stats.lost_samples != lost_before:
            _log_seq_gaps(run, results)
        if self._seqs is not None:
            self._reserve_seqs(results)
        for item, published, parsed in zip(run, results, samples or [None] * len(run), strict=True):
            try:
                self._handle_result(item, published, parsed)
            except Exception:  # one input's trouble (a recorder, a dashboard): the others still go out
                self.stats.errors += 1
                log.exception("error handling the outputs of an input on %s", item.key)

    def _handle_result(self, item: _Input, published: list[Published], parsed: ParsedSample | None) -> None:
        """Publish, log and record the outputs of one input (``parsed``: the input as the ingest parsed
        it, given when there is a Rerun logger to draw it)."""
        if parsed is not None and any(type(p.output) is Estimate for p in published):
            assert self.rerun is not None
            self.rerun.log_sample(*parsed)
        self._publish(published)
        if self.recorder is not None:
            t = published[0].output.t if published else None
            self.recorder.write(item.key, item.data, item.receive_ns, _mcap_time_ns(t, item.receive_ns))
        self._health.processed(item.receive_ns, time.time_ns(), len(published))

    def _reserve_seqs(self, results: list[list[Published]]) -> None:
        """Before any of these estimates goes out: their ``seq`` numbers are reserved on disk, so that a
        daemon killed now resumes above them."""
        highest: dict[str, int] = {}
        for published in results:
            for p in published:
                if type(p.output) is Estimate:
                    e = p.output
                    if e.seq > highest.get(e.vehicle, -1):
                        highest[e.vehicle] = e.seq
        assert self._seqs is not None
        if highest and not self._seqs.cover(highest):
            self.stats.seq_reservation_failures += 1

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
                    state = json.dumps({**self.engine.state(vehicle), "daemon": self.name}, allow_nan=False)
                    query.reply(key, state, encoding=zenoh.Encoding.APPLICATION_JSON)
        finally:
            query.drop()

    def _reply_health(self, query: zenoh.Query) -> None:
        self.stats.queries += 1
        try:
            # the rates and latency of the last full window, the counts as they are now
            record = {**(self.last_health or self._health_record(peek=True)), **self.counters()}
            query.reply(service_key(self.prefix, self.name, "health"), json.dumps(record),
                        encoding=zenoh.Encoding.APPLICATION_JSON)
        finally:
            query.drop()

    def _publish(self, published: list[Published]) -> None:
        publishers = self._publishers
        for p in published:
            try:
                publisher = publishers.get(p.key)
                if publisher is None and p.output.vehicle in self.engine.vehicles:
                    publisher = self._publisher(p.key)
                if publisher is not None:
                    publisher.put(p.payload)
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

    # periodic duties (worker) ----------------------------------------------------------------------

    def _periodic(self) -> None:
        now = time.monotonic()
        if self.rerun is not None:
            self.rerun.maybe_send()
        if self.recorder is not None:
            self.recorder.tick()
        self._release_idle(now)
        if self._shed_report and now >= self._next_shed_report:
            self._next_shed_report = now + _SHED_REPORT_S
            self._report_shed()
        if self.options.health_interval_s is not None and now >= self._next_health:
            self._next_health = now + self.options.health_interval_s
            self._publish_health()
        if now >= self._next_snapshot:
            self._next_snapshot = now + self.options.snapshot_interval_s
            self._snapshot()

    def _report_shed(self) -> None:
        """One ``overload`` alarm per input key with inputs shed since the last report."""
        with self._shed_lock:
            report, self._shed_report = self._shed_report, {}
        capacity = self._inbox.capacity
        total = 0
        for key, count in report.items():
            total += count
            what = "sample(s)" if "/sensor/" in key else "command(s)"
            self._publish(self.ingest.overload(key, count, f"{count} {what} shed: the daemon's input queue was full "
                                                           f"({capacity}), it cannot keep up with the input"))
        log.warning("overloaded: %d inputs shed on %d keys in the last %.0f s (queue capacity %d)", total,
                    len(report), _SHED_REPORT_S, capacity)

    def _release_idle(self, now: float) -> None:
        """Release idle vehicles and undeclare their publishers (checked about once a second)."""
        if now < self._next_idle_check:
            return
        self._next_idle_check = now + 1.0
        for _prefix, vehicle in self.ingest.release_idle(time.time_ns()):
            if self._seqs is not None:
                self._seqs.forget({vehicle})
            for kind in ("estimate", "params", "event"):
                publisher = self._publishers.pop(topic(self.prefix, vehicle, kind), None)
                if publisher is not None:
                    publisher.undeclare()

    def counters(self) -> dict[str, Any]:
        """The running counts a health record carries (bounded: keyed by reason code)."""
        inbox, engine, store = self._inbox.stats, self.engine.counters, self.options.snapshots
        return {
            "daemon": self.name,
            "uptime_s": round(time.time() - self._started_s, 1),
            "vehicles": len(self.engine.vehicles),
            "inputs": self.stats.inputs,
            "outputs": self.stats.outputs,
            "accepted": engine.accepted,
            "rejected": engine.rejected,
            "rejected_by_code": {str(code): n for code, n in sorted(engine.by_code.items())},
            "lost_samples": self.ingest.stats.lost_samples,
            "errors": self.stats.errors,
            "unroutable": self.stats.unroutable,
            "queue_depth": len(self._inbox),
            "queue_max": inbox.max_depth,
            "queue_capacity": self._inbox.capacity,
            "shed": self.stats.shed_samples + self.stats.shed_other,
            "shed_samples": self.stats.shed_samples,
            "snapshots": 0 if store is None else store.writes,
            "snapshot_failures": 0 if store is None else store.failures,
            "snapshot_error": None if store is None else store.last_error,
            "resumed_vehicles": self.stats.resumed_vehicles,
            "rejected_vehicles": self.stats.rejected_vehicles,
            "seq_reservation_failures": self.stats.seq_reservation_failures,
            "snapshot_pause_ms": round(1e3 * self.snapshot_pause_s, 1),
            "snapshot_age_s": None if store is None or store.last_write_s is None
            else round(time.time() - store.last_write_s, 1),
        }

    def _health_record(self, peek: bool = False) -> dict[str, Any]:
        if peek:
            return {"window_s": 0.0, "input_rate": 0.0, "output_rate": 0.0, "latency_ms": None, **self.counters()}
        return self._health.summary(time.time_ns(), self.counters())

    def _publish_health(self) -> None:
        record = self.last_health = self._health_record()
        log.info(health_line(record), extra={"health": record})
        if self._health_publisher is not None:
            self._health_publisher.put(json.dumps(record))

    # snapshots -------------------------------------------------------------------------------------

    def _identity(self) -> dict[str, Any]:
        return {"name": self.name, "prefix": self.prefix, "vehicles": list(self.chunks),
                "config_digest": config_digest(self.engine.config.model_dump_json())}

    def _snapshot(self, background: bool = True) -> None:
        """Take the engine's snapshot and encode it here (the worker owns the engine), write it on the
        background writer's thread (or here, at stop)."""
        store = self.options.snapshots
        if store is None or self._writer is None:
            return
        started = time.perf_counter()
        envelope = {"format": FORMAT, "version": VERSION, **self._identity(), "written_unix": time.time(),
                    "stats": asdict(self.stats), "engine": self.engine.snapshot(history=False)}
        data = encode(envelope)
        self.snapshot_pause_s = time.perf_counter() - started
        if background:
            self._writer.submit(data)  # counted by the store when (and if) it is written
        elif not store.write(data):
            self.final_snapshot_error = store.last_error or "not written"

    def _resume(self) -> None:
        """Restore the engine from this daemon's snapshot, if there is one that fits; vehicles whose data
        is damaged start afresh (logged, an event each), the others resume. Estimate ``seq`` numbers go
        on above every one that may have been published (the reservations)."""
        store = self.options.snapshots
        envelope = None if store is None else store.load()
        if envelope is not None:
            assert store is not None
            self._restore(store, envelope)
        if self._seqs is not None:
            reserved = self._seqs.load()
            for name, n in reserved.items():
                v = self.engine.vehicles.get(name)
                if v is not None:
                    v.seq = max(v.seq, n)
                else:
                    self.engine.seq_floor[name] = max(self.engine.seq_floor.get(name, 0), n)

    def _restore(self, store: SnapshotStore, envelope: dict[str, Any]) -> None:
        identity = self._identity()
        mismatch = [k for k, v in identity.items() if envelope.get(k) != v]
        if mismatch:
            store.reject(f"taken with another {', '.join(mismatch)}")
            return
        try:  # (a snapshot that fails as a whole leaves the engine as it was)
            dropped = self.engine.restore(envelope["engine"])
        except Exception as exc:  # whatever a damaged file holds (RecursionError too)
            store.reject(f"does not restore ({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})")
            return
        if dropped:
            store.set_aside()
        for vehicle, reason in dropped.items():
            log.warning("snapshot %s: vehicle %s not resumed (snapshot_rejected): %s; it starts from its priors",
                        store.path, vehicle, reason)
            event = Event(vehicle, _last_t(envelope, vehicle), EventType.STRUCTURE, None,
                          f"its snapshot was not usable ({reason}): it starts from its priors", Code.SNAPSHOT_REJECTED)
            self._startup_events += self.ingest.encode_for(self.prefix, vehicle, [event])
        self.stats.rejected_vehicles = len(dropped)
        now_ns = time.time_ns()
        for vehicle in self.engine.vehicles:  # idle release counts from the restart
            self.ingest.touch(self.prefix, vehicle, now_ns)
        self.stats.resumed_vehicles = len(self.engine.vehicles)
        written = envelope.get("written_unix")
        age = time.time() - written if type(written) is float and math.isfinite(written) else math.nan
        log.info("resumed %d vehicles from %s, written %.1f s ago%s", len(self.engine.vehicles), store.path, age,
                 f"; {len(dropped)} damaged, started afresh" if dropped else "")
