"""The default tuner: the configured parameters (or the priors of the sensor kinds), never changed."""

from __future__ import annotations

from typing import TYPE_CHECKING

from adaptnav.models.state import ParamState
from adaptnav.tuning.seam import Observation, ParamProposal, Tuner

if TYPE_CHECKING:
    from adaptnav.config import EngineConfig


class FixedParams(Tuner):
    """Learns nothing and proposes nothing."""

    observes = False
    """It needs no final samples (the vehicle does not hand them out)."""

    @classmethod
    def from_config(cls, vehicle: str, config: EngineConfig) -> FixedParams:
        return cls()

    def observe(self, observation: Observation, params: ParamState) -> ParamProposal | None:
        return None

    def snapshot(self) -> dict:
        return {}

    def restore(self, snap: dict) -> None:
        pass
