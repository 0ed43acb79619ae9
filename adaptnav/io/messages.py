"""The wire-v1 messages: JSON models, fast parsers and encoders, key expressions.

Every payload on the wire and in recordings is one JSON object (shared spec ``wire-v1.md``).
The pydantic models below state what is well-formed: they supply the JSON Schema stored with
each MCAP channel and validate commands and every encoded output but the Estimate. The two
payloads of the replay hot path are handled by hand: :func:`parse_sample` accepts exactly what
the contract's checker calls well-formed, and :func:`encode_estimate` writes the bytes the JSON
encoder would. Parsers turn the first violation into a short :class:`Rejection` reason instead
of raising.

The engine's dataclasses (:mod:`adaptnav.types`) carry a ``vehicle``; on the wire the vehicle is
part of the key expression, never of the payload. Encoders write compact JSON with a fixed field
order (same value, same bytes) and raise :class:`ValueError` on a non-finite number or a negative
variance: those are bugs upstream and must never reach the wire.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache, lru_cache
from math import isfinite
from typing import Annotated, Any, NamedTuple

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    StrictInt,
    StrictStr,
    ValidationError,
    WithJsonSchema,
    model_validator,
)

from adaptnav.types import (
    SENSOR_KINDS,
    Command,
    Estimate,
    Event,
    Output,
    ParamReport,
    ParamValue,
    SensorKind,
    SensorSample,
    Truth,
)

NAME_PATTERN = r"[A-Za-z0-9_-]{1,64}"
"""Vehicle, sensor and prefix-segment names (wire-v1 key expressions)."""

_NAME = re.compile(NAME_PATTERN)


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
    """A spectral parameter with its standard error."""

    model_config = _wire_config("ParamValue")

    value: _FiniteFloat
    se: _NonNegativeFloat


class ParamReportMessage(BaseModel):
    """wire-v1 ParamReport: ``sigma2``, ``B2``, ``gamma`` per sensor, ``C2``, ``beta`` for the motion."""

    model_config = _wire_config("ParamReport")

    t: _FiniteFloat
    motion: dict[StrictStr, ParamValueMessage]
    sensors: dict[Name, dict[StrictStr, ParamValueMessage]]
    source: StrictStr = Field("prior", description="where the values come from, e.g. prior or estimated")


class EventMessage(BaseModel):
    """wire-v1 Event (``type`` is open: more types may be added)."""

    model_config = _wire_config("Event")

    t: _FiniteFloat
    type: Annotated[StrictStr, Field(min_length=1)]
    sensor: Name | None = None
    detail: StrictStr = ""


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


# ---------------------------------------------------------------- parsing (hot path)


@dataclass(frozen=True, slots=True)
class Rejection:
    """Why an input payload is not a well-formed wire-v1 message; ``t`` is its time when readable."""

    reason: str
    t: float | None = None


_FIELD_REASONS = {
    "t": "t not a finite number",
    "value": "value not a number or a list of numbers",
    "seq": "seq not a non-negative integer",
    "std": "std must be positive finite",
    "type": "type not a non-empty string",
    "sensor": f"sensor not a name matching {NAME_PATTERN}",
}


def _show(x: object) -> str:
    text = x if isinstance(x, str) else json.dumps(x, default=str)
    return text if len(text) <= 40 else text[:37] + "..."


def _reason(error: ValidationError) -> str:
    """One short reason for the first violation, e.g. ``missing field 'value'``."""
    first = error.errors(include_url=False)[0]
    kind, loc = first["type"], first["loc"]
    if kind == "json_invalid":
        return "not JSON"
    if kind in ("model_type", "model_attributes_type"):
        return "not a JSON object"
    if not loc:
        return str(first["ctx"]["error"])
    field = str(loc[0])
    if kind == "missing":
        return f"missing field '{field}'"
    if field == "kind":
        return f"unknown kind '{_show(first['input'])}'"
    if field == "value" and kind == "finite_number":
        return "non-finite value"
    if field == "value" and kind == "too_short":
        return "value has no axes"
    return _FIELD_REASONS.get(field, f"bad field '{field}'")


def _readable_t(data: bytes | str) -> float | None:
    """The payload's ``t`` if it is a finite number (for rejections), else None."""
    try:
        t = json.loads(data).get("t")
    except (ValueError, AttributeError):
        return None
    return float(t) if type(t) in (int, float) and isfinite(t) else None


_KINDS = frozenset(SENSOR_KINDS)
_NUMBER_TYPES = (int, float, bool)
_scan_json = json.JSONDecoder().scan_once
_as_float = float.__float__  # raises TypeError unless handed a float


