"""The variance B^2 of a sensor's systematic error, obtained the three ways of section 12.6, and the
estimate of a continuous meter's B^2 from accurate discrete fixes (12.24).

B^2 cannot be measured during long operation. The part of the error variance it causes is linear in
it at the filter's gains (:mod:`.parameters`: B^2 dP/dB^2), so a B^2 from elsewhere replaces the
filter's own in the error budget without touching the filter:

* :class:`PriorB2` (a): a data-sheet constant, averaged over all conditions;
* :class:`AuxiliaryB2` (b): a function of indirect data, here the range from the estimated position to
  a station, interpolated in a table;
* :class:`InitialSegmentB2` (c): the square of the bias estimated over the initial segment (section
  6.2b, an accurately known start), b^2 + its variance: a single chi-square sample of one degree of
  freedom, whose standard error sqrt(2) B^2 the indication carries;
* :class:`FixResiduals` (12.24): B1*^2 = 1/N sum (z1(t_i) - x2(t_i))^2, where z1 is the meter's own
  filtered coordinate (a filter of x1 alone, its bias passing through) and x2 the fixes, less the
  known parts (the filter's own variance D_r and the fix noise): its expectation is then B1^2.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import NamedTuple

import numpy as np

from adaptnav.filters.kalman import ContinuousDiscreteKF
from adaptnav.models.assembly import assemble
from adaptnav.models.params import MotionParams, SensorParams
from adaptnav.models.state import ParamState
from adaptnav.settings.accuracy import SystematicSource


class B2Value(NamedTuple):
    """B^2 per axis with its standard error per axis."""

    B2: tuple[float, ...]
    se: tuple[float, ...]


class PriorB2:
    """(a): the data-sheet B^2 (default: the filter's own) with its standard error."""

    def __init__(self, spec: SystematicSource) -> None:
        self.spec = spec

    def value(self, filter_B2: tuple[float, ...], position: tuple[float, ...]) -> B2Value:
        axes = len(filter_B2)
        b2 = filter_B2 if self.spec.B2 is None else (self.spec.B2,) * axes
        return B2Value(b2, (self.spec.B2_se,) * axes)


class AuxiliaryB2:
    """(b): B^2 interpolated in (range, B^2) at the range from the estimated position to the station."""

    def __init__(self, spec: SystematicSource) -> None:
        assert spec.station is not None
        self.station = np.asarray(spec.station, dtype=float)
        self.ranges = np.asarray(spec.ranges, dtype=float)
        self.B2_at = np.asarray(spec.B2_at, dtype=float)
        self.se = spec.B2_se

    def value(self, filter_B2: tuple[float, ...], position: tuple[float, ...]) -> B2Value:
        axes = len(filter_B2)
        p = np.asarray(position, dtype=float)
        station = self.station if self.station.size == p.size else np.resize(self.station, p.size)
        distance = float(np.linalg.norm(p - station))
        if not math.isfinite(distance):
            return B2Value(filter_B2, (0.0,) * axes)
        b2 = float(np.interp(distance, self.ranges, self.B2_at))
        return B2Value((b2,) * axes, (self.se,) * axes)


class InitialSegmentB2:
    """(c): b^2 + Var b of the bias the filter estimated at the end of the initial segment."""

    def __init__(self, spec: SystematicSource) -> None:
        self.duration = spec.duration
        self.start: float | None = None
        self.estimate: B2Value | None = None

    def observe_start(self, t: float) -> None:
        if self.start is None:
            self.start = t

    def due(self, t: float) -> bool:
        return self.estimate is None and self.start is not None and t >= self.start + self.duration

    def take(self, b: tuple[float, ...], var_b: tuple[float, ...]) -> None:
        """The bias estimate per axis and its variance at the end of the initial segment."""
        b2 = tuple(float(x * x + v) for x, v in zip(b, var_b, strict=True))
        self.estimate = B2Value(b2, tuple(math.sqrt(2.0) * x for x in b2))

    def value(self, filter_B2: tuple[float, ...], position: tuple[float, ...]) -> B2Value:
        if self.estimate is None:
            return B2Value(filter_B2, (0.0,) * len(filter_B2))
        return self.estimate

    def snapshot(self) -> dict:
        return {"start": self.start, "estimate": None if self.estimate is None else
                [list(self.estimate.B2), list(self.estimate.se)]}

    def restore(self, snap: dict) -> None:
        self.start = snap["start"]
        e = snap["estimate"]
        self.estimate = None if e is None else B2Value(tuple(e[0]), tuple(e[1]))


class FixResiduals:
    """(12.24): the systematic error of the continuous position meter ``sensor`` from the accurate
    discrete position sensor ``fixes``, per axis, with its standard error.

    z1 comes from a filter of ``sensor`` alone (its bias left out of the model, so it passes through,
    as through the book's W1). At a fix, d = (z1 - x2)^2 - D_r - r_fix has expectation B1^2. Successive
    fixes see the same slowly varying bias: with correlation rho = exp(-gamma dt) between them, N fixes
    are worth N (1 - rho^2)/(1 + rho^2) independent squares (one when the bias is constant), each with
    relative variance 2."""

    def __init__(self, sensor: str, fixes: str, motion: MotionParams, params: SensorParams, axes: int) -> None:
        self.sensor = sensor
        self.fixes = fixes
        self._made_of = (motion, params)
        self.gamma = params.gamma
        own = params.replace(B2=0.0, gamma=0.0)
        self.model = assemble(motion, {sensor: own})
        self.filter = ContinuousDiscreteKF(self.model, signals=axes)
        self.h = self.model.measurements[sensor].h
        self.sigma2 = params.sigma2
        self.period = params.period
        self._last: float | None = None
        self._last_fix: float | None = None
        self.axes = axes
        self.sum_d = np.zeros(axes)
        self.sum_sq = np.zeros(axes)
        self.n = 0
        self.n_eff = 0.0

    def meter(self, t: float, value: tuple[float, ...]) -> None:
        """A sample of the continuous meter."""
        if len(value) != self.axes:
            return
        interval = self.period or (t - self._last if self._last is not None and t > self._last else None)
        self._last = t
        self.filter.predict(t)
        if interval is None or interval <= 0.0:
            return
        self.filter.update(self.h, np.asarray(value, dtype=float), self.sigma2 / interval)

    def fix(self, t: float, value: tuple[float, ...], r_fix: float) -> None:
        """A fix with per-sample noise variance ``r_fix``."""
        f = self.filter
        if len(value) != self.axes or f.t is None or (f.Pinf is not None and f.is_diffuse(self.h)):
            return
        f.predict(t)
        z1 = f.x[0]
        D_r = float(f.P[0, 0])
        res2 = (z1 - np.asarray(value, dtype=float)) ** 2
        self.sum_d += res2 - D_r - r_fix
        self.sum_sq += res2
        if self._last_fix is None:
            self.n_eff += 1.0
        else:
            rho2 = math.exp(-2.0 * self.gamma * (t - self._last_fix))
            self.n_eff += (1.0 - rho2) / (1.0 + rho2)
        self._last_fix = t
        self.n += 1

    def value(self, filter_B2: tuple[float, ...], position: tuple[float, ...]) -> B2Value:
        if self.n == 0:
            return B2Value(filter_B2, (0.0,) * len(filter_B2))
        b2 = np.maximum(self.sum_d / self.n, 0.0)
        se = math.sqrt(2.0 / max(self.n_eff, 1.0)) * (self.sum_sq / self.n)
        return B2Value(tuple(b2.tolist()), tuple(se.tolist()))

    def snapshot(self) -> dict:
        motion, params = self._made_of
        return {"motion": motion.model_dump(), "params": params.model_dump(), "axes": self.axes,
                "filter": self.filter.snapshot(), "last": self._last, "last_fix": self._last_fix,
                "sum_d": self.sum_d.tolist(), "sum_sq": self.sum_sq.tolist(), "n": self.n, "n_eff": self.n_eff}

    def restore(self, snap: dict) -> None:
        self.filter.restore(snap["filter"])
        self._last, self._last_fix = snap["last"], snap["last_fix"]
        self.sum_d = np.array(snap["sum_d"], dtype=float)
        self.sum_sq = np.array(snap["sum_sq"], dtype=float)
        self.n, self.n_eff = int(snap["n"]), float(snap["n_eff"])


class SystematicSources:
    """The configured B^2 source of each sensor (:class:`~adaptnav.settings.accuracy.SystematicSource`),
    fed with the final samples."""

    def __init__(self, specs: Mapping[str, SystematicSource]) -> None:
        self.specs = dict(specs)
        self.sources: dict[str, PriorB2 | AuxiliaryB2 | InitialSegmentB2 | FixResiduals] = {}
        for name, spec in self.specs.items():
            if spec.source == "prior":
                self.sources[name] = PriorB2(spec)
            elif spec.source == "auxiliary":
                self.sources[name] = AuxiliaryB2(spec)
            elif spec.source == "initial_segment":
                self.sources[name] = InitialSegmentB2(spec)

    def __bool__(self) -> bool:
        return bool(self.specs)

    def observe(self, sensor: str, t: float, value: tuple[float, ...], used: bool, params: ParamState,
                bias: Callable[[str], tuple[tuple[float, ...], tuple[float, ...]] | None]) -> None:
        """One final sample; ``bias(sensor)`` gives the filter's estimate of a sensor's bias per axis
        and its variance (for the initial segment)."""
        for name, spec in self.specs.items():
            if name not in params.sensors:
                continue
            src = self.sources.get(name)
            if spec.source == "fixes" and spec.fixes is not None:
                if not isinstance(src, FixResiduals):
                    motion, sensors = params.axis(0)
                    src = self.sources[name] = FixResiduals(name, spec.fixes, motion, sensors[name], params.axes)
                if sensor == name:
                    src.meter(t, value)
                elif sensor == spec.fixes and spec.fixes in params.sensors:
                    p = params.sensors[spec.fixes][0]
                    src.fix(t, value, p.sigma2 / (p.period or 1.0))
            elif isinstance(src, InitialSegmentB2):
                if sensor == name and used:
                    src.observe_start(t)
                if src.due(t):
                    b = bias(name)
                    if b is not None:
                        src.take(*b)

    def values(self, params: ParamState, position: tuple[float, ...]) -> dict[str, B2Value]:
        """B^2 per axis and its standard error for every sensor with a source."""
        out = {}
        for name, src in self.sources.items():
            per_axis = params.sensors.get(name)
            if per_axis is not None and len(position) == len(per_axis):
                out[name] = src.value(tuple(p.B2 for p in per_axis), position)
        return out

    def snapshot(self) -> dict:
        return {name: src.snapshot() for name, src in self.sources.items()
                if isinstance(src, InitialSegmentB2 | FixResiduals)}

    def restore(self, snap: dict) -> None:
        for name, s in snap.items():
            spec = self.specs.get(name)
            if spec is None:
                continue
            if spec.source == "fixes" and spec.fixes is not None:
                src = self.sources[name] = FixResiduals(name, spec.fixes, MotionParams.model_validate(s["motion"]),
                                                        SensorParams.model_validate(s["params"]), int(s["axes"]))
                src.restore(s)
            elif isinstance(self.sources.get(name), InitialSegmentB2):
                self.sources[name].restore(s)  # type: ignore[union-attr]
