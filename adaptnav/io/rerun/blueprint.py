"""The adaptnav dashboards as a Rerun blueprint (layout only; the data comes from :mod:`.log`).

A **fleet** tab (the predicted position sigma of every vehicle on a log scale, their modes, every
event) and one tab per vehicle:

* per axis, the **position** and **velocity** plots: estimate with its ±2σ band, measurements,
  truth when there is one;
* per axis, the **innovations** of every sensor in units of their predicted sigma, with ±2 guides
  (about 95 % inside when the filter is consistent);
* the **predicted error variances** (log10: the steady value and the start-up transient both show);
* the **learned parameters**, one plot per parameter kind (``sigma2``, ``B2``, ``C2``, ...), log10
  of value ±2 SE (values of a kind span decades across sensors);
* the **mode and structure** timeline (state lanes), and the **events** as a text log.

Rerun 0.41 has no logarithmic plot axis, so the logger plots log10 of what spans decades and the
plot titles say so. Every plot shows the whole run (``time_ranges`` from -inf to +inf on the
``time`` timeline: sample time in seconds since the start of the run).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import rerun.blueprint as rrb

from adaptnav.io.rerun import entities as ent

APP_ID = "adaptnav"
DEFAULT_PARAMS = ("C2", "beta", "sigma2", "B2", "gamma")
"""Parameter kinds laid out before any report names its own."""

_WHOLE_RUN = rrb.VisibleTimeRange(ent.TIMELINE, start=rrb.TimeRangeBoundary.infinite(),
                                  end=rrb.TimeRangeBoundary.infinite())
_WHOLE_AXIS = rrb.TimeAxis(link="Independent", view_range=rrb.TimeRange(
    start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.infinite()))


def _plot(origin: str, name: str, contents: Sequence[str] | None = None) -> rrb.TimeSeriesView:
    return rrb.TimeSeriesView(
        origin=origin, contents=list(contents) if contents is not None else "$origin/**", name=name,
        time_ranges=[_WHOLE_RUN], axis_x=_WHOLE_AXIS, plot_legend=rrb.PlotLegend(corner="LeftTop", visible=True))


def _vehicle_tab(vehicle: str, axes: Sequence[str], params: Sequence[str]) -> rrb.Container:
    signals = [_plot(ent.quantity_path(vehicle, axis, quantity), f"{axis}: {quantity} (estimate ±2σ, measured)")
               for axis in axes for quantity in ent.QUANTITIES]
    innovations = [_plot(ent.innovation_path(vehicle, axis), f"{axis}: innovations / predicted σ") for axis in axes]
    variance = _plot(ent.variance_path(vehicle), "predicted error variance, log10")
    parameters = [_plot(ent.params_path(vehicle, name), f"{name}: log10, ±2 SE") for name in params]
    states = rrb.StateTimelineView(origin=f"/{vehicle}", contents=[f"+ {ent.mode_path(vehicle)}",
                                                                  f"+ {ent.structure_path(vehicle)}/**"],
                                   name="mode and sensors in use", time_ranges=[_WHOLE_RUN], time_view=_WHOLE_AXIS)
    events = rrb.TextLogView(origin=ent.events_path(vehicle), name="events")
    return rrb.Vertical(
        rrb.Grid(*signals, grid_columns=len(ent.QUANTITIES)),
        rrb.Horizontal(*innovations, variance),
        rrb.Horizontal(*parameters),
        rrb.Horizontal(states, events, column_shares=[3, 2]),
        row_shares=[3 * max(1, len(axes) // 2), 2, 2, 2],
        name=vehicle,
    )


def _fleet_tab(vehicles: Sequence[str]) -> rrb.Container:
    sigma = _plot(ent.fleet_sigma_path(), "predicted position σ of each vehicle, log10 m")
    modes = rrb.StateTimelineView(origin=ent.fleet_mode_path(), name="modes", time_ranges=[_WHOLE_RUN],
                                  time_view=_WHOLE_AXIS)
    events = rrb.TextLogView(origin="/", contents=[f"+ {ent.events_path(v)}" for v in vehicles], name="all events")
    return rrb.Vertical(sigma, rrb.Horizontal(modes, events), row_shares=[3, 2], name=ent.FLEET)


def build_blueprint(vehicles: Sequence[str], axes: Sequence[str] | Mapping[str, Sequence[str]],
                    params: Mapping[str, Sequence[str]] | None = None) -> rrb.Blueprint:
    """The dashboards for ``vehicles``; ``axes`` names the axes of all of them or of each one,
    ``params`` the parameter kinds to plot per vehicle (default :data:`DEFAULT_PARAMS`)."""
    if not vehicles:
        raise ValueError("a dashboard needs at least one vehicle")
    per_vehicle = ({v: axes[v] for v in vehicles} if isinstance(axes, Mapping) else dict.fromkeys(vehicles, axes))
    if not all(per_vehicle.values()):
        raise ValueError("a dashboard needs at least one axis per vehicle")
    params = params or {}
    tabs = [_vehicle_tab(v, a, params.get(v) or DEFAULT_PARAMS) for v, a in per_vehicle.items()]
    fleet = _fleet_tab(list(per_vehicle))
    ordered = [fleet, *tabs] if len(tabs) > 1 else [*tabs, fleet]
    # following: the time cursor stays at the newest data, live or in a saved recording
    return rrb.Blueprint(rrb.Tabs(*ordered), rrb.TimePanel(timeline=ent.TIMELINE, play_state="following",
                                                           state="collapsed"),
                         collapse_panels=True)


def save_blueprint(
    path: str | Path,
    vehicles: Sequence[str] = ("v1",),
    axes: Sequence[str] | Mapping[str, Sequence[str]] = ("axis0",),
    params: Mapping[str, Sequence[str]] | None = None,
) -> Path:
    """Write the dashboards as a ``.rbl`` file that the viewer opens next to a recording."""
    path = Path(path)
    build_blueprint(vehicles, axes, params).save(APP_ID, path)
    return path
