"""``adaptnav simulate SCENARIO --zenoh``: a scenario's sensors as live publishers on Zenoh.

The simulated vehicle's samples (and truth, and commands) are put on their wire-v1 keys in real
time (``--speed 1``), faster or as fast as possible (``--speed 0``); each sensor holds its
liveliness token while it is up (dropped after a ``sensor_off`` command and during a dropout of
more than ``--silence-periods`` sample intervals). ``--sensor VEHICLE/SENSOR`` publishes only some
sensors, so that every sensor can run as a process of its own (kill or hang one to see the daemon
notice). Ctrl-C stops publishing (exit 0).

While it publishes it says how far it is on stderr (:class:`Progress`): samples sent, the rate, the
simulated time and the vehicles, updated in place on a terminal, a line every
:data:`PROGRESS_EVERY_S` seconds otherwise; the summary at the end goes to stdout.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from typing import TextIO, TypeVar

from adaptnav.apps.client_options import add_client_arguments, cannot_connect, client_settings

PROGRESS_EVERY_S = 5.0
"""Seconds between progress lines when stderr is not a terminal."""
REDRAW_EVERY_S = 0.5
"""Seconds between redraws of the progress line on a terminal."""

M = TypeVar("M")


class Progress:
    """How far a publisher is, on ``stream``: redrawn in place on a terminal, else a line at a time."""

    def __init__(self, stream: TextIO, vehicles: Iterable[str], duration: float,
                 clock: Callable[[], float] = time.monotonic, tty: bool | None = None) -> None:
        self.stream = stream
        self.vehicles = ", ".join(vehicles)
        self.duration = duration
        self.clock = clock
        self.tty = stream.isatty() if tty is None else tty
        self.every = REDRAW_EVERY_S if self.tty else PROGRESS_EVERY_S
        self.samples = 0
        self.t = 0.0
        self._start = clock()
        self._next = self._start + self.every
        self._drawn = False

    def line(self) -> str:
        elapsed = max(self.clock() - self._start, 1e-9)
        return (f"adaptnav simulate: {self.samples} samples sent, {self.samples / elapsed:,.0f} samples/s, "
                f"t = {self.t:.0f} of {self.duration:g} s, vehicles {self.vehicles}")

    def update(self, samples: int, t: float) -> None:
        self.samples, self.t = samples, t
        if self.clock() >= self._next:
            self._next = self.clock() + self.every
            self._draw()

    def _draw(self) -> None:
        if self.tty:
            self.stream.write("\r\x1b[K" + self.line())
            self._drawn = True
        else:
            self.stream.write(self.line() + "\n")
        self.stream.flush()

    def close(self) -> None:
        """End an in-place line (the terminal's next output starts on a line of its own)."""
        if self.tty and self._drawn:
            self.stream.write("\r\x1b[K")
            self.stream.flush()

    def follow(self, messages: Iterable[M]) -> Iterator[M]:
        """``messages`` as they are taken, counting the sensor samples among them."""
        samples = 0
        for m in messages:
            if getattr(m, "topic_kind", None) == "sensor":
                samples += 1
            self.update(samples, getattr(m, "t", self.t))
            yield m


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The ``--zenoh`` options of ``adaptnav simulate``."""
    g = p.add_argument_group("live on Zenoh (--zenoh)")
    g.add_argument("--zenoh", action="store_true", help="publish live on Zenoh instead of writing a recording")
    add_client_arguments(g)
    g.add_argument("--speed", type=float, default=1.0, help="real-time factor; 0 publishes as fast as possible")
    g.add_argument("--sensor", action="append", default=None, metavar="VEHICLE/SENSOR",
                   help="publish only this sensor (repeatable; default: all, with truth and commands)")
    g.add_argument("--silence-periods", type=float, default=5.0,
                   help="a sensor silent for this many sample intervals drops its liveliness token")


def run_simulate_zenoh(args: argparse.Namespace) -> int:
    """Publish the scenario live; 0 when it was sent, 1 if the daemon cannot be reached, 2 for bad options."""
    import zenoh

    from adaptnav.apps.simulate import check_duration
    from adaptnav.io.zenoh.publisher import SimPublisher
    from adaptnav.sim import load_scenario, simulate

    if not args.scenario:
        print("adaptnav simulate: give a scenario (see --list)", file=sys.stderr)
        return 2
    try:
        security = client_settings(args)
        scenario = load_scenario(args.scenario)
        if args.speed < 0:
            raise ValueError("--speed must be >= 0")
        duration = check_duration(args.duration, scenario)
        sim = simulate(scenario, seed=args.seed)
        wanted = _wanted_sensors(args.sensor, sim.axes)
    except ValueError as exc:
        print(f"adaptnav simulate: {exc}", file=sys.stderr)
        return 2
    messages = (m for m in sim.messages() if m.t < duration and (
        wanted is None or (m.topic_kind == "sensor" and (m.vehicle, m.sensor) in wanted)))
    vehicles = sorted(sim.axes) if wanted is None else sorted({v for v, _ in wanted})
    try:
        publisher = SimPublisher(args.connect, args.prefix, speed=args.speed,
                                 silence_periods=args.silence_periods, security=security)
    except zenoh.ZError as exc:
        print(cannot_connect("simulate", args.connect, exc), file=sys.stderr)
        return 1
    progress = Progress(sys.stderr, vehicles, duration)
    with publisher:
        try:
            stats = publisher.publish(progress.follow(messages))
        except KeyboardInterrupt:
            progress.close()
            print(f"adaptnav simulate: stopped after {progress.samples} samples", file=sys.stderr)
            return 0
        finally:
            progress.close()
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
