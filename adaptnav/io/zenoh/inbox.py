"""The daemon's one bounded queue: many threads put, one worker takes everything waiting.

Zenoh callbacks and the daemon's feeder threads only stamp and :meth:`Inbox.put` (docs/design.md,
principle 7); an item may stand for several messages (a feeder's batch), counted by its
``weight``. The worker :meth:`Inbox.take` s all that is waiting at once (up to a batch), so that
the ingest can parse, feed and encode a batch in one go. Memory stays bounded by ``capacity``
messages (plus a reserve the caller may grant to rare control items).

Two ways in: :meth:`Inbox.put` waits while the inbox is full (back-pressure on the putting thread:
for threads of the caller's own); :meth:`Inbox.offer` never waits and says whether the item went in,
so that a full inbox sheds explicitly and counts it. A Zenoh callback must not wait: a callback
blocked for longer than the link lease makes Zenoh close the link, and everything in flight on it is
lost with no count at all (measured: 39,029 of 60,000 samples under a sustained overload). Counters
say how deep the queue got, how often a put waited and how many items were shed.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Generic, TypeVar

T = TypeVar("T")


@dataclass
class InboxStats:
    """Counts kept by the inbox (they only grow, except ``depth``)."""

    put: int = 0
    taken: int = 0
    blocked: int = 0
    """Puts that had to wait for room (back-pressure on the publishers)."""
    blocked_s: float = 0.0
    """Total time putting threads waited."""
    max_depth: int = 0
    shed: int = 0
    """Items :meth:`Inbox.offer` refused because the inbox was full (their weights)."""


class Inbox(Generic[T]):
    """A bounded multi-producer, single-consumer queue with batch takes (see the module docstring)."""

    def __init__(self, capacity: int) -> None:
        if capacity < 1:
            raise ValueError(f"inbox capacity must be >= 1, got {capacity}")
        self.capacity = capacity
        self.stats = InboxStats()
        self._items: deque[tuple[T, int]] = deque()
        self._depth = 0
        """The weight of what is waiting."""
        self._lock = threading.Lock()
        self._not_empty = threading.Condition(self._lock)
        self._not_full = threading.Condition(self._lock)

    def __len__(self) -> int:
        """Messages waiting (the weights of the items)."""
        return self._depth

    def put(self, item: T, weight: int = 1) -> None:
        """Append ``item`` (standing for ``weight`` messages), waiting while the inbox is full."""
        with self._lock:
            if self._depth and self._depth + weight > self.capacity:
                self.stats.blocked += 1
                started = time.monotonic()
                while self._depth and self._depth + weight > self.capacity:
                    self._not_full.wait()
                self.stats.blocked_s += time.monotonic() - started
            self._append(item, weight)

    def offer(self, item: T, weight: int = 1, reserve: int = 0) -> bool:
        """Append ``item`` if there is room (``reserve`` more than the capacity for this item); never
        waits. False, counted in ``stats.shed``, when the inbox is full."""
        with self._lock:
            if self._depth and self._depth + weight > self.capacity + reserve:
                self.stats.shed += weight
                return False
            self._append(item, weight)
            return True

    def _append(self, item: T, weight: int) -> None:
        """Append under the lock, count it, and wake the taker of an empty inbox."""
        self._items.append((item, weight))
        self._depth += weight
        self.stats.put += weight
        if self._depth > self.stats.max_depth:
            self.stats.max_depth = self._depth
        if len(self._items) == 1:
            self._not_empty.notify()

    def take(self, max_items: int, timeout: float) -> list[T]:
        """What is waiting, oldest first, up to ``max_items`` messages (at least one item); waits up to
        ``timeout`` s for the first item and returns ``[]`` if none came."""
        with self._lock:
            items = self._items
            if not items:
                self._not_empty.wait(timeout)
                if not items:
                    return []
            batch, weight = [], 0
            while items and (not batch or weight + items[0][1] <= max_items):
                item, w = items.popleft()
                batch.append(item)
                weight += w
            self._depth -= weight
            self.stats.taken += weight
            self._not_full.notify_all()
            return batch
