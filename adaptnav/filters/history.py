"""The reorder history: the samples of the last seconds with the vehicle's state before them, to go
back to.

A sample older than the newest one processed (samples of different sensors arrive out of time order,
e.g. in a live recording ordered by receive time) is taken in its time order: the vehicle goes back
to its state before the first later sample (:meth:`ReorderHistory.take_since`), takes the late one,
then the later ones again. The structure policy may also ask to go further back, to take a faulty
sensor's samples out of the estimate since the fault's onset (its ``lookback``).

Every entry of the last ``window`` seconds keeps the state that taking it changed (``mark``: the
filters, and its sensor's timing and policy state); older entries keep only their sample and result,
except a *checkpoint* every ``checkpoint`` seconds, which keeps the whole state (``full``). Going back
past the window starts from the checkpoint before and takes the samples after it again, so memory
grows with the samples kept, not with the states. An entry is *final* once it leaves the history:
nothing can make the vehicle take it again, and only then do the roles that must see every sample
once, in time order (the tuner, the accuracy self-check), see it.

Entries hold references, not copies: the filter never changes an array in place, so keeping a state
costs a tuple.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

from adaptnav.types import SensorSample

CHECKPOINT = 1.0
"""Seconds of sample time between two entries that keep the whole state."""
MAX_ENTRIES = 100_000
"""Entries kept at most, whatever the lookback (older ones become final sooner)."""


class Entry:
    """One processed sample: its time, sensor, the sample, the state that taking it changed (``mark``,
    None once it is older than the window), the whole state before it if it is a checkpoint
    (``full``), and what its (last) processing did (``result``, filled in after processing)."""

    __slots__ = ("full", "mark", "result", "sample", "sensor", "t")

    def __init__(self, t: float, sensor: str, sample: SensorSample, mark: Any) -> None:
        self.t = t
        self.sensor = sensor
        self.sample = sample
        self.mark = mark
        self.full: Any = None
        self.result: Any = None

    def measured(self) -> SensorSample:
        """The sample at the entry's time (its stamp less its sensor's time offset), as the roles take it."""
        return self.sample if self.t == self.sample.t else self.sample._replace(t=self.t)


class ReorderHistory:
    """The entries of the last ``max(window, lookback)`` seconds of sample time, oldest first."""

    def __init__(self, window: float, lookback: float = 0.0, checkpoint: float = CHECKPOINT,
                 max_entries: int = MAX_ENTRIES) -> None:
        self.window = window
        self.keep = max(window, lookback)
        self.checkpoint = checkpoint
        self.max_entries = max_entries
        self.entries: deque[Entry] = deque()
        self._marked: deque[Entry] = deque()
        """The entries that still have their ``mark`` (those of the last ``window`` seconds)."""
        self._last_checkpoint = -math.inf
        self.floor = -math.inf
        """No sample older than this can be taken in its time order any more."""

    @property
    def enabled(self) -> bool:
        return self.keep > 0.0

    def can_reorder(self, t: float) -> bool:
        """Whether a sample at ``t`` (older than the newest one) can still be taken in its time order."""
        return self.enabled and t >= self.floor

    def wants_checkpoint(self, t: float) -> bool:
        """Whether an entry at ``t`` should keep the whole state (only when going back past the window
        is possible at all)."""
        return self.keep > self.window and (not self.entries or t >= self._last_checkpoint + self.checkpoint)

    def record(self, entry: Entry) -> list[Entry]:
        """Keep ``entry`` (the newest); returns the entries that leave the history (final)."""
        entries, marked = self.entries, self._marked
        entries.append(entry)
        marked.append(entry)
        if entry.full is not None:
            self._last_checkpoint = entry.t
        horizon = entry.t - self.window
        while marked[0].t < horizon:
            marked.popleft().mark = None
        final = []
        horizon = entry.t - self.keep
        while entries[0].t < horizon or len(entries) > self.max_entries or (
                entries[0].mark is None and entries[0].full is None):
            old = entries.popleft()
            if marked and marked[0] is old:
                marked.popleft()
            self.floor = old.t
            final.append(old)
        return final

    def take_since(self, t: float, inclusive: bool = False) -> tuple[list[Entry], list[Entry]]:
        """Remove the entries later than ``t`` (at or after it with ``inclusive``), and as many before
        as it takes to reach an entry with a state to go back to; returns (those before, those after),
        each oldest first. The vehicle goes back to the state before the first of them."""
        entries, marked = self.entries, self._marked
        later: list[Entry] = []
        while entries and (entries[-1].t >= t if inclusive else entries[-1].t > t):
            e = entries.pop()
            if marked and marked[-1] is e:
                marked.pop()
            later.append(e)
        later.reverse()
        earlier: list[Entry] = []
        first = later[0] if later else None
        while first is not None and first.mark is None and first.full is None and entries:
            first = entries.pop()
            if marked and marked[-1] is first:
                marked.pop()
            earlier.append(first)
        earlier.reverse()
        self._last_checkpoint = next((e.t for e in reversed(entries) if e.full is not None), -math.inf)
        return earlier, later

    def restore(self, entries: list[Entry], floor: float) -> None:
        """Hold ``entries`` (oldest first, as :attr:`entries` held them) and ``floor`` again."""
        self.entries = deque(entries)
        self._marked = deque(e for e in entries if e.mark is not None)
        self._last_checkpoint = next((e.t for e in reversed(entries) if e.full is not None), -math.inf)
        self.floor = floor

    def clear(self, t: float | None) -> list[Entry]:
        """Forget every entry (no going back across a change of the model); returns them (final)."""
        final = list(self.entries)
        self.entries.clear()
        self._marked.clear()
        self._last_checkpoint = -math.inf
        if t is not None:
            self.floor = max(self.floor, t)
        return final