def _loads(data: bytes | str) -> Any:
    """``json.loads(data)``, with its errors; quicker when ``data`` is bytes holding one JSON object.

    ``json.loads`` decodes bytes that start with ``{`` as UTF-8 (with ``surrogatepass``) unless a
    NUL follows, which no UTF-8 JSON text has there; when the object scanned from the start is all
    there is, it is the answer. Anything else (leading or trailing whitespace, other types,
    malformed text, the NUL) goes through ``json.loads``.
    """
    if type(data) is bytes and data[:1] == b"{":
        try:
            text = data.decode("utf-8", "surrogatepass")
            obj, end = _scan_json(text, 0)
        except (ValueError, StopIteration):
            pass
        else:
            if end == len(text):
                return obj
    return json.loads(data)


def parse_sample(data: bytes | str) -> SensorSample | Rejection:
    """Validate one SensorSample payload (stateless checks only; hot path).

    What counts as well-formed is exactly what the contract's checker counts (``t`` anything
    ``float()`` reads as a finite number, ``kind`` one of the three, ``value`` a finite number or a
    list of them, JSON booleans counting as numbers), so that every sample a consumer of the
    contract expects an estimate for gets one. The optional hints are checked on their own: a
    malformed ``seq`` or ``std`` is dropped, never the sample. The engine does the stateful checks:
    ``t`` increasing per sensor, axis count per vehicle.
    """
    try:
        m = _loads(data)
    except ValueError:
        return Rejection("not JSON")
    if type(m) is dict:
        # The common case, decided without the general checks: a finite float t, a known kind and
        # a non-empty list of floats with a finite sum (so each is finite).
        t, kind, raw = m.get("t"), m.get("kind"), m.get("value")
        if type(t) is float and type(kind) is str and type(raw) is list and kind in _KINDS and isfinite(t):
            try:
                value = tuple(map(_as_float, raw))
            except TypeError:
                value = ()
            if value and isfinite(sum(value)):
                std = m.get("std")
                return SensorSample(t, kind, value, _hint_seq(m.get("seq")),
                                    None if std is None else _hint_std(std, len(value)))
    return _checked_sample(m)


def _checked_sample(m: Any) -> SensorSample | Rejection:
    """:func:`parse_sample` of any decoded JSON value, with the first reason it is not well-formed."""
    if not isinstance(m, dict):
        return Rejection("not a JSON object")
    for name in ("t", "kind", "value"):
        if name not in m:
            return Rejection(f"missing field '{name}'", _finite_time(m.get("t")))
    t = _finite_time(m["t"])
    if t is None:
        return Rejection(_FIELD_REASONS["t"])
    kind = m["kind"]
    if not isinstance(kind, str) or kind not in _KINDS:
        return Rejection(f"unknown kind '{_show(kind)}'", t)
    raw = m["value"]
    items = raw if isinstance(raw, list) else [raw]
    if not items:
        return Rejection("value has no axes", t)
    if not all(type(x) in _NUMBER_TYPES for x in items):
        return Rejection(_FIELD_REASONS["value"], t)
    try:
        value = tuple(float(x) for x in items)
    except OverflowError:  # an integer literal beyond float range
        return Rejection(_FIELD_REASONS["value"], t)
    if not isfinite(sum(value)) and not all(isfinite(x) for x in value):
        return Rejection("non-finite value", t)
    return SensorSample(t, kind, value, _hint_seq(m.get("seq")), _hint_std(m.get("std"), len(value)))


def _finite_time(t: Any) -> float | None:
    """``float(t)`` when that is a finite number (the checker's reading of ``t``), else None."""
    if isinstance(t, (list, dict)) or t is None:
        return None
    try:
        value = float(t)
    except (TypeError, ValueError, OverflowError):
        return None
    return value if isfinite(value) else None


def _hint_seq(seq: Any) -> int | None:
    return seq if type(seq) is int and seq >= 0 else None


def _hint_std(std: Any, axes: int) -> tuple[float, ...] | None:
    items = std if isinstance(std, list) else [std]
    if std is None or len(items) != axes or not all(type(x) in (int, float) for x in items):
        return None
    values = tuple(float(x) for x in items)
    return values if all(isfinite(x) and x > 0.0 for x in values) else None


def parse_command(data: bytes | str) -> Command | Rejection:
    """Validate one Command payload."""
    try:
        m = CommandMessage.model_validate_json(data)
    except ValidationError as e:
        return Rejection(_reason(e), _readable_t(data))
    return Command(m.type, m.sensor, m.t)


# ---------------------------------------------------------------- decoding (non-hot path)


