"""The quantisation of a vehicle's sensors as the ``auto`` tuner sees it: one
:class:`~adaptnav.tuning.quantization.LatticeDetector` per sensor and axis, fed with every sample the
tuner observes, and what follows from a detected step q:

* the floor of the sensor's white level on that axis, q^2 dt / 12 with its SE (3.165), dt the sensor's
  sample period as the tuner's grid knows it (:meth:`Quanta.floors`); the retune policy never lets the
  white level in use go below it (:mod:`.policy`);
* whether an exact repeat of the sensor's previous value is a draw of its noise (:meth:`Quanta.repeats`):
  a repeated value is otherwise taken for a frozen output and left out, which on a coarse lattice would
  leave out the samples that say the noise is small, and the sensor's cells with them;
* the optional ``quantum`` entry of the sensor in the ParamReport (:meth:`Quanta.reported`): q per axis
  with its SE, present only where a lattice is detected.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import NamedTuple

from adaptnav.models.state import ParamState
from adaptnav.tuning.estimates import Estimates, Learned
from adaptnav.tuning.quantization import LatticeDetector
from adaptnav.types import ParamValue

REPEAT_SHARE = 0.1
"""Exact repeats of a quantised sensor are draws of its noise where at least this share of its recent
samples repeat the one before on every axis: two successive samples of a steady signal fall on one level
about q / (2 sqrt(pi) sigma) of the time, and leaving them out would bias the white level up by as
much. A continuous channel written with a few decimals (q far below the noise) repeats less, and a
repeat is still taken for a frozen output there."""
RUN_LIMIT = 32
"""More repeats in a row than this are a frozen output, quantised or not."""


class Floor(NamedTuple):
    """The quantisation floor of one sensor's white level on one axis (unit^2 s), with its SE."""

    value: float
    se: float


Floors = Mapping[str, tuple["Floor | None", ...]]
"""sensor -> per axis, the floor of its white level (None: no lattice detected on that axis)."""


FLOOR_METHOD = "quantisation floor"


def floored(estimates: Estimates, floors: Floors, params: ParamState) -> Estimates:
    """The white levels of ``estimates`` raised to their floors: an estimate below its floor, or none
    where the value in use is below it, becomes the floor (3.165), with the SE of the estimate or of
    the floor, the larger."""
    out = dict(estimates)
    for sensor, per_axis in floors.items():
        used = params.sensors.get(sensor)
        if used is None:
            continue
        key = (sensor, "sigma2")
        values = list(out.get(key, [None] * len(per_axis)))
        for a, f in enumerate(per_axis):
            v = values[a]
            if f is not None and (v.value if v is not None else used[a].sigma2) < f.value:
                # (the SE of the data's estimate where there is one: what they say of the level)
                se_log = max(v.se_log, f.se / f.value) if v is not None else f.se / f.value
                values[a] = Learned(f.value, se_log, True, v.n if v is not None else 0, FLOOR_METHOD)
        out[key] = values
    return out


class Quanta:
    """The lattice detectors of one vehicle's sensors, per axis (module docstring)."""

    def __init__(self, axes: int) -> None:
        self.axes = axes
        self.detectors: dict[str, list[LatticeDetector]] = {}

    def add(self, sensor: str, value: Sequence[float]) -> bool:
        """One sample of ``sensor`` (one value per axis); True when a detection changed on some axis."""
        per_axis = self.detectors.get(sensor)
        if per_axis is None:
            per_axis = self.detectors[sensor] = [LatticeDetector() for _ in range(self.axes)]
        changed = False
        for d, x in zip(per_axis, value, strict=True):
            changed = d.update(x) or changed
        return changed

    def floors(self, periods: Mapping[str, float | None]) -> dict[str, tuple[Floor | None, ...]]:
        """The floors of the sensors with a detected lattice on some axis and a known period."""
        out: dict[str, tuple[Floor | None, ...]] = {}
        for sensor, per_axis in self.detectors.items():
            dt = periods.get(sensor)
            if not dt or not any(d.detected for d in per_axis):
                continue
            out[sensor] = tuple(self._floor(d, dt) for d in per_axis)
        return out

    @staticmethod
    def _floor(d: LatticeDetector, dt: float) -> Floor | None:
        e = d.estimate()
        if e is None:
            return None
        floor = e.floor_intensity(dt)
        # (an SE the level fit cannot give yet, with fewer than three levels: the floor itself)
        return Floor(floor, min(e.floor_intensity_se(dt), floor))

    def repeats(self, sensor: str) -> bool:
        """Whether an exact repeat of ``sensor``'s previous value (on every axis) is a draw of its noise:
        a lattice on every axis, repeats at least :data:`REPEAT_SHARE` of the time and a run of them of
        at most :data:`RUN_LIMIT`."""
        per_axis = self.detectors.get(sensor)
        if per_axis is None:
            return False
        return all(d.detected and d.repeat_share >= REPEAT_SHARE and d.run <= RUN_LIMIT for d in per_axis)

    def reported(self) -> dict[str, dict[str, ParamValue]]:
        """The ParamReport's optional ``quantum`` of each sensor with a lattice on some axis: the step
        per axis (0 where none is detected) with its SE (0 there too)."""
        out: dict[str, dict[str, ParamValue]] = {}
        for sensor, per_axis in sorted(self.detectors.items()):
            estimates = [d.estimate() for d in per_axis]
            if all(e is None for e in estimates):
                continue
            q = tuple(e.q if e is not None else 0.0 for e in estimates)
            se = tuple(0.0 if e is None else min(e.se, e.q) for e in estimates)
            n = min(d.samples for d in per_axis)
            out[sensor] = {"quantum": ParamValue(q[0] if len(set(q)) == 1 else q,
                                                 se[0] if len(set(se)) == 1 else se, n)}
        return out

    # -- persistence ---------------------------------------------------------------------------------
    def snapshot(self) -> dict:
        return {s: [d.snapshot() for d in per_axis] for s, per_axis in self.detectors.items()}

    def restore(self, snap: dict) -> None:
        self.detectors = {s: [LatticeDetector.from_snapshot(d) for d in per_axis] for s, per_axis in snap.items()}
