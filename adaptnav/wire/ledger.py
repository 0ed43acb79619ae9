"""The ``seq`` numbers of samples a daemon shed (its queue full), to tell their gap from a loss.

A sensor that numbers its samples (wire-v1 ``seq``) lets the receiver see samples that never came: a
gap. A sample the daemon refused itself, because its input queue was full, leaves the same gap but is
counted already, as shed (an ``overload`` event). The ledger keeps the shed numbers per key until the
gap they leave is seen, so that only the rest of a gap counts as lost in transport.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable

MAX_KEYS = 65_536
MAX_SHED = 65_536
"""Shed numbers kept per key (the oldest forgotten first)."""


class ShedLedger:
    """Per key, the ``seq`` numbers of samples the daemon shed, until the gap they leave is seen: a gap
    ``(after, before)`` is explained by the shed numbers between the two (bounded: at most
    :data:`MAX_KEYS` keys and :data:`MAX_SHED` numbers per key, the oldest forgotten first)."""

    def __init__(self) -> None:
        self._seqs: dict[object, deque[int]] = {}

    def __bool__(self) -> bool:
        return bool(self._seqs)

    def add(self, key: object, seqs: Iterable[int]) -> None:
        kept = self._seqs.get(key)
        if kept is None:
            if len(self._seqs) >= MAX_KEYS:
                self._seqs.clear()
            kept = self._seqs[key] = deque(maxlen=MAX_SHED)
        kept.extend(seqs)

    def explained(self, key: object, after: int | None, before: int) -> int:
        """How many shed numbers lie strictly between ``after`` and ``before``; those up to ``before``
        are forgotten (they can explain no later gap)."""
        kept = self._seqs.get(key)
        if kept is None:
            return 0
        count = 0
        while kept and kept[0] <= before:
            seq = kept.popleft()
            count += after is not None and after < seq < before
        if not kept:
            del self._seqs[key]
        return count
