"""What ``adaptnav bench structure`` measures beyond efficiency: detection delays, missed detections,
false alarms, and the error excursion at every switch.

* **Detection delay** of an expected change (:class:`~adaptnav.apps.bench.structure_cases.Expected`):
  from its onset to the first event of its sensor that notices it (a fault or an alarm for a fault, a
  timeout for a dropout or an unannounced switch-off), in seconds and in the sensor's samples; a change
  not noticed before it ends is *missed*.
* **False alarm**: a fault or alarm event of a structure test (:data:`STRUCTURE_CODES`) of a sensor
  that has no fault at that time (from its onset to ``grace`` seconds after its end it is the fault's).
* **Excursion at a switch**: over the ``window`` seconds after each switch (a scheduled or announced
  switch, a fault's onset and end, and every structure decision the estimator published), the RMS of
  the position error over the RMS of the predicted standard deviation; the target is at most 3.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from adaptnav.apps.bench.structure_cases import NOTICED, STRUCTURE_CODES, Expected
from adaptnav.types import Event, EventType

EXCURSION_WINDOW = 60.0
"""Seconds after a switch over which its excursion is measured (about one time constant of the
book's position filter, T0 = 47 s, section 12.4)."""


@dataclass(frozen=True)
class Detection:
    expected: Expected
    delay: float | None
    """Seconds from the onset to the first event that noticed it; None: missed."""
    samples: int | None
    """The sensor's samples from the onset to that event, both included."""
    code: str | None


def detections(expected: Sequence[Expected], events: Iterable[Event], sample_times: dict[str, np.ndarray]
               ) -> list[Detection]:
    """When each expected change was first noticed by the events (``sample_times``: sensor -> its
    sample times)."""
    events = sorted(events, key=lambda e: e.t)
    out = []
    for x in expected:
        kinds = NOTICED[x.kind]
        hit = next((e for e in events if e.sensor == x.sensor and e.type in kinds and x.t0 <= e.t <= x.t1
                    and (x.kind == "dropout" or e.code in STRUCTURE_CODES)), None)
        if hit is None:
            out.append(Detection(x, None, None, None))
            continue
        t = sample_times.get(x.sensor, np.empty(0))
        n = int(((t >= x.t0) & (t <= hit.t)).sum())
        out.append(Detection(x, hit.t - x.t0, n, str(hit.code)))
    return out


def false_alarms(expected: Sequence[Expected], events: Iterable[Event], grace: float) -> list[Event]:
    """Structure-test fault and alarm events of sensors that have no fault at their time."""
    out = []
    for e in events:
        if e.type not in (EventType.FAULT, EventType.ALARM) or e.code not in STRUCTURE_CODES:
            continue
        if any(x.sensor == e.sensor and x.t0 <= e.t <= x.t1 + grace for x in expected if x.kind == "fault"):
            continue
        out.append(e)
    return out


def switch_times(expected: Sequence[Expected], events: Iterable[Event], scheduled: Iterable[float]) -> list[float]:
    """Every switch of a run: the scenario's switches and faults' ends, and the decisions published."""
    times = set(scheduled)
    for x in expected:
        times.update((x.t0, x.t1))
    for e in events:
        if e.type in (EventType.STRUCTURE, EventType.FAULT, EventType.RECOVERED):
            times.add(e.t)
    return sorted(times)


def worst_excursion(t: np.ndarray, err: np.ndarray, var: np.ndarray, switches: Iterable[float],
                    window: float = EXCURSION_WINDOW) -> tuple[float, float]:
    """The largest RMS(error) / RMS(predicted sigma) over ``window`` seconds after a switch, and when."""
    worst, when = 0.0, float("nan")
    for ts in switches:
        k = (t >= ts) & (t < ts + window)
        if k.sum() < 2:
            continue
        ratio = float(np.sqrt(np.mean(err[k] ** 2)) / np.sqrt(np.mean(var[k])))
        if ratio > worst:
            worst, when = ratio, ts
    return worst, when
