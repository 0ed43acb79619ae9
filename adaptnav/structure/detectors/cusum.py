"""Page's two-sided CUSUM on a stream of normalised innovations, one pair of sums per axis.

S+ = max(0, S+ + z - k) and S- = max(0, S- - z - k); an alarm when either exceeds h. The reference
value k is half the shift the test is tuned to (Page 1954), h follows from the stated false-alarm
rate (:func:`adaptnav.structure.thresholds.cusum_threshold`). Each increment is clipped to
+-:data:`CLIP` so that one spike cannot raise an alarm by itself (a Huber-type CUSUM; it only lowers
the in-control alarm rate). The onset of a change is estimated, after Page, as the time of the first
sample of the run of positive sums that ended in the alarm.
"""

from __future__ import annotations

from typing import NamedTuple

CLIP = 3.0
"""Largest |z| one sample adds to a sum."""


class Cusum(NamedTuple):
    """The sums per axis and the time each positive run began."""

    up: tuple[float, ...]
    down: tuple[float, ...]
    up_since: tuple[float, ...]
    down_since: tuple[float, ...]


class CusumAlarm(NamedTuple):
    axis: int
    direction: int
    """+1: the stream's mean rose; -1: it fell."""
    statistic: float
    onset: float


def initial(axes: int) -> Cusum:
    zeros = (0.0,) * axes
    return Cusum(zeros, zeros, zeros, zeros)


def step(state: Cusum, z: tuple[float, ...], t: float, k: float, h: float) -> tuple[Cusum, CusumAlarm | None]:
    """The sums after one more sample at ``t``; the alarm with the largest statistic, if any (the sums
    of an axis that alarms start again from zero)."""
    up, down, up_since, down_since = [], [], [], []
    alarm: CusumAlarm | None = None
    for a, v in enumerate(z):
        v = CLIP if v > CLIP else (-CLIP if v < -CLIP else v)
        u0, d0 = state.up[a], state.down[a]
        u = u0 + v - k
        d = d0 - v - k
        us = state.up_since[a] if u0 > 0.0 else t
        ds = state.down_since[a] if d0 > 0.0 else t
        if u > h and (alarm is None or u > alarm.statistic):
            alarm = CusumAlarm(a, +1, u, us)
        if d > h and (alarm is None or d > alarm.statistic):
            alarm = CusumAlarm(a, -1, d, ds)
        if u > h or d > h:
            u = d = 0.0
        up.append(u if u > 0.0 else 0.0)
        down.append(d if d > 0.0 else 0.0)
        up_since.append(us)
        down_since.append(ds)
    return Cusum(tuple(up), tuple(down), tuple(up_since), tuple(down_since)), alarm


def largest(state: Cusum) -> float:
    """The largest sum of any axis and direction (how close the test is to an alarm)."""
    return max(max(state.up), max(state.down))
