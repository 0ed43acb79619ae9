"""The shared benchmark harness: adaptnav and its peers on the same simulated samples, scored alike.

A benchmark names a scenario, a number of Monte Carlo runs and its contenders::

    from adaptnav.apps.bench import harness as h
    from adaptnav.apps.bench.harness_configs import nominal

    result = h.run_benchmark("aircraft_position", [
        h.ideal(),                                          # knows the truth and the schedule
        h.engine("adaptnav", nominal(sigma2_factor=100.0)), # Engine(config), priors sigma x 10
        h.peer("sage_husa", config=nominal(sigma2_factor=100.0)),
    ], runs=20)
    print(h.format_result(result))

Each run simulates the scenario with its own seed (1, 2, ...; :func:`adaptnav.sim.simulate`); every
contender is built afresh for the run (:class:`RunSetup`: the scenario, the simulation, its true
configuration) and sees the same messages in time order: samples through ``feed(vehicle, sensor,
sample)``, commands through ``command(vehicle, command)`` when it has one (an Engine does; the peers
ignore the schedule), and, for an offline contender, ``finish()`` at the end. Every estimate is paired with
the truth at its time, and scored per segment (:mod:`adaptnav.evaluation.segments`: whole, steady,
learning, after switches, during faults, after recovery, during drifts, from the scenario's schedule,
faults and parameter changes plus an initial learning window).

Per contender and segment (:mod:`adaptnav.evaluation.scoring`):

* efficiency = sum over runs of MSE(reference) / sum over runs of MSE (position, all axes, every
  estimate of the segment; the reference is the ideal filter), with its SE from the per-run spread;
* calibration mean(err^2 / var) of the contender's own predicted position variance, and the share of
  errors inside its 2-sigma band, each with an SE;
* n_eff, the effectively independent samples behind the figures (runs x axes x segment length / the
  correlation time of the normalised error), next to each figure.

The same for the velocity is in :attr:`BenchmarkResult.velocity`.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from importlib import resources
from typing import Any, Protocol

import numpy as np
from tqdm import tqdm

from adaptnav.apps.bench.peers import PEERS
from adaptnav.apps.bench.peers.ideal import ScheduledReference, known_schedules
from adaptnav.config import EngineConfig
from adaptnav.engine import Engine
from adaptnav.evaluation.scoring import Score, ScoreAccumulator, pieces, ratio_with_se
from adaptnav.evaluation.segments import DEFAULT_SPEC, SEGMENTS, SegmentSpec, Windows, mask, scenario_segments
from adaptnav.sim import Scenario, Simulation, load_scenario, parse_scenario, simulate
from adaptnav.sim.timeline import NS
from adaptnav.types import Command, Estimate, Event, Output, SensorSample

# ---------------------------------------------------------------- contenders


@dataclass(frozen=True, eq=False)
class RunSetup:
    """What a contender may be built from for one run (the truth is there for the ideal filter only)."""

    scenario: Scenario
    seed: int
    sim: Simulation
    true_config: EngineConfig
    """The scenario's true parameters at t = 0 (:meth:`~adaptnav.sim.Simulation.engine_config`)."""
    sensors: dict[str, dict[str, str]]
    """vehicle -> sensor -> kind."""
    axes: dict[str, int]
    """vehicle -> number of axes."""


class Feeder(Protocol):
    """Anything that takes samples like :meth:`adaptnav.engine.Engine.feed`."""

    def feed(self, vehicle: str, sensor: str, sample: SensorSample) -> list[Output]: ...


ConfigSource = EngineConfig | Callable[[RunSetup], EngineConfig] | None
"""A configuration, a function of the run giving one, or None for the run's true configuration."""


@dataclass(frozen=True, eq=False)
class Contender:
    """A named estimator, built afresh for every run."""

    name: str
    build: Callable[[RunSetup], Feeder]


def _config(source: ConfigSource, setup: RunSetup) -> EngineConfig:
    if source is None:
        return setup.true_config
    return source if isinstance(source, EngineConfig) else source(setup)


class PerVehicle:
    """One single-vehicle filter per vehicle behind one ``feed`` (and ``finish`` for offline ones)."""

    def __init__(self, filters: dict[str, Any]) -> None:
        self.filters = filters

    def feed(self, vehicle: str, sensor: str, sample: SensorSample) -> list[Output]:
        f = self.filters.get(vehicle)
        return f.feed(vehicle, sensor, sample) if f is not None else []

    def finish(self) -> list[Output]:
        out: list[Output] = []
        for f in self.filters.values():
            finish = getattr(f, "finish", None)
            if finish is not None:
                out += finish()
        return out


