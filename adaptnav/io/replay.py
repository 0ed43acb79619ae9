"""Offline replay: run the estimator over a wire-v1 recording (wire-v1 "Offline replay contract").

``adaptnav replay IN.mcap --output OUT.mcap [--config CONFIG.toml]`` reads every vehicle's sensor
and command channels, whatever their prefix, feeds the :class:`~adaptnav.engine.Engine` in
``log_time`` order and writes the ``estimate``, ``params`` and ``event`` channels of every vehicle
under the same prefix. Outputs caused by an input message carry that message's ``log_time`` as
both ``log_time`` and ``publish_time``; no wall clock or random id enters the file, so two replays
of one input are byte-identical. A malformed message becomes an ``input_rejected`` event and the
run goes on; only an input that cannot be read at all stops it.

The stages are separate so that they can be timed one by one: :func:`read_recording` (file to
messages), :func:`replay_messages` (messages through the engine to encoded outputs) and
:class:`RecordingWriter` (outputs to file).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

from adaptnav.config import EngineConfig
from adaptnav.engine import Engine
from adaptnav.io.mcap_io import (
    RecordedMessage,
    RecordingError,
    RecordingWriter,
    read_recording,
    recording_axes,
    recording_message_count,
)
from adaptnav.io.messages import (
    NAME_PATTERN,
    Rejection,
    encode_estimate,
    encode_output,
    parse_command,
    parse_sample,
    parse_topic,
    topic,
)
from adaptnav.io.progress import track
from adaptnav.types import Command, Estimate, Event, Output, ParamReport, SensorSample


@dataclass
class ReplayStats:
    """What one replay read and wrote."""

    messages: int = 0
    """Input messages read (all topics)."""
    samples: int = 0
    """Sensor messages, well-formed or not."""
    commands: int = 0
    """Command messages, well-formed or not."""
    ignored: int = 0
    """Messages on topics replay does not read (truth, estimates, foreign topics)."""
    rejected: int = 0
    """``input_rejected`` events written."""
    estimates: int = 0
    params: int = 0
    events: int = 0
    """All events written, ``input_rejected`` included."""
    wall_s: float = 0.0
    input_error: str | None = None
    """Why the input ended early (truncated or damaged), if it did."""


@dataclass(frozen=True, slots=True)
class _Route:
    """Where one input topic goes: its vehicle and sensor, or why its samples cannot be used."""

    prefix: str
    vehicle: str
    sensor: str | None
    """The sensor of a sensor topic; None for a command topic or a badly named sensor."""
    is_sensor: bool
    bad_name: str | None
    """Why the sensor topic's name is unusable, if it is."""
    topics: dict[type, str]
    """Output topic per output type for the route's vehicle."""


def _route(key: str) -> _Route | None:
    """The route of an input topic, or None if replay ignores it."""
    parts = parse_topic(key)
    if parts is not None:
        if parts.kind not in ("sensor", "command"):
            return None
        prefix, vehicle, sensor, is_sensor, bad_name = (parts.prefix, parts.vehicle, parts.sensor,
                                                        parts.kind == "sensor", None)
    else:
        # A sensor topic of a valid vehicle but with an invalid sensor name: reject its samples.
        segments = key.split("/")
        if len(segments) < 4 or segments[-2] != "sensor":
            return None
        prefix, vehicle, sensor, is_sensor = "/".join(segments[:-3]), segments[-3], None, True
        if parse_topic(f"{prefix}/{vehicle}/event") is None:
            return None
        bad_name = f"sensor name {segments[-1]!r} does not match {NAME_PATTERN}"
    return _Route(prefix, vehicle, sensor, is_sensor, bad_name, _output_topics(prefix, vehicle))


_OUTPUT_KINDS = {Estimate: "estimate", ParamReport: "params", Event: "event"}


def _output_topics(prefix: str, vehicle: str) -> dict[type, str]:
    """The output topic of each output type of ``vehicle`` under ``prefix``."""
    return {cls: topic(prefix, vehicle, kind) for cls, kind in _OUTPUT_KINDS.items()}


_UNSEEN = object()  # a topic not routed yet

BATCH = 256
"""Input messages taken per round: all parsed, then all fed to the engine, then all outputs encoded.

Each phase runs with its code and data warm in the processor's caches, which saves about 2 us
per sample against one message at a time (the engine's numerical work in between evicts them).
"""

_Input = tuple[_Route, int, SensorSample | Command | Rejection]
"""A routed input: its route, its log time and its payload parsed (or why it cannot be)."""


def _read_batch(messages: Iterator[RecordedMessage], routes: dict[str, _Route | None],
                stats: ReplayStats) -> tuple[list[_Input], Exception | None]:
    """Up to :data:`BATCH` inputs from ``messages``, fewer when they run out.

    If reading raises, the inputs before the failure come back with the error, to be replayed
    before it is raised.
    """
    batch: list[_Input] = []
    n_messages = samples = commands = ignored = 0
    try:
        for key, log_time, _publish_time, data in messages:
            n_messages += 1
            route = routes.get(key, _UNSEEN)
            if route is _UNSEEN:
                route = routes[key] = _route(key)
            if route is None:
                ignored += 1
            elif route.is_sensor:
                samples += 1
                batch.append((route, log_time, parse_sample(data)))
            else:
                commands += 1
                batch.append((route, log_time, parse_command(data)))
            if len(batch) == BATCH:
                break
    except Exception as error:
        return batch, error
    finally:
        stats.messages += n_messages
        stats.samples += samples
        stats.commands += commands
        stats.ignored += ignored
    return batch, None


