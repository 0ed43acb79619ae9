"""``adaptnav serve``: the estimator daemon on Zenoh (deployment files in ``services/``).

Settings come from ``--config`` (a service configuration, :mod:`adaptnav.apps.serve_config`),
overridden by the command-line options. The daemon resumes from its snapshot in the state
directory when there is one (the same command line finds the same snapshot), snapshots every
``snapshot_interval_s`` and once more on SIGTERM or SIGINT, after the queued input is processed.
Exit codes follow the CLI's policy (:mod:`adaptnav.apps.cli`): 0 after a clean stop, 1 when the
daemon cannot run (the endpoint is taken) or its last snapshot could not be written (a read-only
state directory, a full disk: said in one line), 2 for a bad option or configuration.
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
import threading
import time
from argparse import Namespace
from contextlib import ExitStack
from types import FrameType

import zenoh

from adaptnav.apps.logs import setup_logging
from adaptnav.apps.serve_config import ServiceConfig, defaults
from adaptnav.engine import Engine
from adaptnav.io.mcap.recording import RecordingWriter
from adaptnav.io.statestore import SnapshotStore, default_state_dir
from adaptnav.io.zenoh.config import redacted, zenoh_reason
from adaptnav.io.zenoh.daemon import Daemon, DaemonOptions
from adaptnav.io.zenoh.partition import daemon_name, vehicle_chunks

log = logging.getLogger("adaptnav.serve")


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``adaptnav serve`` (defaults are those of the service configuration)."""
    d = defaults()
    p.add_argument("--config", metavar="FILE.toml",
                   help="service configuration ([zenoh], [state], [security], [engine], ...; see services/)")
    p.add_argument("--listen", action="append", metavar="ENDPOINT",
                   help=f"Zenoh endpoint to listen on, repeatable (default: {' '.join(d['zenoh']['listen'])}); "
                        "off loopback only with TLS or user/password in the configuration")
    p.add_argument("--connect", action="append", metavar="ENDPOINT",
                   help="another daemon's router to link to, repeatable (default: none)")
    p.add_argument("--prefix", help=f"key-expression prefix (default: {d['zenoh']['prefix']})")
    p.add_argument("--vehicles", action="append", metavar="CHUNK",
                   help="this daemon's partition of the fleet, repeatable: '*', a vehicle name or a pattern "
                        "such as 'east-$*' (default: *)")
    p.add_argument("--name", help="daemon name, unique in a fleet; names the snapshot and health key "
                                  "(default: derived from the prefix and partition)")
    p.add_argument("--state-dir", metavar="DIR",
                   help=f"where snapshots are kept (default: {default_state_dir()})")
    p.add_argument("--no-state", action="store_true", help="neither resume from nor write snapshots")
    p.add_argument("--snapshot-interval", type=float, metavar="S",
                   help=f"seconds between snapshots (default: {d['state']['snapshot_interval_s']})")
    p.add_argument("--queue-size", type=int, help=f"input queue bound (default: {d['daemon']['queue_size']})")
    p.add_argument("--idle-release", type=float, metavar="S",
                   help=f"release vehicles silent this long (default: {d['daemon']['idle_release_s']})")
    p.add_argument("--health-interval", type=float, metavar="S",
                   help=f"seconds between health summaries (default: {d['daemon']['health_interval_s']})")
    p.add_argument("--rrd", metavar="FILE.rrd", help="also log the dashboards to this Rerun file (default: none)")
    p.add_argument("--rerun-url", metavar="URL", help="also stream the dashboards to this Rerun viewer/proxy "
                                                      "(default: none)")
    p.add_argument("--record", metavar="FILE.mcap", help="also record inputs and outputs, crash-safe (default: none)")
    p.add_argument("--log-format", choices=("text", "json"), help=f"log format (default: {d['log']['format']})")
    p.add_argument("--log-level", choices=("debug", "info", "warning", "error"),
                   help=f"log level (default: {d['log']['level']})")
    p.add_argument("--print-zenoh-config", action="store_true",
                   help="print the router's Zenoh configuration (JSON, password hidden) and exit")


