"""A stuck sensor: the same value, on every axis, in ``stuck_samples`` samples in a row.

Measurement noise never repeats a value exactly, so under the model the test never fires (the book's
"elements saturating" symptom, section 12.5, and a frozen output). The state is the last value, the
length of the run of identical values and the time of the first repeat (the first sample that says
nothing new).
"""

from __future__ import annotations

from typing import NamedTuple


class Stuck(NamedTuple):
    last: tuple[float, ...] | None
    run: int
    since: float


EMPTY = Stuck(None, 0, 0.0)


def step(state: Stuck, value: tuple[float, ...], t: float) -> Stuck:
    value = tuple(value)
    if state.last is not None and value == state.last:
        return Stuck(state.last, state.run + 1, t if state.run == 1 else state.since)
    return Stuck(value, 1, t)
