"""The adaptnav dashboards as a Rerun blueprint (layout only; the data comes from :mod:`.log`).

A **fleet** tab (the predicted position sigma of every vehicle on a log scale, their modes, every
event) and one tab per vehicle:

* per axis, the **position** and **velocity** plots: estimate with its ±2σ band, measurements,
  truth when there is one; and, when there is a truth, the **error** of each (estimate − truth)
  with the ±2σ band around zero, where the band's width can be read against the error;
* per axis, the **innovations** of every sensor in units of their predicted sigma, with ±2 guides
  (about 95 % inside when the filter is consistent);
* the **predicted error variances** (log10: the steady value and the start-up transient both show);
* the **learned parameters**, one plot per parameter kind (``sigma2``, ``B2``, ``C2``, ...), log10
  of value ±2 SE (values of a kind span decades across sensors);
* the **mode and structure** timeline (state lanes), and the **events** as a table (time, level,
  text: the vehicle is the tab's).

Every plot title names its unit (in brackets; ``log10`` where the logger plots a logarithm, since
Rerun 0.41 has no logarithmic plot axis), and every series is named with its unit where a plot holds
several. Legends sit in the upper right corner, away from the start-up transient at the left. Every
plot shows the whole run (``time_ranges`` from -inf to +inf on the ``time`` timeline: sample time in
seconds since the start of the run).
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping, Sequence
from pathlib import Path

import rerun.blueprint as rrb
from rerun.blueprint.encodings import TextLogColumn, TimelineColumn

from adaptnav.io.rerun import entities as ent

APP_ID = "adaptnav"
DEFAULT_PARAMS = ("C2", "beta", "sigma2", "B2", "gamma")
"""Parameter kinds laid out before any report names its own."""

_WHOLE_RUN = rrb.VisibleTimeRange(ent.TIMELINE, start=rrb.TimeRangeBoundary.infinite(),
                                  end=rrb.TimeRangeBoundary.infinite())
_WHOLE_AXIS = rrb.TimeAxis(link="Independent", view_range=rrb.TimeRange(
    start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.infinite()))
_LABEL_STEPS_S = (1.0, 10.0, 60.0, 600.0, 3600.0, 36000.0, 86400.0, 864000.0)
"""Steps between the viewer's time labels (1 s, 10 s, 1 min, 10 min, 1 h, ...): a plot too narrow for
the finer one labels only multiples of the coarser one."""


def axis_end(span_s: float) -> float:
    """Where the time axis of a run of ``span_s`` seconds ends: a little past the run, and past the
    next label step when that is near (a 600 s run ends its axis past +10m, so that a narrow plot,
    which labels only every 10 minutes, still has a label past +0s)."""
    end = 1.03 * span_s
    for step in _LABEL_STEPS_S:
        if span_s < step <= 1.25 * span_s:
            end = 1.06 * step
    return end


def readable_range(lo: float, hi: float) -> tuple[float, float]:
    """A plot range around [lo, hi] (the truth's, padded by a quarter of its span on each side) whose
    length is 2 to 5 times a power of ten, so that the viewer's base-10 labels are neither one "0"
    nor too dense to print."""
    span = max(hi - lo, 1.0)
    centre, length = 0.5 * (lo + hi), 1.5 * span
    unit = 10.0 ** math.floor(math.log10(length))
    ratio = length / unit
    if ratio < 2.0:
        length = 2.0 * unit
    elif ratio > 5.0:
        length = 20.0 * unit
    return centre - 0.5 * length, centre + 0.5 * length


def _time_axis(span_s: float | None) -> rrb.TimeAxis:
    if span_s is None or not span_s > 0:
        return _WHOLE_AXIS
    return rrb.TimeAxis(link="Independent", view_range=rrb.TimeRange(
        start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.absolute(seconds=axis_end(span_s))))


PARAM_UNITS = {"C2": "m²/s²", "beta": "1/s", "A2": "m²/s⁴", "alpha": "1/s", "gamma": "1/s"}
"""The unit of a parameter kind that has one unit whatever its owner (``sigma2`` and ``B2`` take their
sensor's: the series names say it)."""
QUANTITY_UNITS = {"position": "m", "velocity": "m/s", "acceleration": "m/s²"}


def _plot(origin: str, name: str, axis: rrb.TimeAxis = _WHOLE_AXIS, contents: Sequence[str] | None = None,
          corner: str = "RightTop", y_range: tuple[float, float] | None = None) -> rrb.TimeSeriesView:
    return rrb.TimeSeriesView(
        origin=origin, contents=list(contents) if contents is not None else "$origin/**", name=name,
        time_ranges=[_WHOLE_RUN], axis_x=axis, plot_legend=rrb.PlotLegend(corner=corner, visible=True),
        axis_y=None if y_range is None else rrb.ScalarAxis(range=readable_range(*y_range), zoom_lock=False))


def param_title(name: str) -> str:
    """The title of a parameter kind's plot."""
    unit = PARAM_UNITS.get(name)
    return f"{name} [log10 {unit}]" if unit else f"{name} [log10, unit in legend]"


def signal_title(axis: str, quantity: str) -> str:
    """The plot of a quantity's estimate ±2σ, its measurements and the truth (the legend says which)."""
    return f"{axis}: {quantity} [{QUANTITY_UNITS[quantity]}]"


def error_title(axis: str, quantity: str) -> str:
    """The plot of a quantity's estimate − truth, with the ±2σ band around zero."""
    return f"{axis}: {quantity} error [{QUANTITY_UNITS[quantity]}]"


INNOVATIONS_TITLE = "{axis}: innovations [predicted σ]"
VARIANCE_TITLE = "predicted error variance [log10 m², log10 m²/s²]"
FLEET_SIGMA_TITLE = "predicted position σ of each vehicle [log10 m]"
# The viewer draws the time column too narrow to read ("+5..."): the body starts with the time instead.
_HIDDEN_TIME = [TimelineColumn(ent.TIMELINE, visible=False)]
_EVENT_COLUMNS = rrb.TextLogColumns(timeline_columns=_HIDDEN_TIME, text_log_columns=[
    TextLogColumn("EntityPath", visible=False), "LogLevel", "Body"])
_FLEET_EVENT_COLUMNS = rrb.TextLogColumns(timeline_columns=_HIDDEN_TIME,
                                          text_log_columns=["EntityPath", "LogLevel", "Body"])


def _vehicle_tab(vehicle: str, axes: Sequence[str], params: Sequence[str], errors: bool = False,
                 span_s: float | None = None, truth_ranges: Mapping[str, tuple[float, float]] | None = None,
                 ) -> rrb.Container:
    time = _time_axis(span_s)
    signals = []
    for axis in axes:
        for quantity in ent.QUANTITIES:
            y_range = (truth_ranges or {}).get(axis) if quantity == "position" else None
            signals.append(_plot(ent.quantity_path(vehicle, axis, quantity), signal_title(axis, quantity), time,
                                 y_range=y_range))
            if errors:
                signals.append(_plot(ent.error_path(vehicle, axis, quantity), error_title(axis, quantity), time))
    innovations = [_plot(ent.innovation_path(vehicle, axis), INNOVATIONS_TITLE.format(axis=axis), time)
                   for axis in axes]
    variance = _plot(ent.variance_path(vehicle), VARIANCE_TITLE, time)
    parameters = [_plot(ent.params_path(vehicle, name), param_title(name), time) for name in params]
    states = rrb.StateTimelineView(origin=f"/{vehicle}", contents=[f"+ {ent.mode_path(vehicle)}",
                                                                  f"+ {ent.structure_path(vehicle)}/**"],
                                   name="mode and sensors in use", time_ranges=[_WHOLE_RUN], time_view=time)
    events = rrb.TextLogView(origin=ent.events_path(vehicle), name="events", columns=_EVENT_COLUMNS)
    columns = len(ent.QUANTITIES) * (2 if errors else 1)
    rows = [rrb.Grid(*signals, grid_columns=columns), rrb.Horizontal(*innovations, variance)]
    shares = [5 * max(1, len(axes) // 2), 2.5]
    if parameters:
        rows.append(rrb.Horizontal(*parameters))
        shares.append(2.5)
    rows.append(rrb.Horizontal(states, events, column_shares=[2, 3]))
    shares.append(1.8)
    return rrb.Vertical(*rows, row_shares=shares, name=vehicle)


def _fleet_tab(vehicles: Sequence[str], span_s: float | None = None) -> rrb.Container:
    time = _time_axis(span_s)
    sigma = _plot(ent.fleet_sigma_path(), FLEET_SIGMA_TITLE, time)
    modes = rrb.StateTimelineView(origin=ent.fleet_mode_path(), name="modes", time_ranges=[_WHOLE_RUN],
                                  time_view=time)
    events = rrb.TextLogView(origin="/", contents=[f"+ {ent.events_path(v)}" for v in vehicles], name="all events",
                             columns=_FLEET_EVENT_COLUMNS)
    return rrb.Vertical(sigma, rrb.Horizontal(modes, events, column_shares=[2, 3]), row_shares=[3, 2], name=ent.FLEET)


def build_blueprint(vehicles: Sequence[str], axes: Sequence[str] | Mapping[str, Sequence[str]],
                    params: Mapping[str, Sequence[str]] | None = None,
                    errors: Collection[str] = (), span_s: float | None = None,
                    truth_ranges: Mapping[str, Mapping[str, tuple[float, float]]] | None = None) -> rrb.Blueprint:
    """The dashboards for ``vehicles``; ``axes`` names the axes of all of them or of each one,
    ``params`` the parameter kinds to plot per vehicle (default :data:`DEFAULT_PARAMS`; none: no row of
    parameter plots, as for a vehicle that has reported none yet), ``errors``
    the vehicles with a truth, whose errors against it are plotted too. ``span_s``, the length of a
    run known in advance (a simulation's), ends every time axis at :func:`axis_end`; without it the
    axes span whatever data there is. ``truth_ranges`` (vehicle -> axis -> the truth's position range)
    sets each position plot's range around the truth (:func:`readable_range`): the measurements'
    scatter and the start-up band would otherwise stretch it to one label; zooming still works."""
    if not vehicles:
        raise ValueError("a dashboard needs at least one vehicle")
    per_vehicle = ({v: axes[v] for v in vehicles} if isinstance(axes, Mapping) else dict.fromkeys(vehicles, axes))
    if not all(per_vehicle.values()):
        raise ValueError("a dashboard needs at least one axis per vehicle")
    params = params or {}
    tabs = [_vehicle_tab(v, a, params.get(v, DEFAULT_PARAMS), v in errors, span_s,
                         (truth_ranges or {}).get(v)) for v, a in per_vehicle.items()]
    fleet = _fleet_tab(list(per_vehicle), span_s)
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
    errors: Collection[str] = (),
) -> Path:
    """Write the dashboards as a ``.rbl`` file that the viewer opens next to a recording."""
    path = Path(path)
    build_blueprint(vehicles, axes, params, errors).save(APP_ID, path)
    return path
