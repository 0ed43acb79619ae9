"""A one-line progress display on a terminal stream (used by offline replay)."""

from __future__ import annotations

import time
from collections.abc import Iterable, Iterator
from typing import TextIO, TypeVar

T = TypeVar("T")


def track(items: Iterable[T], total: int | None, stream: TextIO, label: str = "replay",
          interval_s: float = 0.25) -> Iterator[T]:
    """Yield ``items`` unchanged, redrawing ``label: 45% (12345/27000)`` on ``stream`` now and then.

    The wall clock only paces the display; it never touches the items. The line is completed
    with a newline when the items run out (or the consumer stops).
    """
    count = 0
    next_draw = time.monotonic() + interval_s

    def draw() -> None:
        share = f"{100 * count / total:3.0f}% " if total else ""
        stream.write(f"\r{label}: {share}({count}{f'/{total}' if total else ''} messages)")
        stream.flush()

    try:
        for item in items:
            yield item
            count += 1
            if not count & 1023 and time.monotonic() >= next_draw:
                draw()
                next_draw = time.monotonic() + interval_s
    finally:
        draw()
        stream.write("\n")
        stream.flush()
