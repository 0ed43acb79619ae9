"""Simulate a scenario: ground truth and sensor samples generated exactly from the estimator's models.

For each vehicle the joint state of motion and sensor errors (:mod:`adaptnav.sim.truth`) is
propagated over every event time: all scheduled samples (dropped ones too, so that faults never
change the truth), window starts and parameter breakpoints. Then

* a point sensor (position, velocity) reports z = h x(t) + v, v ~ N(0, sigma2(t) / period), with
  period = 1/rate (white intensity averaged over the period, docs/design.md, principle 5);
* an accelerometer reports its integrator state zeta over the interval since its previous sample,
  divided by that interval, and zeta restarts from 0: its output is the exact interval mean of
  s'' + Omega^2 s + errors (2.72)-(2.74), the estimator's own measurement model.

Random streams are independent per purpose: one for the truth of each vehicle, one for each point
sensor's white noise and one for each fault, all derived from the seed (same seed, same messages).
"""

from __future__ import annotations

import heapq
from collections.abc import Iterator
from dataclasses import dataclass
from functools import partial
from typing import NamedTuple

import numpy as np

from adaptnav.config import EngineConfig, VehicleConfig
from adaptnav.models.assembly import assemble
from adaptnav.models.statespace import Measurement, StateSpaceModel
from adaptnav.sim.faults import SensorOutput, report
from adaptnav.sim.scenario import Scenario, ScenarioVehicle
from adaptnav.sim.timeline import NS, SensorSchedule, VehicleParams, sample_schedule, to_ns
from adaptnav.sim.truth import initial_state, propagate
from adaptnav.types import Command, SensorSample, Truth

_RANK = {"command": 0, "sensor": 1, "truth": 2}
"""Order of messages at the same time: commands, then samples, then truth."""


class SimMessage(NamedTuple):
    """One timed message of one vehicle; ``topic_kind`` is "sensor", "truth" or "command", and
    ``sensor`` names the sensor of a "sensor" message (None otherwise, as in its key expression)."""

    t: float
    vehicle: str
    topic_kind: str
    sensor: str | None
    payload: SensorSample | Truth | Command


@dataclass(frozen=True, eq=False)
class TruthTrack:
    """True coordinate and velocity per axis at every reported sample time of a vehicle."""

    t_ns: np.ndarray
    position: np.ndarray
    velocity: np.ndarray


@dataclass(frozen=True, eq=False)
class VehicleRun:
    """Everything simulated for one vehicle."""

    name: str
    axes: tuple[str, ...]
    kinds: dict[str, str]
    sensors: dict[str, SensorOutput]
    truth: TruthTrack
    commands: tuple[Command, ...]
    params: VehicleParams


class Simulation:
    """The result of :func:`simulate`: per-vehicle arrays, and the wire messages in time order."""

    def __init__(self, scenario: Scenario, seed: int, vehicles: dict[str, VehicleRun]) -> None:
        self.scenario = scenario
        self.seed = seed
        self.vehicles = vehicles

    @property
    def axes(self) -> dict[str, tuple[str, ...]]:
        """Axis names per vehicle."""
        return {name: run.axes for name, run in self.vehicles.items()}

    @property
    def n_samples(self) -> int:
        """Number of sensor samples reported, over all vehicles."""
        return sum(out.t_ns.size for run in self.vehicles.values() for out in run.sensors.values())

    def engine_config(self, t: float = 0.0) -> EngineConfig:
        """An estimator configuration with the scenario's true parameters in effect at ``t`` (the
        "ideal" estimator of the benchmarks), with every sensor's ``period`` = 1/rate."""
        vehicles = {}
        for name, run in self.vehicles.items():
            motion, sensors = run.params.at(t)
            vehicles[name] = VehicleConfig(axes=run.axes, motion=motion, sensors=sensors)
        return EngineConfig(vehicles=vehicles)

    def messages(self) -> Iterator[SimMessage]:
        """Every sample, truth and command message, in time order; at equal times commands come
        first, then samples, then truth, each by vehicle and sensor name."""
        streams = []
        for name in sorted(self.vehicles):
            run = self.vehicles[name]
            streams.append(_commands(run))
            streams += [_samples(run, sensor) for sensor in sorted(run.sensors)]
            streams.append(_truths(run))
        for _, message in heapq.merge(*streams, key=lambda item: item[0]):
            yield message


_Keyed = Iterator[tuple[tuple[int, int, str, str], SimMessage]]


def _commands(run: VehicleRun) -> _Keyed:
    for c in run.commands:
        assert c.t is not None and c.sensor is not None
        key = (to_ns(c.t), _RANK["command"], run.name, c.sensor)
        yield key, SimMessage(c.t, run.name, "command", None, c)


def _samples(run: VehicleRun, sensor: str) -> _Keyed:
    out, kind = run.sensors[sensor], run.kinds[sensor]
    for t_ns, value, seq in zip(out.t_ns.tolist(), out.value.tolist(), out.seq.tolist(), strict=True):
        t = t_ns / NS
        sample = SensorSample(t, kind, tuple(value), seq=seq)
        yield (t_ns, _RANK["sensor"], run.name, sensor), SimMessage(t, run.name, "sensor", sensor, sample)


def _truths(run: VehicleRun) -> _Keyed:
    tr = run.truth
    for t_ns, pos, vel in zip(tr.t_ns.tolist(), tr.position.tolist(), tr.velocity.tolist(), strict=True):
        t = t_ns / NS
        yield (t_ns, _RANK["truth"], run.name, ""), SimMessage(t, run.name, "truth", None,
                                                              Truth(t, tuple(pos), tuple(vel)))


def _rng(seed: int, *key: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=key))


