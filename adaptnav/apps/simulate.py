"""``adaptnav simulate``: a scenario into a wire-v1 MCAP recording (sensor, truth and command channels)."""

from __future__ import annotations

import sys
from argparse import Namespace
from pathlib import Path

from adaptnav.io.mcap.recording import RecordingWriter, seconds_to_ns
from adaptnav.sim.scenario import builtin_scenarios, load_scenario
from adaptnav.sim.simulator import Simulation, simulate
from adaptnav.types import Command, SensorSample, Truth
from adaptnav.wire.encode import encode_command, encode_sample, encode_truth
from adaptnav.wire.keys import topic

PREFIX = "adaptnav"


def write_simulation(sim: Simulation, writer: RecordingWriter, prefix: str = PREFIX) -> int:
    """Write every message of ``sim`` and its axis names to an open recording (log_time = publish_time
    = t, as wire-v1 asks of a simulated recording); returns the number of messages."""
    for vehicle, axes in sim.axes.items():
        writer.set_axes(vehicle, axes)
    count = 0
    for m in sim.messages():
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


def _list() -> None:
    for name in builtin_scenarios():
        print(f"{name:24s} {load_scenario(name).description}")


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
        sim = simulate(scenario, seed=args.seed)
    except ValueError as exc:
        print(f"adaptnav simulate: {exc}", file=sys.stderr)
        return 2
    output = Path(args.output or f"{scenario.name}.mcap")
    try:
        with RecordingWriter(output) as writer:
            count = write_simulation(sim, writer)
    except OSError as exc:
        print(f"adaptnav simulate: cannot write {output}: {exc.strerror or exc}", file=sys.stderr)
        return 1
    vehicles = ", ".join(f"{v} ({len(a)} axes)" for v, a in sim.axes.items())
    print(f"{output}: {count} messages, {sim.n_samples} sensor samples over {scenario.duration:g} s, "
          f"vehicles {vehicles}, seed {sim.seed}")
    return 0
