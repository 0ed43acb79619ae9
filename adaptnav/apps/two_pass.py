"""``adaptnav replay --two-pass``: tuning "with full use of information" (book §12.2), the offline bound
that current tuning is measured against.

Current tuning filters each sample with the parameters learned from the samples before it. With the
whole record at hand, each stretch of it can be filtered with what the whole of that stretch says:

1. the first pass replays the record with the ``auto`` tuner and notes, per vehicle, the parameters it
   had learned at the end of each stationary stretch (the stretches end where the tuner detected a
   change of a channel's noise level, at the change's estimated onset);
2. the second pass replays the record again from the start with tuning off, each stretch filtered with
   the parameters of the end of that stretch, handed to the filter before the stretch's first sample
   (after a sensor's first sample, for the sensors that join then).

The output has the same channels as an ordinary replay; its ParamReports say ``learned`` and carry the
first pass's standard errors. With constant parameters this is the re-filtering of the stored record
with the final estimates that the book describes; a smoother would do better still (its estimates use
later samples too), at the price of no longer being a filter.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path

from adaptnav.config import EngineConfig
from adaptnav.io.mcap.recording import RecordingError, RecordingWriter, read_recording, recording_axes
from adaptnav.models.state import MOTION, ParamState
from adaptnav.types import Code, Estimate, Event, EventType, Output
from adaptnav.wire.encode import encode_estimate, encode_output
from adaptnav.wire.ingest import Ingest
from adaptnav.wire.keys import parse_topic, topic


@dataclass(frozen=True)
class Stretch:
    """Parameters of one vehicle to use from sample time ``start`` on."""

    start: float
    params: ParamState


@dataclass
class TwoPassStats:
    """What the two passes did."""

    messages: int = 0
    samples: int = 0
    outputs: int = 0
    retunes_first_pass: int = 0
    stretches: dict[str, int] = field(default_factory=dict)
    """``prefix/vehicle`` -> stretches of stationary parameters found by the first pass."""
    wall_s: float = 0.0
    input_error: str | None = None


Plans = dict[tuple[str, str], list[Stretch]]


def _first_pass(input_path: str | os.PathLike[str], config: EngineConfig) -> tuple[Plans, int, int]:
    """Replay with the tuner; per (prefix, vehicle) the parameters at the end of each stretch."""
    ingest = Ingest(config)
    states: dict[tuple[str, str], list[tuple[float, ParamState]]] = {}
    retunes = 0
    samples = 0
    for m in read_recording(input_path):
        parts = parse_topic(m.topic)
        published = ingest.receive(m.topic, m.data, m.log_time_ns)
        if parts is None or parts.kind != "sensor":
            continue
        samples += 1
        retunes += sum(1 for p in published if type(p.output) is Event and p.output.type == EventType.RETUNE)
        engine = ingest.engine(parts.prefix)
        if engine is None:
            continue
        v = engine.vehicles.get(parts.vehicle)
        if v is not None:
            key = (parts.prefix, parts.vehicle)
            hist = states.setdefault(key, [])
            if not hist or hist[-1][1] is not v.params:
                hist.append((m.log_time_ns / 1e9, v.params))
    marks: dict[tuple[str, str], list[tuple[float, float]]] = {}
    """(prefix, vehicle) -> (detection time, estimated onset) of each change the tuner detected."""
    for prefix, engine in ingest.engines.items():
        for name, v in engine.vehicles.items():
            changes = getattr(v.tuner, "changes", ())
            marks[prefix, name] = [(t, onset) for t, onset, _ in changes]
    return _stretches(states, marks), retunes, samples


def _stretches(states: dict[tuple[str, str], list[tuple[float, ParamState]]],
               marks: dict[tuple[str, str], list[tuple[float, float]]]) -> dict[tuple[str, str], list[Stretch]]:
    """Per vehicle: the stretch boundaries (estimated onsets of detected changes) and, for each stretch,
    the last parameters in use before the next change was detected (or at the end)."""
    out: dict[tuple[str, str], list[Stretch]] = {}
    for key, hist in states.items():
        changes = sorted(marks.get(key, []))
        bounds = [float("-inf")] + [onset for _, onset in changes]
        detected = [t for t, _ in changes] + [float("inf")]
        stretches = []
        for start, until in zip(bounds, detected, strict=True):
            before = [p for t, p in hist if t < until]
            if before:
                stretches.append(Stretch(start, before[-1]))
        out[key] = stretches
    return out


class TwoPassEngine:
    """The two passes on plain engine inputs, for the benchmarks (no recording): :meth:`feed` and
    :meth:`command` keep the inputs and return nothing; :meth:`finish` runs both passes and returns the
    second pass's outputs."""

    def __init__(self, config: EngineConfig | None = None) -> None:
        self.config = config or EngineConfig()
        self._inputs: list[tuple[str, str | None, object]] = []

    def feed(self, vehicle: str, sensor: str, sample: object) -> list[Output]:
        self._inputs.append((vehicle, sensor, sample))
        return []

    def command(self, vehicle: str, command: object) -> list[Output]:
        self._inputs.append((vehicle, None, command))
        return []

    def finish(self) -> list[Output]:
        from adaptnav.engine import Engine

        base = self.config
        first = Engine(base.model_copy(update={"tuning": "auto"}))
        states: dict[tuple[str, str], list[tuple[float, ParamState]]] = {}
        for vehicle, sensor, item in self._inputs:
            if sensor is None:
                first.command(vehicle, item)  # type: ignore[arg-type]
                continue
            first.feed(vehicle, sensor, item)  # type: ignore[arg-type]
            v = first.vehicles.get(vehicle)
            if v is not None:
                hist = states.setdefault(("", vehicle), [])
                if not hist or hist[-1][1] is not v.params:
                    hist.append((item.t, v.params))  # type: ignore[attr-defined]
        marks = {("", name): [(t, onset) for t, onset, _ in getattr(v.tuner, "changes", ())]
                 for name, v in first.vehicles.items()}
        plans = _stretches(states, marks)
        second = Engine(base.model_copy(update={"tuning": "fixed"}))
        applied: dict[str, tuple[int, frozenset[str]]] = {}
        out: list[Output] = []
        for vehicle, sensor, item in self._inputs:
            if sensor is None:
                out += second.command(vehicle, item)  # type: ignore[arg-type]
                continue
            out += second.feed(vehicle, sensor, item)  # type: ignore[arg-type]
            plan = plans.get(("", vehicle))
            v = second.vehicles.get(vehicle)
            if not plan or v is None:
                continue
            t = item.t  # type: ignore[attr-defined]
            index = max(i for i, s in enumerate(plan) if s.start <= t or i == 0)
            sensors = frozenset(v.params.sensors)
            if applied.get(vehicle) != (index, sensors):
                applied[vehicle] = (index, sensors)
                out += _hand_over(v, plan[index].params, t)
        self._inputs = []
        return out


