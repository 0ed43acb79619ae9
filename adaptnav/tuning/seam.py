"""The tuner seam: where online self-tuning (book sections 12.1-12.4) plugs into a vehicle.

The vehicle hands :meth:`Tuner.observe` every accepted sample exactly once, in time order, after its
update, as an :class:`Observation` (the sample, and the update's innovation, its predicted variance
and the gain), and only once the sample is final: never during a rewind, never a sample the vehicle
may still take again (see :mod:`adaptnav.filters.history`). The tuner keeps its own statistics and
now and then returns a :class:`ParamProposal`, which the vehicle applies bumplessly through
``set_params`` from its next sample on. It changes nothing else.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, NamedTuple, Protocol

from adaptnav.filters.kalman import UpdateResult
from adaptnav.models.params import MotionParams, SensorParams
from adaptnav.models.state import ParamState
from adaptnav.types import ParamValue, SensorSample


class Observation(NamedTuple):
    """One final sample of one sensor and what its update did.

    ``results`` holds one :class:`UpdateResult` per group of axes that share a filter (the axes of
    ``groups[i]`` for ``results[i]``); it is empty when the sample was not used (its sensor switched
    off, its interval unknown, a kind that contradicts its sensor's)."""

    sensor: str
    kind: str
    sample: SensorSample
    results: tuple[UpdateResult, ...]
    groups: tuple[tuple[int, ...], ...]
    used: bool
    stamp: float | None = None
    """The sample's own time stamp where ``sample.t`` was moved by its sensor's time offset in use."""


class ParamProposal(NamedTuple):
    """New parameter values, per axis, with their standard errors and the evidence.

    ``motion`` replaces every axis's motion when given; ``sensors`` replaces the error models of the
    sensors it names; ``se`` and ``n`` are keyed by (owner, name) with owner ``"motion"`` or a sensor."""

    motion: tuple[MotionParams, ...] | None = None
    sensors: Mapping[str, tuple[SensorParams, ...]] | None = None
    se: Mapping[tuple[str, str], tuple[float, ...]] | None = None
    n: Mapping[tuple[str, str], int] | None = None
    reason: str = ""
    evidence: Mapping[str, Any] | None = None
    delays: Mapping[str, float] | None = None
    """New time offsets of some sensors (s), applied to their error models as they are when the proposal
    is applied (a model changed in between keeps its other values)."""
    since: float | None = None
    """The sample time from which the new values hold, when the tuner knows it (a jump of a noise level
    seen in samples that are already final): a vehicle that can may take the later samples its history
    still holds again with them; None, or a vehicle that cannot: from its next sample on."""


class Tuner(Protocol):
    """Learns parameters from final samples and proposes them."""

    observes: bool = True
    """Whether it looks at final samples at all (False: the vehicle does not hand them out, unless its
    accuracy indicator observes them)."""

    def observe(self, observation: Observation, params: ParamState) -> ParamProposal | None:
        """Take one final sample; return new parameters when a retune is due, else None."""
        ...

    def reported(self) -> Mapping[str, Mapping[str, ParamValue]]:
        """Optional entries of the ParamReport's sensors that the tuner adds (e.g. ``quantum``): none
        unless the tuner says so."""
        return {}

    def snapshot(self) -> dict:
        """Plain data of what the tuner has learned (for :meth:`~adaptnav.engine.Engine.snapshot`)."""
        ...

    def restore(self, snap: dict) -> None:
        """Load a :meth:`snapshot`."""
        ...
