"""Typed values that cross the engine boundary, and the vocabulary they use (no I/O, no validation).

The engine consumes :class:`SensorSample` and :class:`Command` and produces :class:`Estimate`,
:class:`ParamReport` and :class:`Event`. Their wire form (JSON, wire-v1) lives in
:mod:`adaptnav.wire`. They are immutable named tuples: a value per message, and four times cheaper
to create than frozen dataclasses, which matters at tens of thousands of samples a second.

Everything a program may branch on is declared here once: the event types (:class:`EventType`), the
reason codes every event carries (:class:`Code`), the operating modes (:class:`Mode`) and the
command types (:class:`CommandType`). They are string enums, so they are their wire strings.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, Literal, NamedTuple

SensorKind = Literal["position", "velocity", "acceleration"]
SENSOR_KINDS: tuple[str, ...] = ("position", "velocity", "acceleration")

NAME_PATTERN = r"[A-Za-z0-9_-]{1,64}"
"""Vehicle, sensor and prefix-segment names (wire-v1 key expressions)."""

_NAME = re.compile(NAME_PATTERN)


def is_name(name: object) -> bool:
    """Whether ``name`` is a valid vehicle, sensor or prefix-segment name."""
    return isinstance(name, str) and _NAME.fullmatch(name) is not None


KEY_SEPARATOR = "|"
"""Between the two names of a key written as one string in a snapshot: (owner, parameter) of a
standard error or a sample count, or the two sensors of a pair. No name has it (:data:`NAME_PATTERN`,
and the parameters' names), so the key is read back unambiguously."""
_OLD_SEPARATOR = "\x1f"
"""What snapshots of the ``auto`` tuner written before put between the two names instead."""


def key_text(key: tuple[str, str]) -> str:
    """A key of two names as one string (:data:`KEY_SEPARATOR`), for a JSON object's keys."""
    return f"{key[0]}{KEY_SEPARATOR}{key[1]}"


def key_from_text(text: str) -> tuple[str, str]:
    """The key a :func:`key_text` (or an older tuner snapshot) wrote."""
    separator = _OLD_SEPARATOR if _OLD_SEPARATOR in text else KEY_SEPARATOR
    first, second = text.rsplit(separator, 1)
    return first, second


class EventType(StrEnum):
    """wire-v1 ``Event.type``."""

    SENSOR_JOINED = "sensor_joined"
    SENSOR_LEFT = "sensor_left"
    FAULT = "fault"
    RECOVERED = "recovered"
    STRUCTURE = "structure"
    RETUNE = "retune"
    ALARM = "alarm"
    INPUT_REJECTED = "input_rejected"


class Code(StrEnum):
    """The fixed reason of an event (wire-v1 ``Event.code``), for programs; ``detail`` is for people."""

    # input_rejected: the message itself
    NOT_JSON = "not_json"
    NOT_OBJECT = "not_object"
    MISSING_FIELD = "missing_field"
    BAD_TIME = "bad_time"
    UNKNOWN_KIND = "unknown_kind"
    BAD_VALUE = "bad_value"
    EMPTY_VALUE = "empty_value"
    NON_FINITE = "non_finite"
    BAD_FIELD = "bad_field"
    TOO_LARGE = "too_large"
    BAD_NAME = "bad_name"
    # input_rejected: against what the engine knows
    NOT_INCREASING = "not_increasing"
    AXIS_COUNT = "axis_count"
    TIME_IMPLAUSIBLE = "time_implausible"
    VALUE_IMPLAUSIBLE = "value_implausible"
    VEHICLE_LIMIT = "vehicle_limit"
    SENSOR_LIMIT = "sensor_limit"
    AXIS_LIMIT = "axis_limit"
    UNKNOWN_COMMAND = "unknown_command"
    NO_SENSOR = "no_sensor"
    UNKNOWN_SENSOR = "unknown_sensor"
    # alarm, fault, recovered: what the structure policy saw
    GATE = "gate"
    GATE_SUSPENDED = "gate_suspended"
    GATE_REARMED = "gate_rearmed"
    KIND_MISMATCH = "kind_mismatch"
    LATE = "late"
    SEQ_GAP = "seq_gap"
    OVERLOAD = "overload"
    INTERNAL_ERROR = "internal_error"
    CUSUM = "cusum"
    NIS = "nis"
    VOTE = "vote"
    PAIRWISE = "pairwise"
    STUCK = "stuck"
    BURST = "burst"
    SPIKE = "spike"
    TIME_JUMP = "time_jump"
    TIMEOUT = "timeout"
    CONFLICT = "conflict"
    QUARANTINE = "quarantine"
    READMITTED = "readmitted"
    # alarm: accuracy indication
    TOLERANCE = "tolerance"
    SELF_CHECK = "self_check"
    # sensor_joined, sensor_left, structure
    FIRST_SAMPLE = "first_sample"
    LIVELINESS = "liveliness"
    COMMAND = "command"
    ANNOUNCED = "announced"
    RESET = "reset"
    GAP = "gap"
    REMOVED = "removed"
    SNAPSHOT_REJECTED = "snapshot_rejected"
    # retune
    PARAMS = "params"
    LEARNED = "learned"


class Mode(StrEnum):
    """wire-v1 ``Estimate.mode``: what the current structure can do (book ch. 5, 8, 12.5)."""

    INITIALIZING = "initializing"
    NORMAL = "normal"
    DEAD_RECKONING = "dead_reckoning"
    MEMORY = "memory"
    DEGRADED = "degraded"


class CommandType(StrEnum):
    """wire-v1 ``Command.type`` values the engine knows (the book's variant 2 of structure change)."""

    SENSOR_ON = "sensor_on"
    SENSOR_OFF = "sensor_off"
    RESET = "reset"


class SensorSample(NamedTuple):
    """One measurement of one sensor: ``value`` holds one number per axis (wire-v1 SensorSample)."""

    t: float
    kind: str
    value: tuple[float, ...]
    seq: int | None = None
    std: tuple[float, ...] | None = None


class Command(NamedTuple):
    """An announced change of the operating schedule (the book's variant 2 of structure change)."""

    type: str
    sensor: str | None = None
    t: float | None = None


class Estimate(NamedTuple):
    """The estimate right after the update with one accepted sample, with its predicted variance.

    ``extras`` holds optional wire fields (error budget, covariance, ...), written after the
    required ones; None when there are none."""

    vehicle: str
    t: float
    seq: int
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    var_position: tuple[float, ...]
    var_velocity: tuple[float, ...]
    sensors: tuple[str, ...]
    mode: str
    extras: Mapping[str, Any] | None = None


PerAxis = float | tuple[float, ...]
"""A parameter's value or standard error: one number for every axis, or one per axis."""


class ParamValue(NamedTuple):
    """A parameter value with its standard error (``se`` is 0 for a value that is not estimated);
    either is a number for every axis or a tuple with one number per axis. ``n`` is the number of
    samples behind an estimate, when it is one."""

    value: PerAxis
    se: PerAxis
    n: int | None = None


ParamSource = Literal["prior", "config", "learned", "mixed"]


class ParamReport(NamedTuple):
    """Spectral parameters in use, per sensor and for the motion model (wire-v1 ParamReport)."""

    vehicle: str
    t: float
    motion: dict[str, ParamValue]
    sensors: dict[str, dict[str, ParamValue]]
    source: str = "prior"


class Event(NamedTuple):
    """Something the operator should know: a sensor joined or left, a fault, a rejected input, ...

    ``code`` is the fixed reason (:class:`Code`); ``evidence`` optional structured evidence (the
    test, its statistic and threshold, the sensors that voted, ...)."""

    vehicle: str
    t: float
    type: str
    sensor: str | None = None
    detail: str = ""
    code: str = ""
    evidence: Mapping[str, Any] | None = None


class Truth(NamedTuple):
    """Simulated ground truth of one vehicle (never read by the estimator)."""

    t: float
    position: tuple[float, ...]
    velocity: tuple[float, ...]


Output = Estimate | ParamReport | Event


@dataclass(slots=True)
class Counters:
    """Running counts an operator can read off the engine; bounded: keyed by :class:`Code` only."""

    accepted: int = 0
    rejected: int = 0
    by_code: dict[Code, int] = field(default_factory=dict)

    def count(self, code: Code) -> None:
        self.rejected += 1
        self.by_code[code] = self.by_code.get(code, 0) + 1
