"""Segments of a run: the time windows over which estimates are scored separately.

An estimator can be good in steady state and poor right after its structure changed, while it learns,
or during a fault. Each segment is a list of half-open time windows [t0, t1):

* ``whole``: the whole record;
* ``learning``: the start, while parameters are still being learned (a fixed initial window, or up to
  the first ``retune`` event of a replay);
* ``switch``: a window after each change of structure: a sensor switched on or off (announced or not),
  a parameter step; in a replay, after each ``structure``, ``sensor_joined`` or ``sensor_left`` event;
* ``fault``: while a sensor's output is faulty (the scenario's fault windows; in a replay, from a
  ``fault`` or ``alarm`` event of a sensor to its ``recovered`` event);
* ``recovery``: a window after each fault ends;
* ``drift``: while a parameter ramps (the scenario's ramp changes, e.g. scenario 7's sigma drift);
* ``steady``: everything else.

Segments other than ``whole`` and ``steady`` may overlap. :func:`scenario_segments` reads them from a
scenario's schedule, :func:`event_segments` from the events a replay published.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from adaptnav.sim.scenario import Scenario, ScenarioVehicle
from adaptnav.types import Code, Event, EventType

Windows = list[tuple[float, float]]
SEGMENTS = ("whole", "steady", "learning", "switch", "fault", "recovery", "drift")
"""Segment names, in the order tables show them."""
TRANSIENT = ("learning", "switch", "fault", "recovery", "drift")
"""The segments that ``steady`` excludes."""


@dataclass(frozen=True)
class SegmentSpec:
    """How long the windows that have no natural end last (seconds)."""

    learning: float = 600.0
    """The initial learning window (when no ``retune`` event ends it earlier)."""
    after_switch: float = 300.0
    """The window after a switch, and after a fault ends (a few filter time constants: T0 = 47 s for
    the book's position meter, section 12.4, up to 500 s over its range)."""


DEFAULT_SPEC = SegmentSpec()


def merge(windows: Iterable[tuple[float, float]], start: float = -np.inf, end: float = np.inf) -> Windows:
    """Windows clipped to [start, end), sorted, overlapping ones merged, empty ones dropped."""
    clipped = sorted((max(a, start), min(b, end)) for a, b in windows)
    out: Windows = []
    for a, b in clipped:
        if b <= a:
            continue
        if out and a <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], b))
        else:
            out.append((a, b))
    return out


def complement(windows: Windows, start: float, end: float) -> Windows:
    """[start, end) less the (merged) windows."""
    out: Windows = []
    t = start
    for a, b in merge(windows, start, end):
        if a > t:
            out.append((t, a))
        t = max(t, b)
    if end > t:
        out.append((t, end))
    return out


def total(windows: Windows) -> float:
    """The summed length of (merged) windows."""
    return float(sum(b - a for a, b in merge(windows)))


def mask(t: np.ndarray, windows: Sequence[tuple[float, float]]) -> np.ndarray:
    """Which times fall in any of the windows [t0, t1)."""
    t = np.asarray(t, dtype=float)
    inside = np.zeros(t.shape, dtype=bool)
    for a, b in windows:
        inside |= (t >= a) & (t < b)
    return inside


def _complete(parts: dict[str, Windows], start: float, end: float) -> dict[str, Windows]:
    segments = {name: merge(parts.get(name, ()), start, end) for name in TRANSIENT}
    transient = [w for name in TRANSIENT for w in segments[name]]
    return {"whole": [(start, end)], "steady": complement(transient, start, end), **segments}


