"""Parsing input payloads (hot path): SensorSample and Command, strictly as wire-v1 states them.

Numbers are JSON numbers and finite: a string such as ``"1.5"``, a boolean, ``NaN`` (not JSON) or an
integer beyond float range makes a sample malformed, and so does an empty ``value``. msgspec decodes
and validates in one pass (eight times quicker than ``json.loads`` and checks by hand); the first
violation becomes a :class:`Rejection` with a fixed :class:`~adaptnav.types.Code` and a short reason,
never an exception. Deep nesting, oversized payloads and bytes that are not UTF-8 are rejections too.

The optional hints are checked on their own: a malformed ``seq`` or ``std`` is dropped, never the
sample (the contract's checker counts the sample well-formed). The engine does the stateful checks:
``t`` increasing per sensor, the axis count per vehicle, the time's plausibility.
"""

from __future__ import annotations

import json
import re
from math import isfinite
from typing import Annotated, Any, NamedTuple

import msgspec
from msgspec import Meta

from adaptnav.types import NAME_PATTERN, SENSOR_KINDS, Code, Command, SensorSample

MAX_PAYLOAD_BYTES = 65_536
"""Default bound on one input payload (a 64-axis sample is under 2 kB)."""


class Rejection(NamedTuple):
    """Why an input payload is not a well-formed wire-v1 message; ``t`` is its time when readable."""

    code: Code
    reason: str
    t: float | None = None


class _Sample(msgspec.Struct):
    t: float
    kind: str
    value: Annotated[list[float], Meta(min_length=1)] | float
    seq: Any = None
    std: Any = None


class _Command(msgspec.Struct):
    type: Annotated[str, Meta(min_length=1)]
    sensor: Annotated[str, Meta(pattern=f"^{NAME_PATTERN}$")] | None = None
    t: float | None = None


class _Time(msgspec.Struct):
    t: Any = None


_decode_sample = msgspec.json.Decoder(_Sample).decode
_decode_command = msgspec.json.Decoder(_Command).decode
_decode_time = msgspec.json.Decoder(_Time).decode
_KINDS = frozenset(SENSOR_KINDS)
_WHERE = re.compile(r" - at `\$\.?(?P<field>[A-Za-z_]*)")

_FIELD_REASONS = {
    "t": (Code.BAD_TIME, "t not a finite number"),
    "value": (Code.BAD_VALUE, "value not a number or a list of numbers"),
    "kind": (Code.UNKNOWN_KIND, "kind not a string"),
    "type": (Code.BAD_FIELD, "type not a non-empty string"),
    "sensor": (Code.BAD_NAME, f"sensor not a name matching {NAME_PATTERN}"),
}


def _show(x: object) -> str:
    text = x if isinstance(x, str) else repr(x)
    return text if len(text) <= 40 else text[:37] + "..."


def _readable_t(data: bytes) -> float | None:
    """The payload's ``t`` if it is a finite JSON number (for rejections), else None."""
    try:
        t = _decode_time(data).t
    except (msgspec.MsgspecError, RecursionError):
        return None
    return float(t) if type(t) in (int, float) and isfinite(t) else None


class _NonFiniteLiteralError(Exception):
    pass


def _refuse(constant: str) -> None:
    raise _NonFiniteLiteralError(constant)


def _has_non_finite_literal(data: bytes) -> bool:
    """Whether ``data`` would be JSON but for a ``NaN`` or ``Infinity`` (which JSON does not have)."""
    if b"NaN" not in data and b"Infinity" not in data:
        return False
    try:
        json.loads(data, parse_constant=_refuse)
    except _NonFiniteLiteralError:
        return True
    except (ValueError, RecursionError):
        return False
    return False


def _without_constants(data: bytes) -> bytes:
    return data.replace(b"-Infinity", b"null").replace(b"Infinity", b"null").replace(b"NaN", b"null")


def _rejection(error: Exception, data: bytes) -> Rejection:
    """The code and reason of a msgspec error."""
    if isinstance(error, RecursionError):
        return Rejection(Code.NOT_JSON, "nested too deeply")
    text = str(error)
    if not isinstance(error, msgspec.ValidationError):
        if _has_non_finite_literal(data):
            return Rejection(Code.NON_FINITE, "non-finite value", _readable_t(_without_constants(data)))
        return Rejection(Code.NOT_JSON, "not JSON")
    t = _readable_t(data)
    if text.startswith("Expected `object`"):
        return Rejection(Code.NOT_OBJECT, "not a JSON object")
    if text.startswith("Object missing required field"):
        return Rejection(Code.MISSING_FIELD, f"missing field '{text.split('`')[1]}'", t)
    where = _WHERE.search(text)
    field = where["field"] if where else ""
    if field == "value":
        if "length >= 1" in text:
            return Rejection(Code.EMPTY_VALUE, "value has no axes", t)
        if "out of range" in text:
            return Rejection(Code.NON_FINITE, "non-finite value", t)
    code, reason = _FIELD_REASONS.get(field, (Code.BAD_FIELD, f"bad field '{field}'"))
    return Rejection(code, reason, t)


def parse_sample(data: bytes, max_bytes: int = MAX_PAYLOAD_BYTES) -> SensorSample | Rejection:
    """Validate one SensorSample payload (stateless checks only)."""
    if len(data) > max_bytes:
        return Rejection(Code.TOO_LARGE, f"payload of {len(data)} bytes, limit {max_bytes}")
    try:
        m = _decode_sample(data)
    except (msgspec.MsgspecError, RecursionError) as error:
        return _rejection(error, data)
    if m.kind not in _KINDS:
        return Rejection(Code.UNKNOWN_KIND, f"unknown kind '{_show(m.kind)}'", m.t)
    value = m.value
    value = tuple(value) if type(value) is list else (value,)
    std = m.std
    return SensorSample(m.t, m.kind, value, _hint_seq(m.seq), None if std is None else _hint_std(std, len(value)))


def _hint_seq(seq: Any) -> int | None:
    return seq if type(seq) is int and seq >= 0 else None


def _hint_std(std: Any, axes: int) -> tuple[float, ...] | None:
    items = std if type(std) is list else [std]
    if len(items) != axes or not all(type(x) in (int, float) for x in items):
        return None
    values = tuple(float(x) for x in items)
    return values if all(isfinite(x) and x > 0.0 for x in values) else None


def parse_command(data: bytes, max_bytes: int = MAX_PAYLOAD_BYTES) -> Command | Rejection:
    """Validate one Command payload."""
    if len(data) > max_bytes:
        return Rejection(Code.TOO_LARGE, f"payload of {len(data)} bytes, limit {max_bytes}")
    try:
        m = _decode_command(data)
    except (msgspec.MsgspecError, RecursionError) as error:
        return _rejection(error, data)
    return Command(m.type, m.sensor, m.t)
