"""Settings of the accuracy role, as the configuration file gives them (``[accuracy_settings]``).

The ``covariance`` indicator reads none of them; the ``honest`` indicator (:mod:`.honest`) reads all::

    [accuracy_settings]
    tolerance = 300.0                     # sigma0 (m) of the position, every axis (or one per axis)
    [accuracy_settings.systematic.radio]  # how the systematic part B^2 of "radio" is obtained (12.20)
    source = "auxiliary"                  # prior | auxiliary | initial_segment | fixes
    station = [0.0]                       # (b): the range to this point (per axis) ...
    ranges = [0.0, 1e5]                   # ... sets B^2 by linear interpolation in this table
    B2_at = [400.0, 6400.0]
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

PerAxis = float | tuple[float, ...]

EXTRAS = ("covariance", "budget", "self_check", "tolerance", "systematic")
"""Optional Estimate fields the honest indicator can publish (see :mod:`adaptnav.accuracy.honest`)."""


class SystematicSource(BaseModel):
    """Where the variance B^2 of one sensor's systematic error comes from (book section 12.6, (12.20)).

    * ``prior`` (a): a constant from the data sheet or from statistics averaged over all conditions:
      ``B2`` (default: the value the filter uses) with its standard error ``B2_se``;
    * ``auxiliary`` (b): computed continuously from indirect data, here the range from the estimated
      position to ``station``: B^2 is interpolated linearly in the table (``ranges``, ``B2_at``);
    * ``initial_segment`` (c): the square of the bias the filter estimated over the first ``duration``
      seconds (section 6.2b; needs an accurately known start), with the standard error of a single
      chi-square sample of one degree of freedom, sqrt(2) B^2;
    * ``fixes``: the mean squared residual of this continuous meter against the accurate discrete
      sensor ``fixes``, less the known parts (12.24).
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    source: Literal["prior", "auxiliary", "initial_segment", "fixes"] = "prior"
    B2: float | None = Field(default=None, ge=0.0, allow_inf_nan=False)
    B2_se: float = Field(default=0.0, ge=0.0, allow_inf_nan=False)
    station: tuple[float, ...] | None = None
    ranges: tuple[float, ...] = ()
    B2_at: tuple[float, ...] = ()
    duration: float = Field(default=300.0, gt=0.0, allow_inf_nan=False)
    fixes: str | None = None

    @model_validator(mode="after")
    def _complete(self) -> SystematicSource:
        if self.source == "auxiliary":
            if self.station is None or len(self.ranges) < 1 or len(self.ranges) != len(self.B2_at):
                raise ValueError("source 'auxiliary' needs a station and equally long ranges and B2_at")
            if any(b < a for a, b in zip(self.ranges, self.ranges[1:], strict=False)):
                raise ValueError("ranges must be increasing")
            if any(not (b >= 0.0) for b in self.B2_at):
                raise ValueError("B2_at must be >= 0")
        if self.source == "fixes" and not self.fixes:
            raise ValueError("source 'fixes' needs the name of the discrete sensor (fixes = ...)")
        return self


class VehicleAccuracy(BaseModel):
    """Per-vehicle overrides."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    tolerance: PerAxis | None = None


class AccuracySettings(BaseModel):
    """Options of the accuracy implementations (each reads the ones it knows)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    tolerance: PerAxis | None = None
    """sigma0: the largest acceptable RMS position error (m), per axis or one for all; None: no
    tolerance forecast and no tolerance alarms."""
    tolerance_lead: float = Field(default=0.0, ge=0.0, allow_inf_nan=False)
    """Raise the tolerance alarm this many seconds before the predicted crossing (0: at it)."""
    tolerance_hysteresis: float = Field(default=0.9, gt=0.0, le=1.0)
    """Back within tolerance when the predicted RMS error is below this fraction of sigma0."""
    forecast_horizon: float = Field(default=86400.0, gt=0.0, allow_inf_nan=False)
    """The tolerance forecast looks this far ahead (s)."""
    forecast_interval: float = Field(default=60.0, gt=0.0, allow_inf_nan=False)
    """The forecast is made again at least this often (s of sample time), and whenever the mode, the
    sensors in use or the parameters change, or the variance leaves the forecast trajectory."""
    continuous_period: float = Field(default=10.0, gt=0.0, allow_inf_nan=False)
    """A sensor sampled this often or less (period >= this, s) is a discrete fix: the forecast is the
    time to tolerance without further fixes (the book's use case 3: when to trigger a correction)."""
    parameter_uncertainty: bool = True
    """Fold the standard errors of the parameters into the published variance."""
    self_check: bool = True
    """Watch the consistency of the indication and widen it when the innovations disagree with it."""
    self_check_window: int = Field(default=100, ge=10)
    """Innovations per sensor in the consistency window."""
    self_check_alpha: float = Field(default=1e-4, gt=0.0, lt=0.5)
    """False-alarm probability of one consistency test (chi-square on the window). The test is made
    at every sample on a sliding window, so over a run the chance of a false alarm is about this times
    the number of windows the run holds, per sensor."""
    systematic: dict[str, SystematicSource] = Field(default_factory=dict)
    """Per sensor: where its systematic error variance B^2 comes from (default ``prior``)."""
    extras: tuple[Literal["covariance", "budget", "self_check", "tolerance", "systematic"], ...] = EXTRAS
    """Optional Estimate fields to publish."""
    vehicles: dict[str, VehicleAccuracy] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _positive_tolerance(self) -> AccuracySettings:
        for tol in [self.tolerance, *(v.tolerance for v in self.vehicles.values())]:
            values = tol if isinstance(tol, tuple) else (tol,)
            if tol is not None and not all(v > 0.0 and v < float("inf") for v in values):
                raise ValueError("tolerance must be positive and finite")
        return self

    def tolerance_for(self, vehicle: str, axes: int) -> tuple[float, ...] | None:
        """sigma0 per axis of ``vehicle`` (None: no tolerance, or one per axis for another number of axes)."""
        v = self.vehicles.get(vehicle)
        tol = v.tolerance if v is not None and v.tolerance is not None else self.tolerance
        if tol is None:
            return None
        if isinstance(tol, tuple):
            return tol if len(tol) == axes else None
        return (float(tol),) * axes
