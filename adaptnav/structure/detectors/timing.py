"""A clock jump: a sample interval off its sensor's grid.

A sensor samples at a steady rate; a dropout makes the interval a whole number of periods, a jump
of the sensor's clock does not. An interval whose ratio to the typical one lies more than
:data:`TOLERANCE` from a whole number (up to :data:`MAX_PERIODS` periods, beyond which the grid is no
longer known well enough), or is shorter than 1 - TOLERANCE periods, is a time jump. The period is
learned from the intervals that are on the grid only (:func:`learn`), so one jump does not move it.
"""

from __future__ import annotations

TOLERANCE = 0.25
"""The jitter a sample time may have, in periods."""
MAX_PERIODS = 10


LEARNING = 0.05
"""Weight of a new on-grid interval in the learned period."""


def learn(period: float, interval: float) -> float:
    """The period after an interval (0: not known yet): an interval on the grid of n periods moves
    it towards interval / n; one off the grid leaves it as it is."""
    if interval <= 0.0:
        return period
    if period <= 0.0:
        return interval
    if is_jump(interval, period):
        return period
    n = max(1, round(interval / period))
    return period + LEARNING * (interval / n - period)


def is_jump(interval: float, typical: float | None) -> bool:
    """Whether an interval of ``interval`` seconds contradicts the ``typical`` one."""
    if typical is None or typical <= 0.0:
        return False
    ratio = interval / typical
    if ratio < 1.0 - TOLERANCE:
        return True
    if ratio > MAX_PERIODS:
        return False
    return abs(ratio - round(ratio)) > TOLERANCE
