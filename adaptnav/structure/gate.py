"""The default structure policy: an innovation gate with hysteresis.

A sample whose innovation lies beyond ``gate`` predicted standard deviations is left out (an
outlier) and an ``alarm`` says so. Innovations that stay beyond the gate for
:data:`GATE_PERSISTENCE` samples in a row mean the model (or the sensor) is wrong, and the filter
must follow the data rather than drift away: the gate is then suspended for that sensor, and armed
again once :data:`GATE_REARM` of its innovations in a row fit within it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

from adaptnav.filters.kalman import Innovation
from adaptnav.structure.policy import USE, Decision, StructurePolicy, Verdict
from adaptnav.structure.presence import Presence
from adaptnav.types import Code, Event, EventType, SensorSample

if TYPE_CHECKING:
    from adaptnav.config import EngineConfig
    from adaptnav.models.state import ParamState

GATE_PERSISTENCE = 3
"""After this many samples of one sensor in a row beyond the gate, the gate is suspended for it."""
GATE_REARM = 20
"""After this many of its samples in a row within the gate, a suspended gate is armed again."""

_ARMED = (0, False, 0)
"""(beyond the gate in a row, suspended, fits in a row) of a sensor the gate has not caught."""


class GatePolicy(StructurePolicy):
    """An outlier gate of ``gate`` sigmas per sensor, suspended while a sensor's innovations stay
    beyond it; ``gate=None`` uses every sample."""

    lookback = 0.0

    def __init__(self, vehicle: str, gate: float | None) -> None:
        self.vehicle = vehicle
        self.gate = gate
        self._state: dict[str, tuple[int, bool, int]] = {}

    @classmethod
    def from_config(cls, vehicle: str, config: EngineConfig) -> GatePolicy:
        return cls(vehicle, config.gate_sigma)

    def judge(self, sensor: str, sample: SensorSample, innovations: Sequence[Innovation],
              presence: Presence) -> Verdict:
        gate = self.gate
        innovation = innovations[0] if len(innovations) == 1 else max(innovations, key=lambda i: abs(i.normalized))
        if gate is None or innovation.diffuse:
            return USE
        gated, suspended, fits_in_row = self._state.get(sensor, _ARMED)
        S = innovation.variance
        beyond = innovation.worst * innovation.worst > gate * gate * S
        if not (gated or suspended or beyond) or S <= 0.0:
            return USE
        t = sample.t
        if suspended:
            fits_in_row = fits_in_row + 1 if abs(innovation.normalized) <= gate else 0
            if fits_in_row < GATE_REARM:
                self._state[sensor] = (gated, True, fits_in_row)
                return USE
            self._state[sensor] = _ARMED
            event = Event(self.vehicle, t, EventType.RECOVERED, sensor,
                          f"innovations fit again: outliers beyond {gate:g} sigma are left out again",
                          Code.GATE_REARMED)
            return Verdict(Decision.USE, (event,))
        if not beyond:
            self._state[sensor] = _ARMED
            return USE
        gated += 1
        detail = f"innovation {innovation.normalized:+.1f} sigma, sample not used"
        code = Code.GATE
        if gated >= GATE_PERSISTENCE:
            self._state[sensor] = (gated, True, 0)
            detail += (f"; {GATE_PERSISTENCE} in a row beyond {gate:g} sigma: the sensor or its parameters are "
                       "wrong, its samples are used whatever their innovation until they fit again")
            code = Code.GATE_SUSPENDED
        else:
            self._state[sensor] = (gated, False, fits_in_row)
        return Verdict(Decision.LEAVE_OUT, (Event(self.vehicle, t, EventType.ALARM, sensor, detail, code),))

    def retuned(self, params: ParamState) -> None:
        """The gate compares innovations with the filters' own variances: nothing to take."""

    def mark(self, sensor: str) -> tuple[int, bool, int]:
        return self._state.get(sensor, _ARMED)

    def rewind(self, sensor: str, mark: tuple[int, bool, int]) -> None:
        gated, suspended, fits_in_row = mark
        self._state[sensor] = (gated, suspended, fits_in_row)

    def snapshot(self) -> dict:
        return {name: list(state) for name, state in self._state.items()}

    def restore(self, snap: dict) -> None:
        self._state = {name: (int(a), bool(b), int(c)) for name, (a, b, c) in snap.items()}
