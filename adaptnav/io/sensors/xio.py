"""x-io Technologies IMU exports (x-IMU3, NGIMU) to samples of their accelerometers and barometer.

An export is a directory of CSV files, one per stream of the device, each with a header row:

* x-IMU3 (its GUI's export): ``Inertial.csv`` (``Timestamp (us)``, gyroscope, ``Accelerometer X (g)``
  ...) is the sensor ``accel``, the low-g accelerometer; ``HighGAccelerometer.csv`` (``Timestamp
  (us)``, ``X Axis (g)`` ...) is the sensor ``highg``, the high-g accelerometer of the same board;
* NGIMU: ``sensors.csv`` (``Time (s)``, gyroscope, ``Accelerometer X (g)`` ..., magnetometer,
  ``Barometer (hPa)``) holds the sensor ``accel`` and the sensor ``baro``.

Every stream keeps its own time stamps (seconds of the device clock; nothing is resampled), so two
accelerometers of one board arrive on their own clocks, as the book's independent meters of one
coordinate. Accelerations are the specific force along the chosen device axes in m/s^2 (g times
9.80665): the inertial accelerometer's output x = s'' + Omega^2 s + n (2.72) plus gravity. On
``gravity_axis`` (the axis that is vertical at rest; default ``z``) the standard gravity g0 is
subtracted, so what remains there is s'' plus a small constant (the local gravity's difference
from g0 and the accelerometer's bias), which the error model carries as its slow component, a
random constant (2.60). The barometer measures the vertical axis only: its samples are positions,
the height above the first sample's pressure level (:mod:`.barometer`). The NGIMU writes its
barometer (about 25 Hz) into every 50 Hz row, repeating the last reading until the next: a row
that repeats the previous row's pressure is taken as held and left out, so each reading keeps the
time of the row it first appears in (a new reading that happens to equal the last one is lost too,
rare at the file's 1e-4 hPa resolution against the sensor's noise).

Which streams: all the export holds that measure every chosen axis (the others are listed in
:attr:`XioExport.left_out`); or those named, each of which must. Rows that cannot be read are
skipped and counted per stream, as :class:`~adaptnav.io.sensors.csv_samples.CsvSamples` does.
"""

from __future__ import annotations

import heapq
from collections import Counter
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from adaptnav.io.sensors.barometer import pressure_height
from adaptnav.io.sensors.csv_samples import CsvSamples
from adaptnav.types import SensorSample

STANDARD_GRAVITY = 9.80665
"""g0, m/s^2: the unit g of the accelerometers' output."""

DEVICE_AXES = ("x", "y", "z")


@dataclass(frozen=True)
class XioStream:
    """One sensor of an export: its file, what it measures and the column of each device axis."""

    sensor: str
    file: str
    kind: str
    time_column: str
    time_scale: float
    columns: Mapping[str, str]
    repeats_readings: bool = False
    """The device writes its last reading into every row until the next one: a row whose value equals
    the previous row's is a repeat, not a measurement, and is left out (counted as ``held``)."""


def _axes(prefix: str, suffix: str = " (g)") -> dict[str, str]:
    return {a: f"{prefix}{a.upper()}{suffix}" for a in DEVICE_AXES}


XIMU3_STREAMS = (
    XioStream("accel", "Inertial.csv", "acceleration", "Timestamp (us)", 1e-6, _axes("Accelerometer ")),
    XioStream("highg", "HighGAccelerometer.csv", "acceleration", "Timestamp (us)", 1e-6, _axes("", " Axis (g)")),
)
NGIMU_STREAMS = (
    XioStream("accel", "sensors.csv", "acceleration", "Time (s)", 1.0, _axes("Accelerometer ")),
    XioStream("baro", "sensors.csv", "position", "Time (s)", 1.0, {"z": "Barometer (hPa)"}, repeats_readings=True),
)
LAYOUTS = {"x-IMU3": XIMU3_STREAMS, "NGIMU": NGIMU_STREAMS}
"""The streams of each device's export; the device is recognised by its first stream's file."""


