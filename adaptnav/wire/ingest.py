"""The one ingest: key expression + bytes + receive time in; engine calls and encoded outputs out.

Offline replay and the daemon both call :class:`Ingest`, so the same bytes give the same outputs and
events on both paths. For every input message it

* routes the key expression: ``<prefix>/<vehicle>/sensor/<sensor>`` and ``<prefix>/<vehicle>/command``
  are inputs, anything else is ignored (and counted); a sensor or command topic whose vehicle or
  sensor name breaks the name rule is malformed, an ``input_rejected`` event on that vehicle's
  event key;
* parses the payload strictly (:mod:`adaptnav.wire.parse`), turning a malformed one into an
  ``input_rejected`` event with its code;
* feeds the engine, with the receive time;
* encodes every output for its key expression ``<prefix>/<vehicle>/estimate|params|event``.

With ``prefix=None`` (replay) every prefix is accepted, each with an engine of its own, so that a
vehicle of one prefix is never fed by another's messages. Idle vehicles can be released
(:meth:`Ingest.release_idle`). No input grows the ingest without bound: the routes it remembers and
the prefixes it serves are bounded.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import NamedTuple

from adaptnav.config import EngineConfig
from adaptnav.engine import Engine
from adaptnav.types import (
    NAME_PATTERN,
    Code,
    Command,
    Estimate,
    Event,
    EventType,
    Output,
    ParamReport,
    SensorSample,
    is_name,
)
from adaptnav.wire.encode import encode_estimate, encode_output
from adaptnav.wire.keys import parse_topic, split_input_topic, topic, valid_prefix
from adaptnav.wire.ledger import ShedLedger
from adaptnav.wire.parse import Rejection, parse_command, parse_sample

log = logging.getLogger(__name__)

MAX_ROUTES = 4096
"""Key expressions whose route is remembered (more are routed afresh each time)."""
MAX_PREFIXES = 64
"""Prefixes served at once when any prefix is accepted."""
NS = 1_000_000_000


class Published(NamedTuple):
    """One output, encoded, with the key expression it goes to."""

    key: str
    payload: bytes
    output: Output


@dataclass
class IngestStats:
    """What the ingest read and produced."""

    messages: int = 0
    samples: int = 0
    """Sensor messages, well-formed or not."""
    commands: int = 0
    liveliness: int = 0
    ignored: int = 0
    """Messages on keys that are not inputs (truth, estimates, foreign keys)."""
    rejected: int = 0
    """``input_rejected`` events produced."""
    estimates: int = 0
    params: int = 0
    events: int = 0
    """All events, ``input_rejected`` included."""
    unpublishable: int = 0
    """Outputs that could not be encoded (never expected: a bug upstream), logged and dropped."""
    errors: int = 0
    """Messages whose handling raised (never expected: a bug), each an ``internal_error`` alarm."""
    lost_samples: int = 0
    """Samples missing between accepted ones of a sensor, by its ``seq`` numbers: the sum of the ``lost``
    of the ``seq_gap`` alarms (the samples the daemon shed itself are not counted)."""
    released: int = 0
    """Idle vehicles released."""


class ParsedSample(NamedTuple):
    """A well-formed sensor sample as the ingest parsed it, with the vehicle and sensor of its key."""

    vehicle: str
    sensor: str
    sample: SensorSample


class _Route(NamedTuple):
    """Where one input key goes."""

    prefix: str
    vehicle: str
    sensor: str | None
    is_sensor: bool
    bad_name: str | None
    """Why the topic's names are unusable, if they are."""
    outputs: dict[type, str]
    """Output key per output type."""


_OUTPUT_KINDS = {Estimate: "estimate", ParamReport: "params", Event: "event"}


def _output_keys(prefix: str, vehicle: str) -> dict[type, str]:
    """The output key of each output type; a badly named vehicle has only its event key (raw)."""
    try:
        return {cls: topic(prefix, vehicle, kind) for cls, kind in _OUTPUT_KINDS.items()}
    except ValueError:
        return {Event: f"{prefix}/{vehicle}/event"}


def _shown(name: str | None) -> str:
    text = repr(name)
    return text if len(text) <= 70 else text[:67] + "..."


