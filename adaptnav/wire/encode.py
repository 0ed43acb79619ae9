"""Encoding engine outputs and simulated inputs as wire-v1 payloads (compact JSON, fixed field order).

Same value, same bytes. Numbers are written by msgspec (shortest round-trip digits, exponents as
``1e20``). An encoder raises :class:`ValueError` on a non-finite number or a negative variance: those
are bugs upstream and must never reach the wire (msgspec itself would write ``null``).
Estimates, the hot path, are checked by hand (their optional fields only when the payload holds a
``null``, the one way msgspec writes a non-finite number); the other payloads against their pydantic
model.
"""

from __future__ import annotations

import numbers
from collections.abc import Callable, Mapping
from math import isfinite
from typing import Any

import msgspec
from pydantic import BaseModel

from adaptnav.types import Command, Estimate, Event, Output, ParamReport, ParamValue, SensorSample, Truth
from adaptnav.wire.schema import (
    CommandMessage,
    EventMessage,
    ParamReportMessage,
    SensorSampleMessage,
    TruthMessage,
)


def _plain(obj: Any) -> Any:
    """What msgspec writes for a value it does not know: a numpy number or a str subclass by value."""
    if isinstance(obj, str):
        return str(obj)
    if isinstance(obj, numbers.Integral):
        return int(obj)
    if isinstance(obj, numbers.Real):
        return float(obj)
    raise TypeError(f"cannot encode {type(obj).__name__} as JSON")


_encode = msgspec.json.Encoder(enc_hook=_plain).encode


def _finite(x: Any) -> bool:
    """Whether every number in a JSON-able value is finite."""
    if isinstance(x, float):
        return isfinite(x)
    if isinstance(x, Mapping):
        return all(_finite(v) for v in x.values())
    if isinstance(x, list | tuple):
        return all(_finite(v) for v in x)
    return True


def _conforming(model: type[BaseModel], payload: dict[str, Any]) -> bytes:
    """Encode ``payload`` after checking it against the wire model (raises ValueError if it does not fit)."""
    model.model_validate(payload)
    if not _finite(payload):
        raise ValueError(f"non-finite number in {model.__name__}: {payload!r}")
    return _encode(payload)


def encode_estimate(e: Estimate) -> bytes:
    """The Estimate payload (hot path): the required fields, then any ``extras``."""
    position, velocity, var_position, var_velocity = e.position, e.velocity, e.var_position, e.var_velocity
    axes = len(position)
    if not (axes == len(velocity) == len(var_position) == len(var_velocity) > 0):
        raise ValueError(f"estimate at t={e.t} has inconsistent axis counts")
    if min(var_position) < 0 or min(var_velocity) < 0:
        raise ValueError(f"estimate at t={e.t} has a negative variance")
    # A sum of finite floats is finite unless it overflows: then look at each.
    numbers = (e.t, *position, *velocity, *var_position, *var_velocity)
    if not isfinite(sum(numbers)) and not all(isfinite(x) for x in numbers):
        raise ValueError(f"estimate at t={e.t} has a non-finite number")
    payload: dict[str, Any] = {
        "t": e.t, "seq": e.seq, "position": position, "velocity": velocity,
        "var_position": var_position, "var_velocity": var_velocity, "sensors": e.sensors, "mode": e.mode,
    }
    extras = e.extras
    if not extras:
        return _encode(payload)
    payload.update(extras)
    data = _encode(payload)
    # msgspec writes a non-finite number as null: only a payload with a null can hold one (an optional
    # field may be null on purpose, e.g. no time to tolerance), and only then are the extras walked.
    if b"null" in data and not _finite(extras):
        raise ValueError(f"estimate at t={e.t} has a non-finite optional field")
    return data


def _per_axis(x: float | tuple[float, ...]) -> float | list[float]:
    return list(x) if isinstance(x, tuple) else x


def _param_payload(values: dict[str, ParamValue]) -> dict[str, dict[str, Any]]:
    payload = {}
    for name in sorted(values):
        p = values[name]
        entry: dict[str, Any] = {"value": _per_axis(p.value), "se": _per_axis(p.se)}
        if p.n is not None:
            entry["n"] = p.n
        payload[name] = entry
    return payload


def encode_params(p: ParamReport) -> bytes:
    """The ParamReport payload; parameter and sensor names sorted, so equal reports give equal bytes."""
    return _conforming(ParamReportMessage, {
        "t": p.t,
        "motion": _param_payload(p.motion),
        "sensors": {s: _param_payload(p.sensors[s]) for s in sorted(p.sensors)},
        "source": p.source,
    })


def encode_event(e: Event) -> bytes:
    """The Event payload, with its ``code`` (and ``evidence`` when it has some)."""
    payload: dict[str, Any] = {"t": e.t, "type": e.type, "sensor": e.sensor, "detail": e.detail, "code": e.code}
    if e.evidence is not None:
        payload["evidence"] = dict(e.evidence)
    return _conforming(EventMessage, payload)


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
