"""The parameters a vehicle's filters use: per axis, the motion and every sensor's error model, with
the standard error of each value and where the values come from (docs/design.md, principle 3: a value).

A vehicle's axes are the book's decoupled problems (section 2.1): they share the sensors, and each may
have parameters of its own (along-track and cross-track motion differ; a GNSS is worse vertically).
Axes whose parameters are all equal share one filter (:meth:`ParamState.groups`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from functools import cached_property

from adaptnav.models.params import MotionParams, SensorParams
from adaptnav.types import ParamReport, ParamValue

Source = str
"""Where an owner's values come from: ``prior`` (a default), ``config`` or ``learned``."""

MOTION = "motion"
"""The owner name of the motion parameters (the others are sensor names)."""

MOTION_NAMES = ("C2", "beta")
ACCELERATION_NAMES = ("A2", "alpha")
SENSOR_NAMES = ("sigma2", "B2", "gamma")
DELAY = "delay"
"""A sensor's time offset (:attr:`SensorParams.delay`): in the report only where it is not 0 or was
estimated, so that the reports of vehicles without offsets stay as wire-v1 has them."""


@dataclass(frozen=True)
class ParamState:
    """Per-axis parameter values in use, their standard errors (0 where not estimated) and sources."""

    motion: tuple[MotionParams, ...]
    sensors: Mapping[str, tuple[SensorParams, ...]] = field(default_factory=dict)
    se: Mapping[tuple[str, str], tuple[float, ...]] = field(default_factory=dict)
    """(owner, name) -> standard error per axis, for values that were estimated."""
    n: Mapping[tuple[str, str], int] = field(default_factory=dict)
    """(owner, name) -> number of samples behind the estimate."""
    sources: Mapping[str, Source] = field(default_factory=dict)
    """owner -> where its values come from."""

    @classmethod
    def uniform(cls, motion: MotionParams, axes: int, source: Source = "prior") -> ParamState:
        return cls(motion=(motion,) * axes, sources={MOTION: source})

    @property
    def axes(self) -> int:
        return len(self.motion)

    def with_sensor(self, name: str, params: SensorParams, source: Source) -> ParamState:
        """The same state with sensor ``name`` added, the same error model on every axis."""
        return replace(self, sensors={**self.sensors, name: (params,) * self.axes},
                       sources={**self.sources, name: source})

    def with_values(self, motion: MotionParams | tuple[MotionParams, ...] | None = None,
                    sensors: Mapping[str, SensorParams | tuple[SensorParams, ...]] | None = None,
                    source: Source = "config", se: Mapping[tuple[str, str], tuple[float, ...]] | None = None,
                    n: Mapping[tuple[str, str], int] | None = None) -> ParamState:
        """The same state with new values of the motion and of some sensors (one for every axis, or a
        tuple per axis; sensors it does not have are left out), from ``source``. The standard errors
        and sample counts of the owners given are replaced by those of ``se`` and ``n`` (an owner
        without any there was not estimated: 0 and no count)."""
        sources = dict(self.sources)
        owners: list[str] = []
        new_motion = self.motion
        if motion is not None:
            new_motion = motion if isinstance(motion, tuple) else (motion,) * self.axes
            sources[MOTION] = source
            owners.append(MOTION)
        new_sensors = dict(self.sensors)
        for name, p in (sensors or {}).items():
            if name in new_sensors:
                new_sensors[name] = p if isinstance(p, tuple) else (p,) * self.axes
                sources[name] = source
                owners.append(name)
        # (a delay is learned on its own: its standard error stays until a new one is given)
        new_se = {k: v for k, v in self.se.items() if k[0] not in owners or k[1] == DELAY}
        new_n = {k: v for k, v in self.n.items() if k[0] not in owners or k[1] == DELAY}
        new_se.update(se or {})
        new_n.update(n or {})
        return ParamState(new_motion, new_sensors, new_se, new_n, sources)

    def without_sensor(self, name: str) -> ParamState:
        return replace(
            self,
            sensors={k: v for k, v in self.sensors.items() if k != name},
            se={k: v for k, v in self.se.items() if k[0] != name},
            n={k: v for k, v in self.n.items() if k[0] != name},
            sources={k: v for k, v in self.sources.items() if k != name},
        )

    def delay(self, sensor: str) -> float:
        """The time offset of ``sensor``'s stamps in use (s; the same on every axis), 0 for a sensor
        the state does not have."""
        per_axis = self.sensors.get(sensor)
        return per_axis[0].delay if per_axis else 0.0

    @cached_property
    def has_delays(self) -> bool:
        """Whether some sensor's stamps are shifted."""
        return any(per_axis[0].delay != 0.0 for per_axis in self.sensors.values())

    def axis(self, a: int) -> tuple[MotionParams, dict[str, SensorParams]]:
        """The motion and sensor error models of axis ``a``."""
        return self.motion[a], {name: per_axis[a] for name, per_axis in self.sensors.items()}

    def groups(self) -> list[list[int]]:
        """The axes in groups whose parameters are all equal, each group in axis order."""
        groups: dict[tuple, list[int]] = {}
        for a in range(self.axes):
            motion, sensors = self.axis(a)
            key = (motion, tuple(sorted(sensors.items())))
            groups.setdefault(key, []).append(a)
        return list(groups.values())

    def _sensor_names(self, sensor: str) -> tuple[str, ...]:
        if self.sensors[sensor][0].delay != 0.0 or (sensor, DELAY) in self.se:
            return (*SENSOR_NAMES, DELAY)
        return SENSOR_NAMES

    def source(self) -> str:
        """The ParamReport ``source``: the one source of every owner, or ``mixed``."""
        sources = set(self.sources.values())
        return sources.pop() if len(sources) == 1 else "mixed"

    def _value(self, owner: str, name: str, values: tuple[float, ...]) -> ParamValue:
        se = self.se.get((owner, name), (0.0,) * len(values))
        value = values[0] if len(set(values)) == 1 else values
        se_value = se[0] if len(set(se)) == 1 else tuple(se)
        return ParamValue(value, se_value, self.n.get((owner, name)))

    def report(self, vehicle: str, t: float) -> ParamReport:
        """The parameters in use as a wire-v1 ParamReport."""
        motion, sensors, source = self._report_parts
        return ParamReport(vehicle, t, motion, sensors, source=source)

    @cached_property
    def _report_parts(self) -> tuple[dict[str, ParamValue], dict[str, dict[str, ParamValue]], str]:
        """What every report of these (immutable) values holds, made once."""
        names = MOTION_NAMES + (ACCELERATION_NAMES if self.motion[0].has_acceleration else ())
        motion = {name: self._value(MOTION, name, tuple(getattr(m, name) for m in self.motion)) for name in names}
        sensors = {
            sensor: {name: self._value(sensor, name, tuple(getattr(p, name) for p in per_axis))
                     for name in self._sensor_names(sensor)}
            for sensor, per_axis in self.sensors.items()
        }
        return motion, sensors, self.source()
