"""Scenario files: what to simulate, validated with readable errors.

A scenario is a TOML file (the built-in ones live in ``adaptnav/sim/scenarios/``)::

    name = "aircraft_pos_vel"            # [A-Za-z0-9_-]{1,64}
    description = "one line shown by `adaptnav simulate --list`"
    duration = 600.0                     # s; the run covers [0, duration)
    seed = 1                             # default seed (numpy Generator); --seed overrides it

    [[vehicles]]
    name = "v1"
    axes = ["along", "cross"]            # independent axes (book section 2.1); default ["along"]

    [vehicles.motion]                    # MotionParams fields (2.35)-(2.44); None/absent var_* = diffuse
    C2 = 100.0
    beta = 1e-3

    [vehicles.truth]                     # true values of the initial constants c0, c1, c2:
    c0 = 0.0                             #   a number (every axis) or a list (one per axis),
    c1_std = 5.0                         #   or <name>_std to draw them N(0, std^2); required for a
                                         #   diffuse prior, optional (overriding the prior) otherwise

    [[vehicles.motion_changes]]          # C2 or beta over time (see "changes" below)
    param = "C2"
    t0 = 300.0
    to = 400.0

    [[vehicles.sensors]]
    name = "radio"
    kind = "position"                    # position | velocity | acceleration
    rate = 1.0                           # Hz; samples at t_on + k/rate (accelerometers from k = 1)
    sigma2 = 1e6                         # SensorParams fields: sigma2, B2, gamma, Omega, [gyro]
    B2 = 2500.0                          # (``period`` is not given: it is 1/rate)
    on = [[0.0, 300.0], [400.0, 600.0]]  # on windows [t_on, t_off); default: the whole run
    announced = true                     # emit sensor_on / sensor_off commands at the window edges

    [[vehicles.sensors.changes]]         # sigma2, B2 or gamma over time
    param = "sigma2"
    t0 = 100.0                           # a step to `to` at t0 when t1 is absent,
    t1 = 500.0                           # else a ramp over [t0, t1] from the value before t0
    to = 4e6
    shape = "linear"                     # or "geometric" (constant relative rate; needs values > 0)

    [[vehicles.sensors.faults]]          # output faults, applied in the listed order
    type = "bias_step"                   # bias_step (value), ramp (rate: adds rate*(t - t0)),
    t0 = 200.0                           # stuck, noise_burst (factor >= 1 on sigma2),
    t1 = 250.0                           # spikes (p, magnitude: +-magnitude with probability p
    value = 3000.0                       # per sample and axis), dropout (no samples at all)

Times are seconds from the start of the run. A parameter that changes is held constant over each
propagation step at its value at the step's start; step and ramp ends are propagation breakpoints.
A change of ``B2`` must keep it positive (the bias state cannot appear or vanish: use a
``bias_step`` fault instead). Faults change only what a sensor reports, never the truth; a fault
window ``[t0, t1]`` is closed, and an absent ``t1`` (bias_step, ramp, spikes) lasts to the end.
"""

from __future__ import annotations

import math
import tomllib
from importlib import resources
from pathlib import Path
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from adaptnav.models.params import MotionParams, SensorParams
from adaptnav.types import NAME_PATTERN

MAX_SAMPLES = 5_000_000
"""A scenario that would produce more sensor samples than this is refused (a likely typo)."""

Name = Annotated[str, Field(pattern=f"^{NAME_PATTERN}$")]
Time = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
Finite = Annotated[float, Field(allow_inf_nan=False)]
PerAxis = Finite | list[Finite]
"""A number for every axis, or a list with one number per axis."""


