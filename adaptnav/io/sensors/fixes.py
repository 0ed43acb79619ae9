"""GNSS fixes to wire-v1 samples: a position meter (and optionally a velocity meter) in a local frame.

Each fix becomes a ``position`` sample on the axes east, north (and up with ``up=True``) of a local
tangent frame (:mod:`adaptnav.io.sensors.geodesy`) whose origin is given or is the first fix. A fix
with speed and course (RMC, gpsd) can also give a ``velocity`` sample: east = v sin(course), north
= v cos(course) (up = 0 when the axes include up: a ground-track speed says nothing vertical).
One position sample per epoch: a second fix at the same time (GGA and RMC of one epoch) adds
nothing. ``uere`` (m, the user equivalent range error) turns HDOP into the sample's ``std`` hint,
HDOP x UERE per horizontal axis (a hint only: the estimator learns the noise itself).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from typing import NamedTuple

from adaptnav.io.sensors.geodesy import LocalTangentFrame
from adaptnav.io.sensors.nmea import Fix
from adaptnav.types import SensorSample


class Sample(NamedTuple):
    """A sample and the sensor name it belongs to."""

    sensor: str
    sample: SensorSample


class FixSamples:
    """Converts fixes to samples of ``position_sensor`` (and ``velocity_sensor`` when named)."""

    def __init__(self, position_sensor: str, velocity_sensor: str | None = None,
                 origin: tuple[float, float, float] | None = None, up: bool = False,
                 uere: float | None = None) -> None:
        if uere is not None and not uere > 0:
            raise ValueError(f"uere must be > 0 m, got {uere}")
        self.position_sensor = position_sensor
        self.velocity_sensor = velocity_sensor
        self.up = up
        self.uere = uere
        self.frame = None if origin is None else LocalTangentFrame(*origin)
        self.skipped_no_height = 0
        self._last_position_t = -math.inf
        self._last_velocity_t = -math.inf
        self._seq = {position_sensor: 0, velocity_sensor: 0}

    @property
    def axes(self) -> tuple[str, ...]:
        return ("east", "north", "up") if self.up else ("east", "north")

    def samples(self, fixes: Iterable[Fix]) -> Iterator[Sample]:
        for fix in fixes:
            yield from self.convert(fix)

    def convert(self, fix: Fix) -> list[Sample]:
        """The samples of one fix (none if it repeats an epoch already taken)."""
        out = []
        if fix.t > self._last_position_t:
            if self.up and fix.height is None:
                self.skipped_no_height += 1
            else:
                if self.frame is None:
                    self.frame = LocalTangentFrame(fix.lat, fix.lon, fix.height or 0.0)
                enu = self.frame.enu(fix.lat, fix.lon, fix.height if fix.height is not None else self.frame.origin[2])
                value = tuple(enu) if self.up else (enu.east, enu.north)
                std = None
                if self.uere is not None and fix.hdop is not None and fix.hdop > 0 and not self.up:
                    std = (fix.hdop * self.uere,) * 2
                out.append(self._sample(self.position_sensor, SensorSample(fix.t, "position", value, std=std)))
                self._last_position_t = fix.t
        if (self.velocity_sensor is not None and fix.speed is not None and fix.course is not None
                and fix.t > self._last_velocity_t):
            course = math.radians(fix.course)
            velocity = (fix.speed * math.sin(course), fix.speed * math.cos(course))
            value = (*velocity, 0.0) if self.up else velocity
            out.append(self._sample(self.velocity_sensor, SensorSample(fix.t, "velocity", value)))
            self._last_velocity_t = fix.t
        return out

    def _sample(self, sensor: str, sample: SensorSample) -> Sample:
        seq = self._seq[sensor]
        self._seq[sensor] = seq + 1
        return Sample(sensor, sample._replace(seq=seq))
