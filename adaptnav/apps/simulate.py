"""``adaptnav simulate``: a scenario into a wire-v1 MCAP recording (sensor, truth and command channels).

``--duration S`` keeps the first S seconds of the scenario's run (the same messages that the full
run has up to there, as ``--zenoh --duration S`` publishes); ``--list`` names the built-in scenarios
with their duration and their sensors' rates."""

from __future__ import annotations

import math
import sys
from argparse import Namespace
from pathlib import Path

from adaptnav.io.mcap.recording import RecordingWriter, seconds_to_ns
from adaptnav.sim.scenario import Scenario, builtin_scenarios, load_scenario
from adaptnav.sim.simulator import Simulation, simulate
from adaptnav.types import Command, SensorSample, Truth
from adaptnav.wire.encode import encode_command, encode_sample, encode_truth
from adaptnav.wire.keys import topic

PREFIX = "adaptnav"


def write_simulation(sim: Simulation, writer: RecordingWriter, prefix: str = PREFIX,
                     until: float = math.inf) -> int:
    """Write every message of ``sim`` before ``until`` (s) and its axis names to an open recording
    (log_time = publish_time = t, as wire-v1 asks of a simulated recording); returns the number of
    messages."""
    for vehicle, axes in sim.axes.items():
        writer.set_axes(vehicle, axes)
    count = 0
    for m in sim.messages():
        if m.t >= until:
            break
        payload = m.payload
        if isinstance(payload, SensorSample):
            data = encode_sample(payload)
        elif isinstance(payload, Truth):
            data = encode_truth(payload)
        else:
            assert isinstance(payload, Command)
            data = encode_command(payload)
        t_ns = seconds_to_ns(m.t)
        writer.write(topic(prefix, m.vehicle, m.topic_kind, m.sensor), data, t_ns, t_ns)
        count += 1
    return count


def _seconds(duration: float) -> str:
    """A duration as a person reads it: 600 s, 2 h, 1.5 h."""
    if duration < 3600.0:
        return f"{duration:g} s"
    return f"{duration / 3600.0:.3g} h"


def _hz(rate: float) -> str:
    return f"{rate:g} Hz"


def scenario_line(name: str, scenario: Scenario) -> str:
    """One line of ``simulate --list``: name, duration, each sensor's rate (per vehicle when the
    vehicles differ), description."""
    rates = [", ".join(f"{s.name} {_hz(s.rate)}" for s in v.sensors) for v in scenario.vehicles]
    if len(set(rates)) == 1:
        sensors = rates[0] + (f" (each of {len(rates)} vehicles)" if len(rates) > 1 else "")
    else:
        sensors = "; ".join(f"{v.name}: {r}" for v, r in zip(scenario.vehicles, rates, strict=True))
    return f"{name:28s} {_seconds(scenario.duration):>7s}  {sensors}  {scenario.description}"


def _list() -> None:
    for name in builtin_scenarios():
        print(scenario_line(name, load_scenario(name)))


def check_duration(duration: float | None, scenario: Scenario) -> float:
    """The seconds to simulate: ``--duration`` (> 0) capped at the scenario's; ValueError if not > 0."""
    if duration is None:
        return scenario.duration
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"--duration must be > 0, got {duration:g}")
    return min(duration, scenario.duration)


def run_simulate(args: Namespace) -> int:
    """Entry point of ``adaptnav simulate`` (args: scenario, output, seed, list)."""
    if args.list:
        _list()
        return 0
    if not args.scenario:
        print("adaptnav simulate: give a scenario (see --list)", file=sys.stderr)
        return 2
    try:
        scenario = load_scenario(args.scenario)
        duration = check_duration(getattr(args, "duration", None), scenario)
        sim = simulate(scenario, seed=args.seed)
    except ValueError as exc:
        print(f"adaptnav simulate: {exc}", file=sys.stderr)
        return 2
    output = Path(args.output or f"{scenario.name}.mcap")
    try:
        with RecordingWriter(output) as writer:
            count = write_simulation(sim, writer, until=duration)
    except OSError as exc:
        print(f"adaptnav simulate: cannot write {output}: {exc.strerror or exc}", file=sys.stderr)
        return 1
    vehicles = ", ".join(f"{v} ({len(a)} axes)" for v, a in sim.axes.items())
    samples = sim.n_samples if duration >= scenario.duration else sum(
        1 for m in sim.messages() if m.t < duration and m.topic_kind == "sensor")
    print(f"{output}: {count} messages, {samples} sensor samples over {duration:g} s, "
          f"vehicles {vehicles}, seed {sim.seed}")
    return 0
