"""``adaptnav serve``: the estimator daemon on Zenoh (deployment files in ``services/``)."""

from __future__ import annotations

import signal
import sys
import threading
import time
from argparse import Namespace
from contextlib import ExitStack
from types import FrameType

import zenoh

from adaptnav.config import EngineConfig
from adaptnav.engine import Engine
from adaptnav.io.mcap.recording import RecordingWriter
from adaptnav.io.rerun.log import RerunLogger
from adaptnav.io.zenoh.config import check_loopback_endpoint
from adaptnav.io.zenoh.daemon import Daemon
from adaptnav.wire.keys import topic


def run_serve(args: Namespace) -> int:
    """``adaptnav serve``: run the daemon until SIGINT or SIGTERM; exit code 0 after a clean stop."""
    try:
        listen = check_loopback_endpoint(args.listen)
        topic(args.prefix, "v", "state")  # ValueError on a bad prefix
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
