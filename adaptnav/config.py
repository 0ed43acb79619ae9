"""Estimator configuration: priors of the motion and sensor-error parameters, per vehicle and sensor.

A TOML file mirrors :class:`EngineConfig`::

    gate_sigma = 8.0
    [motion]                 # default for every vehicle (the book's aircraft: C = 10 m/s, beta = 1e-3 1/s)
    C2 = 100.0
    beta = 1e-3
    [sensors.gnss1]          # default for a sensor of this name on any vehicle
    kind = "position"
    sigma2 = 1e6
    [vehicles.v1]
    axes = ["along", "cross"]
    [vehicles.v1.sensors.dvl]
    kind = "velocity"
    sigma2 = 0.5
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from adaptnav.models.params import MotionParams, SensorParams, default_sensor
from adaptnav.settings.accuracy import AccuracySettings
from adaptnav.settings.structure import StructureSettings
from adaptnav.settings.tuning import TuningSettings


class VehicleConfig(BaseModel):
    """Priors of one vehicle; anything left out falls back to the engine-wide defaults."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    axes: tuple[str, ...] | None = None
    motion: MotionParams | None = None
    sensors: dict[str, SensorParams] = Field(default_factory=dict)


class Limits(BaseModel):
    """Bounds on what input may make the engine hold (docs/design.md, principle 6: bad input stops at the
    edge).

    A sample beyond a limit is rejected with its code (``vehicle_limit``, ``sensor_limit``,
    ``axis_limit``, ``time_implausible``)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    max_vehicles: int = Field(default=1000, ge=1)
    max_sensors: int = Field(default=32, ge=1)
    """Sensors per vehicle."""
    max_axes: int = Field(default=64, ge=1)
    max_time_lead: float = Field(default=60.0, gt=0.0, allow_inf_nan=False)
    """How far (s) a sample's time may jump ahead of its vehicle's newest sample, beyond the receive
    time that passed in between: a time further ahead is implausible and never becomes the clock, unless
    :attr:`consistent_jumps` samples in a row agree on the new time (the vehicle's clock really jumped).
    One sample that leaps ahead alone is rejected (``time_implausible``) and the later good samples of
    its sensor and vehicle are taken: were it believed, it would become its sensor's clock and every
    good sample after it would be ``not_increasing``. Between two samples of a live stream the receive
    time passes as the sample time does (within the transport's jitter), so the lead stays near zero:
    60 s allows for sensors on slightly different time bases, and for a replay put on the wire faster
    than real time, whose sample time runs ahead of the receive time by at most the longest silence
    of a vehicle."""
    max_payload: int = Field(default=64 * 1024, ge=64, le=16 * 1024 * 1024)
    """Bytes of one input payload (``too_large`` beyond)."""
    consistent_jumps: int = Field(default=3, ge=1)
    max_abs_time: float = Field(default=1e11, gt=0.0, allow_inf_nan=False)
    """No sample time is larger in magnitude (about 3,000 years)."""
    max_abs_value: dict[str, float] = Field(
        default_factory=lambda: {"position": 1e10, "velocity": 1e6, "acceleration": 1e5})
    """No measured value of a kind is larger in magnitude (in the stream's units: generous for metres,
    millimetres or g alike); beyond, the numbers would overflow the filter's squares."""
    pending: int = Field(default=1024, ge=0)
    """Commands and liveliness changes remembered for sensors of vehicles not seen yet."""


TunerName = Literal["fixed", "auto", "two_level"]
"""The tuners of :data:`adaptnav.tuning.TUNERS` (the configuration's words for them)."""
PolicyName = Literal["gate", "fdi"]
"""The structure policies of :data:`adaptnav.structure.POLICIES`."""
IndicatorName = Literal["covariance", "honest"]
"""The accuracy indicators of :data:`adaptnav.accuracy.INDICATORS`."""


class EngineConfig(BaseModel):
    """Everything the engine needs besides the data."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    tuning: TunerName = "fixed"
    """The tuner (:data:`adaptnav.tuning.TUNERS`): ``fixed`` keeps the configured values or the priors."""
    structure: PolicyName = "gate"
    """The structure policy (:data:`adaptnav.structure.POLICIES`): ``gate`` leaves out outliers."""
    accuracy: IndicatorName = "covariance"
    """The accuracy indicator (:data:`adaptnav.accuracy.INDICATORS`): ``covariance`` publishes the
    filters' own variances."""
    tuning_settings: TuningSettings = TuningSettings()
    structure_settings: StructureSettings = StructureSettings()
    accuracy_settings: AccuracySettings = AccuracySettings()
    limits: Limits = Limits()

    motion: MotionParams = MotionParams()
    sensors: dict[str, SensorParams] = Field(default_factory=dict)
    vehicles: dict[str, VehicleConfig] = Field(default_factory=dict)
    gate_sigma: float | None = Field(default=8.0, gt=0.0)
    """Innovations beyond this many predicted sigmas are not applied (an outlier alarm); None: off."""
    params_interval: float = Field(default=10.0, gt=0.0)
    """Seconds of sample time between two ParamReports of a vehicle."""
    reorder_window: float = Field(default=2.0, ge=0.0)
    """Seconds of samples kept with the filter state before each. A sample older than the newest one
    processed (out of order across sensors) is then taken in its time order: the filter goes back,
    takes it, and takes the later samples again (their estimates were published already). A sample
    older than what is kept is taken at the current time, with an alarm. 0 turns this off."""
    innovations: bool = False
    """Estimates carry the optional fields ``innovation`` (the sample's innovation per axis in units of
    its predicted standard deviation), ``innovation_sensor`` and ``innovation_used`` (for dashboards)."""
    max_gap: float = Field(default=1e6, gt=0.0)
    """A vehicle silent for longer than this (s) restarts from its priors: nothing it knew still holds,
    and one prediction over an absurd gap would only lose precision."""

    @classmethod
    def from_toml(cls, path: str | Path) -> EngineConfig:
        """Read a configuration file; raise ValueError with a readable reason if it is not valid."""
        try:
            data = tomllib.loads(Path(path).read_text())
        except (OSError, tomllib.TOMLDecodeError) as exc:
            raise ValueError(f"cannot read configuration {path}: {exc}") from exc
        try:
            return cls.model_validate(data)
        except ValidationError as exc:
            raise ValueError(f"invalid configuration {path}: {one_line(exc)}") from None

    def motion_for(self, vehicle: str) -> MotionParams:
        v = self.vehicles.get(vehicle)
        return v.motion if v is not None and v.motion is not None else self.motion

    def axes_for(self, vehicle: str) -> tuple[str, ...] | None:
        v = self.vehicles.get(vehicle)
        return v.axes if v is not None else None

    def motion_source(self, vehicle: str) -> str:
        """``config`` if the motion of ``vehicle`` is configured, else ``prior``."""
        v = self.vehicles.get(vehicle)
        configured = (v is not None and v.motion is not None) or "motion" in self.model_fields_set
        return "config" if configured else "prior"

    def sensor_for(self, vehicle: str, sensor: str, kind: str) -> SensorParams:
        """The configured error model of ``sensor`` on ``vehicle``, or the prior for its kind."""
        return self.sensor_source(vehicle, sensor, kind)[0]

    def sensor_source(self, vehicle: str, sensor: str, kind: str) -> tuple[SensorParams, str]:
        """The error model of ``sensor`` on ``vehicle`` and where it comes from (``config`` or ``prior``)."""
        v = self.vehicles.get(vehicle)
        if v is not None and sensor in v.sensors:
            return v.sensors[sensor], "config"
        if sensor in self.sensors:
            return self.sensors[sensor], "config"
        return default_sensor(kind), "prior"


ADAPTIVE_ROLES: dict[str, str] = {"tuning": "auto", "structure": "gate", "accuracy": "honest"}
"""The roles ``adaptnav replay`` and ``adaptnav demo`` play unless their configuration names others:
every parameter learned, the accuracy indication honest (``adaptnav serve`` plays what its
configuration says, the plain filter by default, so that its capacity holds; the shipped
``services/adaptnav.toml`` names these roles). The fault detector (``structure =
"fdi"``) is chosen in the configuration: with the parameters known it finds every fault of the
structure benchmark, but while they are still being learned it takes some of the learning for faults
(``adaptnav bench structure``). A library
:class:`EngineConfig` gets exactly what it says (by default the plain optimal filter with the
configured or prior parameters, today's behaviour pinned by the golden test)."""


def with_adaptive_roles(config: EngineConfig | None = None) -> EngineConfig:
    """``config`` (default: none at all) with :data:`ADAPTIVE_ROLES` for every role it does not set."""
    config = config or EngineConfig()
    unset = {role: name for role, name in ADAPTIVE_ROLES.items() if role not in config.model_fields_set}
    return config.model_copy(update=unset) if unset else config


def one_line(exc: ValidationError) -> str:
    """A pydantic error as one line: ``field.path: message; ...`` (no URLs, no input echoed)."""
    parts = []
    for error in exc.errors(include_url=False, include_input=False):
        location = ".".join(str(p) for p in error["loc"])
        message = str(error["msg"]).removeprefix("Value error, ").splitlines()[0]
        parts.append(f"{location}: {message}" if location else message)
    return "; ".join(parts)