def decode_estimate(data: bytes | str, vehicle: str) -> Estimate:
    """An Estimate payload of ``vehicle``; raises pydantic's ValidationError (a ValueError) if malformed."""
    m = EstimateMessage.model_validate_json(data)
    return Estimate(vehicle, m.t, m.seq, m.position, m.velocity, m.var_position, m.var_velocity,
                    m.sensors, m.mode)


def _param_values(values: dict[str, ParamValueMessage]) -> dict[str, ParamValue]:
    return {name: ParamValue(p.value, p.se) for name, p in values.items()}


def decode_params(data: bytes | str, vehicle: str) -> ParamReport:
    """A ParamReport payload of ``vehicle``; raises ValueError if malformed."""
    m = ParamReportMessage.model_validate_json(data)
    return ParamReport(vehicle, m.t, _param_values(m.motion),
                       {s: _param_values(p) for s, p in m.sensors.items()}, m.source)


def decode_event(data: bytes | str, vehicle: str) -> Event:
    """An Event payload of ``vehicle``; raises ValueError if malformed."""
    m = EventMessage.model_validate_json(data)
    return Event(vehicle, m.t, m.type, m.sensor, m.detail)


def decode_truth(data: bytes | str) -> Truth:
    """A Truth payload; raises ValueError if malformed."""
    m = TruthMessage.model_validate_json(data)
    return Truth(m.t, m.position, m.velocity)


# ---------------------------------------------------------------- encoding

_dumps = json.JSONEncoder(separators=(",", ":"), allow_nan=False).encode


def _conforming(model: type[BaseModel], payload: dict[str, Any]) -> bytes:
    """Encode ``payload`` after checking it against the wire model (raises ValueError if it does not fit)."""
    model.model_validate(payload)
    return _dumps(payload).encode()


def encode_estimate(e: Estimate) -> bytes:
    """The Estimate payload (hot path: checked by hand, not by the model, for speed).

    The bytes are always those of the compact JSON encoder (:func:`_estimate_json`). When every
    number is a finite ``float``, the seq an ``int`` and the names strings, they are formatted
    from a template instead, which is quicker: ``%r`` of a float and ``%d`` of an int are exactly
    what the encoder writes for them.
    """
    position, velocity, var_position, var_velocity = e.position, e.velocity, e.var_position, e.var_velocity
    axes = len(position)
    if not (axes == len(velocity) == len(var_position) == len(var_velocity) > 0):
        raise ValueError(f"estimate at t={e.t} has inconsistent axis counts")
    if min(var_position) < 0 or min(var_velocity) < 0:
        raise ValueError(f"estimate at t={e.t} has a negative variance")
    numbers = (*position, *velocity, *var_position, *var_velocity)
    # A sum of finite floats is finite unless it overflows, and then the encoder decides.
    if (type(e.seq) is int and type(e.t) is float and set(map(type, numbers)) == _FLOAT
            and isfinite(e.t + sum(numbers))):
        try:
            names = _estimate_names(e.sensors, e.mode)
        except TypeError:  # unhashable names: the encoder decides
            names = None
        if names is not None:
            return (_estimate_template(axes) % (e.t, e.seq, *numbers, names)).encode()
    return _estimate_json(e)


_FLOAT = frozenset({float})


@cache
def _estimate_template(axes: int) -> str:
    """The ``%``-template of an Estimate payload with ``axes`` axes: t, seq, the numbers, the names."""
    row = ",".join(["%r"] * axes)
    return (f'{{"t":%r,"seq":%d,"position":[{row}],"velocity":[{row}],"var_position":[{row}],'
            f'"var_velocity":[{row}]%s')


@lru_cache(maxsize=256)
def _estimate_names(sensors: tuple[str, ...], mode: str) -> str | None:
    """The end of an Estimate payload, ``,"sensors":[...],"mode":"..."}``; None unless all are strings."""
    if type(sensors) is not tuple or type(mode) is not str or not all(type(s) is str for s in sensors):
        return None
    return "," + _dumps({"sensors": sensors, "mode": mode})[1:]


def _estimate_json(e: Estimate) -> bytes:
    """The Estimate payload by the JSON encoder (raises ValueError on a non-finite number)."""
    return _dumps({
        "t": e.t,
        "seq": e.seq,
        "position": e.position,
        "velocity": e.velocity,
        "var_position": e.var_position,
        "var_velocity": e.var_velocity,
        "sensors": e.sensors,
        "mode": e.mode,
    }).encode()


def _param_payload(values: dict[str, ParamValue]) -> dict[str, dict[str, float]]:
    return {name: {"value": values[name].value, "se": values[name].se} for name in sorted(values)}