def _engine_outputs(engine: Engine, route: _Route, item: SensorSample | Command | Rejection) -> list[Output]:
    """What the engine makes of one routed input."""
    vehicle = route.vehicle
    if route.bad_name is not None:
        return engine.reject(vehicle, None, item.t, route.bad_name)
    if route.is_sensor:
        if type(item) is Rejection:
            return engine.reject(vehicle, route.sensor, item.t, item.reason)
        return engine.feed(vehicle, route.sensor, item)
    if type(item) is Rejection:
        return engine.reject(vehicle, None, item.t, f"command: {item.reason}")
    return engine.command(vehicle, item)


def replay_messages(messages: Iterable[RecordedMessage], engine: Engine,
                    stats: ReplayStats | None = None) -> Iterator[tuple[str, int, bytes]]:
    """Feed recorded messages to ``engine``; yield ``(topic, log_time_ns, payload)`` of every output.

    Outputs keep the engine's order and take the ``log_time`` of the input that caused them. The
    messages are taken :data:`BATCH` at a time; if they raise, the outputs of those read before
    come first. ``stats`` counts the messages as they are read and the outputs as they are yielded.
    """
    stats = stats if stats is not None else ReplayStats()
    routes: dict[str, _Route | None] = {}
    messages = iter(messages)
    while True:
        batch, error = _read_batch(messages, routes, stats)
        results = [(route, log_time, _engine_outputs(engine, route, item)) for route, log_time, item in batch]
        for route, log_time, outputs in results:
            for output in outputs:
                cls = type(output)
                if cls is Estimate:
                    stats.estimates += 1
                    payload = encode_estimate(output)
                else:
                    payload = encode_output(output)[1]
                    if cls is ParamReport:
                        stats.params += 1
                    else:
                        stats.events += 1
                        stats.rejected += output.type == "input_rejected"
                topics = (route.topics if output.vehicle == route.vehicle
                          else _output_topics(route.prefix, output.vehicle))
                yield topics[cls], log_time, payload
        if error is not None:
            raise error
        if len(batch) < BATCH:
            return


def replay(input_path: str | os.PathLike[str], output_path: str | os.PathLike[str],
           config: EngineConfig | None = None, progress: bool = False) -> ReplayStats:
    """Replay ``input_path`` into ``output_path`` (written completely or not at all).

    Raises :class:`RecordingError` if the input cannot be read at all. If it is cut short after
    some messages, the output holds everything up to there and ``input_error`` says why.
    The output's axis names are the input's, overridden by those the configuration declares.
    ``progress`` draws a progress line on stderr.
    """
    started = time.perf_counter()
    messages: Iterable[RecordedMessage] = read_recording(input_path)
    if progress:
        messages = track(messages, recording_message_count(input_path), sys.stderr)
    engine = Engine(config)
    axes = recording_axes(input_path) | {
        vehicle: list(v.axes) for vehicle, v in engine.config.vehicles.items() if v.axes}
    stats = ReplayStats()
    output = Path(output_path)
    partial = output.with_name(output.name + ".partial")
    try:
        with RecordingWriter(partial, axes=axes) as writer:
            try:
                write = writer.write
                for out_topic, log_time, payload in replay_messages(messages, engine, stats):
                    write(out_topic, payload, log_time, log_time)
            except RecordingError as e:
                if stats.messages == 0:
                    raise
                stats.input_error = str(e)
        os.replace(partial, output)
    except BaseException:
        partial.unlink(missing_ok=True)
        raise
    stats.wall_s = time.perf_counter() - started
    return stats


def _summary(stats: ReplayStats) -> str:
    rate = f", {stats.samples / stats.wall_s:,.0f} samples/s" if stats.wall_s > 0 else ""
    return (f"replayed {stats.messages} messages ({stats.samples} samples, {stats.commands} commands, "
            f"{stats.ignored} ignored): {stats.estimates} estimates, {stats.params} params, "
            f"{stats.events} events ({stats.rejected} input_rejected) in {stats.wall_s:.2f} s{rate}")


def run_replay(args: argparse.Namespace) -> int:
    """``adaptnav replay``: returns 0, or 1 with a one-line reason on stderr if it cannot run."""
    try:
        config = EngineConfig.from_toml(args.config) if args.config else None
    except ValueError as e:
        print(f"adaptnav replay: {e}", file=sys.stderr)
        return 1
    try:
        stats = replay(args.input, args.output, config,
                       progress=not args.no_progress and sys.stderr.isatty())
    except RecordingError as e:
        print(f"adaptnav replay: {e}", file=sys.stderr)
        return 1
    except OSError as e:
        print(f"adaptnav replay: cannot write {args.output}: {e.strerror or e}", file=sys.stderr)
        return 1
    if stats.input_error is not None:
        print(f"adaptnav replay: warning: {stats.input_error}", file=sys.stderr)
    print(_summary(stats), file=sys.stderr)
    return 0
