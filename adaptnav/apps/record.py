"""``adaptnav record OUT.mcap``: everything on the wire-v1 keys of a prefix, recorded to MCAP.

A Zenoh client subscribes ``<prefix>/**`` (or the ``--key`` expressions) and records every message
on a wire-v1 key that carries one (sensor, command, estimate, params, event, truth) with
``log_time`` = receive time and ``publish_time`` = the message's own ``t`` (the receive time when it
has none), as wire-v1 asks of a recorded live stream. Outputs that no daemon sent are dropped and
counted (:class:`~adaptnav.io.zenoh.origin.DaemonOrigins`). The subscriber callback only enqueues; one
thread writes. The recording is crash-safe: it is made complete at least every
``--flush-interval`` seconds (:class:`~adaptnav.io.mcap.recording.RecordingWriter`), so a recorder
killed with SIGKILL leaves a file that every MCAP reader and ``adaptnav replay`` read up to the
last flush. SIGINT or SIGTERM (or ``--duration``) finish the file properly (exit 0).
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import threading
import time
from collections import Counter
from types import FrameType
from typing import TYPE_CHECKING

import msgspec

from adaptnav.apps.client_options import add_client_arguments, cannot_connect, client_settings

if TYPE_CHECKING:
    import zenoh

log = logging.getLogger("adaptnav.record")

_PAYLOAD_KINDS = frozenset({"sensor", "command", "estimate", "params", "event", "truth"})
_MAX_MCAP_NS = 2**63 - 1


class _Time(msgspec.Struct):
    t: float | None = None


_decode_time = msgspec.json.Decoder(_Time).decode


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("output", help="the .mcap file to write (replaced if it exists)")
    add_client_arguments(p)
    p.add_argument("--key", action="append", default=None, metavar="KEYEXPR",
                   help="record these key expressions (repeatable; default: PREFIX/**)")
    p.add_argument("--flush-interval", type=float, default=1.0, metavar="S",
                   help="make the file complete at least this often (what a crash can lose)")
    p.add_argument("--fsync", action="store_true", help="also force every flush to the disk")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="stop after this long (default: "
                                                                             "until SIGINT or SIGTERM)")
    p.add_argument("--queue-size", type=int, default=100_000, help="messages waiting to be written, at most")


def publish_time_ns(data: bytes, fallback_ns: int) -> int:
    """The payload's ``t`` in ns (wire-v1: a recorded stream's publish time), else ``fallback_ns``."""
    from adaptnav.io.mcap.recording import seconds_to_ns

    try:
        t = _decode_time(data).t
    except (msgspec.DecodeError, msgspec.ValidationError):
        return fallback_ns
    if t is None or not 0.0 <= t < _MAX_MCAP_NS / 1e9:
        return fallback_ns
    return seconds_to_ns(t)


class Recorder:
    """Subscribes and writes (see the module docstring); :meth:`stop` finishes the file."""

    def __init__(self, output: str, connect: str, keys: list[str], security: object = None,
                 flush_interval_s: float = 1.0, fsync: bool = False, queue_size: int = 100_000,
                 prefix: str = "adaptnav") -> None:
        from adaptnav.io.mcap.recording import RecordingWriter
        from adaptnav.io.zenoh.config import client_config, open_session
        from adaptnav.io.zenoh.inbox import Inbox
        from adaptnav.io.zenoh.origin import DaemonOrigins

        self.counts: Counter[str] = Counter()
        self.skipped = 0
        self._inbox: Inbox[tuple[str, bytes, int] | None] = Inbox(queue_size)
        self._writer = RecordingWriter(output, flush_interval_s=flush_interval_s, fsync=fsync)
        try:
            self._session = open_session(client_config(connect, security))  # type: ignore[arg-type]
        except BaseException:
            self._writer.close()
            raise
        self.origins = DaemonOrigins(self._session, prefix)
        self._thread = threading.Thread(target=self._write, name="adaptnav-recorder", daemon=True)
        self._thread.start()
        self._subscribers = [self._session.declare_subscriber(key, self._on_sample) for key in keys]

    def _on_sample(self, sample: zenoh.Sample) -> None:
        if not self.origins.accepts(sample):
            return
        self._inbox.put((str(sample.key_expr), sample.payload.to_bytes(), time.time_ns()))

    def _write(self) -> None:
        from adaptnav.wire.keys import parse_topic

        kinds: dict[str, str | None] = {}
        while True:
            batch = self._inbox.take(4096, 0.2)
            if not batch:
                self._writer.tick()
                continue
            for item in batch:
                if item is None:
                    return
                key, data, receive_ns = item
                kind = kinds.get(key, "?")
                if kind == "?":
                    parts = parse_topic(key)
                    kind = kinds[key] = parts.kind if parts is not None and parts.kind in _PAYLOAD_KINDS else None
                    if len(kinds) > 100_000:
                        kinds.clear()
                if kind is None:
                    self.skipped += 1
                    continue
                self._writer.write(key, data, receive_ns, publish_time_ns(data, receive_ns))
                self.counts[kind] += 1

    def stop(self) -> None:
        """Stop subscribing, write what is queued, finish the file."""
        for subscriber in self._subscribers:
            subscriber.undeclare()
        self._inbox.put(None)
        self._thread.join()
        self._session.close()
        self._writer.close()


def run_record(args: argparse.Namespace) -> int:
    """``adaptnav record``: 0 after a clean stop, 1 if the daemon or file cannot be reached, 2 for bad options."""
    import zenoh

    from adaptnav.apps.logs import setup_logging
    from adaptnav.io.zenoh.config import zenoh_reason

    setup_logging()
    try:
        security = client_settings(args)
        if not args.flush_interval > 0 or (args.duration is not None and not args.duration > 0):
            raise ValueError("--flush-interval and --duration must be > 0")
        keys = args.key or [f"{args.prefix}/**"]
        for key in keys:
            zenoh.KeyExpr(key)
    except (ValueError, zenoh.ZError) as exc:
        print(f"adaptnav record: {zenoh_reason(exc) if isinstance(exc, zenoh.ZError) else exc}", file=sys.stderr)
        return 2
    stop = threading.Event()

    def request_stop(signum: int, _frame: FrameType | None) -> None:
        stop.set()

    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, request_stop)
    try:
        recorder = Recorder(args.output, args.connect, keys, security, args.flush_interval, args.fsync,
                            args.queue_size, args.prefix)
    except OSError as exc:
        print(f"adaptnav record: cannot write {args.output}: {exc.strerror or exc}", file=sys.stderr)
        return 1
    except zenoh.ZError as exc:
        print(cannot_connect("record", args.connect, exc), file=sys.stderr)
        return 1
    print(f"adaptnav record: recording {', '.join(keys)} from {args.connect} to {args.output}",
          file=sys.stderr, flush=True)
    deadline = None if args.duration is None else time.monotonic() + args.duration
    while not stop.wait(0.2):
        if deadline is not None and time.monotonic() >= deadline:
            break
    recorder.stop()
    counts = ", ".join(f"{n} {kind}" for kind, n in sorted(recorder.counts.items())) or "nothing"
    dropped = recorder.origins.forged
    forged = f"; dropped {dropped} outputs that no daemon sent" if dropped else ""
    print(f"adaptnav record: wrote {args.output}: {counts}{forged}", file=sys.stderr)
    return 0