def two_pass_replay(input_path: str | os.PathLike[str], output_path: str | os.PathLike[str],
                    config: EngineConfig | None = None) -> TwoPassStats:
    """Replay ``input_path`` twice (see the module docstring) and write the second pass to
    ``output_path`` (completely or not at all). Raises :class:`RecordingError` if the input cannot be
    read at all."""
    started = time.perf_counter()
    base = config or EngineConfig()
    stats = TwoPassStats()
    learning = base if base.tuning == "auto" else base.model_copy(update={"tuning": "auto"})
    stretches, stats.retunes_first_pass, _ = _first_pass(input_path, learning)
    stats.stretches = {f"{p}/{v}": len(s) for (p, v), s in stretches.items()}
    fixed = base.model_copy(update={"tuning": "fixed"})
    ingest = Ingest(fixed)
    axes = recording_axes(input_path) | {v: list(c.axes) for v, c in fixed.vehicles.items() if c.axes}
    output = Path(output_path)
    partial = output.with_name(output.name + ".partial")
    applied: dict[tuple[str, str], tuple[int, frozenset[str]]] = {}
    """(prefix, vehicle) -> (index of the stretch in use, sensors it was handed for)."""
    try:
        with RecordingWriter(partial, axes=axes) as writer:
            try:
                for m in read_recording(input_path):
                    stats.messages += 1
                    parts = parse_topic(m.topic)
                    for p in ingest.receive(m.topic, m.data, m.log_time_ns):
                        writer.write(p.key, p.payload, m.log_time_ns, m.log_time_ns)
                        stats.outputs += 1
                    if parts is None or parts.kind != "sensor":
                        continue
                    stats.samples += 1
                    key = (parts.prefix, parts.vehicle)
                    plan = stretches.get(key)
                    engine = ingest.engine(parts.prefix)
                    v = engine.vehicles.get(parts.vehicle) if engine is not None else None
                    if not plan or v is None:
                        continue
                    t = m.log_time_ns / 1e9
                    index = max(i for i, s in enumerate(plan) if s.start <= t or i == 0)
                    sensors = frozenset(v.params.sensors)
                    if applied.get(key) == (index, sensors):
                        continue
                    applied[key] = (index, sensors)
                    outs = _hand_over(v, plan[index].params, t)
                    for o in outs:
                        kind, payload = _encoded(o)
                        writer.write(topic(parts.prefix, parts.vehicle, kind), payload, m.log_time_ns, m.log_time_ns)
                        stats.outputs += 1
            except RecordingError as e:
                if stats.messages == 0:
                    raise
                stats.input_error = str(e)
        os.replace(partial, output)
    except BaseException:
        partial.unlink(missing_ok=True)
        raise
    stats.wall_s = time.perf_counter() - started
    return stats


def _hand_over(v, learned: ParamState, t: float) -> list[Output]:
    """Hand a vehicle of the second pass the first pass's parameters for the sensors it has."""
    sensors = {s: per_axis for s, per_axis in learned.sensors.items() if s in v.params.sensors}
    se = {k: val for k, val in learned.se.items() if k[0] == MOTION or k[0] in sensors}
    n = {k: val for k, val in learned.n.items() if k[0] == MOTION or k[0] in sensors}
    return v.set_params(learned.motion, sensors, t, "two-pass: the parameters the first pass learned for this stretch",
                        "learned", se, n, None, Code.LEARNED)


def _encoded(o: Output) -> tuple[str, bytes]:
    if type(o) is Estimate:
        return "estimate", encode_estimate(o)
    return encode_output(o)
