"""Samples lost in transport, seen from the gaps in each sensor's ``seq`` (wire-v1 SensorSample).

A publisher that numbers its samples lets the daemon tell how many never arrived: a publisher that
was hung (SIGSTOP) and continued, a link that broke and came back, a daemon restart. The
tracker reads only the ``seq`` field of a payload (msgspec skips the rest), remembers the last one
per sensor key (bounded: at most :data:`MAX_KEYS` keys; beyond that it starts afresh) and reports
each gap once. A ``seq`` that goes back (a publisher restarted) starts the count again.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import NamedTuple

import msgspec

from adaptnav.wire.ledger import ShedLedger

MAX_KEYS = 65_536


class _Seq(msgspec.Struct):
    seq: int | None = None


_decode = msgspec.json.Decoder(_Seq).decode


class Gap(NamedTuple):
    """``lost`` samples between two received ones, ``after`` and ``before`` their seq numbers, less
    the ``shed`` ones the daemon refused itself (counted as shed, not lost)."""

    key: str
    after: int
    before: int
    shed: int = 0

    @property
    def lost(self) -> int:
        return self.before - self.after - 1 - self.shed


def seq_of(data: bytes) -> int | None:
    """The ``seq`` of a sample payload, if it has a usable one (only that field is read)."""
    try:
        seq = _decode(data).seq
    except (msgspec.DecodeError, msgspec.ValidationError):
        return None
    return seq if seq is not None and seq >= 0 else None


class SeqTracker:
    """Per sensor key, the last ``seq`` seen and the total lost."""

    def __init__(self) -> None:
        self._last: dict[str, int] = {}
        self._shed = ShedLedger()
        self.lost = 0

    def shed(self, key: str, seqs: Iterable[int]) -> None:
        """Samples of sensor ``key`` with these ``seq`` numbers were shed by the daemon: a gap they
        leave is theirs, not a loss."""
        self._shed.add(key, seqs)

    def see(self, key: str, data: bytes) -> Gap | None:
        """Note one sample payload on sensor ``key``; the gap before it, if samples are missing."""
        seq = seq_of(data)
        if seq is None:
            return None
        last = self._last.get(key)
        if last is None and len(self._last) >= MAX_KEYS:
            self._last.clear()
        self._last[key] = seq
        shed = self._shed.explained(key, last, seq) if self._shed else 0
        if last is None or seq <= last + 1:
            return None
        gap = Gap(key, last, seq, shed)
        self.lost += gap.lost
        return gap if gap.lost > 0 else None
