"""When things happen in a simulated run: sample times, on windows and the true parameters over time.

Times are integer nanoseconds internally (the MCAP time base), so that sensors at different rates
meet exactly on common instants; seconds are ``t_ns / 1e9``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from adaptnav.models.assembly import assemble
from adaptnav.models.params import MotionParams, SensorParams
from adaptnav.models.statespace import StateSpaceModel
from adaptnav.sim.scenario import MotionChange, ScenarioSensor, ScenarioVehicle, SensorChange

NS = 1_000_000_000


def to_ns(t: float) -> int:
    """Seconds to integer nanoseconds (t >= 0)."""
    return round(t * NS)


# ---------------------------------------------------------------- sample schedules


@dataclass(frozen=True, eq=False)
class SensorSchedule:
    """Every sample a sensor produces while it is on, before any fault.

    ``start_ns`` is the start of each sample's averaging interval: for an accelerometer the previous
    sample of the same on window (or the window's start), for a point sensor one period earlier
    (its white noise is averaged over the period: per-sample variance sigma2/period).
    """

    t_ns: np.ndarray
    start_ns: np.ndarray
    window: np.ndarray
    window_starts_ns: np.ndarray


def sample_schedule(sensor: ScenarioSensor, duration: float) -> SensorSchedule:
    """Samples at t_on + k/rate inside each on window [t_on, t_off); an accelerometer's first sample is
    one period after t_on (its output is the mean over the interval, which opens at t_on)."""
    period = to_ns(1.0 / sensor.rate)
    integrating = sensor.kind == "acceleration"
    first_k = 1 if integrating else 0
    none = np.zeros(0, dtype=np.int64)
    times, starts, windows = [none], [none], [none]
    windows_on = [(to_ns(a), to_ns(b)) for a, b in sensor.windows(duration)]
    for w, (on, off) in enumerate(windows_on):
        last_k = (off - on - 1) // period
        t = on + period * np.arange(first_k, last_k + 1, dtype=np.int64)
        times.append(t)
        starts.append(np.concatenate(([on], t[:-1])) if integrating else t - period)
        windows.append(np.full(t.size, w, dtype=np.int64))
    return SensorSchedule(
        t_ns=np.concatenate(times), start_ns=np.concatenate(starts), window=np.concatenate(windows),
        window_starts_ns=np.array([on for on, _ in windows_on], dtype=np.int64),
    )


# ---------------------------------------------------------------- parameters over time


@dataclass(frozen=True, eq=False)
class ParamTrack:
    """One parameter over time: ``base`` changed by steps and ramps (sorted, not overlapping)."""

    base: float
    changes: tuple[SensorChange | MotionChange, ...]

    def at(self, t: np.ndarray) -> np.ndarray:
        """The value at each time in ``t`` (seconds)."""
        t = np.asarray(t, dtype=float)
        value = np.full(t.shape, self.base)
        before = self.base
        for c in self.changes:
            if c.t1 is None:
                reached = np.full(t.shape, c.to)
            else:
                frac = np.clip((t - c.t0) / (c.t1 - c.t0), 0.0, 1.0)
                if c.shape == "geometric":
                    reached = before * (c.to / before) ** frac
                else:
                    reached = before + (c.to - before) * frac
            value = np.where(t >= c.t0, reached, value)
            before = c.to
        return value

    def breakpoints(self) -> list[float]:
        return [t for c in self.changes for t in (c.t0, c.t1) if t is not None]


def _tracks(base: MotionParams | SensorParams, names: Sequence[str],
            changes: Sequence[SensorChange | MotionChange]) -> dict[str, ParamTrack]:
    return {
        name: ParamTrack(getattr(base, name), tuple(sorted((c for c in changes if c.param == name),
                                                          key=lambda c: c.t0)))
        for name in names
    }


class VehicleParams:
    """The true motion and sensor parameters of one vehicle at any time, and the model they make."""

    def __init__(self, vehicle: ScenarioVehicle) -> None:
        self.motion = vehicle.motion
        self.sensors = {s.name: s.params for s in vehicle.sensors}
        self.motion_tracks = _tracks(self.motion, ("C2", "beta"), vehicle.motion_changes)
        self.sensor_tracks = {s.name: _tracks(s.params, ("sigma2", "B2", "gamma"), s.changes)
                              for s in vehicle.sensors}
        # Only these enter F and Qc: a point sensor's sigma2 is measurement noise alone.
        self._dynamic = [(None, name) for name in self.motion_tracks] + [
            (sensor, name) for sensor, tracks in sorted(self.sensor_tracks.items()) for name in tracks
            if name != "sigma2" or self.sensors[sensor].kind == "acceleration"
        ]

    def breakpoints(self) -> list[float]:
        tracks = [*self.motion_tracks.values(),
                  *(track for tracks in self.sensor_tracks.values() for track in tracks.values())]
        return sorted({t for track in tracks for t in track.breakpoints()})

    def sigma2(self, sensor: str, t: np.ndarray) -> np.ndarray:
        return self.sensor_tracks[sensor]["sigma2"].at(t)

    def at(self, t: float) -> tuple[MotionParams, dict[str, SensorParams]]:
        """Motion and sensor parameters in effect at ``t`` (seconds)."""
        def value(track: ParamTrack) -> float:
            return float(track.at(np.array(t)))

        motion = self.motion.replace(**{k: value(tr) for k, tr in self.motion_tracks.items()})
        sensors = {name: self.sensors[name].replace(**{k: value(tr) for k, tr in tracks.items()})
                   for name, tracks in self.sensor_tracks.items()}
        return motion, sensors  # type: ignore[return-value]

    def models(self, t: np.ndarray) -> list[StateSpaceModel]:
        """The model in effect at each time of ``t`` (seconds); equal parameters share one object."""
        columns = [
            (self.motion_tracks[name] if sensor is None else self.sensor_tracks[sensor][name]).at(t)
            for sensor, name in self._dynamic
        ]
        keys = list(zip(*(c.tolist() for c in columns), strict=True))
        models: dict[tuple[float, ...], StateSpaceModel] = {}
        out = []
        for key, ti in zip(keys, np.asarray(t, dtype=float).tolist(), strict=True):
            model = models.get(key)
            if model is None:
                model = models[key] = assemble(*self.at(ti))
            out.append(model)
        return out