def engine(name: str = "adaptnav", config: ConfigSource = None) -> Contender:
    """adaptnav's :class:`~adaptnav.engine.Engine` built from ``config`` (the true one by default)."""
    return Contender(name, lambda setup: Engine(_config(config, setup)))


def peer(name: str, cls: type | str | None = None, config: ConfigSource = None, **constants: Any) -> Contender:
    """A peer of :mod:`adaptnav.apps.bench.peers` (by class or registered name; default: ``name``),
    one per vehicle, assuming the model of ``config``, with its free constants overridden by ``constants``."""
    peer_cls = PEERS[cls or name] if cls is None or isinstance(cls, str) else cls

    def build(setup: RunSetup) -> PerVehicle:
        cfg = _config(config, setup)
        return PerVehicle({v: peer_cls(cfg, v, setup.sensors[v], setup.axes[v], **constants) for v in setup.sensors})

    return Contender(name, build)


def ideal(name: str = "ideal") -> Contender:
    """The ideal filter: true model and parameters, the parameters' changes, and the faulty samples left
    out (:class:`~adaptnav.apps.bench.peers.ideal.ScheduledReference`)."""
    def build(setup: RunSetup) -> PerVehicle:
        schedules = known_schedules(setup.sim)
        return PerVehicle({v: ScheduledReference(setup.true_config, v, setup.sensors[v], setup.axes[v], schedules[v])
                           for v in setup.sensors})

    return Contender(name, build)


# ---------------------------------------------------------------- results


@dataclass(frozen=True)
class Row:
    """One contender over one segment."""

    estimator: str
    segment: str
    efficiency: float
    efficiency_se: float
    score: Score
    runs: int
    """Runs whose segment held estimates."""


@dataclass(frozen=True, eq=False)
class Track:
    """One contender's estimates of one vehicle in one run, paired with the truth (time x axis)."""

    t: np.ndarray
    err_position: np.ndarray
    var_position: np.ndarray
    err_velocity: np.ndarray
    var_velocity: np.ndarray
    modes: tuple[str, ...]


@dataclass
class BenchmarkResult:
    """Everything one :func:`run_benchmark` measured."""

    scenario: str
    runs: int
    duration: float
    reference: str
    contenders: list[str]
    segments: dict[str, dict[str, Windows]]
    """vehicle -> segment -> windows."""
    spec: SegmentSpec
    position: list[Row]
    velocity: list[Row]
    events: dict[tuple[str, int], list[Event]] = field(default_factory=dict)
    """(contender, seed) -> the events it published."""
    tracks: dict[tuple[str, int, str], Track] = field(default_factory=dict)
    """(contender, seed, vehicle) -> paired track (with ``keep_tracks``)."""
    wall_s: dict[str, float] = field(default_factory=dict)
    """Seconds of wall time each contender took, over all runs."""
    samples: int = 0
    """Sensor samples fed to each contender, over all runs."""

    def row(self, estimator: str, segment: str = "whole", quantity: str = "position") -> Row | None:
        rows = self.position if quantity == "position" else self.velocity
        return next((r for r in rows if r.estimator == estimator and r.segment == segment), None)


# ---------------------------------------------------------------- running


Input = tuple[bool, str, str | None, SensorSample | Command]
"""(is a sample, vehicle, sensor, payload), in time order."""


def _inputs(sim: Simulation) -> list[Input]:
    return [(m.topic_kind == "sensor", m.vehicle, m.sensor, m.payload)
            for m in sim.messages() if m.topic_kind != "truth"]


def run_contender(feeder: Feeder, inputs: Sequence[Input]) -> tuple[dict[str, list[Estimate]], list[Event]]:
    estimates: dict[str, list[Estimate]] = {}
    events: list[Event] = []
    feed = feeder.feed
    command = getattr(feeder, "command", None)

    def take(outputs: Iterable[Output]) -> None:
        for o in outputs:
            if type(o) is Estimate:
                estimates.setdefault(o.vehicle, []).append(o)
            elif type(o) is Event:
                events.append(o)

    for is_sample, vehicle, sensor, payload in inputs:
        if is_sample:
            take(feed(vehicle, sensor, payload))  # type: ignore[arg-type]
        elif command is not None:
            take(command(vehicle, payload))
    finish = getattr(feeder, "finish", None)
    if finish is not None:
        take(finish())
    return estimates, events


