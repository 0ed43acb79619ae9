"""The wire-v1 messages as pydantic models: what is well-formed, stated once.

The models give each MCAP channel its JSON Schema (:func:`json_schema`), validate the non-hot
outputs before they are written (parameter reports, events) and decode messages for tools and
tests (``decode_*``). The two payloads of the hot path, samples in and estimates out, are parsed
and encoded by :mod:`adaptnav.wire.parse` and :mod:`adaptnav.wire.encode` (msgspec), to the same
rules.

The engine's named tuples (:mod:`adaptnav.types`) carry a ``vehicle``; on the wire the vehicle is
part of the key expression, never of the payload.
"""

from __future__ import annotations

import json
from functools import cache
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    StrictInt,
    StrictStr,
    WithJsonSchema,
    model_validator,
)

from adaptnav.types import (
    NAME_PATTERN,
    Estimate,
    Event,
    ParamReport,
    ParamValue,
    SensorKind,
    Truth,
)

# ---------------------------------------------------------------- field types

def _one_axis_shorthand(v: Any) -> Any:
    """wire-v1: a scalar is accepted as shorthand for a one-axis list."""
    return v if isinstance(v, list | tuple) else (v,)


def _per_axis_schema(item: dict[str, Any]) -> dict[str, Any]:
    return {"anyOf": [item, {"type": "array", "items": item, "minItems": 1}]}


_FiniteFloat = Annotated[float, Field(strict=True, allow_inf_nan=False)]
_NonNegativeFloat = Annotated[float, Field(strict=True, allow_inf_nan=False, ge=0)]
_PositiveFloat = Annotated[float, Field(strict=True, allow_inf_nan=False, gt=0)]

PerAxis = Annotated[
    tuple[_FiniteFloat, ...],
    BeforeValidator(_one_axis_shorthand),
    Field(min_length=1),
    WithJsonSchema(_per_axis_schema({"type": "number"})),
]
PerAxisNonNegative = Annotated[
    tuple[_NonNegativeFloat, ...],
    BeforeValidator(_one_axis_shorthand),
    Field(min_length=1),
    WithJsonSchema(_per_axis_schema({"type": "number", "minimum": 0})),
]
PerAxisPositive = Annotated[
    tuple[_PositiveFloat, ...],
    BeforeValidator(_one_axis_shorthand),
    Field(min_length=1),
    WithJsonSchema(_per_axis_schema({"type": "number", "exclusiveMinimum": 0})),
]
Name = Annotated[StrictStr, Field(pattern=f"^{NAME_PATTERN}$")]


def _wire_config(title: str) -> ConfigDict:
    # extra="ignore": wire-v1 grows only by optional fields, which old readers must accept.
    return ConfigDict(title=title, frozen=True, extra="ignore")


def _same_axis_count(model: BaseModel, fields: tuple[str, ...]) -> None:
    counts = {name: len(getattr(model, name)) for name in fields if getattr(model, name) is not None}
    if len(set(counts.values())) > 1:
        raise ValueError(f"{' and '.join(counts)} differ in axis count")


# ---------------------------------------------------------------- wire models


class SensorSampleMessage(BaseModel):
    """wire-v1 SensorSample: one measurement of one sensor, one number per axis."""

    model_config = _wire_config("SensorSample")

    t: _FiniteFloat = Field(description="sample time, s, strictly increasing per sensor")
    kind: SensorKind = Field(description="what the sensor measures")
    value: PerAxis = Field(description="the measurement, one per axis (m, m/s or m/s^2)")
    seq: Annotated[StrictInt, Field(ge=0)] | None = Field(None, description="per-sensor sequence number")
    std: PerAxisPositive | None = Field(None, description="the sensor's own 1-sigma noise claim per axis")

    @model_validator(mode="after")
    def _axes(self) -> SensorSampleMessage:
        _same_axis_count(self, ("value", "std"))
        return self


class EstimateMessage(BaseModel):
    """wire-v1 Estimate: the estimate after one accepted sample, with its predicted error variance."""

    model_config = _wire_config("Estimate")

    t: _FiniteFloat
    seq: Annotated[StrictInt, Field(ge=0)]
    position: PerAxis
    velocity: PerAxis
    var_position: PerAxisNonNegative
    var_velocity: PerAxisNonNegative
    sensors: tuple[Name, ...]
    mode: StrictStr

    @model_validator(mode="after")
    def _axes(self) -> EstimateMessage:
        _same_axis_count(self, ("position", "velocity", "var_position", "var_velocity"))
        return self


