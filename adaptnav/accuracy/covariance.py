"""The default accuracy indicator: the filters' own error covariance, as the filters compute it."""

from __future__ import annotations

from typing import TYPE_CHECKING

from adaptnav.accuracy.seam import AccuracyIndicator, Indication
from adaptnav.filters.bank import FilterBank
from adaptnav.models.state import ParamState
from adaptnav.tuning.seam import Observation
from adaptnav.types import Event

if TYPE_CHECKING:
    from adaptnav.config import EngineConfig


class CovarianceIndicator(AccuracyIndicator):
    """Publishes P[s, s] and h_v P h_v' of each axis (the diffuse placeholder while initializing)."""

    observes = False
    """It needs no final samples."""
    passthrough = True
    """Its indication is the filters' own (the vehicle takes them as they are)."""

    @classmethod
    def from_config(cls, vehicle: str, config: EngineConfig) -> CovarianceIndicator:
        return cls()

    def indicate(self, bank: FilterBank, params: ParamState, mode: str, filtered: Indication) -> Indication:
        return filtered

    def observe(self, observation: Observation, params: ParamState) -> list[Event]:
        return []

    def snapshot(self) -> dict:
        return {}

    def restore(self, snap: dict) -> None:
        pass
