"""Timestamped CSV rows (an IMU log, a wheel odometer, any logger) to samples of a chosen kind.

The file has a header row naming its columns. One column is the time, ``t = time * time_scale +
time_offset`` seconds on the vehicle's common time base (``time_scale`` 1e-9 for nanosecond
stamps); the ``value_columns`` are the sample's axes, in order, each multiplied by ``value_scale``
(e.g. 9.80665 for accelerations logged in g); optional ``std_columns`` give the ``std`` hint.
Rows with a missing or non-numeric cell, a non-finite number, or a time not after the previous
row's are skipped and counted by reason, never raised.
"""

from __future__ import annotations

import csv
import math
from collections import Counter
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field

from adaptnav.types import SENSOR_KINDS, SensorSample


@dataclass
class CsvSamples:
    """Reads rows (see the module docstring)."""

    kind: str
    time_column: str
    value_columns: Sequence[str]
    std_columns: Sequence[str] = ()
    time_scale: float = 1.0
    time_offset: float = 0.0
    value_scale: float = 1.0
    delimiter: str = ","
    counts: Counter[str] = field(default_factory=Counter)

    def __post_init__(self) -> None:
        if self.kind not in SENSOR_KINDS:
            raise ValueError(f"kind {self.kind!r}: one of {', '.join(SENSOR_KINDS)}")
        if not self.value_columns:
            raise ValueError("name at least one value column")
        if self.std_columns and len(self.std_columns) != len(self.value_columns):
            raise ValueError("give one std column per value column, or none")
        if not all(math.isfinite(x) and x != 0 for x in (self.time_scale, self.value_scale)):
            raise ValueError("time_scale and value_scale must be finite and non-zero")
        if not math.isfinite(self.time_offset):
            raise ValueError("time_offset must be finite")

    def samples(self, lines: Iterable[str]) -> Iterator[SensorSample]:
        """The samples of a CSV file's lines (the first is the header)."""
        reader = csv.reader(lines, delimiter=self.delimiter)
        try:
            header = [name.strip() for name in next(reader)]
        except StopIteration:
            return
        wanted = [self.time_column, *self.value_columns, *self.std_columns]
        missing = [name for name in wanted if name not in header]
        if missing:
            raise ValueError(f"CSV header has no column {', '.join(map(repr, missing))} (it has {header})")
        index = [header.index(name) for name in wanted]
        n = len(self.value_columns)
        last_t = -math.inf
        seq = 0
        for row in reader:
            if not row or (len(row) == 1 and not row[0].strip()):
                continue
            try:
                cells = [float(row[i]) for i in index]
            except (IndexError, ValueError):
                self.counts["malformed"] += 1
                continue
            if not all(math.isfinite(c) for c in cells):
                self.counts["non_finite"] += 1
                continue
            t = cells[0] * self.time_scale + self.time_offset
            if not t > last_t:
                self.counts["not_increasing"] += 1
                continue
            last_t = t
            value = tuple(c * self.value_scale for c in cells[1:1 + n])
            std = tuple(abs(c) * abs(self.value_scale) for c in cells[1 + n:]) or None
            self.counts["rows"] += 1
            yield SensorSample(t, self.kind, value, seq=seq, std=std)
            seq += 1