def service_config(args: Namespace) -> ServiceConfig:
    """The configuration of ``--config`` with the command-line options applied; ValueError if bad."""
    config = ServiceConfig.from_toml(args.config) if getattr(args, "config", None) else ServiceConfig()
    get = lambda name: getattr(args, name, None)  # noqa: E731
    return config.with_overrides(
        zenoh={"listen": get("listen"), "connect": get("connect"), "prefix": get("prefix"),
               "vehicles": get("vehicles"), "name": get("name")},
        state={"dir": get("state_dir"), "enabled": False if get("no_state") else None,
               "snapshot_interval_s": get("snapshot_interval")},
        daemon={"queue_size": get("queue_size"), "idle_release_s": get("idle_release"),
                "health_interval_s": get("health_interval")},
        rerun={"rrd": get("rrd"), "url": get("rerun_url")},
        record={"path": get("record")},
        log={"format": get("log_format"), "level": get("log_level")},
    )


def build_daemon(config: ServiceConfig, stack: ExitStack) -> Daemon:
    """The daemon of ``config`` with its snapshot store, dashboards and recorder (closed by ``stack``)."""
    z = config.zenoh
    chunks = vehicle_chunks(z.prefix, z.vehicles)
    name = z.name or daemon_name(z.prefix, chunks)
    store = None
    if config.state.enabled:
        store = SnapshotStore(config.state.dir or default_state_dir(), name)
    engine = Engine(config.engine)
    axes = {vehicle: v.axes for vehicle, v in config.engine.vehicles.items() if v.axes}
    rerun = None
    if config.rerun.rrd or config.rerun.url:
        from adaptnav.io.rerun.log import RerunLogger

        rerun = RerunLogger(recording_id=f"{name}-{time.strftime('%Y%m%dT%H%M%S')}", axes=axes)
        stack.callback(rerun.close)
        if config.rerun.rrd:
            rerun.save(config.rerun.rrd)
        if config.rerun.url:
            rerun.connect_grpc(config.rerun.url)
    recorder = None
    if config.record.path:
        recorder = stack.enter_context(RecordingWriter(config.record.path, axes=axes,
                                                       flush_interval_s=config.record.flush_interval_s))
    options = DaemonOptions(
        connect=z.connect, vehicles=chunks, security=config.security, name=name, command_keys=z.command_keys,
        batch_max=config.daemon.batch_max, health_interval_s=config.daemon.health_interval_s, snapshots=store,
        snapshot_interval_s=config.state.snapshot_interval_s, lease_ms=z.lease_ms,
    )
    return Daemon(engine, z.listen, z.prefix, rerun=rerun, recorder=recorder, queue_size=config.daemon.queue_size,
                  idle_release_s=config.daemon.idle_release_s, options=options)


def run_serve(args: Namespace) -> int:
    """``adaptnav serve``: run the daemon until SIGINT or SIGTERM; exit code 0 after a clean stop."""
    try:
        config = service_config(args)
    except ValueError as exc:
        print(f"adaptnav serve: {exc}", file=sys.stderr)
        return 2
    setup_logging(config.log.format, config.log.level)
    stop = threading.Event()

    def request_stop(signum: int, _frame: FrameType | None) -> None:
        stop.set()

    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, request_stop)
    listen = ", ".join(config.zenoh.listen)
    with ExitStack() as stack:
        try:
            daemon = build_daemon(config, stack)
        except (OSError, RuntimeError) as exc:  # rerun reports a file it cannot create as RuntimeError
            print(f"adaptnav serve: {exc}", file=sys.stderr)
            return 2
        except ValueError as exc:
            print(f"adaptnav serve: {exc}", file=sys.stderr)
            return 2
        except zenoh.ZError as exc:
            print(f"adaptnav serve: invalid Zenoh settings: {zenoh_reason(exc)}", file=sys.stderr)
            return 2
        if getattr(args, "print_zenoh_config", False):
            print(json.dumps(redacted(daemon.zenoh_settings), indent=2))
            return 0
        try:
            daemon.start()
        except zenoh.ZError as exc:
            print(f"adaptnav serve: cannot listen on {listen}: {zenoh_reason(exc)} (is another `adaptnav serve` "
                  "running there? give it another --listen)", file=sys.stderr)
            return 1
        stack.callback(daemon.stop)
        print(f"adaptnav serve: listening on {listen}, prefix {config.zenoh.prefix!r}", file=sys.stderr, flush=True)
        while not stop.wait(0.5):
            pass
        log.info("stopping: processing what is queued, then a last snapshot")
        daemon.stop()
        if daemon.final_snapshot_error is not None:
            store = daemon.options.snapshots
            print(f"adaptnav serve: the last snapshot could not be written to {store.path if store else '?'}: "
                  f"{daemon.final_snapshot_error} (what was learned since the last snapshot written is lost)",
                  file=sys.stderr)
            return 1
    return 0
