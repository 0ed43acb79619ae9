"""``adaptnav simulate SCENARIO --zenoh``: a scenario's sensors as live publishers on Zenoh.

The simulated vehicle's samples (and truth, and commands) are put on their wire-v1 keys in real
time (``--speed 1``), faster or as fast as possible (``--speed 0``); each sensor holds its
liveliness token while it is up (dropped after a ``sensor_off`` command and during a dropout of
more than ``--silence-periods`` sample intervals). ``--sensor VEHICLE/SENSOR`` publishes only some
sensors, so that every sensor can run as a process of its own (kill or hang one to see the daemon
notice). Ctrl-C stops publishing (exit 0).
"""

from __future__ import annotations

import argparse
import sys

from adaptnav.apps.client_options import add_client_arguments, client_settings


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The ``--zenoh`` options of ``adaptnav simulate``."""
    g = p.add_argument_group("live on Zenoh (--zenoh)")
    g.add_argument("--zenoh", action="store_true", help="publish live on Zenoh instead of writing a recording")
    add_client_arguments(g)
    g.add_argument("--speed", type=float, default=1.0, help="real-time factor; 0 publishes as fast as possible")
    g.add_argument("--duration", type=float, default=None, help="simulated seconds (default: the scenario's)")
    g.add_argument("--sensor", action="append", default=None, metavar="VEHICLE/SENSOR",
                   help="publish only this sensor (repeatable; default: all, with truth and commands)")
    g.add_argument("--silence-periods", type=float, default=5.0,
                   help="a sensor silent for this many sample intervals drops its liveliness token")


def run_simulate_zenoh(args: argparse.Namespace) -> int:
    """Publish the scenario live; 0 when it was sent, 1 if the daemon cannot be reached, 2 for bad options."""
    import zenoh

    from adaptnav.io.zenoh.publisher import SimPublisher
    from adaptnav.sim import load_scenario, simulate

    if not args.scenario:
        print("adaptnav simulate: give a scenario (see --list)", file=sys.stderr)
        return 2
    try:
        security = client_settings(args)
        scenario = load_scenario(args.scenario)
        if args.speed < 0 or (args.duration is not None and not args.duration > 0):
            raise ValueError("--speed must be >= 0 and --duration > 0")
        sim = simulate(scenario, seed=args.seed)
        wanted = _wanted_sensors(args.sensor, sim.axes)
    except ValueError as exc:
        print(f"adaptnav simulate: {exc}", file=sys.stderr)
        return 2
    duration = scenario.duration if args.duration is None else min(args.duration, scenario.duration)
    messages = (m for m in sim.messages() if m.t < duration and (
        wanted is None or (m.topic_kind == "sensor" and (m.vehicle, m.sensor) in wanted)))
    try:
        publisher = SimPublisher(args.connect, args.prefix, speed=args.speed,
                                 silence_periods=args.silence_periods, security=security)
    except zenoh.ZError as exc:
        print(f"adaptnav simulate: cannot connect to {args.connect}: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 1
    with publisher:
        try:
            stats = publisher.publish(messages)
        except KeyboardInterrupt:
            print("adaptnav simulate: stopped", file=sys.stderr)
            return 0
    print(f"adaptnav simulate: published {stats.samples} samples, {stats.truths} truth and {stats.commands} "
          f"command messages of {scenario.name} in {stats.wall_s:.1f} s")
    return 0


def _wanted_sensors(specs: list[str] | None, axes: dict[str, tuple[str, ...]]) -> set[tuple[str, str]] | None:
    if not specs:
        return None
    wanted = set()
    for spec in specs:
        vehicle, _, sensor = spec.partition("/")
        if vehicle not in axes or not sensor:
            raise ValueError(f"--sensor {spec!r}: not VEHICLE/SENSOR of this scenario (vehicles: "
                             f"{', '.join(sorted(axes))})")
        wanted.add((vehicle, sensor))
    return wanted
