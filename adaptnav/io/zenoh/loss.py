"""Samples lost in transport, seen from the gaps in each sensor's ``seq`` (wire-v1 SensorSample).

A publisher that numbers its samples lets the daemon tell how many never arrived: a publisher that
was hung (SIGSTOP) and continued, a link that broke and came back, a daemon restart. The
tracker reads only the ``seq`` field of a payload (msgspec skips the rest), remembers the last one
per sensor key (bounded: at most :data:`MAX_KEYS` keys; beyond that it starts afresh) and reports
each gap once. A ``seq`` that goes back (a publisher restarted) starts the count again.
"""

from __future__ import annotations

from typing import NamedTuple

import msgspec

MAX_KEYS = 65_536


class _Seq(msgspec.Struct):
    seq: int | None = None


_decode = msgspec.json.Decoder(_Seq).decode


class Gap(NamedTuple):
    """``lost`` samples between two received ones, ``after`` and ``before`` their seq numbers."""

    key: str
    after: int
    before: int

    @property
    def lost(self) -> int:
        return self.before - self.after - 1


class SeqTracker:
    """Per sensor key, the last ``seq`` seen and the total lost."""

    def __init__(self) -> None:
        self._last: dict[str, int] = {}
        self.lost = 0

    def see(self, key: str, data: bytes) -> Gap | None:
        """Note one sample payload on sensor ``key``; the gap before it, if samples are missing."""
        try:
            seq = _decode(data).seq
        except (msgspec.DecodeError, msgspec.ValidationError):
            return None
        if seq is None or seq < 0:
            return None
        last = self._last.get(key)
        if last is None and len(self._last) >= MAX_KEYS:
            self._last.clear()
        self._last[key] = seq
        if last is None or seq <= last + 1:
            return None
        gap = Gap(key, last, seq)
        self.lost += gap.lost
        return gap
