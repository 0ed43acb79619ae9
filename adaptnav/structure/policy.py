"""The fault/structure seam: what to do with each measurement, given what it says and who is present.

The vehicle calls :meth:`StructurePolicy.judge` for every sample of a sensor in use, after the
prediction and before the update, with the sample's :class:`~adaptnav.filters.kalman.Innovation`
(one per group of axes that share a filter) and the vehicle's
:class:`~adaptnav.structure.presence.Presence`; it applies the returned :class:`Verdict`: *use*
the sample, *leave it out*, *isolate* the sensor (no more of its samples are used; with ``since``,
its samples from then on are taken out of the estimate too) or *restore* it (its samples are used
again, this one included). The policy may keep state per sensor; the vehicle saves it
(:meth:`~StructurePolicy.mark`) before each sample and puts it back (:meth:`~StructurePolicy.rewind`)
when it goes back in time to take a late sample, so the policy sees re-taken samples as if for the
first time. A policy may also mark sensors of the :class:`Presence` it is handed as silent (a
timeout) or switch them by a schedule known in advance, and may name the mode the vehicle publishes
(:attr:`StructurePolicy.mode_override`, e.g. ``degraded`` during an unresolved conflict). It changes
nothing else.
"""

from __future__ import annotations

from collections.abc import Sequence
from enum import StrEnum
from typing import Any, NamedTuple, Protocol

from adaptnav.filters.kalman import Innovation
from adaptnav.models.state import ParamState
from adaptnav.structure.presence import Presence
from adaptnav.types import Event, Mode, SensorSample


class Decision(StrEnum):
    USE = "use"
    LEAVE_OUT = "leave_out"
    ISOLATE = "isolate"
    RESTORE = "restore"


class Verdict(NamedTuple):
    """A decision, the events that give its evidence, and for ISOLATE the time the fault began."""

    decision: Decision
    events: tuple[Event, ...] = ()
    since: float | None = None


USE = Verdict(Decision.USE)


class StructurePolicy(Protocol):
    """Decides use / leave out / isolate / restore for each measurement, with evidence.

    Samples of an isolated sensor are judged too (so that it can be watched in quarantine) but used
    only with RESTORE. ``lookback`` is how far back (s of sample time) an ISOLATE's ``since`` may
    reach: the vehicle keeps its states for that long. A policy subclasses this class to take the
    default of :attr:`mode_override`."""

    lookback: float

    mode_override: Mode | None = None
    """The mode the vehicle must publish instead of the one its sensors in use give (None: theirs); a
    policy may make it a property."""

    def judge(self, sensor: str, sample: SensorSample, innovations: Sequence[Innovation],
              presence: Presence) -> Verdict:
        """The verdict on one sample of ``sensor`` (called once per taking of the sample);
        ``innovations`` has one entry per group of axes that share a filter."""
        ...

    def retuned(self, params: ParamState) -> None:
        """The parameters in use changed (a retune, between two samples; no going back across it): a
        policy that models the sensors itself takes the new values, so that a learned parameter is
        not mistaken for a fault."""
        ...

    def mark(self, sensor: str) -> Any:
        """What judging a sample of ``sensor`` may change, to put back with :meth:`rewind`."""
        ...

    def rewind(self, sensor: str, mark: Any) -> None:
        """Put back a :meth:`mark` of ``sensor``."""
        ...

    def snapshot(self) -> dict:
        """Plain data of the policy's state (for :meth:`~adaptnav.engine.Engine.snapshot`)."""
        ...

    def restore(self, snap: dict) -> None:
        """Load a :meth:`snapshot`."""
        ...
