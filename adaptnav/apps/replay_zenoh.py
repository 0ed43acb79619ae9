"""``adaptnav replay IN.mcap --zenoh``: a recording's inputs put back on Zenoh, as its sensors did.

Every sensor, command and truth message of the recording is put on its key expression (the
recorded one, or under ``--prefix`` when given), byte for byte, in ``log_time`` order, spaced by
the recorded ``log_time`` scaled by ``--speed`` (1: real time; 0: as fast as possible). Each sensor
holds its liveliness token from its first sample to the end of the replay (or to a ``sensor_off``
command for it). Outputs recorded from a daemon (estimates, parameters, events) are not replayed:
the daemon listening makes its own.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import TYPE_CHECKING

from adaptnav.apps.client_options import cannot_connect, client_settings
from adaptnav.types import is_name

if TYPE_CHECKING:
    from adaptnav.io.zenoh.publisher import WirePublisher

_INPUT_KINDS = frozenset({"sensor", "command", "truth"})


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The ``--zenoh`` options of ``adaptnav replay``."""
    g = p.add_argument_group("onto Zenoh (--zenoh)")
    g.add_argument("--zenoh", action="store_true", help="put the recording's inputs on Zenoh instead")
    g.add_argument("--connect", default="tcp/127.0.0.1:7447", metavar="ENDPOINT", help="the daemon's endpoint")
    g.add_argument("--prefix", default=None, help="publish under this prefix instead of the recorded one "
                                                  "(default: as recorded)")
    g.add_argument("--security", metavar="FILE.toml", help="this client's TLS/auth settings (default: none)")
    g.add_argument("--speed", type=float, default=1.0, help="real-time factor of the recorded log times; "
                                                            "0 publishes as fast as possible")


def _key(topic: str, prefix: str | None) -> tuple[str, str, str | None] | None:
    """(key to publish on, vehicle, sensor) of an input topic, or None if it is not one."""
    from adaptnav.wire.keys import parse_topic

    parts = parse_topic(topic)
    if parts is None or parts.kind not in _INPUT_KINDS:
        return None
    key = topic if prefix is None else "/".join([prefix, *topic.split("/")[-3 if parts.sensor else -2:]])
    return key, parts.vehicle, parts.sensor


def run_replay_zenoh(args: argparse.Namespace) -> int:
    """Publish the recording; 0 when done, 1 if it cannot be read or the daemon reached, 2 for bad options."""
    import zenoh

    from adaptnav.io.mcap.recording import RecordingError, read_recording
    from adaptnav.io.zenoh.publisher import Pacer, WirePublisher

    try:
        security = client_settings(argparse.Namespace(connect=args.connect, prefix=args.prefix or "adaptnav",
                                                      security=args.security))
        pacer = Pacer(args.speed)
    except ValueError as exc:
        print(f"adaptnav replay: {exc}", file=sys.stderr)
        return 2
    try:
        messages = read_recording(args.input)
    except RecordingError as exc:
        print(f"adaptnav replay: {exc}", file=sys.stderr)
        return 1
    try:
        publisher = WirePublisher(args.connect, args.prefix or "adaptnav", security)
    except zenoh.ZError as exc:
        print(cannot_connect("replay", args.connect, exc), file=sys.stderr)
        return 1
    sent = skipped = 0
    started = time.monotonic()
    with publisher:
        try:
            for m in messages:
                target = _key(m.topic, args.prefix)
                if target is None:
                    skipped += 1
                    continue
                key, vehicle, sensor = target
                pacer.wait(m.log_time_ns / 1e9)
                if sensor is not None:
                    publisher.set_alive(vehicle, sensor, True)
                publisher.put(key, m.data)
                sent += 1
                if key.endswith("/command"):
                    _follow_command(publisher, vehicle, m.data)
        except RecordingError as exc:
            print(f"adaptnav replay: warning: {exc}", file=sys.stderr)
        except KeyboardInterrupt:
            print("adaptnav replay: stopped", file=sys.stderr)
    print(f"adaptnav replay: put {sent} messages on Zenoh in {time.monotonic() - started:.1f} s "
          f"({skipped} recorded outputs not replayed)", file=sys.stderr)
    return 0


def _follow_command(publisher: WirePublisher, vehicle: str, data: bytes) -> None:
    """A recorded ``sensor_off`` drops that sensor's token, as the sensor would have."""
    try:
        command = json.loads(data)
    except ValueError:
        return
    if isinstance(command, dict) and command.get("type") == "sensor_off" and is_name(command.get("sensor")):
        publisher.set_alive(vehicle, command["sensor"], False)