def _announcements(vehicle: ScenarioVehicle, duration: float) -> tuple[Command, ...]:
    """sensor_on / sensor_off at the window edges of announced sensors (not at the run's own ends)."""
    commands = []
    for s in vehicle.sensors:
        if not s.announced:
            continue
        for t_on, t_off in s.windows(duration):
            if t_on > 0.0:
                commands.append(Command("sensor_on", s.name, to_ns(t_on) / NS))
            if t_off < duration:
                commands.append(Command("sensor_off", s.name, to_ns(t_off) / NS))
    return tuple(sorted(commands, key=lambda c: (c.t, c.sensor)))


def _group(pairs: list[tuple[int, int]]) -> dict[int, np.ndarray]:
    """(grid index, state index) pairs as grid index -> state indices."""
    groups: dict[int, list[int]] = {}
    for i, state in pairs:
        groups.setdefault(i, []).append(state)
    return {i: np.array(sorted(set(states))) for i, states in groups.items()}


def _event_grid(params: VehicleParams, schedules: dict[str, SensorSchedule], duration: float,
                stamps: list[np.ndarray]) -> np.ndarray:
    """Every time the state is needed (ns): samples, their stamps (the truth is given at them), window
    starts, parameter breakpoints and 0."""
    edges = [0] + [to_ns(t) for t in params.breakpoints() if t < duration]
    times = [sch.t_ns for sch in schedules.values()] + [sch.window_starts_ns for sch in schedules.values()]
    return np.unique(np.concatenate([np.array(edges, dtype=np.int64), *times, *stamps]))


def _grid_actions(layout: StateSpaceModel, schedules: dict[str, SensorSchedule], grid: np.ndarray
                  ) -> tuple[dict[int, np.ndarray], dict[int, np.ndarray]]:
    """States to redraw from their prior (a sensor's error states at its first switch-on) and to
    reset to zero (an accelerometer's integrator after each sample and at each window start)."""
    redraws, resets = [], []
    for name, sch in schedules.items():
        m = layout.measurements[name]
        if m.integrator is not None:
            at = np.searchsorted(grid, np.concatenate([sch.t_ns, sch.window_starts_ns]))
            resets += [(int(i), m.integrator) for i in at]
        if sch.window_starts_ns.size and sch.window_starts_ns[0] > 0:
            first_on = int(np.searchsorted(grid, sch.window_starts_ns[0]))
            redraws += [(first_on, j) for j, state in enumerate(layout.states)
                        if state.startswith(f"{name}.") and j != m.integrator]
    return _group(redraws), _group(resets)


def _clean_samples(m: Measurement, sch: SensorSchedule, grid: np.ndarray, states: np.ndarray,
                   sigma2: np.ndarray, rate: float, rng: np.random.Generator) -> np.ndarray:
    """Every scheduled sample before faults: h x + v for a point sensor, zeta / interval for an
    accelerometer (its white noise is already in zeta)."""
    at = np.searchsorted(grid, sch.t_ns)
    if m.integrator is not None:
        return states[at, m.integrator, :] / ((sch.t_ns - sch.start_ns) / NS)[:, None]
    clean = np.einsum("n,kna->ka", m.h, states[at])
    return clean + np.sqrt(sigma2 * rate)[:, None] * rng.standard_normal(clean.shape)


def _simulate_vehicle(vehicle: ScenarioVehicle, index: int, duration: float, seed: int) -> VehicleRun:
    params = VehicleParams(vehicle)
    sensors = sorted(vehicle.sensors, key=lambda s: s.name)
    schedules = {s.name: sample_schedule(s, duration) for s in sensors}
    delays = {s.name: to_ns(s.delay) for s in sensors}
    grid = _event_grid(params, schedules, duration,
                       [schedules[name].t_ns + d for name, d in delays.items() if d])
    layout = assemble(*params.at(0.0))
    redraw, reset = _grid_actions(layout, schedules, grid)
    truth_rng = _rng(seed, index, 0)
    x0 = initial_state(layout, vehicle.truth, len(vehicle.axes), truth_rng)
    states = propagate(grid, params.models(grid[:-1] / NS), x0, redraw, reset, truth_rng)

    outputs = {}
    for k, s in enumerate(sensors):
        sch = schedules[s.name]
        sigma2 = partial(params.sigma2, s.name)
        clean = _clean_samples(layout.measurements[s.name], sch, grid, states, sigma2(sch.t_ns / NS), s.rate,
                               _rng(seed, index, 1, k))
        out = report(s, sch, clean, sigma2, partial(_rng, seed, index, 2, k))
        # stamped ``delay`` after the measurement: the truth at the stamps is what an estimator should give
        outputs[s.name] = SensorOutput(out.t_ns + delays[s.name], out.value, out.seq) if delays[s.name] else out

    truth_t = np.unique(np.concatenate([out.t_ns for out in outputs.values()]))
    at = np.searchsorted(grid, truth_t)
    truth = TruthTrack(truth_t, np.einsum("n,kna->ka", layout.position, states[at]),
                       np.einsum("n,kna->ka", layout.velocity, states[at]))
    return VehicleRun(
        name=vehicle.name, axes=tuple(vehicle.axes), kinds={s.name: s.kind for s in sensors},
        sensors=outputs, truth=truth, commands=_announcements(vehicle, duration), params=params,
    )


def simulate(scenario: Scenario, seed: int | None = None) -> Simulation:
    """Simulate every vehicle of ``scenario``; ``seed`` overrides the scenario's own."""
    seed = scenario.seed if seed is None else seed
    if not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    runs = {v.name: _simulate_vehicle(v, i, scenario.duration, seed) for i, v in enumerate(scenario.vehicles)}
    return Simulation(scenario, seed, runs)