def _pair(sim: Simulation, vehicle: str, estimates: list[Estimate]) -> Track | None:
    truth = sim.vehicles[vehicle].truth
    if not estimates:
        return None
    t = np.array([e.t for e in estimates])
    t_ns = np.rint(t * NS).astype(np.int64)
    i = np.clip(np.searchsorted(truth.t_ns, t_ns), 0, truth.t_ns.size - 1)
    found = truth.t_ns[i] == t_ns
    if not found.any():
        return None
    i = i[found]
    kept = [e for e, ok in zip(estimates, found.tolist(), strict=True) if ok]
    pos = np.array([e.position for e in kept], dtype=float)
    vel = np.array([e.velocity for e in kept], dtype=float)
    return Track(
        t=t[found],
        err_position=pos - truth.position[i], var_position=np.array([e.var_position for e in kept], dtype=float),
        err_velocity=vel - truth.velocity[i], var_velocity=np.array([e.var_velocity for e in kept], dtype=float),
        modes=tuple(e.mode for e in kept),
    )


class _Scores:
    """Per contender and segment: accumulators of position and velocity, and per-run sums of squares."""

    def __init__(self) -> None:
        self.acc: dict[tuple[str, str, str], ScoreAccumulator] = {}
        self.sse: dict[tuple[str, str], dict[int, list[float]]] = {}

    def add(self, name: str, seed: int, track: Track, windows: dict[str, Windows]) -> None:
        for segment in SEGMENTS:
            inside = mask(track.t, windows.get(segment, ()))
            if not inside.any():
                continue
            for quantity, err, var in (("position", track.err_position, track.var_position),
                                       ("velocity", track.err_velocity, track.var_velocity)):
                acc = self.acc.setdefault((name, segment, quantity), ScoreAccumulator())
                for s in pieces(inside):
                    acc.add(track.t[s], err[s], var[s])
            e = track.err_position[inside]
            sums = self.sse.setdefault((name, segment), {}).setdefault(seed, [0.0, 0])
            sums[0] += float(np.sum(e * e)) if np.isfinite(e).all() else float("inf")
            sums[1] += e.size

    def rows(self, names: Sequence[str], reference: str, quantity: str) -> list[Row]:
        rows = []
        for name in names:
            for segment in SEGMENTS:
                acc = self.acc.get((name, segment, quantity))
                score = acc.score() if acc is not None else None
                if score is None:
                    continue
                mine = self.sse.get((name, segment), {})
                ref = self.sse.get((reference, segment), {})
                seeds = sorted(s for s in mine if s in ref and mine[s][1] and ref[s][1])
                eff, se = float("nan"), float("nan")
                if seeds and quantity == "position":
                    eff, se = ratio_with_se([ref[s][0] / ref[s][1] for s in seeds],
                                            [mine[s][0] / mine[s][1] for s in seeds])
                rows.append(Row(name, segment, eff, se, score, len(seeds) or len(mine)))
        return rows


BENCH_SCENARIOS = resources.files("adaptnav.apps.bench").joinpath("scenarios")
"""Scenarios written for the benchmarks (``adaptnav/apps/bench/scenarios/*.toml``), besides the built-in ones."""


def bench_scenario(name: str) -> Scenario:
    """A scenario by name: one of the benchmarks' own (:data:`BENCH_SCENARIOS`), else a built-in one or a
    TOML path (:func:`adaptnav.sim.load_scenario`)."""
    own = BENCH_SCENARIOS.joinpath(f"{name}.toml")
    if own.is_file():
        return parse_scenario(own.read_text(), name)
    return load_scenario(name)


def _scenario(scenario: str | Scenario, duration: float | None) -> Scenario:
    sc = bench_scenario(scenario) if isinstance(scenario, str) else scenario
    if duration is not None:
        sc = sc.model_copy(update={"duration": min(duration, sc.duration)})
    return sc


