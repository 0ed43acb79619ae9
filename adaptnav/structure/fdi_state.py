"""What the fault detection and isolation of one vehicle (:mod:`.fdi`) keeps between samples, and the
context in which it judges one sample.

:class:`FdiState` holds a :class:`~.watch.SensorWatch` per sensor, the pairwise consistency monitors
(:mod:`.pairs`, (12.19)) and the shadows of an unresolved conflict's pair (the book's memory block,
trick 2 of section 12.5), the states kept to go back to, and the parameters the pairs' models use.
The judges of a sensor in use (:mod:`.fdi_in_use`) and of one in quarantine (:mod:`.quarantine`)
share it. :class:`SampleContext` is what one sample brings to them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from adaptnav.models.params import MotionParams, SensorParams
from adaptnav.settings.structure import StructureSettings
from adaptnav.structure.detectors import stuck
from adaptnav.structure.pairs import PairAlarm, PairMonitor, pair_key
from adaptnav.structure.presence import Presence, SensorTrack
from adaptnav.structure.watch import SensorWatch, Thresholds, fresh_signal
from adaptnav.types import Code, Event, EventType, SensorSample

if TYPE_CHECKING:
    from adaptnav.config import EngineConfig


@dataclass(frozen=True, slots=True)
class SampleContext:
    """One sample of a sensor as the judges see it: the sensor's watch and track, the sample, its
    innovations in units of their predicted standard deviation (``y``, None while diffuse) and after the
    sensor's usual level (``z``, :mod:`.detectors.scale`), whether it is a spike, the stuck test after
    it, the thresholds, the other sensors in use that are watched (``partners``), whether it is judged
    for the first time (``fresh``: else it is taken again in a rewind and decides nothing new), the
    vehicle's presence, and the sample's interval (None: unknown)."""

    watch: SensorWatch
    track: SensorTrack
    sample: SensorSample
    y: tuple[float, ...] | None
    z: tuple[float, ...] | None
    spike: bool
    stuck: stuck.Stuck
    thr: Thresholds
    partners: list[str]
    fresh: bool
    presence: Presence
    interval: float | None

    @property
    def t(self) -> float:
        return self.sample.t

    @property
    def name(self) -> str:
        """The sensor's name."""
        return self.watch.name


class FdiState:
    """The watches, pairs, shadows and saved states of one vehicle's fault detection (see the module)."""

    def __init__(self, vehicle: str, settings: StructureSettings, config: EngineConfig) -> None:
        self.vehicle = vehicle
        self.settings = settings
        self.config = config
        self.watches: dict[str, SensorWatch] = {}
        self.pairs: dict[tuple[str, str], PairMonitor] = {}
        self._pair_index: dict[str, tuple[tuple[str, str], ...]] = {}
        self.shadows: dict[str, PairMonitor] = {}
        """Per sensor of an unresolved conflict: its pair's filter as it was, updated by it alone."""
        self.saved: dict[int, tuple[float, str, Any]] = {}
        """Per token of :meth:`~.fdi.FdiPolicy.mark`: (clock, sensor, what judging its sample changed)."""
        self.learned: dict[str, SensorParams] = {}
        """The parameters in use of sensors the vehicle retuned (first axis), for the pairs' models."""
        self.learned_motion: MotionParams | None = None

    def event(self, kind: EventType, sensor: str | None, t: float, detail: str, code: Code,
              evidence: dict | None = None) -> Event:
        return Event(self.vehicle, t, kind, sensor, detail, code, evidence)

    def watch(self, sensor: str, track: SensorTrack, axes: int) -> SensorWatch:
        """The watch of ``sensor`` (a new one at its first sample)."""
        watch = self.watches.get(sensor)
        if watch is None:
            watch = self.watches[sensor] = SensorWatch(sensor, track.kind, axes, fresh_signal(axes))
        return watch

    def pair(self, a: str, b: str) -> PairMonitor:
        """The consistency monitor of sensors ``a`` and ``b`` (a new one the first time)."""
        key = pair_key(a, b)
        pair = self.pairs.get(key)
        if pair is None:
            params = {name: self.params(name) for name in key}
            pair = self.pairs[key] = PairMonitor(key, self.motion(), params, self.watches[a].axes)
            self._pair_index.clear()
        return pair

    def pairs_of(self, sensor: str) -> tuple[tuple[str, str], ...]:
        """The keys of the pairs ``sensor`` belongs to."""
        keys = self._pair_index.get(sensor)
        if keys is None:
            keys = self._pair_index[sensor] = tuple(key for key in self.pairs if sensor in key)
        return keys

    def forget_pairs(self) -> None:
        """No pair any more (before a restore)."""
        self.pairs = {}
        self._pair_index = {}

    def params(self, sensor: str) -> SensorParams:
        """The error model a pair uses for ``sensor``: the learned one, else the configured one."""
        learned = self.learned.get(sensor)
        return learned if learned is not None else self.config.sensor_for(self.vehicle, sensor,
                                                                          self.watches[sensor].kind)

    def motion(self) -> MotionParams:
        return self.learned_motion or self.config.motion_for(self.vehicle)

    def quarantined(self, presence: Presence, but: str) -> list[str]:
        """The watched sensors in quarantine (present but isolated), other than ``but``."""
        return [name for name, w in self.watches.items()
                if w.isolated and name != but and name in presence.tracks and presence.tracks[name].present]

    def observe_pair(self, pair: PairMonitor, c: SampleContext, outlier: bool, learn: bool = True) -> None:
        """Take the context's sample into one of its sensor's pairs (a sample left out as an ``outlier``
        is tested but not used; with ``learn`` False the usual levels stay as they are)."""
        s = self.settings
        assert c.interval is not None
        pair.observe(c.name, c.t, c.sample.value, c.interval, c.track.last_t, c.thr.k, c.thr.pair_h,
                     s.scale_memory, outlier, learn=learn)


def alarm_evidence(a: PairAlarm) -> dict:
    """A pair's alarm as event evidence."""
    return {"sensor": a.sensor, "t": a.t, "onset": a.onset, "statistic": a.statistic, "threshold": a.threshold,
            "axis": a.axis, "direction": a.direction}
