"""Which sensor the inconsistent pairs point at (the book's logic device, (12.19), Fig. 12.13).

"If two of the differences exceed the tolerance while the third is small, meter 2 is faulty": a
single failure makes every pair that contains the faulty sensor inconsistent and leaves the others
consistent. Among the sensors in use, the one that belongs to the most inconsistent pairs, two at
least and strictly more than any other sensor, is isolated; the sensors it disagrees with are the
voters. A lone inconsistent pair can name no culprit: it is an unresolved *conflict* at once when no
third sensor is in use, and after ``vote_wait`` seconds when a third sensor is in use but takes no
side (it cannot tell, e.g. a gyro-inertial system whose errors have grown).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import NamedTuple

from adaptnav.structure.pairs import PairAlarm


class Isolation(NamedTuple):
    sensor: str
    voters: tuple[str, ...]
    """The sensors it disagrees with."""
    agreeing: tuple[str, ...]
    """The other sensors in use, which agree with each other."""
    onset: float
    alarms: tuple[PairAlarm, ...]


class Conflict(NamedTuple):
    sensors: tuple[str, str]
    onset: float
    alarm: PairAlarm
    third: tuple[str, ...]
    """Sensors in use that could not take sides."""


def vote(alarms: Mapping[tuple[str, str], PairAlarm], in_use: Iterable[str], t: float, vote_wait: float
         ) -> Isolation | Conflict | None:
    """The decision the inconsistent pairs among the sensors ``in_use`` support at time ``t``."""
    used = [s for s in in_use]
    live = {pair: alarm for pair, alarm in alarms.items() if pair[0] in used and pair[1] in used}
    if not live:
        return None
    counts: dict[str, int] = {}
    for a, b in live:
        counts[a] = counts.get(a, 0) + 1
        counts[b] = counts.get(b, 0) + 1
    top = max(counts.values())
    leaders = [s for s, c in counts.items() if c == top]
    if top >= 2 and len(leaders) == 1:
        culprit = leaders[0]
        mine = {pair: alarm for pair, alarm in live.items() if culprit in pair}
        voters = tuple(sorted(a if b == culprit else b for a, b in mine))
        agreeing = tuple(s for s in used if s != culprit and s not in voters)
        onset = min(alarm.onset for alarm in mine.values())
        return Isolation(culprit, voters, agreeing, onset, tuple(mine[p] for p in sorted(mine)))
    for pair in sorted(live, key=lambda p: live[p].t):
        alarm = live[pair]
        third = tuple(s for s in used if s not in pair)
        if not third or t - alarm.t >= vote_wait:
            return Conflict(pair, alarm.onset, alarm, third)
    return None
