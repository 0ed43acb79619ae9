"""Log the estimator's inputs and outputs to Rerun, batched so logging stays cheap.

Rows are buffered per entity and sent column-wise (``send_columns``): a row-wise ``log`` costs
50-80 µs, a column of thousands of scalars about 2 ms. The buffer goes out when it holds
``batch_rows`` rows, when ``max_delay_s`` of wall time has passed since the last send (so a live
viewer lags by at most that much while data flows), and on :meth:`RerunLogger.flush`.

Two timelines: ``sensor_time``, the sample time as ``np.datetime64(t_ns, "ns")`` (float seconds
would lose sub-microsecond precision), and ``seq``, the index of the message in the order the
logger received it. Rerun has no confidence-band primitive, so each estimate is logged as three
series of one entity: estimate - 2 sigma, estimate, estimate + 2 sigma, with sigma the square root
of the predicted error variance.

A logger is not thread-safe: one thread (the daemon's worker) owns it. It never spawns a viewer.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr

from adaptnav.io import rerun_entities as ent
from adaptnav.io.mcap_io import seconds_to_ns
from adaptnav.io.rerun_blueprint import APP_ID, build_blueprint
from adaptnav.types import Estimate, Event, Output, ParamReport, SensorSample, Truth

log = logging.getLogger(__name__)

_ESTIMATE_COLOURS = ([120, 170, 255], [0, 90, 255], [120, 170, 255])
_ESTIMATE_WIDTHS = (1.0, 2.0, 1.0)
_TRUTH_COLOUR = [0, 170, 0]
_MEASUREMENT_COLOURS = ([255, 110, 0], [200, 0, 160], [140, 90, 0], [0, 150, 160], [230, 30, 30])
_WARNING_EVENTS = frozenset({"sensor_left", "fault", "alarm", "input_rejected"})


@dataclass
class _Column:
    """Rows of one entity waiting to be sent: scalar rows of equal width, or text-log rows."""

    t_ns: list[int] = field(default_factory=list)
    seq: list[int] = field(default_factory=list)
    values: list[Sequence[float]] = field(default_factory=list)
    texts: list[str] = field(default_factory=list)
    levels: list[str] = field(default_factory=list)


def band(centre: float, variance: float) -> tuple[float, float, float]:
    """``(centre - 2 sigma, centre, centre + 2 sigma)`` with ``sigma = sqrt(variance)``."""
    two_sigma = 2.0 * math.sqrt(max(variance, 0.0))
    return centre - two_sigma, centre, centre + two_sigma


class RerunLogger:
    """Logs samples, estimates, truth, parameters and events of any number of vehicles.

    ``axes`` optionally names the axes of each vehicle (``{"v1": ["along", "cross"]}``); without
    a name for a vehicle its axes are ``axis0``, ``axis1``, ... Attach sinks with :meth:`save`
    and/or :meth:`connect_grpc` before logging. The dashboard blueprint is sent whenever a new
    vehicle appears.
    """

    def __init__(
        self,
        recording_id: str,
        app_id: str = APP_ID,
        *,
        axes: Mapping[str, Sequence[str]] | None = None,
        batch_rows: int = 2048,
        max_delay_s: float = 0.25,
    ) -> None:
        self.recording = rr.RecordingStream(app_id, recording_id=recording_id)
        self._sinks: list[rr.FileSink | rr.GrpcSink] = []
        self._axis_hint = dict(axes or {})
        self._axes: dict[str, tuple[str, ...]] = {}
        self._styled: set[str] = set()
        self._sensor_colours: dict[tuple[str, str], list[int]] = {}
        self._columns: dict[str, _Column] = {}
        self._buffered = 0
        self._seq = 0
        self._batch_rows = batch_rows
        self._max_delay_s = max_delay_s
        self._last_send = time.monotonic()

    # sinks -------------------------------------------------------------------------------------

    def save(self, path: str | Path) -> RerunLogger:
        """Also write everything logged from now on to the ``.rrd`` file at ``path``."""
        return self._add_sink(rr.FileSink(str(path)))

    def connect_grpc(self, url: str) -> RerunLogger:
        """Also stream to a viewer or proxy, e.g. ``rerun+http://127.0.0.1:9876/proxy``."""
        return self._add_sink(rr.GrpcSink(url))

    def _add_sink(self, sink: rr.FileSink | rr.GrpcSink) -> RerunLogger:
        self._sinks.append(sink)
        self.recording.set_sinks(*self._sinks)
        return self

    # logging -----------------------------------------------------------------------------------

    def log_sample(self, vehicle: str, sensor: str, sample: SensorSample) -> None:
        """A sensor's measurement, one point per axis on the plot of the quantity it measures."""
        axes = self._vehicle_axes(vehicle, len(sample.value))
        seq = self._next_seq()
        t_ns = seconds_to_ns(sample.t)
        colour = self._sensor_colour(vehicle, sensor)
        for axis, value in zip(axes, sample.value, strict=True):
            path = ent.measurement_path(vehicle, axis, sample.kind, sensor)
            self._style(path, rr.SeriesPoints, colors=colour, names=sensor, markers="cross", marker_sizes=2.0)
            self._append(path, t_ns, seq, (value,))
        self._maybe_send()

    def log_estimate(self, estimate: Estimate) -> None:
        """Position and velocity with their 2-sigma bands, and the predicted error variances."""
        vehicle = estimate.vehicle
        axes = self._vehicle_axes(vehicle, len(estimate.position))
        seq = self._next_seq()
        t_ns = seconds_to_ns(estimate.t)
        per_quantity = (
            ("position", estimate.position, estimate.var_position),
            ("velocity", estimate.velocity, estimate.var_velocity),
        )
        for quantity, centres, variances in per_quantity:
            for axis, centre, variance in zip(axes, centres, variances, strict=True):
                path = ent.estimate_path(vehicle, axis, quantity)
                self._style(
                    path,
                    rr.SeriesLines,
                    colors=_ESTIMATE_COLOURS,
                    widths=_ESTIMATE_WIDTHS,
                    names=ent.BAND_NAMES,
                )
                self._append(path, t_ns, seq, band(centre, variance))
                var_path = ent.variance_path(vehicle, axis, quantity)
                self._style(var_path, rr.SeriesLines, names=f"{quantity} variance")
                self._append(var_path, t_ns, seq, (variance,))
        self._maybe_send()

    def log_truth(self, vehicle: str, truth: Truth) -> None:
        """Simulated ground truth of position and velocity."""
        axes = self._vehicle_axes(vehicle, len(truth.position))
        seq = self._next_seq()
        t_ns = seconds_to_ns(truth.t)
        for quantity, values in (("position", truth.position), ("velocity", truth.velocity)):
            for axis, value in zip(axes, values, strict=True):
                path = ent.truth_path(vehicle, axis, quantity)
                self._style(path, rr.SeriesLines, colors=_TRUTH_COLOUR, names="truth", widths=1.0)
                self._append(path, t_ns, seq, (value,))
        self._maybe_send()

    def log_params(self, report: ParamReport) -> None:
        """Every reported spectral parameter as value -+ 2 SE (three series, like a band)."""
        seq = self._next_seq()
        t_ns = seconds_to_ns(report.t)
        owners = {"motion": report.motion, **report.sensors}
        for owner, params in owners.items():
            for name, param in params.items():
                path = ent.params_path(report.vehicle, owner, name)
                self._style(path, rr.SeriesLines, names=(f"{name} - 2 SE", name, f"{name} + 2 SE"))
                se2 = 2.0 * param.se
                self._append(path, t_ns, seq, (param.value - se2, param.value, param.value + se2))
        self._maybe_send()

    def log_event(self, event: Event) -> None:
        """An event as a text-log line (warning level for losses, faults, alarms and rejections)."""
        column = self._column(ent.events_path(event.vehicle))
        column.t_ns.append(seconds_to_ns(event.t))
        column.seq.append(self._next_seq())
        head = f"{event.type} {event.sensor}" if event.sensor else event.type
        column.texts.append(f"{head}: {event.detail}" if event.detail else head)
        level = rr.TextLogLevel.WARN if event.type in _WARNING_EVENTS else rr.TextLogLevel.INFO
        column.levels.append(str(level))
        self._buffered += 1
        self._maybe_send()

    def log_outputs(self, outputs: Iterable[Output]) -> None:
        """Log whatever the engine returned for one input."""
        for output in outputs:
            if isinstance(output, Estimate):
                self.log_estimate(output)
            elif isinstance(output, ParamReport):
                self.log_params(output)
            else:
                self.log_event(output)

    # buffering ---------------------------------------------------------------------------------

    def flush(self) -> None:
        """Send every buffered row and wait until the sinks have taken it.

        A viewer that cannot be reached is not an error of the estimator: Rerun's complaint (a
        gRPC sink that never connected raises after about 6 s) is logged, not raised.
        """
        self._send()
        try:
            self.recording.flush()
        except RuntimeError as exc:
            log.warning("Rerun sink not flushed: %s", exc)

    def close(self) -> None:
        """Flush and detach from the sinks (the ``.rrd`` file is complete afterwards)."""
        self.flush()
        self.recording.disconnect()

    def maybe_send(self) -> None:
        """Send the buffer if ``max_delay_s`` has passed since the last send (call when idle)."""
        if self._buffered and time.monotonic() - self._last_send >= self._max_delay_s:
            self._send()

    def _maybe_send(self) -> None:
        if self._buffered >= self._batch_rows:
            self._send()
        else:
            self.maybe_send()

    def _send(self) -> None:
        for path, column in self._columns.items():
            if not column.t_ns:
                continue
            indexes = [
                rr.TimeColumn("sensor_time", timestamp=np.array(column.t_ns, dtype="datetime64[ns]")),
                rr.TimeColumn("seq", sequence=np.array(column.seq, dtype=np.int64)),
            ]
            if column.texts:
                columns = rr.TextLog.columns(text=column.texts, level=column.levels)
            else:
                columns = rr.Scalars.columns(scalars=np.array(column.values, dtype=np.float64))
            self.recording.send_columns(path, indexes=indexes, columns=columns)
        self._columns.clear()
        self._buffered = 0
        self._last_send = time.monotonic()

    def _append(self, path: str, t_ns: int, seq: int, values: Sequence[float]) -> None:
        column = self._column(path)
        column.t_ns.append(t_ns)
        column.seq.append(seq)
        column.values.append(values)
        self._buffered += 1

    def _column(self, path: str) -> _Column:
        column = self._columns.get(path)
        if column is None:
            column = self._columns[path] = _Column()
        return column

    # layout ------------------------------------------------------------------------------------

    def _next_seq(self) -> int:
        seq = self._seq
        self._seq += 1
        return seq

    def _vehicle_axes(self, vehicle: str, count: int) -> tuple[str, ...]:
        axes = self._axes.get(vehicle)
        if axes is None or len(axes) != count:
            axes = ent.axis_names(count, self._axis_hint.get(vehicle))
            self._axes[vehicle] = axes
            self._send_blueprint()
        return axes

    def _send_blueprint(self) -> None:
        blueprint = build_blueprint(sorted(self._axes), self._axes)
        self.recording.send_blueprint(blueprint, make_active=True, make_default=True)

    def _style(
        self, path: str, archetype: type[rr.SeriesLines] | type[rr.SeriesPoints], **style: Any
    ) -> None:
        """Log the series style of ``path`` once, when the entity first appears (built only then)."""
        if path not in self._styled:
            self._styled.add(path)
            self.recording.log(path, archetype(**style), static=True)

    def _sensor_colour(self, vehicle: str, sensor: str) -> list[int]:
        key = (vehicle, sensor)
        if key not in self._sensor_colours:
            used = sum(1 for v, _ in self._sensor_colours if v == vehicle)
            self._sensor_colours[key] = list(_MEASUREMENT_COLOURS[used % len(_MEASUREMENT_COLOURS)])
        return self._sensor_colours[key]