def run_benchmark(
    scenario: str | Scenario,
    contenders: Sequence[Contender],
    runs: int = 10,
    duration: float | None = None,
    seeds: Sequence[int] | None = None,
    spec: SegmentSpec = DEFAULT_SPEC,
    reference: str = "ideal",
    progress: bool | None = None,
    keep_tracks: bool = False,
) -> BenchmarkResult:
    """Run ``contenders`` on ``runs`` simulations of ``scenario`` (seeds 1..runs unless ``seeds`` are given;
    ``duration`` shortens the scenario) and score them per segment against ``reference`` (the name of one
    contender, normally :func:`ideal`). ``progress``: a tqdm bar on stderr (default: when it is a terminal)."""
    names = [c.name for c in contenders]
    if len(set(names)) != len(names):
        raise ValueError(f"contender names repeat: {names}")
    if reference not in names:
        raise ValueError(f"the reference {reference!r} is not among the contenders {names}")
    sc = _scenario(scenario, duration)
    seeds = list(seeds) if seeds is not None else list(range(1, runs + 1))
    windows = scenario_segments(sc, spec)
    scores = _Scores()
    result = BenchmarkResult(sc.name, len(seeds), sc.duration, reference, names, windows, spec, [], [],
                             wall_s=dict.fromkeys(names, 0.0))
    show = sys.stderr.isatty() if progress is None else progress
    with tqdm(total=len(seeds) * len(contenders), desc=sc.name, disable=not show, leave=False,
              file=sys.stderr) as bar:
        for seed in seeds:
            sim = simulate(sc, seed=seed)
            setup = RunSetup(sc, seed, sim, sim.engine_config(),
                             {v: dict(run.kinds) for v, run in sim.vehicles.items()},
                             {v: len(run.axes) for v, run in sim.vehicles.items()})
            inputs = _inputs(sim)
            result.samples += sim.n_samples
            for c in contenders:
                started = time.perf_counter()
                estimates, events = run_contender(c.build(setup), inputs)
                result.wall_s[c.name] += time.perf_counter() - started
                result.events[c.name, seed] = events
                for vehicle, ests in estimates.items():
                    track = _pair(sim, vehicle, ests)
                    if track is None:
                        continue
                    scores.add(c.name, seed, track, windows[vehicle])
                    if keep_tracks:
                        result.tracks[c.name, seed, vehicle] = track
                bar.update()
    result.position = scores.rows(names, reference, "position")
    result.velocity = scores.rows(names, reference, "velocity")
    return result


# ---------------------------------------------------------------- printing

METHOD = (
    "Method: every contender sees the same simulated samples of each run (seeds 1..runs); each estimate\n"
    "(one per sample) is paired with the truth at its time. eff = sum over runs of MSE(ideal) / sum of\n"
    "MSE(contender), position error over all axes in the segment, +- its SE from the per-run spread; the\n"
    "ideal filter knows the true model, the parameters' changes and which samples are faulty (it leaves\n"
    "them out). NEES = mean(err^2/var) of the contender's own predicted position variance (1 = honest),\n"
    "cover = share of |err| < 2 sigma (0.954), each +- its SE; n_eff = effectively independent samples\n"
    "(runs x axes x segment length / correlation time tau of err/sigma, Sokal's integrated\n"
    "autocorrelation time); segments: learning = the first {learning:g} s, switch/recovery = {after:g} s\n"
    "after a sensor switch or parameter step / the end of a fault, fault = the scenario's fault windows,\n"
    "drift = parameter ramps, steady = the rest."
)


def method(spec: SegmentSpec = DEFAULT_SPEC) -> str:
    """The method paragraph printed above every table."""
    return METHOD.format(learning=spec.learning, after=spec.after_switch)


def _fmt(x: float, digits: int = 3) -> str:
    if not np.isfinite(x):
        return "-" if np.isnan(x) else "inf"
    return f"{x:.{digits}f}"


def format_rows(rows: Sequence[Row], segments: Sequence[str] | None = None, label: str = "") -> str:
    """A table of rows (segments in :data:`SEGMENTS` order, or those given)."""
    keep = [r for r in rows if segments is None or r.segment in segments]
    head = (f"{label:28s} {'segment':9s} {'eff':>6s} {'+-se':>6s} {'NEES':>7s} {'+-se':>6s} "
            f"{'cover':>6s} {'+-se':>5s} {'RMSE':>9s} {'n_eff':>7s} {'tau s':>7s} {'runs':>4s}")
    lines = [head]
    for r in keep:
        s = r.score
        lines.append(
            f"{r.estimator:28s} {r.segment:9s} {_fmt(r.efficiency):>6s} {_fmt(r.efficiency_se):>6s} "
            f"{_fmt(s.nees):>7s} {_fmt(s.nees_se):>6s} {_fmt(s.coverage):>6s} {_fmt(s.coverage_se):>5s} "
            f"{s.rmse:9.4g} {s.n_eff:7.0f} {s.tau:7.1f} {r.runs:4d}")
    return "\n".join(lines)


def format_result(result: BenchmarkResult, segments: Sequence[str] | None = None, with_method: bool = True) -> str:
    """The method, then a title and the position table of one benchmark."""
    title = f"{result.scenario}: {result.runs} runs of {result.duration:g} s"
    cost = ", ".join(f"{n} {1e6 * result.wall_s[n] / max(result.samples, 1):.0f}" for n in result.contenders)
    parts = [method(result.spec)] if with_method else []
    parts += [title, format_rows(result.position, segments), f"(us per sample: {cost})"]
    return "\n".join(parts)