def export_layout(directory: Path) -> str:
    """The device whose export ``directory`` holds; ValueError if none."""
    for device, streams in LAYOUTS.items():
        if (directory / streams[0].file).is_file():
            return device
    files = " or ".join(s[0].file for s in LAYOUTS.values())
    raise ValueError(f"{directory} is not an x-io export (it has no {files})")


@dataclass
class XioExport:
    """The samples of an export directory (see the module docstring)."""

    directory: Path
    axes: Sequence[str] = ("z",)
    streams: Sequence[str] | None = None
    gravity_axis: str | None = "z"
    device: str = field(init=False)
    used: tuple[XioStream, ...] = field(init=False)
    left_out: tuple[str, ...] = field(init=False)
    counts: Counter[str] = field(default_factory=Counter, init=False)

    def __post_init__(self) -> None:
        self.directory = Path(self.directory)
        self.axes = tuple(self.axes)
        bad = [a for a in self.axes if a not in DEVICE_AXES]
        if not self.axes or bad or len(set(self.axes)) != len(self.axes):
            raise ValueError(f"axes {','.join(self.axes)!r}: distinct device axes among x, y, z")
        if self.gravity_axis is not None and self.gravity_axis not in DEVICE_AXES:
            raise ValueError(f"gravity axis {self.gravity_axis!r}: one of x, y, z")
        self.device = export_layout(self.directory)
        available = LAYOUTS[self.device]
        fits = [s for s in available if all(a in s.columns for a in self.axes)]
        if self.streams is None:
            self.used = tuple(fits)
        else:
            names = {s.sensor: s for s in available}
            unknown = [n for n in self.streams if n not in names]
            if unknown:
                raise ValueError(f"{self.device} has no stream {', '.join(unknown)} (it has {', '.join(names)})")
            unfit = [n for n in self.streams if names[n] not in fits]
            if unfit:
                raise ValueError(f"stream {', '.join(unfit)} does not measure axes {','.join(self.axes)}")
            self.used = tuple(names[n] for n in dict.fromkeys(self.streams))
        self.left_out = tuple(s.sensor for s in available if s not in self.used)
        if not self.used:
            raise ValueError(f"no stream of {self.device} measures axes {','.join(self.axes)}")

    def samples(self) -> Iterator[tuple[str, SensorSample]]:
        """(sensor, sample) pairs of every used stream, merged in time order (ties: stream order)."""
        iterators = [((s.t, rank, name, s) for name, s in self._stream(stream))
                     for rank, stream in enumerate(self.used)]
        for _, _, name, sample in heapq.merge(*iterators):
            yield name, sample

    def _stream(self, stream: XioStream) -> Iterator[tuple[str, SensorSample]]:
        columns = [stream.columns[a] for a in self.axes]
        scale = STANDARD_GRAVITY if stream.kind == "acceleration" else 1.0
        reader = CsvSamples(stream.kind, stream.time_column, columns, time_scale=stream.time_scale,
                            value_scale=scale)
        offset = tuple(STANDARD_GRAVITY if a == self.gravity_axis and stream.kind == "acceleration" else 0.0
                       for a in self.axes)
        p0: float | None = None
        previous: tuple[float, ...] | None = None
        seq = 0
        try:
            with open(self.directory / stream.file, encoding="utf-8", newline="") as f:
                for sample in reader.samples(f):
                    if stream.repeats_readings:
                        if sample.value == previous:
                            self.counts[f"{stream.sensor} held"] += 1
                            continue
                        previous = sample.value
                    if stream.kind == "position":  # the barometer: pressure to height (axes == ("z",))
                        if not sample.value[0] > 0:
                            self.counts[f"{stream.sensor} non_positive"] += 1
                            continue
                        p0 = sample.value[0] if p0 is None else p0
                        value = (pressure_height(sample.value[0], p0),)
                    else:
                        value = tuple(v - o for v, o in zip(sample.value, offset, strict=True))
                    yield stream.sensor, sample._replace(value=value, seq=seq)
                    seq += 1
        finally:
            for reason, n in reader.counts.items():
                self.counts[f"{stream.sensor} {reason}"] += n
