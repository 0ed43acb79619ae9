"""Settings of the tuning role, as the configuration file gives them (``[tuning_settings]``)."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class TuningSettings(BaseModel):
    """Options of the tuning implementations (each reads the ones it knows)."""

    model_config = ConfigDict(frozen=True, extra="forbid")
