"""The common base grid: every sensor's samples averaged over cells of one length (book §12.2: the
channels are brought to one time base before their correlations are estimated).

The grid's cell length T is the longest sample period among the grid's sensors, and the cells are
centred on the samples of that slowest sensor, so that jitter never moves its samples between cells.
A faster sensor's cell value is the mean of its samples in the cell: for a white intensity sigma2 its
noise variance is sigma2 / T whatever the rate (wire-v1; docs/design.md, principle 5), which is what makes the
channels comparable. A sensor whose period is more than :data:`SPARSE_RATIO` times the fastest one's
(a fix every few minutes next to a 1 Hz meter) is not on the grid: its parameters come from its
innovations (:mod:`.matching`).

Each sample costs a few additions (O(1)); a cell is handed on when the first sample of a later cell
arrives. Periods are learned from the first intervals of each sensor (no configuration needed).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

PERIOD_SAMPLES = 3
"""Intervals of a sensor from which its period is taken (their median)."""
SPARSE_RATIO = 16.0
"""A sensor slower than this many times the fastest grid sensor is left off the grid."""
COMPLETE_SHARE = 0.5
"""A sensor is complete in a cell with at least this share of the samples its period promises."""


@dataclass
class SensorClock:
    """What the grid knows of one sensor's timing."""

    intervals: list[float] = field(default_factory=list)
    last_t: float | None = None
    period: float | None = None

    def tick(self, t: float) -> bool:
        """Record a sample time; True when the period has just become known."""
        if self.last_t is not None and self.period is None:
            dt = t - self.last_t
            if dt > 0.0:
                self.intervals.append(dt)
            if len(self.intervals) >= PERIOD_SAMPLES:
                s = sorted(self.intervals)
                self.period = s[len(s) // 2]
                self.last_t = t
                return True
        self.last_t = t
        return False


class Plan:
    """The grid in force: its sensors (in name order), cell length and origin."""

    __slots__ = ("T", "expected", "index", "inv_T", "sensors", "t_ref")

    def __init__(self, sensors: Sequence[str], periods: dict[str, float], t_ref: float) -> None:
        self.sensors = tuple(sorted(sensors))
        self.T = max(periods[s] for s in self.sensors)
        self.inv_T = 1.0 / self.T
        self.t_ref = t_ref
        self.index = {s: i for i, s in enumerate(self.sensors)}
        self.expected = {s: max(1.0, COMPLETE_SHARE * self.T / periods[s]) for s in self.sensors}

    def cell(self, t: float) -> int:
        return math.floor((t - self.t_ref) * self.inv_T + 0.5)


CellSink = Callable[[int, tuple[str, ...], list[list[float]], "Plan"], None]
"""Receives a closed cell: its index, the complete sensors, their means per axis
(``means[axis][i]`` for ``sensors[i]``) and the plan."""


class CellGrid:
    """Cell means of one vehicle's sensors; closed cells go to ``sink``."""

    def __init__(self, axes: int, sink: CellSink) -> None:
        self.axes = axes
        self.sink = sink
        self.clocks: dict[str, SensorClock] = {}
        self.plan: Plan | None = None
        self.plans = 0
        """How many plans there have been (a new plan starts new channel-set statistics)."""
        self._k: int | None = None
        self._sums: dict[str, list[float]] = {}
        self._counts: dict[str, int] = {}

    def tick(self, sensor: str, t: float) -> None:
        """The time of a sample of ``sensor`` (every used one, also one whose value is left out, a
        repeat): its clock learns the sensor's period from them."""
        clock = self.clocks.get(sensor)
        if clock is None:
            clock = self.clocks[sensor] = SensorClock()
        if clock.tick(t):
            self._replan(sensor, t)

    def add(self, sensor: str, t: float, value: Sequence[float]) -> None:
        """One used, final sample (in time order across sensors)."""
        self.tick(sensor, t)
        plan = self.plan
        if plan is None or sensor not in plan.index:
            return
        k = plan.cell(t)
        if k != self._k:
            if self._k is not None and k < self._k:
                return
            self._close()
            self._k = k
        s = self._sums.get(sensor)
        if s is None:
            self._sums[sensor] = list(value)
            self._counts[sensor] = 1
        else:
            for a, v in enumerate(value):
                s[a] += v
            self._counts[sensor] += 1

    def _close(self) -> None:
        plan = self.plan
        if self._k is None or plan is None or not self._counts:
            self._sums.clear()
            self._counts.clear()
            return
        complete = [s for s in plan.sensors if self._counts.get(s, 0) >= plan.expected[s]]
        if complete:
            means = [[self._sums[s][a] / self._counts[s] for s in complete] for a in range(self.axes)]
            self.sink(self._k, tuple(complete), means, plan)
        self._sums.clear()
        self._counts.clear()

    def _replan(self, sensor: str, t: float) -> None:
        """A sensor's period became known: the grid takes in every sensor whose period is known and not
        sparse; a new plan starts at the next cell of its slowest sensor."""
        periods = {s: c.period for s, c in self.clocks.items() if c.period is not None}
        fastest = min(periods.values())
        sensors = [s for s, p in periods.items() if p <= SPARSE_RATIO * fastest]
        old = self.plan
        if old is not None and tuple(sorted(sensors)) == old.sensors:
            return
        T = max(periods[s] for s in sensors)
        if old is not None and T == old.T and set(old.sensors) <= set(sensors):
            # a faster sensor joins the same grid: keep the origin
            t_ref = old.t_ref
        else:
            slowest = max(sensors, key=lambda s: periods[s])
            last = self.clocks[slowest].last_t
            t_ref = last if last is not None else t
        self._close()
        self._k = None
        self.plan = Plan(sensors, {s: periods[s] for s in sensors}, t_ref)
        self.plans += 1

    def sparse(self) -> list[str]:
        """Sensors with a known period that are not on the grid."""
        plan = self.plan
        return [s for s, c in self.clocks.items() if c.period is not None and (plan is None or s not in plan.index)]

    # -- persistence ---------------------------------------------------------------------------------
    def snapshot(self) -> dict:
        plan = self.plan
        return {
            "clocks": {s: [c.intervals, c.last_t, c.period] for s, c in self.clocks.items()},
            "plan": None if plan is None else [list(plan.sensors), {s: self.clocks[s].period for s in plan.sensors},
                                               plan.t_ref],
            "plans": self.plans, "k": self._k, "sums": self._sums, "counts": self._counts,
        }

    def restore(self, snap: dict) -> None:
        self.clocks = {s: SensorClock(list(v[0]), v[1], v[2]) for s, v in snap["clocks"].items()}
        p = snap["plan"]
        self.plan = None if p is None else Plan(p[0], p[1], p[2])
        self.plans = int(snap["plans"])
        self._k = snap["k"]
        self._sums = {s: list(v) for s, v in snap["sums"].items()}
        self._counts = {s: int(v) for s, v in snap["counts"].items()}
