"""Immutable parameter sets of the book's signal and sensor-error models (ch. 2).

Names follow the book and wire-v1: ``C2`` and ``beta`` for the stationary-velocity motion (2.35)-(2.39),
``A2`` and ``alpha`` for the stationary-acceleration part (2.40)-(2.44), ``sigma2`` for a white-noise
intensity (2.62), ``B2`` and ``gamma`` for the slow "systematic" component (2.61). A parameter set is a
value: retuning means handing the running filter a new one (docs/design.md, principle 3).

Priors of the deterministic components (``var_c0``, ``var_c1``, ``var_c2``) are variances; ``None``
means a diffuse prior, the book's unbiasedness condition ``C_i -> infinity`` (3.2).
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

SCHULER_OMEGA = math.sqrt(9.80665 / 6.371e6)
"""Schuler frequency Omega = sqrt(g/R) = 1.2407e-3 1/s (2.67)."""


class _Params(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")

    def replace(self, **changes: object) -> _Params:
        """A copy with some fields changed, validated like a new value."""
        return type(self).model_validate({**self.model_dump(), **changes})


MAX_DELAY = 10.0
"""The largest time offset of a sensor's stamps accepted (s)."""

NonNegative = Field(default=0.0, ge=0.0, allow_inf_nan=False)


class MotionParams(_Params):
    """Motion of one axis: s = c0 + c1 t + c2 t^2/2 + r (2.35), (2.40).

    * ``kind="stationary_velocity"``: dr/dt is an OU process of variance ``C2`` and rate ``beta`` (2.26)-(2.27).
    * ``kind="stationary_acceleration"``: d^2r/dt^2 is OU with ``A2``, ``alpha`` (2.28).
    * ``kind="mixed"``: both, acceleration spectrum (2.44).
    """

    kind: Literal["stationary_velocity", "stationary_acceleration", "mixed"] = "stationary_velocity"
    C2: float = Field(default=100.0, ge=0.0, allow_inf_nan=False)
    beta: float = Field(default=1e-3, gt=0.0, allow_inf_nan=False)
    A2: float = Field(default=0.0, ge=0.0, allow_inf_nan=False)
    alpha: float = Field(default=1e-2, gt=0.0, allow_inf_nan=False)
    var_c0: float | None = Field(default=None, ge=0.0, allow_inf_nan=False)
    var_c1: float | None = Field(default=None, ge=0.0, allow_inf_nan=False)
    var_c2: float | None = Field(default=0.0, ge=0.0, allow_inf_nan=False)

    @property
    def has_velocity_ou(self) -> bool:
        return self.kind in ("stationary_velocity", "mixed")

    @property
    def has_acceleration(self) -> bool:
        return self.kind in ("stationary_acceleration", "mixed")


class GyroDriftParams(_Params):
    """Gyro-inertial error n4 = g*phi with correlation (2.75)/(8.82).

    ``B0_2`` = (g phi0)^2 initial misalignment, ``B1_2`` = (g omega0)^2 constant drift rate,
    ``B2`` = (g U)^2 and ``gamma`` the OU variable drift rate (2.64)-(2.66).
    """

    B0_2: float = NonNegative
    B1_2: float = NonNegative
    B2: float = NonNegative
    gamma: float = Field(default=1e-2, gt=0.0, allow_inf_nan=False)


class SensorParams(_Params):
    """Error model of one sensor: n = n' + n'' (2.59), measured quantity by ``kind`` (2.68)-(2.74).

    * ``sigma2``: white intensity (unit^2 s); sampled at period dt the per-sample variance is sigma2/dt.
    * ``B2``, ``gamma``: slow component with correlation B2 exp(-gamma |tau|) (2.61); ``gamma = 0`` is a
      random constant of variance ``B2`` (2.60).
    * ``Omega``: for ``kind="acceleration"``, the inertial accelerometer x = s'' + Omega^2 s + n (2.72);
      0 for an accelerometer on a Schuler-tuned (local-level) platform.
    * ``gyro``: makes an acceleration sensor gyro-inertial (2.74).
    * ``period``: nominal sample period (s); None means "the interval since the sensor's last sample".
    * ``delay``: how late the sensor's time stamps are (s): its sample stamped t measured the motion at
      t - delay (transport latency, an unsynchronised clock, a filter inside the sensor); relative to
      the vehicle's time reference (:mod:`adaptnav.tuning.delays`).
    """

    kind: Literal["position", "velocity", "acceleration"]
    sigma2: float = Field(gt=0.0, allow_inf_nan=False)
    B2: float = NonNegative
    gamma: float = Field(default=0.0, ge=0.0, allow_inf_nan=False)
    Omega: float = Field(default=SCHULER_OMEGA, ge=0.0, allow_inf_nan=False)
    gyro: GyroDriftParams | None = None
    period: float | None = Field(default=None, gt=0.0, allow_inf_nan=False)
    delay: float = Field(default=0.0, ge=-MAX_DELAY, le=MAX_DELAY, allow_inf_nan=False)

    @model_validator(mode="after")
    def _gyro_only_on_accelerometers(self) -> SensorParams:
        if self.gyro is not None and self.kind != "acceleration":
            raise ValueError("gyro drift belongs to an acceleration sensor (2.74)")
        return self


DEFAULT_SIGMA2: dict[str, float] = {"position": 1e6, "velocity": 1.0, "acceleration": 1e-4}
"""Priors for a sensor nobody configured: the book's nominal position meter sigma = 1e3 m s^1/2 (6.63),
a 1 m s^-1/2 velocity meter (9.34 example) and a 1e-2 m s^-3/2 accelerometer (10.1 examples)."""


def default_sensor(kind: str) -> SensorParams:
    """The prior error model for a sensor of ``kind`` that the configuration does not name."""
    return SensorParams(kind=kind, sigma2=DEFAULT_SIGMA2[kind])  # type: ignore[arg-type]