def vehicle_segments(vehicle: ScenarioVehicle, duration: float, spec: SegmentSpec = DEFAULT_SPEC
                     ) -> dict[str, Windows]:
    """The segments of one simulated vehicle over [0, duration), from its scenario entry."""
    parts: dict[str, Windows] = {"learning": [(0.0, spec.learning)], "switch": [], "fault": [],
                                 "recovery": [], "drift": []}
    W = spec.after_switch
    changes = [c for s in vehicle.sensors for c in s.changes] + list(vehicle.motion_changes)
    for c in changes:
        if c.t1 is None:
            parts["switch"].append((c.t0, c.t0 + W))
        else:
            parts["drift"].append((c.t0, c.t1))
    for s in vehicle.sensors:
        for t_on, t_off in s.windows(duration):
            for edge in (t_on, t_off):
                if 0.0 < edge < duration:
                    parts["switch"].append((edge, edge + W))
        for f in s.faults:
            t1 = duration if f.t1 is None else f.t1
            parts["fault"].append((f.t0, max(t1, np.nextafter(f.t0, np.inf))))
            if f.t1 is not None and f.t1 < duration:
                parts["recovery"].append((f.t1, f.t1 + W))
    return _complete(parts, 0.0, duration)


def scenario_segments(scenario: Scenario, spec: SegmentSpec = DEFAULT_SPEC) -> dict[str, dict[str, Windows]]:
    """The segments of every vehicle of a scenario (vehicle -> segment -> windows)."""
    return {v.name: vehicle_segments(v, scenario.duration, spec) for v in scenario.vehicles}


_NOT_FAULTS = frozenset({Code.TOLERANCE, Code.SELF_CHECK})
"""Alarm codes of the accuracy indication: they say nothing about a sensor's output."""


@dataclass
class _Episode:
    """A sensor's fault episode being read: since when, whether a ``fault`` event made it lasting (to its
    ``recovered``, else to the end), and the time of its last ``alarm``."""

    since: float
    lasting: bool
    last_alarm: float


def event_segments(events: Iterable[Event], start: float, end: float, spec: SegmentSpec = DEFAULT_SPEC
                   ) -> dict[str, Windows]:
    """The segments of one vehicle's record [start, end) from the events it published.

    * learning: from the start to the first ``retune`` event, or ``spec.learning`` seconds when there
      is none;
    * switch: ``spec.after_switch`` seconds after each ``structure``, ``sensor_joined`` or ``sensor_left``;
    * fault: from a sensor's ``fault`` or ``alarm`` event (accuracy alarms aside) to its next ``recovered``
      event; a ``fault`` that never recovers lasts to the end, an ``alarm`` that is not followed by a
      ``recovered`` lasts ``spec.after_switch`` seconds (an isolated outlier); an event more than that
      after the last alarm of an episode that is not lasting begins a new episode;
    * recovery: ``spec.after_switch`` seconds after each ``recovered``.
    """
    ordered = sorted(events, key=lambda e: e.t)
    retunes = [e.t for e in ordered if e.type == EventType.RETUNE]
    learning_end = retunes[0] if retunes else start + spec.learning
    W = spec.after_switch
    parts: dict[str, Windows] = {"learning": [(start, learning_end)], "switch": [], "fault": [],
                                 "recovery": [], "drift": []}
    episodes: dict[str | None, _Episode] = {}
    for e in ordered:
        if e.type in (EventType.STRUCTURE, EventType.SENSOR_JOINED, EventType.SENSOR_LEFT):
            parts["switch"].append((e.t, e.t + W))
        elif e.type == EventType.FAULT or (e.type == EventType.ALARM and e.code not in _NOT_FAULTS):
            ep = episodes.get(e.sensor)
            if ep is None or (not ep.lasting and e.t > ep.last_alarm + W):
                ep = episodes[e.sensor] = _Episode(e.t, False, e.t)
            if e.type == EventType.FAULT:
                ep.lasting = True
            else:
                ep.last_alarm = e.t
                parts["fault"].append((e.t, e.t + W))
        elif e.type == EventType.RECOVERED:
            ep = episodes.pop(e.sensor, None)
            if ep is not None:
                parts["fault"].append((ep.since, e.t))
            parts["recovery"].append((e.t, e.t + W))
    for ep in episodes.values():
        if ep.lasting:
            parts["fault"].append((ep.since, end))
    return _complete(parts, start, end)
