"""The reorder history: the samples of the last seconds with the vehicle's state before each, to go
back to.

A sample older than the newest one processed (samples of different sensors arrive out of time order,
e.g. in a live recording ordered by receive time) is taken in its time order: the vehicle goes back
to its state before the first later sample (:meth:`ReorderHistory.take_later`), takes the late one,
then the later ones again. An entry is *final* once it leaves the history: nothing can make the
vehicle take it again, and only then do the roles that must see every sample once, in time order
(the tuner, the accuracy self-check), see it.

Entries hold references, not copies: the filter never changes an array in place, so keeping a state
costs a tuple.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

from adaptnav.types import SensorSample


class Entry:
    """One processed sample: its time, sensor, the sample, the vehicle's state before it (``mark``),
    and what its (last) processing did (``result``, filled in after processing)."""

    __slots__ = ("mark", "result", "sample", "sensor", "t")

    def __init__(self, t: float, sensor: str, sample: SensorSample, mark: Any) -> None:
        self.t = t
        self.sensor = sensor
        self.sample = sample
        self.mark = mark
        self.result: Any = None


class ReorderHistory:
    """The entries of the last ``window`` seconds of sample time, oldest first."""

    def __init__(self, window: float) -> None:
        self.window = window
        self.entries: deque[Entry] = deque()
        self.floor = -math.inf
        """No sample older than this can be taken in its time order any more."""

    @property
    def enabled(self) -> bool:
        return self.window > 0.0

    def can_reorder(self, t: float) -> bool:
        """Whether a sample at ``t`` (older than the newest one) can still be taken in its time order."""
        return self.enabled and t >= self.floor

    def record(self, entry: Entry) -> list[Entry]:
        """Keep ``entry`` (the newest); returns the entries that fall out of the window (final)."""
        entries = self.entries
        entries.append(entry)
        final = []
        horizon = entry.t - self.window
        while entries[0].t < horizon:
            old = entries.popleft()
            self.floor = old.t
            final.append(old)
        return final

    def take_later(self, t: float) -> list[Entry]:
        """Remove and return (oldest first) the entries later than ``t``."""
        later: list[Entry] = []
        entries = self.entries
        while entries and entries[-1].t > t:
            later.append(entries.pop())
        later.reverse()
        return later

    def clear(self, t: float | None) -> list[Entry]:
        """Forget every entry (no going back across a change of the model); returns them (final)."""
        final = list(self.entries)
        self.entries.clear()
        if t is not None:
            self.floor = max(self.floor, t)
        return final
