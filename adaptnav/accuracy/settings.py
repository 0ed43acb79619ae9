"""Settings of the accuracy role, as the configuration file gives them (``[accuracy_settings]``)."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class AccuracySettings(BaseModel):
    """Options of the accuracy implementations (each reads the ones it knows)."""

    model_config = ConfigDict(frozen=True, extra="forbid")
