"""Log the estimator's inputs and outputs to Rerun, batched so logging stays cheap.

Logging a message only appends it, with its two time stamps, to the buffer of its kind (per
vehicle, sensor and axis count). The buffers are turned into numpy columns and sent with
``send_columns`` when ``batch_rows`` messages are waiting, when ``max_delay_s`` of wall time has
passed since the last send (so a live viewer lags by at most that much while data flows), and on
:meth:`RerunLogger.flush`. A row-wise ``rr.log`` costs 50-80 µs; this costs a few µs per message.

Two timelines: ``sensor_time``, the sample time as ``np.datetime64(t_ns, "ns")`` (float seconds
would lose sub-microsecond precision), and ``seq``, the index of the message in the order the
logger received it. Rerun has no confidence-band primitive, so each estimate is logged as three
series of one entity: estimate - 2 sigma, estimate, estimate + 2 sigma, with sigma the square root
of the predicted error variance. Entity paths: :mod:`adaptnav.io.rerun.entities`.

A logger is not thread-safe: one thread (the daemon's worker) owns it. It never spawns a viewer.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import rerun as rr

from adaptnav.io.mcap.recording import seconds_to_ns
from adaptnav.io.rerun import entities as ent
from adaptnav.io.rerun.blueprint import APP_ID, build_blueprint
from adaptnav.types import Estimate, Event, Output, ParamReport, SensorSample, Truth

log = logging.getLogger(__name__)

_ESTIMATE_STYLE = {
    "colors": ([120, 170, 255], [0, 90, 255], [120, 170, 255]),
    "widths": (1.0, 2.0, 1.0),
    "names": ent.BAND_NAMES,
}
_TRUTH_STYLE = {"colors": [0, 170, 0], "names": "truth", "widths": 1.0}
_MEASUREMENT_COLOURS = ([255, 110, 0], [200, 0, 160], [140, 90, 0], [0, 150, 160], [230, 30, 30])
_MAX_TIME_S = 9.2e9
"""Times beyond about ±292 years from 1970 do not fit int64 nanoseconds."""
_WARNING_EVENTS = frozenset({"sensor_left", "fault", "alarm", "input_rejected"})

Array = npt.NDArray[np.float64]


def band(centre: npt.ArrayLike, variance: npt.ArrayLike) -> Array:
    """``[centre - 2 sigma, centre, centre + 2 sigma]`` along a new last axis, sigma = sqrt(variance).

    A variance below zero (round-off) counts as zero, so the band never holds NaN.
    """
    centre = np.asarray(centre, dtype=np.float64)
    two_sigma = 2.0 * np.sqrt(np.maximum(np.asarray(variance, dtype=np.float64), 0.0))
    return np.stack([centre - two_sigma, centre, centre + two_sigma], axis=-1)


@dataclass
class _Batch:
    """Messages of one kind waiting to be sent, with their time stamps."""

    t_ns: list[int] = field(default_factory=list)
    seq: list[int] = field(default_factory=list)
    items: list[Any] = field(default_factory=list)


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
        batch_rows: int = 4096,
        max_delay_s: float = 0.25,
    ) -> None:
        self.recording = rr.RecordingStream(app_id, recording_id=recording_id)
        self.skipped = 0  # messages not logged: their time does not fit a nanosecond timestamp
        self._sinks: list[rr.FileSink | rr.GrpcSink] = []
        self._axis_hint = dict(axes or {})
        self._axes: dict[str, tuple[str, ...]] = {}
        self._styled: set[str] = set()
        self._sensor_colours: dict[tuple[str, str], list[int]] = {}
        self._batches: dict[tuple[Any, ...], _Batch] = {}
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
        self._add(("sample", vehicle, sensor, sample.kind, len(sample.value)), sample.t, sample.value)

    def log_estimate(self, estimate: Estimate) -> None:
        """Position and velocity with their 2-sigma bands, and the predicted error variances.

        Estimates of mode ``initializing`` are not drawn: their coordinate is not determined yet and
        its placeholder variance would flatten every plot."""
        if estimate.mode == "initializing":
            return
        self._add(("estimate", estimate.vehicle, len(estimate.position)), estimate.t, estimate)

    def log_truth(self, vehicle: str, truth: Truth) -> None:
        """Simulated ground truth of position and velocity."""
        self._add(("truth", vehicle, len(truth.position)), truth.t, truth)

    def log_params(self, report: ParamReport) -> None:
        """Every reported spectral parameter as value -+ 2 SE (three series, like a band)."""
        self._add(("params", report.vehicle), report.t, report)

    def log_event(self, event: Event) -> None:
        """An event as a text-log line (warning level for losses, faults, alarms and rejections)."""
        self._add(("events", event.vehicle), event.t, event)

    def log_outputs(self, outputs: Iterable[Output]) -> None:
        """Log whatever the engine returned for one input."""
        for output in outputs:
            if isinstance(output, Estimate):
                self.log_estimate(output)
            elif isinstance(output, ParamReport):
                self.log_params(output)
            else:
                self.log_event(output)

    def flush(self) -> None:
        """Send every buffered message and wait until the sinks have taken it.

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
        """Send the buffers if ``max_delay_s`` has passed since the last send (call when idle)."""
        if self._buffered and time.monotonic() - self._last_send >= self._max_delay_s:
            self._send()

    # buffering ---------------------------------------------------------------------------------

    def _add(self, key: tuple[Any, ...], t: float, item: object) -> None:
        if not -_MAX_TIME_S < t < _MAX_TIME_S:
            self.skipped += 1
            return
        batch = self._batches.get(key)
        if batch is None:
            batch = self._batches[key] = _Batch()
        batch.t_ns.append(seconds_to_ns(t))
        batch.seq.append(self._seq)
        batch.items.append(item)
        self._seq += 1
        self._buffered += 1
        if self._buffered >= self._batch_rows:
            self._send()
        else:
            self.maybe_send()

    def _send(self) -> None:
        senders = {
            "sample": self._send_samples,
            "estimate": self._send_estimates,
            "truth": self._send_truth,
            "params": self._send_params,
            "events": self._send_events,
        }
        for key, batch in self._batches.items():
            t_ns, seq = np.array(batch.t_ns, dtype=np.int64), np.array(batch.seq, dtype=np.int64)
            senders[key[0]](key[1:], t_ns, seq, batch.items)
        self._batches.clear()
        self._buffered = 0
        self._last_send = time.monotonic()

    def _send_samples(
        self, key: tuple[Any, ...], t_ns: np.ndarray, seq: np.ndarray, items: list[Any]
    ) -> None:
        vehicle, sensor, kind, n_axes = key
        values = np.array(items, dtype=np.float64)
        colour = self._sensor_colour(vehicle, sensor)
        for k, axis in enumerate(self._vehicle_axes(vehicle, n_axes)):
            path = ent.measurement_path(vehicle, axis, kind, sensor)
            self._style(path, rr.SeriesPoints, colors=colour, names=sensor, markers="cross", marker_sizes=2.0)
            self._send_scalars(path, t_ns, seq, values[:, k])

    def _send_estimates(
        self, key: tuple[Any, ...], t_ns: np.ndarray, seq: np.ndarray, items: list[Any]
    ) -> None:
        vehicle, n_axes = key
        axes = self._vehicle_axes(vehicle, n_axes)
        for quantity in ent.QUANTITIES:
            centres = np.array([getattr(e, quantity) for e in items], dtype=np.float64)
            variances = np.array([getattr(e, f"var_{quantity}") for e in items], dtype=np.float64)
            bands = band(centres, variances)
            for k, axis in enumerate(axes):
                path = ent.estimate_path(vehicle, axis, quantity)
                self._style(path, rr.SeriesLines, **_ESTIMATE_STYLE)
                self._send_scalars(path, t_ns, seq, bands[:, k, :])
                var_path = ent.variance_path(vehicle, axis, quantity)
                self._style(var_path, rr.SeriesLines, names=f"{quantity} variance")
                self._send_scalars(var_path, t_ns, seq, variances[:, k])

    def _send_truth(self, key: tuple[Any, ...], t_ns: np.ndarray, seq: np.ndarray, items: list[Any]) -> None:
        vehicle, n_axes = key
        axes = self._vehicle_axes(vehicle, n_axes)
        for quantity in ent.QUANTITIES:
            values = np.array([getattr(truth, quantity) for truth in items], dtype=np.float64)
            for k, axis in enumerate(axes):
                path = ent.truth_path(vehicle, axis, quantity)
                self._style(path, rr.SeriesLines, **_TRUTH_STYLE)
                self._send_scalars(path, t_ns, seq, values[:, k])

    def _send_params(self, key: tuple[Any, ...], t_ns: np.ndarray, seq: np.ndarray, items: list[Any]) -> None:
        (vehicle,) = key
        series: dict[tuple[str, str], tuple[list[int], list[tuple[float, float]]]] = {}
        for row, report in enumerate(items):
            for owner, params in {"motion": report.motion, **report.sensors}.items():
                for name, param in params.items():
                    rows, values = series.setdefault((owner, name), ([], []))
                    rows.append(row)
                    values.append((param.value, param.se))
        for (owner, name), (rows, values) in series.items():
            path = ent.params_path(vehicle, owner, name)
            self._style(path, rr.SeriesLines, names=(f"{name} - 2 SE", name, f"{name} + 2 SE"))
            value, se = np.array(values, dtype=np.float64).T
            self._send_scalars(path, t_ns[rows], seq[rows], band(value, se**2))

    def _send_events(self, key: tuple[Any, ...], t_ns: np.ndarray, seq: np.ndarray, items: list[Any]) -> None:
        (vehicle,) = key
        texts, levels = [], []
        for event in items:
            head = f"{event.type} {event.sensor}" if event.sensor else event.type
            texts.append(f"{head}: {event.detail}" if event.detail else head)
            levels.append(
                str(rr.TextLogLevel.WARN if event.type in _WARNING_EVENTS else rr.TextLogLevel.INFO)
            )
        columns = rr.TextLog.columns(text=texts, level=levels)
        self.recording.send_columns(ent.events_path(vehicle), indexes=_indexes(t_ns, seq), columns=columns)

    def _send_scalars(self, path: str, t_ns: np.ndarray, seq: np.ndarray, values: np.ndarray) -> None:
        columns = rr.Scalars.columns(scalars=values)
        self.recording.send_columns(path, indexes=_indexes(t_ns, seq), columns=columns)

    # layout ------------------------------------------------------------------------------------

    def _vehicle_axes(self, vehicle: str, count: int) -> tuple[str, ...]:
        axes = self._axes.get(vehicle)
        if axes is None or len(axes) != count:
            axes = ent.axis_names(count, self._axis_hint.get(vehicle))
            self._axes[vehicle] = axes
            blueprint = build_blueprint(sorted(self._axes), self._axes)
            self.recording.send_blueprint(blueprint, make_active=True, make_default=True)
        return axes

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


def _indexes(t_ns: np.ndarray, seq: np.ndarray) -> list[rr.TimeColumn]:
    return [
        rr.TimeColumn("sensor_time", timestamp=t_ns.astype("datetime64[ns]")),
        rr.TimeColumn("seq", sequence=seq),
    ]
