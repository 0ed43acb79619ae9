"""Typed values that cross the engine boundary (no I/O, no validation here).

The engine consumes :class:`SensorSample` and :class:`Command` and produces :class:`Estimate`,
:class:`ParamReport` and :class:`Event`. Their wire form (JSON, wire-v1) lives in
:mod:`adaptnav.io.messages`. They are immutable named tuples: a value per message, and four times
cheaper to create than frozen dataclasses, which matters at tens of thousands of samples a second.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, NamedTuple

SensorKind = Literal["position", "velocity", "acceleration"]
SENSOR_KINDS: tuple[str, ...] = ("position", "velocity", "acceleration")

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
    """The estimate right after the update with one accepted sample, with its predicted variance."""

    vehicle: str
    t: float
    seq: int
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    var_position: tuple[float, ...]
    var_velocity: tuple[float, ...]
    sensors: tuple[str, ...]
    mode: str


class ParamValue(NamedTuple):
    """A parameter value with its standard error (``se`` is 0 for a configured prior)."""

    value: float
    se: float


class ParamReport(NamedTuple):
    """Spectral parameters in use, per sensor and for the motion model (wire-v1 ParamReport)."""

    vehicle: str
    t: float
    motion: dict[str, ParamValue]
    sensors: dict[str, dict[str, ParamValue]]
    source: str = "prior"


class Event(NamedTuple):
    """Something the operator should know: a sensor joined or left, a fault, a rejected input, ..."""

    vehicle: str
    t: float
    type: str
    sensor: str | None = None
    detail: str = ""


class Truth(NamedTuple):
    """Simulated ground truth of one vehicle (never read by the estimator)."""

    t: float
    position: tuple[float, ...]
    velocity: tuple[float, ...]


Output = Estimate | ParamReport | Event


@dataclass(slots=True)
class Counters:
    """Running counts an operator can read off the engine."""

    accepted: int = 0
    rejected: int = 0
    by_reason: dict[str, int] = field(default_factory=dict)