class _Strict(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


def per_axis(value: PerAxis, n_axes: int) -> tuple[float, ...]:
    """``value`` as one number per axis (a scalar repeats)."""
    return tuple(value) if isinstance(value, list) else (float(value),) * n_axes


def _check_axis_count(value: PerAxis | None, n_axes: int, what: str) -> None:
    if isinstance(value, list) and len(value) != n_axes:
        raise ValueError(f"{what} has {len(value)} values for {n_axes} axes")


# ---------------------------------------------------------------- truth and parameter changes

INITIAL_STATES = {"c0": "s", "c1": "c1", "c2": "c2"}
"""The truth field of each initial constant and the model state (:func:`adaptnav.models.assemble`) it sets."""


def initial_priors(motion: MotionParams) -> dict[str, float | None]:
    """Prior variance (None: diffuse) of each initial constant the motion model has."""
    priors = {"c0": motion.var_c0, "c1": motion.var_c1}
    if motion.has_acceleration and motion.var_c2 != 0.0:
        priors["c2"] = motion.var_c2
    return priors


class TruthInit(_Strict):
    """True initial constants of the motion per axis: s(0) = c0, c1, c2 (2.35), (2.40)."""

    c0: PerAxis | None = None
    c1: PerAxis | None = None
    c2: PerAxis | None = None
    c0_std: float | None = Field(default=None, ge=0.0, allow_inf_nan=False)
    c1_std: float | None = Field(default=None, ge=0.0, allow_inf_nan=False)
    c2_std: float | None = Field(default=None, ge=0.0, allow_inf_nan=False)

    @model_validator(mode="after")
    def _value_or_std(self) -> TruthInit:
        for name in ("c0", "c1", "c2"):
            if getattr(self, name) is not None and getattr(self, f"{name}_std") is not None:
                raise ValueError(f"give {name} or {name}_std, not both")
        return self


class _Change(_Strict):
    """A parameter stepping to ``to`` at ``t0`` (no ``t1``) or ramping to it over [t0, t1]."""

    t0: Time
    t1: Time | None = None
    to: Finite
    shape: Literal["linear", "geometric"] = "linear"

    @model_validator(mode="after")
    def _window(self) -> _Change:
        if self.t1 is not None and not self.t1 > self.t0:
            raise ValueError(f"ramp needs t1 > t0, got [{self.t0}, {self.t1}]")
        return self

    @property
    def end(self) -> float:
        return self.t0 if self.t1 is None else self.t1


class SensorChange(_Change):
    param: Literal["sigma2", "B2", "gamma"]


class MotionChange(_Change):
    param: Literal["C2", "beta"]


def check_changes(changes: list[SensorChange] | list[MotionChange], base: BaseModel, owner: str) -> None:
    """Changes of one parameter must not overlap, and every value reached must be valid for ``base``."""
    for param in sorted({c.param for c in changes}):
        value = getattr(base, param)
        end = -math.inf
        for c in sorted((c for c in changes if c.param == param), key=lambda c: c.t0):
            where = f"{owner}: change of {param} at t0={c.t0}"
            if c.t0 < end:
                raise ValueError(f"{where} overlaps the previous change of {param}")
            if c.shape == "geometric" and c.t1 is not None and not (value > 0.0 and c.to > 0.0):
                raise ValueError(f"{where}: a geometric ramp needs positive values, {value} -> {c.to}")
            if param == "B2" and not (value > 0.0 and c.to > 0.0):
                raise ValueError(f"{where}: B2 must stay > 0 ({value} -> {c.to}); use a bias_step fault "
                                 "for a bias that appears")
            try:
                base.replace(**{param: c.to})  # type: ignore[attr-defined]
            except ValidationError as exc:
                raise ValueError(f"{where}: {param} = {c.to} is not valid: "
                                 f"{exc.errors()[0]['msg']}") from None
            value, end = c.to, c.end


# ---------------------------------------------------------------- faults


class _Fault(_Strict):
    t0: Time = 0.0
    t1: Time | None = None

    @model_validator(mode="after")
    def _window(self) -> _Fault:
        if self.t1 is not None and not self.t1 >= self.t0:
            raise ValueError(f"fault window needs t1 >= t0, got [{self.t0}, {self.t1}]")
        return self


class _BoundedFault(_Fault):
    t1: Time  # type: ignore[assignment]


class BiasStep(_Fault):
    """A constant ``value`` added to the output from t0 (to t1)."""

    type: Literal["bias_step"]
    value: PerAxis


class RampFault(_Fault):
    """``rate * (t - t0)`` added to the output from t0 (to t1)."""

    type: Literal["ramp"]
    rate: PerAxis


class Stuck(_BoundedFault):
    """The output frozen over [t0, t1] at its value at the first sample in the window."""

    type: Literal["stuck"]


class NoiseBurst(_BoundedFault):
    """The white intensity sigma2 multiplied by ``factor`` over [t0, t1] (jamming, section 12.5)."""

    type: Literal["noise_burst"]
    factor: float = Field(ge=1.0, allow_inf_nan=False)


class Spikes(_Fault):
    """With probability ``p`` per sample and axis, +-``magnitude`` added (sign equally likely)."""

    type: Literal["spikes"]
    p: float = Field(gt=0.0, le=1.0)
    magnitude: float = Field(gt=0.0, allow_inf_nan=False)


class Dropout(_BoundedFault):
    """No samples over [t0, t1], unannounced (the sensor keeps running: seq numbers skip)."""

    type: Literal["dropout"]


Fault = Annotated[BiasStep | RampFault | Stuck | NoiseBurst | Spikes | Dropout, Field(discriminator="type")]


# ---------------------------------------------------------------- sensors, vehicles, scenario


class ScenarioSensor(SensorParams):
    """One sensor: its true error model (SensorParams fields), rate, on/off schedule, changes, faults."""

    name: Name
    rate: float = Field(gt=0.0, le=1e4, allow_inf_nan=False)
    on: list[tuple[Time, Time]] | None = None
    announced: bool = False
    changes: list[SensorChange] = Field(default_factory=list)
    faults: list[Fault] = Field(default_factory=list)

    @model_validator(mode="after")
    def _check(self) -> ScenarioSensor:
        if self.period is not None:
            raise ValueError(f"sensor {self.name}: give rate, not period (period is 1/rate)")
        if self.delay < 0.0:
            raise ValueError(f"sensor {self.name}: a simulated sensor's stamps are late (delay >= 0), not early")
        prev_off = -math.inf
        for t_on, t_off in self.on or ():
            if not t_off > t_on:
                raise ValueError(f"sensor {self.name}: on window [{t_on}, {t_off}] is empty")
            if not t_on > prev_off:
                raise ValueError(f"sensor {self.name}: on windows must be sorted and separated")
            prev_off = t_off
        check_changes(self.changes, self.params, f"sensor {self.name}")
        return self

    @property
    def params(self) -> SensorParams:
        """The error model at the start of the run, with ``period`` = 1/rate."""
        fields = {name: getattr(self, name) for name in SensorParams.model_fields}
        return SensorParams.model_validate({**fields, "period": 1.0 / self.rate})

    def windows(self, duration: float) -> list[tuple[float, float]]:
        """The on windows within [0, duration): the whole run when none are given; windows are cut at
        ``duration`` (a scenario copied with a shorter duration stays consistent)."""
        if self.on is None:
            return [(0.0, duration)]
        return [(a, min(b, duration)) for a, b in self.on if a < duration]


class ScenarioVehicle(_Strict):
    """One vehicle: axes, true motion parameters and initial constants, sensors."""

    name: Name
    axes: list[Name] = Field(default_factory=lambda: ["along"], min_length=1)
    motion: MotionParams = MotionParams()
    truth: TruthInit = TruthInit()
    motion_changes: list[MotionChange] = Field(default_factory=list)
    sensors: list[ScenarioSensor] = Field(min_length=1)

    @model_validator(mode="after")
    def _check(self) -> ScenarioVehicle:
        where = f"vehicle {self.name}"
        if len(set(self.axes)) != len(self.axes):
            raise ValueError(f"{where}: axis names repeat: {self.axes}")
        names = [s.name for s in self.sensors]
        if len(set(names)) != len(names):
            raise ValueError(f"{where}: sensor names repeat: {names}")
        n = len(self.axes)
        m = self.motion
        for name, prior in initial_priors(m).items():
            value = getattr(self.truth, name)
            given = value is not None or getattr(self.truth, f"{name}_std") is not None
            _check_axis_count(value, n, f"{where}: truth.{name}")
            if prior is None and not given:
                raise ValueError(f"{where}: {name} has a diffuse prior (var_{name} unset): "
                                 f"give truth.{name} or truth.{name}_std")
        if "c2" not in initial_priors(m) and (self.truth.c2 is not None or self.truth.c2_std is not None):
            raise ValueError(f"{where}: truth.c2 given but the motion has no constant acceleration "
                             "(kind without acceleration, or var_c2 = 0)")
        check_changes(self.motion_changes, self.motion, where)
        for s in self.sensors:
            for f in s.faults:
                for field in ("value", "rate"):
                    what = f"{where}: sensor {s.name}: {f.type}.{field}"
                    _check_axis_count(getattr(f, field, None), n, what)
        return self


class Scenario(_Strict):
    """A whole simulated run: one or more vehicles over [0, duration)."""

    name: Name
    description: str = ""
    duration: float = Field(gt=0.0, allow_inf_nan=False)
    seed: int = Field(default=0, ge=0)
    vehicles: list[ScenarioVehicle] = Field(min_length=1)

    @model_validator(mode="after")
    def _check(self) -> Scenario:
        names = [v.name for v in self.vehicles]
        if len(set(names)) != len(names):
            raise ValueError(f"vehicle names repeat: {names}")
        total = 0.0
        for v in self.vehicles:
            for s in v.sensors:
                for t_on, t_off in s.on or ():
                    if t_off > self.duration:
                        raise ValueError(f"vehicle {v.name}: sensor {s.name}: on window [{t_on}, {t_off}] "
                                         f"ends after the run (duration {self.duration})")
                total += sum(t_off - t_on for t_on, t_off in s.windows(self.duration)) * s.rate
        if total > MAX_SAMPLES:
            raise ValueError(f"the scenario would produce about {total:.3g} samples (limit {MAX_SAMPLES:g})")
        return self


# ---------------------------------------------------------------- loading


def _builtin_dir() -> resources.abc.Traversable:
    return resources.files("adaptnav.sim").joinpath("scenarios")


def builtin_scenarios() -> list[str]:
    """Names of the built-in scenarios, sorted."""
    return sorted(p.name.removesuffix(".toml") for p in _builtin_dir().iterdir() if p.name.endswith(".toml"))


def parse_scenario(text: str, source: str = "<string>") -> Scenario:
    """A scenario from TOML text; ValueError with a readable reason naming ``source``."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"cannot read scenario {source}: {exc}") from None
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        raise ValueError(f"invalid scenario {source}: {exc}") from None


def load_scenario(name_or_path: str) -> Scenario:
    """A built-in scenario by name, or a scenario TOML file by path."""
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists():
        try:
            text = path.read_text()
        except OSError as exc:
            raise ValueError(f"cannot read scenario {name_or_path}: {exc.strerror or exc}") from None
        return parse_scenario(text, name_or_path)
    if name_or_path not in builtin_scenarios():
        raise ValueError(f"unknown scenario {name_or_path!r}: not a file and not a built-in "
                         f"({', '.join(builtin_scenarios())})")
    return parse_scenario(_builtin_dir().joinpath(f"{name_or_path}.toml").read_text(), name_or_path)
