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
from collections.abc import Callable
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


_ABSENT = msgspec.Raw()
"""An optional hint that is not there (an empty Raw is false)."""


class _Sample(msgspec.Struct):
    t: float
    kind: str
    value: Annotated[tuple[float, ...], Meta(min_length=1)] | float
    seq: msgspec.Raw = _ABSENT
    std: msgspec.Raw = _ABSENT


class _Command(msgspec.Struct):
    type: Annotated[str, Meta(min_length=1)]
    sensor: Annotated[str, Meta(pattern=f"^{NAME_PATTERN}$")] | None = None
    t: float | None = None


class _Time(msgspec.Struct):
    t: Any = None


class _Seq(msgspec.Struct):
    seq: msgspec.Raw = _ABSENT


_decode_sample = msgspec.json.Decoder(_Sample).decode
_decode_command = msgspec.json.Decoder(_Command).decode
_decode_time = msgspec.json.Decoder(_Time).decode
_decode_seq = msgspec.json.Decoder(_Seq).decode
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
    try:
        return float(t) if type(t) in (int, float) and isfinite(t) else None
    except OverflowError:  # an integer beyond float range
        return None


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


def _rejection(error: Exception, data: bytes, decode: Callable[[bytes], Any]) -> Any:
    """The code and reason of a msgspec error of ``decode(data)``; the decoded message after all if the
    error was only a NaN or Infinity (not JSON) in a field that may be null."""
    if isinstance(error, RecursionError):
        return Rejection(Code.NOT_JSON, "nested too deeply")
    text = str(error)
    if not isinstance(error, msgspec.ValidationError):
        encoding = json.detect_encoding(data)
        if encoding != "utf-8":  # JSON in UTF-16 or UTF-32 (RFC 8259 section 8.1): read it all the same
            try:
                return decode(data.decode(encoding).encode())
            except (UnicodeError, msgspec.MsgspecError, RecursionError) as again:
                return _rejection(again, data.decode(encoding, "replace").encode(), decode)
        if not _has_non_finite_literal(data):
            return Rejection(Code.NOT_JSON, "not JSON")
        # Which field holds the NaN or Infinity: decode again with them as nulls. If that succeeds,
        # they were in fields that may be null (optional hints, later additions): dropped.
        nulled = _without_constants(data)
        try:
            return decode(nulled)
        except (msgspec.MsgspecError, RecursionError) as again:
            where = _WHERE.search(str(again))
            if where and where["field"] == "t":
                return Rejection(Code.BAD_TIME, "t not a finite number")
        return Rejection(Code.NON_FINITE, "non-finite value", _readable_t(nulled))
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


def _as_bytes(data: bytes | str) -> bytes:
    return data.encode("utf-8", "surrogatepass") if isinstance(data, str) else data


def parse_sample(data: bytes, max_bytes: int = MAX_PAYLOAD_BYTES) -> SensorSample | Rejection:
    """Validate one SensorSample payload (stateless checks only)."""
    if type(data) is not bytes:  # (the usual bytes skip the call)
        data = _as_bytes(data)
    if len(data) > max_bytes:
        return Rejection(Code.TOO_LARGE, f"payload of {len(data)} bytes, limit {max_bytes}")
    try:
        m = _decode_sample(data)
    except (msgspec.MsgspecError, RecursionError) as error:
        m = _rejection(error, data, _decode_sample)
        if type(m) is Rejection:
            return m
    if m.kind not in _KINDS:
        return Rejection(Code.UNKNOWN_KIND, f"unknown kind '{_show(m.kind)}'", m.t)
    value = m.value
    if type(value) is not tuple:
        value = (value,)
    seq, std = m.seq, m.std
    return SensorSample(m.t, m.kind, value, _hint_seq(seq) if seq else None,
                        _hint_std(std, len(value)) if std else None)


def _hint(raw: msgspec.Raw) -> Any:
    """An optional hint's value, or None when it is not JSON this decoder takes."""
    try:
        return msgspec.json.decode(raw)
    except (msgspec.MsgspecError, RecursionError):
        return None


_MAX_SEQ = 2**63 - 1


def _hint_seq(raw: msgspec.Raw) -> int | None:
    seq = _hint(raw)
    return seq if type(seq) is int and 0 <= seq <= _MAX_SEQ else None


def sample_seq(data: bytes) -> int | None:
    """The ``seq`` of a sample payload that is not parsed otherwise (one the daemon sheds), by the rule
    of :func:`parse_sample`; None if it has no usable one. Only that field is read."""
    try:
        seq = _decode_seq(data).seq
    except (msgspec.MsgspecError, RecursionError):
        return None
    return _hint_seq(seq) if seq else None


def _hint_std(raw: msgspec.Raw, axes: int) -> tuple[float, ...] | None:
    std = _hint(raw)
    items = std if type(std) is list else [std]
    if len(items) != axes or not all(type(x) in (int, float) for x in items):
        return None
    try:
        values = tuple(float(x) for x in items)
    except OverflowError:
        return None
    return values if all(isfinite(x) and x > 0.0 for x in values) else None


def parse_command(data: bytes, max_bytes: int = MAX_PAYLOAD_BYTES) -> Command | Rejection:
    """Validate one Command payload."""
    data = _as_bytes(data)
    if len(data) > max_bytes:
        return Rejection(Code.TOO_LARGE, f"payload of {len(data)} bytes, limit {max_bytes}")
    try:
        m = _decode_command(data)
    except (msgspec.MsgspecError, RecursionError) as error:
        m = _rejection(error, data, _decode_command)
        return m if type(m) is Rejection else Rejection(Code.NON_FINITE, "non-finite value")
    return Command(m.type, m.sensor, m.t)