class ParamValueMessage(BaseModel):
    """A spectral parameter with its standard error: a number for every axis, or one per axis."""

    model_config = _wire_config("ParamValue")

    value: _FiniteFloat | Annotated[tuple[_FiniteFloat, ...], Field(min_length=1)]
    se: _NonNegativeFloat | Annotated[tuple[_NonNegativeFloat, ...], Field(min_length=1)]
    n: Annotated[StrictInt, Field(ge=0)] | None = Field(None, description="samples behind the estimate")

    @model_validator(mode="after")
    def _axes(self) -> ParamValueMessage:
        if isinstance(self.value, tuple) and isinstance(self.se, tuple) and len(self.value) != len(self.se):
            raise ValueError("value and se differ in axis count")
        return self


class ParamReportMessage(BaseModel):
    """wire-v1 ParamReport: ``sigma2``, ``B2``, ``gamma`` per sensor, ``C2``, ``beta`` for the motion."""

    model_config = _wire_config("ParamReport")

    t: _FiniteFloat
    motion: dict[StrictStr, ParamValueMessage]
    sensors: dict[Name, dict[StrictStr, ParamValueMessage]]
    source: Literal["prior", "config", "learned", "mixed"] = Field(
        "prior", description="where the values in use come from")


class EventMessage(BaseModel):
    """wire-v1 Event (``type`` is open: more types may be added)."""

    model_config = _wire_config("Event")

    t: _FiniteFloat
    type: Annotated[StrictStr, Field(min_length=1)]
    sensor: Name | None = None
    detail: StrictStr = ""
    code: StrictStr | None = Field(None, description="the fixed reason, e.g. not_increasing, gate, cusum")
    evidence: dict[StrictStr, Any] | None = Field(None, description="the test, statistic, threshold, ...")


class CommandMessage(BaseModel):
    """wire-v1 Command: an announced change of the operating schedule (``type`` is open)."""

    model_config = _wire_config("Command")

    type: Annotated[StrictStr, Field(min_length=1)]
    sensor: Name | None = None
    t: _FiniteFloat | None = None


class TruthMessage(BaseModel):
    """wire-v1 Truth: simulated ground truth (the estimator never reads it)."""

    model_config = _wire_config("Truth")

    t: _FiniteFloat
    position: PerAxis
    velocity: PerAxis

    @model_validator(mode="after")
    def _axes(self) -> TruthMessage:
        _same_axis_count(self, ("position", "velocity"))
        return self


MESSAGE_MODELS: dict[str, type[BaseModel]] = {
    "sensor": SensorSampleMessage,
    "command": CommandMessage,
    "estimate": EstimateMessage,
    "params": ParamReportMessage,
    "event": EventMessage,
    "truth": TruthMessage,
}
"""The payload model of each key-expression kind that carries one."""


@cache
def json_schema(kind: str) -> tuple[str, bytes]:
    """``(message name, JSON Schema as compact UTF-8 JSON)`` of the payload of topic kind ``kind``."""
    model = MESSAGE_MODELS[kind]
    schema = model.model_json_schema(mode="validation")
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    text = json.dumps(schema, separators=(",", ":"), sort_keys=True)
    return str(model.model_config["title"]), text.encode()


# ---------------------------------------------------------------- decoding (non-hot path)


def decode_estimate(data: bytes | str, vehicle: str) -> Estimate:
    """An Estimate payload of ``vehicle``; raises pydantic's ValidationError (a ValueError) if malformed."""
    m = EstimateMessage.model_validate_json(data)
    extras = {k: v for k, v in json.loads(data).items() if k not in EstimateMessage.model_fields} or None
    return Estimate(vehicle, m.t, m.seq, m.position, m.velocity, m.var_position, m.var_velocity,
                    m.sensors, m.mode, extras)


def _param_values(values: dict[str, ParamValueMessage]) -> dict[str, ParamValue]:
    return {name: ParamValue(p.value, p.se, p.n) for name, p in values.items()}


def decode_params(data: bytes | str, vehicle: str) -> ParamReport:
    """A ParamReport payload of ``vehicle``; raises ValueError if malformed."""
    m = ParamReportMessage.model_validate_json(data)
    return ParamReport(vehicle, m.t, _param_values(m.motion),
                       {s: _param_values(p) for s, p in m.sensors.items()}, m.source)


def decode_event(data: bytes | str, vehicle: str) -> Event:
    """An Event payload of ``vehicle``; raises ValueError if malformed."""
    m = EventMessage.model_validate_json(data)
    return Event(vehicle, m.t, m.type, m.sensor, m.detail, m.code or "", m.evidence)


def decode_truth(data: bytes | str) -> Truth:
    """A Truth payload; raises ValueError if malformed."""
    m = TruthMessage.model_validate_json(data)
    return Truth(m.t, m.position, m.velocity)
