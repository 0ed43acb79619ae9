"""Settings of the structure role, as the configuration file gives them (``[structure_settings]``).

Only the false-alarm rate sets thresholds (:mod:`adaptnav.structure.thresholds`); the other numbers
say what a test is tuned to, how long a decision waits, and how far back it may reach::

    structure = "fdi"
    [structure_settings]
    false_alarms_per_hour = 0.1      # per sensor: fewer than one per 10 hours
    readmit_after = 120.0            # s of agreement before a quarantined sensor is used again
    [[structure_settings.schedule]]  # switches known in advance (book 12.5, variant 1)
    t = 300.0
    sensor = "radio"
    on = true
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class ScheduledSwitch(BaseModel):
    """A switch of a sensor known in advance: from ``t`` on it is on (``on``) or off."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    t: float = Field(allow_inf_nan=False)
    sensor: str
    on: bool
    vehicle: str | None = None
    """The vehicle it applies to; None: every vehicle that has (or gets) a sensor of that name."""


class StructureSettings(BaseModel):
    """Options of the structure implementations (each reads the ones it knows)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    false_alarms_per_hour: float = Field(default=0.1, gt=0.0, allow_inf_nan=False)
    """False alarms a sensor may raise per hour on data that follow the model (the sum over all the
    tests of :data:`~adaptnav.structure.thresholds.BUDGET`)."""
    cusum_shift: float = Field(default=0.5, gt=0.0, allow_inf_nan=False)
    """The mean shift (in innovation standard deviations) the CUSUM tests detect fastest; their
    reference value is half of it (Page). Larger shifts are found sooner, smaller ones later."""
    nis_window: int = Field(default=10, ge=1, le=1000)
    """Samples in the sliding NIS window of the noise-burst (jamming) test."""
    scale_memory: int = Field(default=200, ge=10)
    """Samples over which the level of a sensor's normalised innovations is followed, so that the
    tests compare against what the sensor normally does: a parameter that is off or drifts slowly is
    not a fault (the tuner's business), a sudden change is."""
    stuck_samples: int = Field(default=3, ge=2)
    """Identical values in a row that make a sensor stuck (noise never repeats a value exactly)."""
    vote_wait: float = Field(default=60.0, ge=0.0, allow_inf_nan=False)
    """s that an inconsistency between two sensors waits for a third sensor to take sides before it
    is an unresolved conflict (both left out, mode degraded)."""
    readmit_after: float = Field(default=120.0, ge=0.0, allow_inf_nan=False)
    """s a quarantined sensor must agree with the estimate before it is used again."""
    lookback: float = Field(default=30.0, ge=0.0, allow_inf_nan=False)
    """s of samples kept so that those taken between a fault's onset and its detection can be taken
    out of the estimate when the fault is isolated."""
    timeout_intervals: float = Field(default=5.0, gt=1.0, allow_inf_nan=False)
    """A sensor silent for more than this many of its typical sample intervals is not counted in use
    (a late sensor is not a failed one: its next sample is used at once)."""
    schedule: tuple[ScheduledSwitch, ...] = ()
    """Switches known in advance (book section 12.5, variant 1)."""
