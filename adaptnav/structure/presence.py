"""Which sensors a vehicle has, which of them the current structure uses, and their sample timing.

A sensor is *in use* when it has joined (sent a sample), is not switched off by command (the book's
variant 2 of structure change, section 12.5) and its liveliness token, if it ever had one, is up.
"""

from __future__ import annotations

from dataclasses import dataclass

from adaptnav.models.params import SensorParams

GAP_FACTOR = 1.5
"""An interval longer than this many typical intervals is a gap: the sample opens a new interval."""


@dataclass
class SensorTrack:
    """Bookkeeping of one sensor of one vehicle."""

    name: str
    params: SensorParams
    last_t: float | None = None
    typical_interval: float | None = None
    commanded_on: bool = True
    alive: bool | None = None
    samples: int = 0
    unusable_reported: bool = False
    gated_in_row: int = 0
    gate_suspended: bool = False
    fits_in_row: int = 0

    @property
    def kind(self) -> str:
        return self.params.kind

    @property
    def in_use(self) -> bool:
        return self.commanded_on and self.alive is not False

    def interval(self, t: float) -> float | None:
        """The averaging interval of a sample at ``t``; None when it is unknown (the first sample
        without a configured period, or the first after a gap for an integrating sensor).

        A point sensor's white noise has per-sample variance sigma2 / interval (DESIGN principle 5):
        the interval is the configured period, else the time since the previous sample but never more
        than the typical one, so a sample after a dropout is not taken as more accurate. An
        accelerometer's output is its mean over the actual interval since its previous sample.
        """
        integrating = self.kind == "acceleration"
        if self.params.period is not None and not integrating:
            return self.params.period
        if self.last_t is None:
            return None
        dt = t - self.last_t
        typical = self.typical_interval
        if typical is None or dt <= GAP_FACTOR * typical:
            return dt
        return None if integrating else typical

    def timing(self) -> tuple:
        """What processing a sample changes in this track, to put it back when rewinding."""
        return (self.last_t, self.typical_interval, self.samples, self.gated_in_row, self.gate_suspended,
                self.fits_in_row)

    def restore_timing(self, saved: tuple) -> None:
        (self.last_t, self.typical_interval, self.samples, self.gated_in_row, self.gate_suspended,
         self.fits_in_row) = saved

    def accept(self, t: float) -> None:
        """Record an accepted sample at ``t``."""
        if self.last_t is not None:
            dt = t - self.last_t
            if self.typical_interval is None or dt <= GAP_FACTOR * self.typical_interval:
                self.typical_interval = dt
        self.last_t = t
        self.samples += 1
