"""The Rerun entity layout of an adaptnav recording, shared by the logger and the dashboards.

Per vehicle ``v`` and axis ``a``::

    /v/a/position/estimate      three series: estimate - 2 sigma, estimate, estimate + 2 sigma
    /v/a/position/truth         simulated ground truth (when available)
    /v/a/position/<sensor>      measurements of a position sensor, as points
    /v/a/velocity/...           the same for velocity (velocity sensors' measurements)
    /v/a/acceleration/<sensor>  accelerometer outputs, as points
    /v/a/variance/position      predicted error variance of the position estimate
    /v/a/variance/velocity      predicted error variance of the velocity estimate
    /v/params/<owner>/<name>    spectral parameter value -+ 2 SE (owner ``motion`` or a sensor)
    /v/events                   events, as a text log

Vehicle, axis and sensor names follow the wire rule ``[A-Za-z0-9_-]{1,64}``, so they are valid
entity path parts as they are.
"""

from __future__ import annotations

from collections.abc import Sequence

BAND_NAMES = ("estimate - 2σ", "estimate", "estimate + 2σ")
"""Series names of a band entity, in the order of the logged scalars (lower, centre, upper)."""

QUANTITIES = ("position", "velocity")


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


def truth_path(vehicle: str, axis: str, quantity: str) -> str:
    return f"{quantity_path(vehicle, axis, quantity)}/truth"


def measurement_path(vehicle: str, axis: str, kind: str, sensor: str) -> str:
    return f"{quantity_path(vehicle, axis, kind)}/{sensor}"


def variance_path(vehicle: str, axis: str, quantity: str | None = None) -> str:
    """The predicted variance of one quantity, or (``quantity=None``) the parent of both."""
    base = f"/{vehicle}/{axis}/variance"
    return base if quantity is None else f"{base}/{quantity}"


def params_path(vehicle: str, owner: str | None = None, name: str | None = None) -> str:
    """A parameter series, or (without ``owner`` and ``name``) the parent of all of a vehicle's."""
    if owner is None or name is None:
        return f"/{vehicle}/params"
    return f"/{vehicle}/params/{owner}/{name}"


def events_path(vehicle: str) -> str:
    return f"/{vehicle}/events"