def encode_params(p: ParamReport) -> bytes:
    """The ParamReport payload; parameter and sensor names sorted, so equal reports give equal bytes."""
    return _conforming(ParamReportMessage, {
        "t": p.t,
        "motion": _param_payload(p.motion),
        "sensors": {s: _param_payload(p.sensors[s]) for s in sorted(p.sensors)},
        "source": p.source,
    })


def encode_event(e: Event) -> bytes:
    """The Event payload."""
    return _conforming(EventMessage, {"t": e.t, "type": e.type, "sensor": e.sensor, "detail": e.detail})


def encode_sample(s: SensorSample) -> bytes:
    """The SensorSample payload (``seq`` and ``std`` only when set)."""
    payload: dict[str, Any] = {"t": s.t, "kind": s.kind, "value": s.value}
    if s.seq is not None:
        payload["seq"] = s.seq
    if s.std is not None:
        payload["std"] = s.std
    return _conforming(SensorSampleMessage, payload)


def encode_truth(truth: Truth) -> bytes:
    """The Truth payload."""
    return _conforming(TruthMessage, {"t": truth.t, "position": truth.position, "velocity": truth.velocity})


def encode_command(c: Command) -> bytes:
    """The Command payload (``sensor`` and ``t`` are written as null when unset)."""
    return _conforming(CommandMessage, {"type": c.type, "sensor": c.sensor, "t": c.t})



_OUTPUT_ENCODERS: dict[type, tuple[str, Callable[[Any], bytes]]] = {
    Estimate: ("estimate", encode_estimate),
    ParamReport: ("params", encode_params),
    Event: ("event", encode_event),
}


def encode_output(output: Output) -> tuple[str, bytes]:
    """``(topic kind, payload)`` of an engine output: ``estimate``, ``params`` or ``event``."""
    kind, encode = _OUTPUT_ENCODERS[type(output)]
    return kind, encode(output)

# ---------------------------------------------------------------- key expressions

SENSOR_TOPIC_KINDS = ("sensor", "alive")
"""Key-expression kinds that end with a sensor name."""
VEHICLE_TOPIC_KINDS = ("command", "estimate", "params", "event", "truth", "state")
"""Key-expression kinds that end with the kind itself."""


class TopicParts(NamedTuple):
    """A wire-v1 key expression taken apart."""

    prefix: str
    vehicle: str
    kind: str
    sensor: str | None


def is_name(name: object) -> bool:
    """Whether ``name`` is a valid vehicle, sensor or prefix-segment name."""
    return isinstance(name, str) and _NAME.fullmatch(name) is not None


def _valid_prefix(prefix: str) -> bool:
    return all(is_name(segment) for segment in prefix.split("/"))


def topic(prefix: str, vehicle: str, kind: str, sensor: str | None = None) -> str:
    """The key expression ``<prefix>/<vehicle>/<kind>[/<sensor>]``; ValueError on a bad name or kind."""
    if not _valid_prefix(prefix):
        raise ValueError(f"bad prefix {prefix!r}: '/'-separated names matching {NAME_PATTERN}")
    if not is_name(vehicle):
        raise ValueError(f"bad vehicle name {vehicle!r}: must match {NAME_PATTERN}")
    if kind in SENSOR_TOPIC_KINDS:
        if not is_name(sensor):
            raise ValueError(f"bad sensor name {sensor!r} for a {kind} topic: must match {NAME_PATTERN}")
        return f"{prefix}/{vehicle}/{kind}/{sensor}"
    if kind not in VEHICLE_TOPIC_KINDS:
        raise ValueError(f"unknown topic kind {kind!r}")
    if sensor is not None:
        raise ValueError(f"a {kind} topic has no sensor")
    return f"{prefix}/{vehicle}/{kind}"


def parse_topic(key: str) -> TopicParts | None:
    """Take a key expression apart, or None if it is not a wire-v1 one.

    The prefix may have several segments. ``.../<vehicle>/sensor/<name>`` is read as a sensor
    topic even when ``<name>`` is also a kind, so a vehicle should not be named ``sensor`` or ``alive``.
    """
    parts = key.split("/")
    if len(parts) >= 4 and parts[-2] in SENSOR_TOPIC_KINDS:
        *head, vehicle, kind, sensor = parts
    elif len(parts) >= 3 and parts[-1] in VEHICLE_TOPIC_KINDS:
        *head, vehicle, kind = parts
        sensor = None
    else:
        return None
    prefix = "/".join(head)
    if not (_valid_prefix(prefix) and is_name(vehicle) and (sensor is None or is_name(sensor))):
        return None
    return TopicParts(prefix, vehicle, kind, sensor)
