"""The adaptnav dashboard as a Rerun blueprint (layout only; the data comes from :mod:`rerun_log`).

One tab per vehicle: per axis, the position and velocity plots (estimate with its 2-sigma band,
measurements and truth), then the predicted error variance of every axis, the spectral
parameters with their standard errors, and the event log.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import rerun.blueprint as rrb

from adaptnav.io.rerun import entities as ent

APP_ID = "adaptnav"


def _vehicle_tab(vehicle: str, axes: Sequence[str]) -> rrb.Container:
    signal_views = [
        rrb.TimeSeriesView(
            origin=ent.quantity_path(vehicle, axis, quantity), name=f"{vehicle} {axis}: {quantity}"
        )
        for axis in axes
        for quantity in ent.QUANTITIES
    ]
    variance_view = rrb.TimeSeriesView(
        origin=f"/{vehicle}",
        contents=[f"+ {ent.variance_path(vehicle, axis)}/**" for axis in axes],
        name=f"{vehicle}: predicted error variance",
    )
    params_view = rrb.TimeSeriesView(
        origin=ent.params_path(vehicle), name=f"{vehicle}: spectral parameters ±2 SE"
    )
    events_view = rrb.TextLogView(origin=ent.events_path(vehicle), name=f"{vehicle}: events")
    return rrb.Vertical(
        rrb.Grid(*signal_views, grid_columns=len(ent.QUANTITIES)),
        rrb.Horizontal(variance_view, params_view, events_view),
        row_shares=[2, 1],
        name=vehicle,
    )


def build_blueprint(
    vehicles: Sequence[str], axes: Sequence[str] | Mapping[str, Sequence[str]]
) -> rrb.Blueprint:
    """The dashboard for ``vehicles``; ``axes`` names the axes of all of them, or of each one."""
    if not vehicles:
        raise ValueError("a dashboard needs at least one vehicle")
    if isinstance(axes, Mapping):
        per_vehicle = {vehicle: axes[vehicle] for vehicle in vehicles}
    else:
        per_vehicle = dict.fromkeys(vehicles, axes)
    if not all(per_vehicle.values()):
        raise ValueError("a dashboard needs at least one axis per vehicle")
    tabs = [_vehicle_tab(vehicle, vehicle_axes) for vehicle, vehicle_axes in per_vehicle.items()]
    return rrb.Blueprint(rrb.Tabs(*tabs), rrb.TimePanel(timeline="sensor_time"), collapse_panels=True)


def save_blueprint(
    path: str | Path,
    vehicles: Sequence[str] = ("v1",),
    axes: Sequence[str] | Mapping[str, Sequence[str]] = ("axis0",),
) -> Path:
    """Write the dashboard as a ``.rbl`` file that the viewer opens next to a recording."""
    path = Path(path)
    build_blueprint(vehicles, axes).save(APP_ID, path)
    return path
