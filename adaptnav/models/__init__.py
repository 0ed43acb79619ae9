"""Signal and sensor-error models of the book (ch. 2) as state-space blocks."""

from adaptnav.models.assembly import assemble
from adaptnav.models.params import (
    DEFAULT_SIGMA2,
    SCHULER_OMEGA,
    GyroDriftParams,
    MotionParams,
    SensorParams,
    default_sensor,
)
from adaptnav.models.statespace import Measurement, StateSpaceModel

__all__ = [
    "DEFAULT_SIGMA2",
    "SCHULER_OMEGA",
    "GyroDriftParams",
    "Measurement",
    "MotionParams",
    "SensorParams",
    "StateSpaceModel",
    "assemble",
    "default_sensor",
]
