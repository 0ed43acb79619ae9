"""The estimator without I/O: samples and commands in; estimates, parameter reports and events out.

It never touches Zenoh, files, threads or the wall clock (DESIGN principle 1): the daemon, offline
replay, tests and benchmarks all drive this same object, so replay is deterministic. Several vehicles
run side by side; each has one independent estimator per axis (:mod:`adaptnav.vehicle`).

Inputs are checked where they enter (DESIGN principle 6): a malformed sample becomes an
``input_rejected`` event and a counter, never an exception, and nothing already accepted is lost. A
well-formed sample always gets its estimate, even when it cannot be used (an outlier, or a kind that
contradicts its sensor's): it is then left out of the update and an ``alarm`` event says why.
"""

from __future__ import annotations

import math

from adaptnav.config import EngineConfig
from adaptnav.models.params import MotionParams, SensorParams
from adaptnav.types import SENSOR_KINDS, Command, Counters, Event, Output, SensorSample
from adaptnav.vehicle import VehicleEstimator


class Engine:
    """All vehicles' estimators behind one pure interface."""

    def __init__(self, config: EngineConfig | None = None) -> None:
        self.config = config or EngineConfig()
        self.vehicles: dict[str, VehicleEstimator] = {}
        self.counters = Counters()

    def _vehicle(self, vehicle: str) -> VehicleEstimator:
        v = self.vehicles.get(vehicle)
        if v is None:
            v = self.vehicles[vehicle] = VehicleEstimator(vehicle, self.config)
        return v

    # -- inputs ------------------------------------------------------------------------------------
    def feed(self, vehicle: str, sensor: str, sample: SensorSample) -> list[Output]:
        """Process one sample; exactly one Estimate (t == sample.t) comes back if it is accepted."""
        reason = _check_sample(sample)
        v = self._vehicle(vehicle)
        if reason is None:
            reason = self._check_against(v, sensor, sample)
        if reason is not None:
            return self.reject(vehicle, sensor, sample.t if math.isfinite(sample.t) else None, reason)
        outputs: list[Output] = []
        if v.n_axes is None:
            v.n_axes = len(sample.value)
        if sensor not in v.tracks:
            outputs += v.join(sensor, sample.kind, sample.t)
        if v.tracks[sensor].kind == sample.kind:
            outputs += v.process(sensor, sample, self.config.gate_sigma)
        else:
            outputs += v.process_unusable(sensor, sample, f"kind {sample.kind!r}, sensor is {v.tracks[sensor].kind!r}")
        self.counters.accepted += 1  # one estimate per accepted sample
        return outputs

    @staticmethod
    def _check_against(v: VehicleEstimator, sensor: str, sample: SensorSample) -> str | None:
        """Checks that need what the engine already knows of the vehicle and sensor."""
        if v.n_axes is not None and len(sample.value) != v.n_axes:
            return f"{len(sample.value)} axes, vehicle has {v.n_axes}"
        track = v.tracks.get(sensor)
        if track is not None and track.last_t is not None and not sample.t > track.last_t:
            return f"t={sample.t!r} not after the sensor's previous sample t={track.last_t!r}"
        return None

    def reject(self, vehicle: str, sensor: str | None, t: float | None, reason: str) -> list[Output]:
        """Record an input that cannot be used (the I/O layer calls this for unparseable messages)."""
        self.counters.rejected += 1
        key = reason.split(" ", 1)[0]
        self.counters.by_reason[key] = self.counters.by_reason.get(key, 0) + 1
        stamp = t if t is not None and math.isfinite(t) else self._last_time(vehicle)
        return [Event(vehicle, stamp, "input_rejected", sensor, reason)]

    def _last_time(self, vehicle: str) -> float:
        v = self.vehicles.get(vehicle)
        if v is None or v.last_estimate is None:
            return 0.0
        return v.last_estimate.t

    def command(self, vehicle: str, command: Command) -> list[Output]:
        """An announced schedule change: ``sensor_on``, ``sensor_off`` or ``reset``."""
        v = self._vehicle(vehicle)
        t = command.t if command.t is not None and math.isfinite(command.t) else self._last_time(vehicle)
        if command.type == "reset":
            self.vehicles[vehicle] = VehicleEstimator(vehicle, self.config)
            return [Event(vehicle, t, "structure", None, "reset: estimator restarted from its priors")]
        if command.type in ("sensor_on", "sensor_off"):
            if not command.sensor:
                return self.reject(vehicle, None, t, f"{command.type} names no sensor")
            on = command.type == "sensor_on"
            track = v.tracks.get(command.sensor)
            if track is None:  # announced before its first sample: it joins in the commanded state
                v.announced[command.sensor] = on
                detail = f"{command.type} announced before its first sample"
                return [Event(vehicle, t, "structure", command.sensor, detail)]
            if track.commanded_on == on:
                return []
            track.commanded_on = on
            v.structure_changed()
            return [Event(vehicle, t, "structure", command.sensor,
                          f"{command.type} by command; filter uses " + (", ".join(v.sensors_in_use()) or "nothing"))]
        return self.reject(vehicle, command.sensor, t, f"unknown command {command.type!r}")

    def sensor_alive(self, vehicle: str, sensor: str, alive: bool, t: float | None = None) -> list[Output]:
        """A sensor's liveliness token appeared or disappeared."""
        v = self._vehicle(vehicle)
        track = v.tracks.get(sensor)
        stamp = t if t is not None else self._last_time(vehicle)
        if track is None:  # seen before its first sample: remembered for when it joins
            if v.announced_alive.get(sensor) == alive:
                return []
            v.announced_alive[sensor] = alive
            return [Event(vehicle, stamp, "sensor_joined" if alive else "sensor_left", sensor,
                          "liveliness, before its first sample")]
        if track.alive == alive:
            return []
        track.alive = alive
        v.structure_changed()
        kind = "sensor_joined" if alive else "sensor_left"
        uses = ", ".join(v.sensors_in_use()) or "nothing"
        return [Event(vehicle, stamp, kind, sensor, f"liveliness; filter uses {uses}")]

    def remove_sensor(self, vehicle: str, sensor: str, t: float | None = None) -> list[Output]:
        """Remove a sensor's blocks from a vehicle's model, bumplessly (structure change, ch. 12.5)."""
        v = self.vehicles.get(vehicle)
        stamp = t if t is not None else self._last_time(vehicle)
        if v is None or sensor not in v.tracks:
            return self.reject(vehicle, sensor, stamp, f"cannot remove unknown sensor {sensor!r}")
        return v.remove(sensor, stamp)

    def set_params(self, vehicle: str, motion: MotionParams | None = None,
                   sensors: dict[str, SensorParams] | None = None, t: float | None = None) -> list[Output]:
        """Hand a vehicle new parameter values (from self-tuning or an operator); bumpless."""
        return self._vehicle(vehicle).set_params(motion, sensors, t)

    # -- introspection -----------------------------------------------------------------------------
    def state(self, vehicle: str) -> dict:
        """JSON-able current estimate, parameters and structure of one vehicle."""
        v = self.vehicles.get(vehicle)
        return {"vehicle": vehicle, "known": False} if v is None else {"known": True, **v.state()}

    def snapshot(self) -> dict:
        """Plain data of every vehicle (estimates, filters, sensors) and the counters."""
        return {
            "vehicles": {name: v.snapshot() for name, v in self.vehicles.items()},
            "counters": {"accepted": self.counters.accepted, "rejected": self.counters.rejected,
                         "by_reason": dict(self.counters.by_reason)},
        }


def _check_sample(sample: SensorSample) -> str | None:
    """Checks a sample can fail on its own (the I/O layer's parser makes the same ones)."""
    if not math.isfinite(sample.t):
        return "t is not a finite number"
    if sample.kind not in SENSOR_KINDS:
        return f"unknown kind {sample.kind!r}"
    if not sample.value:
        return "empty value"
    if not math.isfinite(sum(sample.value)) and not all(math.isfinite(x) for x in sample.value):
        return "non-finite value"  # (the sum of finite numbers can only overflow, hence the second look)
    return None
