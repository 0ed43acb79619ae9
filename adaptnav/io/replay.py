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
    TopicParts,
    encode_output,
    parse_command,
    parse_sample,
    parse_topic,
    topic,
)
from adaptnav.io.progress import track
from adaptnav.types import Output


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
    """Where one input topic goes: its vehicle and sensor, or why it cannot be used."""

    parts: TopicParts
    bad_name: str | None = None


def _route(key: str) -> _Route | None:
    """The route of an input topic, or None if replay ignores it."""
    parts = parse_topic(key)
    if parts is not None:
        return _Route(parts) if parts.kind in ("sensor", "command") else None
    # A sensor topic of a valid vehicle but with an invalid sensor name: reject its samples.
    segments = key.split("/")
    if len(segments) >= 4 and segments[-2] == "sensor":
        prefix, vehicle = "/".join(segments[:-3]), segments[-3]
        if parse_topic(f"{prefix}/{vehicle}/event") is not None:
            reason = f"sensor name {segments[-1]!r} does not match {NAME_PATTERN}"
            return _Route(TopicParts(prefix, vehicle, "sensor", None), reason)
    return None


def _feed(engine: Engine, route: _Route, data: bytes) -> list[Output]:
    """The engine's outputs for one input message on ``route``."""
    vehicle, kind, sensor = route.parts.vehicle, route.parts.kind, route.parts.sensor
    if kind == "sensor":
        sample = parse_sample(data)
        if route.bad_name is not None:
            return engine.reject(vehicle, None, sample.t, route.bad_name)
        if type(sample) is Rejection:
            return engine.reject(vehicle, sensor, sample.t, sample.reason)
        assert sensor is not None
        return engine.feed(vehicle, sensor, sample)
    command = parse_command(data)
    if type(command) is Rejection:
        return engine.reject(vehicle, None, command.t, f"command: {command.reason}")
    return engine.command(vehicle, command)


def replay_messages(messages: Iterable[RecordedMessage], engine: Engine,
                    stats: ReplayStats | None = None) -> Iterator[tuple[str, int, bytes]]:
    """Feed recorded messages to ``engine``; yield ``(topic, log_time_ns, payload)`` of every output.

    Outputs keep the engine's order and take the ``log_time`` of the input that caused them.
    """
    stats = stats if stats is not None else ReplayStats()
    routes: dict[str, _Route | None] = {}
    out_topics: dict[tuple[str, str, str], str] = {}
    for key, log_time, _publish_time, data in messages:
        stats.messages += 1
        if key in routes:
            route = routes[key]
        else:
            route = routes[key] = _route(key)
        if route is None:
            stats.ignored += 1
            continue
        if route.parts.kind == "sensor":
            stats.samples += 1
        else:
            stats.commands += 1
        for output in _feed(engine, route, data):
            kind, payload = encode_output(output)
            out_key = (route.parts.prefix, output.vehicle, kind)
            out_topic = out_topics.get(out_key)
            if out_topic is None:
                out_topic = out_topics[out_key] = topic(*out_key)
            if kind == "estimate":
                stats.estimates += 1
            elif kind == "params":
                stats.params += 1
            else:
                stats.events += 1
                stats.rejected += output.type == "input_rejected"
            yield out_topic, log_time, payload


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
                for out_topic, log_time, payload in replay_messages(messages, engine, stats):
                    writer.write(out_topic, payload, log_time, log_time)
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
