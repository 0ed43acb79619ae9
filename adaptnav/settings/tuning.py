"""Settings of the tuning role, as the configuration file gives them (``[tuning_settings]``)."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class TuningSettings(BaseModel):
    """Options of the tuning implementations (each reads the ones it knows).

    ``auto`` (:class:`~adaptnav.tuning.auto.AutoTuner`) reads everything but the ``two_level_*``
    options; ``two_level`` (:class:`~adaptnav.tuning.two_level.TwoLevelTuner`) reads those."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    memory: float = Field(default=16.0, gt=0.0, allow_inf_nan=True)
    """How many of its own segments each spectral level remembers (exponential forgetting): the
    highest frequencies, from short segments, follow a drift quickly; the lowest accumulate long."""
    first_fit_cells: int = Field(default=65, ge=65)
    """Base cells before the first spectral fit (one 64-cell segment)."""
    fit_growth: float = Field(default=1.5, gt=1.0)
    """The next fit when the cells behind the statistics have grown by this factor..."""
    max_fit_interval: int = Field(default=1024, ge=32)
    """... or by this many cells, whichever comes first."""
    early_cells: tuple[int, ...] = (8, 16, 32)
    """Cells after which the fast first guess of the white levels (cross-correlation estimators) runs,
    before the first spectral fit and again after a detected change."""
    z_retune: float = Field(default=3.0, gt=0.0)
    """A parameter is changed when its new value differs from the one in use by this many standard
    errors ..."""
    min_change: float = Field(default=0.2, ge=0.0)
    """... and by at least this share (a smaller change does nothing the filter would notice)."""
    min_interval_cells: int = Field(default=16, ge=1)
    """At least this many base cells, and one filter time constant, between two retunes."""
    prior_sd: float = Field(default=7.0, gt=0.0)
    """Standard deviation (natural log) of the prior of a level (sigma2, q, q_b) nobody configured."""
    prior_sd_rate: float = Field(default=5.0, gt=0.0)
    """... of a rate (beta, gamma) nobody configured."""
    config_sd: float = Field(default=3.0, gt=0.0)
    """... of a configured value."""
    hint_sd: float = Field(default=2.0, gt=0.0)
    """... of a sensor's own ``std`` claim (a hint, never trusted blindly)."""
    change_ratio: float = Field(default=4.0, gt=1.0)
    """The change detector looks for a noise level this many times higher or lower ..."""
    change_threshold: float = Field(default=16.0, gt=0.0)
    """... and fires when its CUSUM exceeds this ..."""
    change_reference_cells: int = Field(default=128, ge=16)
    """... against the level of this many cells (before it, no change is looked for)."""
    time_reference: str | None = None
    """The sensor whose time stamps the others' offsets are learned against (None: the most precise,
    :mod:`adaptnav.tuning.delay_learner`)."""
    learn_delays: bool = True
    """Learn each sensor's time offset (:mod:`adaptnav.tuning.delay_learner`)."""
    pool_axes: bool = True
    """Use one value for all axes where the axes' estimates agree (then they share one filter)."""
    two_level_sigma2: float | None = Field(default=None, gt=0.0)
    """``two_level``: the design value sigma_(1)^2 of the wide filter; None: the sensor's prior."""
    two_level_ratio: float = Field(default=5.0, gt=1.0)
    """``two_level``: rho2 / rho1 of the two filters (12.13)-(12.14)."""
