"""Settings of the structure role, as the configuration file gives them (``[structure_settings]``)."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class StructureSettings(BaseModel):
    """Options of the structure implementations (each reads the ones it knows)."""

    model_config = ConfigDict(frozen=True, extra="forbid")
