"""The Rerun entity layout of an adaptnav recording, shared by the logger and the dashboards.

Per vehicle ``v`` and axis ``a``::

    /v/a/position/estimate       three series: estimate - 2 sigma, estimate, estimate + 2 sigma
    /v/a/position/truth          simulated ground truth (when available)
    /v/a/position/<sensor>       measurements of a position sensor, as points
    /v/a/velocity/...            the same for velocity (velocity sensors' measurements)
    /v/a/acceleration/<sensor>   accelerometer outputs, as points
    /v/a/error/position          estimate - truth with -2 sigma and +2 sigma around zero (three series; when
    /v/a/error/velocity          a truth is logged)
    /v/a/innovation/<sensor>     the sample's innovation in units of its predicted sigma, as points
    /v/a/innovation/bounds       the +-2 guides of a normalised innovation
    /v/variance/a/position       log10 of the predicted error variance of the position estimate
    /v/variance/a/velocity       log10 of the predicted error variance of the velocity estimate
    /v/params/<name>/<owner>     log10 of a spectral parameter: value and value + 2 SE (owner ``motion``
                                 or a sensor; ``.../<owner>/<axis>`` when the axes differ), with
    /v/params/<name>/<owner>/minus_2se  log10 of value - 2 SE, where that is positive
    /v/mode                      the operating mode, as state changes
    /v/structure/<sensor>        whether the sensor is in use, not used, isolated or gone
    /v/events                    events, as a text log

and across vehicles::

    /fleet/sigma/<v>             log10 of the largest predicted position sigma of each vehicle
    /fleet/mode/<v>              each vehicle's mode

Vehicle, axis and sensor names follow the wire rule ``[A-Za-z0-9_-]{1,64}``, so they are valid
entity path parts as they are. The one timeline is ``time``: the sample time in seconds since the
start of the run (a duration).
"""

from __future__ import annotations

from collections.abc import Sequence

BAND_NAMES = ("−2σ", "estimate", "+2σ")
"""Series names of a band entity, in the order of the logged scalars (lower, centre, upper)."""
ERROR_NAMES = ("−2σ", "estimate − truth", "+2σ")
"""Series names of an error entity (lower, centre, upper)."""

LOWER_BAND = "minus_2se"
"""The child entity of a parameter series that holds its value - 2 SE."""
QUANTITIES = ("position", "velocity")
TIMELINE = "time"
"""The duration timeline of sample time since the start of the run."""
FLEET = "fleet"


def axis_names(count: int, names: Sequence[str] | None = None) -> tuple[str, ...]:
    """The axis names of a vehicle: ``names`` when they fit ``count`` axes, else ``axis0``, ``axis1``, ..."""
    if names is not None and len(names) == count:
        return tuple(names)
    return tuple(f"axis{i}" for i in range(count))


def quantity_path(vehicle: str, axis: str, quantity: str) -> str:
    """The plot of one quantity (``position``, ``velocity`` or ``acceleration``) of one axis."""
    return f"/{vehicle}/{axis}/{quantity}"


def estimate_path(vehicle: str, axis: str, quantity: str) -> str:
    return f"{quantity_path(vehicle, axis, quantity)}/estimate"


def error_path(vehicle: str, axis: str, quantity: str) -> str:
    """The estimate's error against the truth, with its ±2σ band around zero."""
    return f"/{vehicle}/{axis}/error/{quantity}"


def truth_path(vehicle: str, axis: str, quantity: str) -> str:
    return f"{quantity_path(vehicle, axis, quantity)}/truth"


def measurement_path(vehicle: str, axis: str, kind: str, sensor: str) -> str:
    return f"{quantity_path(vehicle, axis, kind)}/{sensor}"


def innovation_path(vehicle: str, axis: str, sensor: str | None = None) -> str:
    """A sensor's normalised innovations on one axis, or (``sensor=None``) the plot of them all."""
    base = f"/{vehicle}/{axis}/innovation"
    return base if sensor is None else f"{base}/{sensor}"


def variance_path(vehicle: str, axis: str | None = None, quantity: str | None = None) -> str:
    """log10 of a predicted variance, or (without ``quantity``/``axis``) the parent of several."""
    base = f"/{vehicle}/variance"
    if axis is None:
        return base
    return f"{base}/{axis}" if quantity is None else f"{base}/{axis}/{quantity}"


def params_path(vehicle: str, name: str | None = None, owner: str | None = None, axis: str | None = None) -> str:
    """A parameter series, the plot of one parameter kind (``name``), or the parent of all."""
    base = f"/{vehicle}/params"
    for part in (name, owner, axis):
        if part is None:
            return base
        base = f"{base}/{part}"
    return base


def mode_path(vehicle: str) -> str:
    return f"/{vehicle}/mode"


def structure_path(vehicle: str, sensor: str | None = None) -> str:
    base = f"/{vehicle}/structure"
    return base if sensor is None else f"{base}/{sensor}"


def events_path(vehicle: str) -> str:
    return f"/{vehicle}/events"


def fleet_sigma_path(vehicle: str | None = None) -> str:
    return f"/{FLEET}/sigma" if vehicle is None else f"/{FLEET}/sigma/{vehicle}"


def fleet_mode_path(vehicle: str | None = None) -> str:
    return f"/{FLEET}/mode" if vehicle is None else f"/{FLEET}/mode/{vehicle}"
