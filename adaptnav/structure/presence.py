"""Which sensors a vehicle has, which of them the current structure uses, and their sample timing.

A sensor is *in use* when it has joined (sent a sample), is not switched off by command (the book's
variant 2 of structure change, section 12.5), its liveliness token, if it ever had one, is up, the
structure policy has not isolated it, and it is not *silent*: a sensor that has sent nothing for
several of its typical intervals (:meth:`SensorTrack.overdue`) is not counted in use until its next
sample, which is used at once (a late sensor is not a failed one).
Commands and liveliness seen before a sensor's first sample are remembered for when it joins.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

GAP_FACTOR = 1.5
"""An interval longer than this many typical intervals is a gap: the sample opens a new interval."""


@dataclass(slots=True)
class SensorTrack:
    """Presence and timing of one sensor of one vehicle."""

    name: str
    kind: str
    period: float | None = None
    """The configured nominal sample period (None: the interval since the sensor's previous sample)."""
    last_t: float | None = None
    typical_interval: float | None = None
    commanded_on: bool = True
    alive: bool | None = None
    samples: int = 0
    unusable_reported: bool = False
    isolated: bool = False
    """Left out of the structure by the structure policy (a fault)."""
    silent: bool = False
    """Nothing received for longer than its timeout (see :meth:`overdue`)."""

    @property
    def present(self) -> bool:
        """Switched on and alive: its samples are judged (and used unless it is isolated)."""
        return self.commanded_on and self.alive is not False

    @property
    def in_use(self) -> bool:
        return self.present and not self.isolated and not self.silent

    def overdue(self, t: float, intervals: float) -> float | None:
        """How long (s) the sensor has been silent at ``t`` if that is more than ``intervals`` of its
        typical sample intervals (None otherwise, or while its interval is not known yet)."""
        if self.last_t is None or self.typical_interval is None:
            return None
        quiet = t - self.last_t
        return quiet if quiet > intervals * self.typical_interval else None

    def interval(self, t: float) -> float | None:
        """The averaging interval of a sample at ``t``; None when it is unknown (the first sample
        without a configured period, or the first after a gap for an integrating sensor).

        A point sensor's white noise has per-sample variance sigma2 / interval (docs/design.md, principle 5):
        the interval is the configured period, else the time since the previous sample but never more
        than the typical one, so a sample after a dropout is not taken as more accurate. An
        accelerometer's output is its mean over the actual interval since its previous sample.
        """
        integrating = self.kind == "acceleration"
        if self.period is not None and not integrating:
            return self.period
        if self.last_t is None:
            return None
        dt = t - self.last_t
        typical = self.typical_interval
        if typical is None or dt <= GAP_FACTOR * typical:
            return dt
        return None if integrating else typical

    def timing(self) -> tuple:
        """What taking a sample changes in this track, to put it back when going back in time."""
        return self.last_t, self.typical_interval, self.samples

    def restore_timing(self, saved: tuple) -> None:
        self.last_t, self.typical_interval, self.samples = saved

    def accept(self, t: float) -> None:
        """Record an accepted sample at ``t``."""
        if self.last_t is not None:
            dt = t - self.last_t
            if self.typical_interval is None or dt <= GAP_FACTOR * self.typical_interval:
                self.typical_interval = dt
        self.last_t = t
        self.samples += 1

    def snapshot(self) -> dict:
        return {"name": self.name, "kind": self.kind, "period": self.period, "last_t": self.last_t,
                "typical_interval": self.typical_interval, "commanded_on": self.commanded_on,
                "alive": self.alive, "samples": self.samples, "unusable_reported": self.unusable_reported,
                "isolated": self.isolated, "silent": self.silent}

    @classmethod
    def from_snapshot(cls, snap: dict) -> SensorTrack:
        track = cls(**snap)
        for name in ("last_t", "typical_interval", "period"):
            value = getattr(track, name)
            if value is not None and not (isinstance(value, int | float) and math.isfinite(value)):
                raise ValueError(f"sensor {track.name}: {name} {value!r} is not a finite number")
        return track


@dataclass(slots=True)
class Presence:
    """The sensors of one vehicle in the order they joined, and what was announced of the others."""

    tracks: dict[str, SensorTrack] = field(default_factory=dict)
    announced: dict[str, bool] = field(default_factory=dict)
    """sensor_on / sensor_off commands for sensors that have not sent a sample yet."""
    announced_alive: dict[str, bool] = field(default_factory=dict)
    """Liveliness of sensors that have not sent a sample yet."""
    in_use: tuple[str, ...] = ()
    """The sensors the current structure uses, in the order they joined."""

    def join(self, name: str, kind: str, period: float | None) -> SensorTrack:
        """A sensor's first sample: it joins in the state announced for it, if any."""
        track = SensorTrack(name, kind, period, commanded_on=self.announced.pop(name, True),
                            alive=self.announced_alive.pop(name, None))
        self.tracks[name] = track
        self.update()
        return track

    def announce(self, name: str, on: bool | None = None, alive: bool | None = None) -> bool:
        """Remember a command (``on``) or a liveliness change (``alive``) of a sensor that has not sent a
        sample yet, for when it joins; False if it changes nothing."""
        changed = False
        if on is not None:
            changed = self.announced.get(name) != on
            self.announced[name] = on
        if alive is not None:
            changed = changed or self.announced_alive.get(name) != alive
            self.announced_alive[name] = alive
        return changed

    def remove(self, name: str) -> None:
        del self.tracks[name]
        self.update()

    def update(self) -> None:
        """Recompute the sensors in use (after a join, a command or a liveliness change)."""
        self.in_use = tuple(name for name, track in self.tracks.items() if track.in_use)

    def kinds_in_use(self) -> set[str]:
        return {self.tracks[name].kind for name in self.in_use}

    def snapshot(self) -> dict:
        return {"tracks": [track.snapshot() for track in self.tracks.values()],
                "announced": dict(self.announced), "announced_alive": dict(self.announced_alive)}

    @classmethod
    def from_snapshot(cls, snap: dict) -> Presence:
        presence = cls({t["name"]: SensorTrack.from_snapshot(t) for t in snap["tracks"]},
                       dict(snap["announced"]), dict(snap["announced_alive"]))
        presence.update()
        return presence