def _failure(exc: BaseException, where: str) -> str:
    """An unexpected error as one line, logged (the traceback at debug level)."""
    text = f"{type(exc).__name__}: {exc}".splitlines()[0] if str(exc) else type(exc).__name__
    text = text if len(text) <= 200 else text[:197] + "..."
    log.error("input for %s: %s", _shown(where), text, exc_info=log.isEnabledFor(logging.DEBUG))
    return text


def _route(key: str, prefix: str | None) -> _Route | None:
    """The route of an input key, or None if it is not an input (of ``prefix``, when given)."""
    parts = split_input_topic(key)
    if parts is None or not valid_prefix(parts.prefix) or (prefix is not None and parts.prefix != prefix):
        return None
    is_sensor = parts.kind == "sensor"
    bad = None
    if not is_name(parts.vehicle):
        bad = f"vehicle name {_shown(parts.vehicle)} does not match {NAME_PATTERN}"
    elif is_sensor and not is_name(parts.sensor):
        bad = f"sensor name {_shown(parts.sensor)} does not match {NAME_PATTERN}"
    return _Route(parts.prefix, parts.vehicle, parts.sensor if bad is None else None, is_sensor, bad,
                  _output_keys(parts.prefix, parts.vehicle))


class Ingest:
    """Routes, parses and feeds input messages; encodes the outputs (see the module docstring)."""

    def __init__(self, config: EngineConfig | None = None, prefix: str | None = None,
                 max_payload: int | None = None, idle_release_s: float | None = None,
                 engine: Engine | None = None) -> None:
        if prefix is not None:
            topic(prefix, "v", "event")  # ValueError on a bad prefix
        self.config = config or (engine.config if engine is not None else EngineConfig())
        self.prefix = prefix
        self.max_payload = self.config.limits.max_payload if max_payload is None else max_payload
        """Bytes of one payload (default: the configuration's ``limits.max_payload``)."""
        self.idle_release_ns = None if idle_release_s is None else int(idle_release_s * NS)
        self.stats = IngestStats()
        self._engines: dict[str, Engine] = {}
        if engine is not None:
            if prefix is None:
                raise ValueError("an engine given to the ingest serves one prefix")
            self._engines[prefix] = engine
        self._routes: dict[str, _Route | None] = {}
        self._last_seen: dict[tuple[str, str], int] = {}
        """(prefix, vehicle) -> receive time (ns) of its last accepted input."""
        self._seq: dict[tuple[str, str, str], int] = {}
        """(prefix, vehicle, sensor) -> ``seq`` of the sensor's last accepted sample."""
        self._shed = ShedLedger()
        """(prefix, vehicle, sensor) -> ``seq`` of the samples the daemon shed, until their gap is seen."""

    # -- engines -------------------------------------------------------------------------------------
    def engine(self, prefix: str | None = None) -> Engine | None:
        """The engine of ``prefix`` (the ingest's own prefix by default), if it has one yet."""
        return self._engines.get(prefix if prefix is not None else (self.prefix or "adaptnav"))

    @property
    def engines(self) -> dict[str, Engine]:
        return self._engines

    def _engine_for(self, prefix: str) -> Engine | None:
        engine = self._engines.get(prefix)
        if engine is None:
            if len(self._engines) >= MAX_PREFIXES:
                return None
            engine = self._engines[prefix] = Engine(self.config)
        return engine

    def _route_of(self, key: str) -> _Route | None:
        routes = self._routes
        route = routes.get(key, routes)  # the dict itself: not seen yet
        if route is routes:
            route = _route(key, self.prefix)
            if len(routes) >= MAX_ROUTES:
                routes.clear()
            routes[key] = route
        return route  # type: ignore[return-value]

    # -- input ---------------------------------------------------------------------------------------
    def receive(self, key: str, data: bytes, receive_ns: int) -> list[Published]:
        """One input message: its outputs, encoded, in the engine's order."""
        return self.receive_many([(key, data, receive_ns)])[0]

    def receive_many(self, messages: Iterable[tuple[str, bytes, int]],
                     samples: list[ParsedSample | None] | None = None) -> list[list[Published]]:
        """Several input messages at once, in order: all parsed, then all fed, then all encoded (each
        phase runs with its code and data warm in the caches). One list of outputs per message.

        ``samples``, when given, gets one entry per message: the sample as parsed, with its vehicle and
        sensor, when the message is a well-formed sensor sample on a well-named key, else None (so that a
        caller need not parse a payload or its key again)."""
        stats = self.stats
        parsed = []
        for key, data, receive_ns in messages:
            stats.messages += 1
            route = self._route_of(key)
            if route is None:
                stats.ignored += 1
                parsed.append(None)
                if samples is not None:
                    samples.append(None)
                continue
            try:
                if route.is_sensor:
                    stats.samples += 1
                    item = parse_sample(data, self.max_payload)
                else:
                    stats.commands += 1
                    item = parse_command(data, self.max_payload)
            except Exception as exc:  # never expected: a bug in the parser; this message only
                item = Rejection(Code.INTERNAL_ERROR, f"the parser failed ({_failure(exc, key)})")
            parsed.append((route, receive_ns, item))
            if samples is not None:
                samples.append(ParsedSample(route.vehicle, route.sensor, item)  # type: ignore[arg-type]
                               if type(item) is SensorSample and route.bad_name is None else None)
        fed = []
        for entry in parsed:
            if entry is None:
                fed.append(None)
                continue
            try:
                fed.append((entry[0], self._feed(*entry)))
            except Exception as exc:  # one message's failure: the others of the batch go on
                fed.append((entry[0], self._failed(entry[0], entry[2], exc)))
        return [[] if item is None else self._encode(*item) for item in fed]

    def _failed(self, route: _Route, item: SensorSample | Command | Rejection, exc: Exception) -> list[Output]:
        """An ``alarm`` (code ``internal_error``) for a message whose handling raised."""
        stats = self.stats
        stats.errors += 1
        engine = self._engines.get(route.prefix)
        t = item.t if isinstance(item.t, float) and math.isfinite(item.t) else (
            engine._last_time(route.vehicle) if engine is not None else 0.0)
        return [Event(route.vehicle, t, EventType.ALARM, route.sensor,
                      f"handling this input failed ({_failure(exc, route.vehicle)})", Code.INTERNAL_ERROR)]

    def _feed(self, route: _Route, receive_ns: int, item: SensorSample | Command | Rejection) -> list[Output]:
        """What the engine makes of one routed input."""
        engine = self._engine_for(route.prefix)
        vehicle = route.vehicle
        if engine is None:
            return [Event(vehicle, item.t or 0.0, EventType.INPUT_REJECTED, None,
                          f"prefix {route.prefix!r}: already {MAX_PREFIXES} prefixes, the limit", Code.VEHICLE_LIMIT)]
        if route.bad_name is not None:
            return engine.reject(vehicle, None, item.t, Code.BAD_NAME, route.bad_name)
        if type(item) is Rejection:
            what = "" if route.is_sensor else "command: "
            return engine.reject(vehicle, route.sensor if route.is_sensor else None, item.t, item.code,
                                 what + item.reason)
        if route.is_sensor:
            outputs = engine.feed(vehicle, route.sensor, item, receive_ns / NS)  # type: ignore[arg-type]
            if item.seq is not None and Estimate in map(type, outputs):  # type: ignore[union-attr]
                gap = self._seq_gap(route, item)  # type: ignore[arg-type]
                if gap is not None:
                    outputs.append(gap)
        else:
            outputs = engine.command(vehicle, item)  # type: ignore[arg-type]
        if vehicle in engine.vehicles:
            self._last_seen[route.prefix, vehicle] = receive_ns
        return outputs

    def _seq_gap(self, route: _Route, sample: SensorSample) -> Event | None:
        """An ``alarm`` when an accepted sample's ``seq`` skips numbers: samples were lost on the way
        (those the daemon shed itself, :meth:`shed`, are not: they have an ``overload`` event). This is
        the one place that tells a gap, counted in ``stats.lost_samples``; a ``seq`` that goes back (a
        publisher restarted) starts the count again."""
        key = (route.prefix, route.vehicle, route.sensor or "")
        seq: int = sample.seq  # type: ignore[assignment]
        last = self._seq.get(key)
        self._seq[key] = seq
        shed = self._shed.explained(key, last, seq) if self._shed else 0
        if last is None or not seq > last + 1:
            return None
        lost = seq - last - 1 - shed
        if not lost > 0:
            return None
        self.stats.lost_samples += lost
        return Event(route.vehicle, sample.t, EventType.ALARM, route.sensor,
                     f"{lost} sample(s) lost before this one (seq {last} -> {seq})", Code.SEQ_GAP,
                     {"lost": lost, "after_seq": last, "before_seq": seq, **({"shed": shed} if shed else {})})

    def shed(self, key: str, seqs: Iterable[int]) -> None:
        """Samples on sensor ``key`` with these ``seq`` numbers never reached the ingest: the daemon shed
        them (its queue was full). The ``seq`` gap they leave is theirs, not a loss in transport."""
        route = self._route_of(key)
        if route is None or not route.is_sensor or route.sensor is None:
            return
        self._shed.add((route.prefix, route.vehicle, route.sensor), seqs)

    def encode_for(self, prefix: str, vehicle: str, outputs: list[Output]) -> list[Published]:
        """Outputs of ``vehicle`` made outside the ingest (the daemon's own events), encoded for its keys."""
        return self._encode(_Route(prefix, vehicle, None, False, None, _output_keys(prefix, vehicle)), outputs)

    def overload(self, key: str, count: int, detail: str) -> list[Published]:
        """The ``alarm`` (code ``overload``) of ``count`` inputs on ``key`` that the daemon shed, encoded for
        the vehicle's event key (nothing for a key that is not an input)."""
        route = self._route_of(key)
        if route is None:
            return []
        engine = self._engines.get(route.prefix)
        t = engine._last_time(route.vehicle) if engine is not None else 0.0
        event = Event(route.vehicle, t, EventType.ALARM, route.sensor, detail, Code.OVERLOAD, {"shed": count})
        return self._encode(route, [event])

    def liveliness(self, key: str, alive: bool, receive_ns: int) -> list[Published]:
        """A sensor's liveliness token ``<prefix>/<vehicle>/alive/<sensor>`` appeared or went."""
        self.stats.liveliness += 1
        parts = parse_topic(key)
        if parts is None or parts.kind != "alive" or (self.prefix is not None and parts.prefix != self.prefix):
            self.stats.ignored += 1
            return []
        engine = self._engine_for(parts.prefix)
        if engine is None:
            return []
        outputs = engine.sensor_alive(parts.vehicle, parts.sensor, alive)  # type: ignore[arg-type]
        route = _Route(parts.prefix, parts.vehicle, parts.sensor, True, None,
                       _output_keys(parts.prefix, parts.vehicle))
        return self._encode(route, outputs)

    def _encode(self, route: _Route, outputs: list[Output]) -> list[Published]:
        stats = self.stats
        published = []
        for output in outputs:
            cls = type(output)
            try:
                if cls is Estimate:
                    payload = encode_estimate(output)  # type: ignore[arg-type]
                    stats.estimates += 1
                else:
                    payload = encode_output(output)[1]
                    if cls is ParamReport:
                        stats.params += 1
                    else:
                        stats.events += 1
                        stats.rejected += output.type == EventType.INPUT_REJECTED  # type: ignore[union-attr]
            except Exception:  # NaN or a negative variance (ValueError), or a bug: never put on the wire
                stats.unpublishable += 1
                log.exception("output not published: %r", output)
                continue
            keys = route.outputs if output.vehicle == route.vehicle else _output_keys(route.prefix, output.vehicle)
            published.append(Published(keys[cls], payload, output))
        return published

    # -- idle vehicles -------------------------------------------------------------------------------
    def touch(self, prefix: str, vehicle: str, receive_ns: int) -> None:
        """Count ``vehicle`` as seen at ``receive_ns`` (e.g. one restored from a snapshot)."""
        self._last_seen[prefix, vehicle] = receive_ns

    def release_idle(self, now_ns: int) -> list[tuple[str, str]]:
        """Release the vehicles with no accepted input for ``idle_release_s``; returns them."""
        if self.idle_release_ns is None:
            return []
        horizon = now_ns - self.idle_release_ns
        idle = [key for key, seen in self._last_seen.items() if seen < horizon]
        for prefix, vehicle in idle:
            del self._last_seen[prefix, vehicle]
            for key in [k for k in self._seq if k[:2] == (prefix, vehicle)]:
                del self._seq[key]
            engine = self._engines.get(prefix)
            if engine is not None and engine.release(vehicle):
                self.stats.released += 1
        return idle
