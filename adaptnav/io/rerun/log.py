"""Log the estimator's inputs and outputs to Rerun, batched so logging stays cheap.

Logging a message only appends it, with its time stamp, to the buffer of its kind (per vehicle,
sensor and axis count). The buffers are turned into numpy columns and sent with ``send_columns``
when ``batch_rows`` messages are waiting, when ``max_delay_s`` of wall time has passed since the
last send (so a live viewer lags by at most that much while data flows), and on
:meth:`RerunLogger.flush`. A row-wise ``rr.log`` costs 50-80 µs; this costs a few µs per message.

The one timeline is ``time``, a *duration*: the sample time in seconds since ``time_origin``
(default: the first time logged), computed in integer nanoseconds so that no precision is lost
even for epoch times. Rerun has no confidence-band primitive, so each estimate is logged as three
series of one entity: estimate - 2 sigma, estimate, estimate + 2 sigma, with sigma the square root
of the predicted error variance. What spans decades (variances, spectral parameters, the fleet's
sigmas) is logged as its log10, since Rerun 0.41 has no logarithmic axis; a parameter's value - 2 SE
is drawn only where it is positive (a log has no room below zero), as an entity of its own, so that
no legend names a line that is never drawn, and a series with no positive value at all (a B2 of 0)
is not logged. When a truth is logged for a vehicle, each estimate's error against it (the truth
interpolated at the estimate's time, from records at most :data:`MAX_TRUTH_GAP_S` apart) is drawn
with its ±2σ band around zero; estimates ahead of the truth wait for it (at most
:data:`MAX_PENDING` of them). The mode and each sensor's part in the structure are logged as state
changes, only when they change. A ``sensor_left`` at or after the end of a simulated run
(``run_ends``) is the run ending, not a loss: logged at info level, and said so. Entity paths:
:mod:`adaptnav.io.rerun.entities`; colours: :mod:`adaptnav.io.rerun.styles`.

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
import numpy.typing as npt
import rerun as rr

from adaptnav.io.mcap.recording import seconds_to_ns
from adaptnav.io.rerun import entities as ent
from adaptnav.io.rerun import styles
from adaptnav.io.rerun.blueprint import APP_ID, DEFAULT_PARAMS, build_blueprint
from adaptnav.types import Estimate, Event, EventType, Mode, Output, ParamReport, SensorSample, Truth

log = logging.getLogger(__name__)

_MAX_DURATION_NS = 9_000_000_000 * 1_000_000_000
"""Durations beyond about ±285 years do not fit int64 nanoseconds."""
_WARNING_EVENTS = frozenset({"sensor_left", "fault", "alarm", "input_rejected"})
MAX_TRUTH_GAP_S = 1.0
"""The longest interval between two truth records that an estimate's truth is interpolated across."""
MAX_PENDING = 100_000
"""Estimates kept waiting for the truth at their time (the oldest go first)."""
SENSOR_UNITS = {"position": "m", "velocity": "m/s", "acceleration": "m/s²"}
_SIGMA2_UNITS = {"position": "m²·s", "velocity": "m²/s", "acceleration": "m²/s³"}
_B2_UNITS = {"position": "m²", "velocity": "m²/s²", "acceleration": "m²/s⁴"}

Array = npt.NDArray[np.float64]


def band(centre: npt.ArrayLike, variance: npt.ArrayLike) -> Array:
    """``[centre - 2 sigma, centre, centre + 2 sigma]`` along a new last axis, sigma = sqrt(variance).

    A variance below zero (round-off) counts as zero, so the band never holds NaN.
    """
    centre = np.asarray(centre, dtype=np.float64)
    two_sigma = 2.0 * np.sqrt(np.maximum(np.asarray(variance, dtype=np.float64), 0.0))
    return np.stack([centre - two_sigma, centre, centre + two_sigma], axis=-1)


def log10_positive(x: npt.ArrayLike) -> Array:
    """log10 of ``x`` where it is positive, NaN (a gap in the plot) elsewhere."""
    x = np.asarray(x, dtype=np.float64)
    out = np.full(x.shape, np.nan)
    np.log10(x, out=out, where=x > 0)
    return out


def log10_band(value: npt.ArrayLike, se: npt.ArrayLike) -> Array:
    """``log10([value - 2 SE, value, value + 2 SE])``; NaN (not drawn) where an end is not positive."""
    value = np.asarray(value, dtype=np.float64)
    two_se = 2.0 * np.abs(np.asarray(se, dtype=np.float64))
    return log10_positive(np.stack([value - two_se, value, value + two_se], axis=-1))


def param_unit(name: str, kind: str | None) -> str | None:
    """The unit of a sensor's ``sigma2`` or ``B2`` (that of its measured quantity), else None."""
    table = {"sigma2": _SIGMA2_UNITS, "B2": _B2_UNITS}.get(name)
    return None if table is None or kind is None else table.get(kind)


class _TruthTrack:
    """A vehicle's truth as logged, kept to draw the estimates' errors against it (trimmed as they are)."""

    def __init__(self) -> None:
        self.t_ns: list[int] = []
        self.values: dict[str, list[tuple[float, ...]]] = {q: [] for q in ent.QUANTITIES}
        self.lo: list[float] = []
        self.hi: list[float] = []
        """The smallest and largest position of each axis ever logged (not trimmed)."""

    def add(self, t_ns: int, truth: Truth) -> None:
        if len(self.lo) != len(truth.position):
            self.lo, self.hi = list(truth.position), list(truth.position)
        self.lo = [min(a, b) for a, b in zip(self.lo, truth.position, strict=True)]
        self.hi = [max(a, b) for a, b in zip(self.hi, truth.position, strict=True)]
        self.t_ns.append(t_ns)
        self.values["position"].append(truth.position)
        self.values["velocity"].append(truth.velocity)

    def arrays(self, n_axes: int) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        keep = [i for i, p in enumerate(self.values["position"]) if len(p) == n_axes]
        t = np.array([self.t_ns[i] for i in keep], dtype=np.int64)
        order = np.argsort(t, kind="stable")
        return t[order], {q: np.array([v[i] for i in keep], dtype=np.float64).reshape(-1, n_axes)[order]
                          for q, v in self.values.items()}

    def trim(self, before_ns: int) -> None:
        """Forget the records before ``before_ns`` but the last one (an estimate there still needs it)."""
        older = [i for i, t in enumerate(self.t_ns) if t < before_ns]
        if len(older) > 1 and older[-1] == len(older) - 1:  # the records are in time order up to there
            cut = len(older) - 1
            del self.t_ns[:cut]
            for values in self.values.values():
                del values[:cut]


@dataclass
class _Batch:
    """Messages of one kind waiting to be sent, with their time stamps."""

    t_ns: list[int] = field(default_factory=list)
    items: list[Any] = field(default_factory=list)


@dataclass
class _VehicleView:
    """What the logger knows of a vehicle's layout and structure."""

    axes: tuple[str, ...]
    sensors: dict[str, int] = field(default_factory=dict)
    """Sensor -> colour index, in order of appearance."""
    params: list[str] = field(default_factory=list)
    mode: str | None = None
    states: dict[str, str] = field(default_factory=dict)
    """Sensor -> its structure state as last logged."""
    gone: dict[str, str] = field(default_factory=dict)
    """Sensor -> ``gone`` or ``isolated`` after a departure or a fault, until it is used again."""


class RerunLogger:
    """Logs samples, estimates, truth, parameters and events of any number of vehicles.

    ``axes`` optionally names the axes of each vehicle (``{"v1": ["along", "cross"]}``); without
    a name for a vehicle its axes are ``axis0``, ``axis1``, ... ``run_ends`` gives, per vehicle, the
    time a simulated run ends (its last sample): the sensors leaving then are the run ending. Attach
    sinks with :meth:`save` and/or :meth:`connect_grpc` before logging. The dashboard blueprint is
    sent whenever a new vehicle, a new parameter kind of one, or its first truth appears.
    """

    def __init__(
        self,
        recording_id: str,
        app_id: str = APP_ID,
        *,
        axes: Mapping[str, Sequence[str]] | None = None,
        batch_rows: int = 4096,
        max_delay_s: float = 0.25,
        time_origin: float | None = None,
        run_ends: Mapping[str, float] | None = None,
    ) -> None:
        self.recording = rr.RecordingStream(app_id, recording_id=recording_id)
        self.skipped = 0  # messages not logged: their time does not fit a nanosecond duration
        self._origin_ns = None if time_origin is None else seconds_to_ns(time_origin)
        self._sinks: list[rr.FileSink | rr.GrpcSink] = []
        self._axis_hint = dict(axes or {})
        self._vehicles: dict[str, _VehicleView] = {}
        self._styled: set[str] = set()
        self._batches: dict[tuple[Any, ...], _Batch] = {}
        self._buffered = 0
        self._batch_rows = batch_rows
        self._max_delay_s = max_delay_s
        self._last_send = time.monotonic()
        self._run_ends = dict(run_ends or {})
        self._truth: dict[str, _TruthTrack] = {}
        self._pending: dict[str, tuple[list[int], list[Estimate]]] = {}
        self._kinds: dict[tuple[str, str], str] = {}
        self._sent_ranges: dict[str, dict[str, tuple[float, float]]] = {}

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
        self._kinds[(vehicle, sensor)] = sample.kind
        self._add(("sample", vehicle, sensor, sample.kind, len(sample.value)), sample.t, sample.value)

    def log_estimate(self, estimate: Estimate) -> None:
        """Position and velocity with their 2-sigma bands, the predicted error variances, the sample's
        normalised innovation (when the estimate carries it), mode and structure changes.

        Estimates of mode ``initializing`` are not drawn: their coordinate is not determined yet and
        its placeholder variance would flatten every plot; their mode is."""
        vehicle = estimate.vehicle
        t_ns = self._duration_ns(estimate.t)
        if t_ns is None:
            return
        view = self._view(vehicle, len(estimate.position))
        self._states(view, vehicle, estimate, t_ns)
        if estimate.mode == Mode.INITIALIZING:
            return
        self._append(("estimate", vehicle, len(estimate.position)), t_ns, estimate)
        extras = estimate.extras
        if extras and "innovation" in extras and isinstance(extras.get("innovation_sensor"), str):
            sensor = extras["innovation_sensor"]
            self._sensor_index(view, sensor)
            used = bool(extras.get("innovation_used", True))
            self._append(("innovation", vehicle, sensor, used, len(estimate.position)), t_ns, extras["innovation"])

    def log_truth(self, vehicle: str, truth: Truth) -> None:
        """Simulated ground truth of position and velocity; from the first one on, the vehicle's
        estimates are drawn against it too (their errors, with the ±2σ band around zero)."""
        t_ns = self._duration_ns(truth.t)
        if t_ns is None:
            return
        track = self._truth.get(vehicle)
        if track is None:
            track = self._truth[vehicle] = _TruthTrack()
            if vehicle in self._vehicles:
                self._send_blueprint()
        track.add(t_ns, truth)
        self._append(("truth", vehicle, len(truth.position)), t_ns, truth)

    def log_params(self, report: ParamReport) -> None:
        """Every reported spectral parameter as log10 of value -+ 2 SE (three series, like a band)."""
        self._add(("params", report.vehicle), report.t, report)

    def log_event(self, event: Event) -> None:
        """An event as a text-log line (warning level for losses, faults, alarms and rejections)."""
        view = self._vehicles.get(event.vehicle)
        if view is not None and event.sensor is not None:
            if event.type == EventType.SENSOR_LEFT:
                view.gone[event.sensor] = "gone"
            elif event.type == EventType.FAULT:
                view.gone[event.sensor] = "isolated"
            elif event.type in (EventType.SENSOR_JOINED, EventType.RECOVERED):
                view.gone.pop(event.sensor, None)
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
        """Flush and detach from the sinks (the ``.rrd`` file is complete afterwards); estimates still
        waiting for a truth at their time are not drawn against it."""
        self.flush()
        self._pending.clear()
        truth_grew = any(len(t.lo) and {a: r for a, r in self._sent_ranges.get(v, {}).items()} !=
                         dict(zip(self._vehicles[v].axes, zip(t.lo, t.hi, strict=False), strict=False))
                         for v, t in self._truth.items() if v in self._vehicles)
        if truth_grew:  # the position plots' ranges follow the whole truth
            self._send_blueprint()
            self.recording.flush()
        self.recording.disconnect()

    def maybe_send(self) -> None:
        """Send the buffers if ``max_delay_s`` has passed since the last send (call when idle)."""
        if self._buffered and time.monotonic() - self._last_send >= self._max_delay_s:
            self._send()

    # time and buffering --------------------------------------------------------------------------

    def _duration_ns(self, t: float) -> int | None:
        if not math.isfinite(t) or abs(t) > 1e18:
            self.skipped += 1
            return None
        t_ns = seconds_to_ns(t)
        if self._origin_ns is None:
            self._origin_ns = t_ns
        duration = t_ns - self._origin_ns
        if abs(duration) > _MAX_DURATION_NS:
            self.skipped += 1
            return None
        return duration

    def _add(self, key: tuple[Any, ...], t: float, item: object) -> None:
        t_ns = self._duration_ns(t)
        if t_ns is not None:
            self._append(key, t_ns, item)

    def _append(self, key: tuple[Any, ...], t_ns: int, item: object) -> None:
        batch = self._batches.get(key)
        if batch is None:
            batch = self._batches[key] = _Batch()
        batch.t_ns.append(t_ns)
        batch.items.append(item)
        self._buffered += 1
        if self._buffered >= self._batch_rows:
            self._send()
        else:
            self.maybe_send()

    def _send(self) -> None:
        senders = {
            "sample": self._send_samples,
            "estimate": self._send_estimates,
            "innovation": self._send_innovations,
            "truth": self._send_truth,
            "params": self._send_params,
            "events": self._send_events,
            "state": self._send_states,
        }
        for key, batch in self._batches.items():
            senders[key[0]](key[1:], np.array(batch.t_ns, dtype=np.int64), batch.items)
        self._batches.clear()
        self._buffered = 0
        self._last_send = time.monotonic()

    # senders ---------------------------------------------------------------------------------------

    def _send_samples(self, key: tuple[Any, ...], t_ns: np.ndarray, items: list[Any]) -> None:
        vehicle, sensor, kind, n_axes = key
        view = self._view(vehicle, n_axes)
        values = np.array(items, dtype=np.float64)
        colour = styles.colour(styles.SENSORS, self._sensor_index(view, sensor))
        for k, axis in enumerate(self._axes_of(vehicle, n_axes)):
            path = ent.measurement_path(vehicle, axis, kind, sensor)
            self._style(path, rr.SeriesPoints, colors=[colour], names=[sensor], markers=["cross"], marker_sizes=[2.0])
            self._send_scalars(path, t_ns, values[:, k])

    def _send_estimates(self, key: tuple[Any, ...], t_ns: np.ndarray, items: list[Any]) -> None:
        vehicle, n_axes = key
        axes = self._axes_of(vehicle, n_axes)
        variances = {}
        for quantity in ent.QUANTITIES:
            centres = np.array([getattr(e, quantity) for e in items], dtype=np.float64)
            variance = variances[quantity] = np.array([getattr(e, f"var_{quantity}") for e in items], dtype=np.float64)
            bands = band(centres, variance)
            for k, axis in enumerate(axes):
                path = ent.estimate_path(vehicle, axis, quantity)
                self._style(path, rr.SeriesLines, colors=[styles.BAND, styles.ESTIMATE, styles.BAND],
                            widths=[styles.BAND_WIDTH, styles.ESTIMATE_WIDTH, styles.BAND_WIDTH],
                            names=list(ent.BAND_NAMES))
                self._send_scalars(path, t_ns, bands[:, k, :])
                var_path = ent.variance_path(vehicle, axis, quantity)
                unit = "m²" if quantity == "position" else "m²/s²"
                self._style(var_path, rr.SeriesLines, colors=[styles.colour(styles.VARIANCE[quantity], k)],
                            widths=[1.5], names=[f"{axis} {quantity} [log10 {unit}]"])
                self._send_scalars(var_path, t_ns, log10_positive(variance[:, k]))
        self._send_errors(vehicle, axes, t_ns, items)
        path = ent.fleet_sigma_path(vehicle)
        index = sorted(self._vehicles).index(vehicle)
        self._style(path, rr.SeriesLines, colors=[styles.colour(styles.VEHICLES, index)], widths=[1.5],
                    names=[vehicle])
        self._send_scalars(path, t_ns, 0.5 * log10_positive(variances["position"].max(axis=1)))

    def _send_errors(self, vehicle: str, axes: Sequence[str], t_ns: np.ndarray, items: list[Estimate]) -> None:
        """Each estimate's error against the truth at its time, with its ±2σ band around zero."""
        track = self._truth.get(vehicle)
        if track is None:
            return
        waiting_t, waiting = self._pending.pop(vehicle, ([], []))
        t_all = np.concatenate([np.array(waiting_t, dtype=np.int64), t_ns])
        items = waiting + items
        tt, truth = track.arrays(len(axes))
        if tt.size < 2:
            ahead = np.ones(t_all.size, dtype=bool)
        else:
            ahead = t_all > tt[-1]
            i = np.clip(np.searchsorted(tt, t_all), 1, tt.size - 1)
            gap_ok = (tt[i] - tt[i - 1]) <= seconds_to_ns(MAX_TRUTH_GAP_S)
            exact = (tt[i] == t_all) | (tt[i - 1] == t_all)
            now = ~ahead & (t_all >= tt[0]) & (gap_ok | exact)
            if now.any():
                t_now = t_all[now]
                chosen = [e for e, take in zip(items, now, strict=True) if take]
                for quantity in ent.QUANTITIES:
                    centres = np.array([getattr(e, quantity) for e in chosen], dtype=np.float64)
                    variance = np.array([getattr(e, f"var_{quantity}") for e in chosen], dtype=np.float64)
                    at = np.column_stack([np.interp(t_now, tt, truth[quantity][:, a]) for a in range(len(axes))])
                    bands = band(centres - at, variance)
                    for k, axis in enumerate(axes):
                        path = ent.error_path(vehicle, axis, quantity)
                        self._style(path, rr.SeriesLines, colors=[styles.BAND, styles.ESTIMATE, styles.BAND],
                                    widths=[styles.BAND_WIDTH, styles.ESTIMATE_WIDTH, styles.BAND_WIDTH],
                                    names=list(ent.ERROR_NAMES))
                        self._send_scalars(path, t_now, bands[:, k, :])
        if ahead.any():
            keep = np.flatnonzero(ahead)[-MAX_PENDING:]
            self._pending[vehicle] = ([int(t_all[j]) for j in keep], [items[j] for j in keep])
            track.trim(int(t_all[keep[0]]))
        elif t_all.size:
            track.trim(int(t_all.max()))

    def _send_innovations(self, key: tuple[Any, ...], t_ns: np.ndarray, items: list[Any]) -> None:
        vehicle, sensor, used, n_axes = key
        view = self._view(vehicle, n_axes)
        values = np.array([[np.nan if x is None else x for x in item] for item in items], dtype=np.float64)
        colour = styles.colour(styles.SENSORS, self._sensor_index(view, sensor))
        ends = t_ns[[0, -1]]
        for k, axis in enumerate(self._axes_of(vehicle, n_axes)):
            name = sensor if used else f"{sensor}_left_out"
            path = ent.innovation_path(vehicle, axis, name)
            self._style(path, rr.SeriesPoints, colors=[colour], names=[name if used else f"{sensor} (left out)"],
                        markers=["circle" if used else "cross"], marker_sizes=[1.5 if used else 3.0])
            self._send_scalars(path, t_ns, values[:, k])
            guide = ent.innovation_path(vehicle, axis, "bounds")
            self._style(guide, rr.SeriesLines, colors=[styles.GUIDE, styles.GUIDE], widths=[1.0, 1.0],
                        names=["−2σ guide", "+2σ guide"])
            self._send_scalars(guide, ends, np.array([[-2.0, 2.0], [-2.0, 2.0]]))

    def _send_truth(self, key: tuple[Any, ...], t_ns: np.ndarray, items: list[Any]) -> None:
        vehicle, n_axes = key
        axes = self._axes_of(vehicle, n_axes)
        for quantity in ent.QUANTITIES:
            values = np.array([getattr(truth, quantity) for truth in items], dtype=np.float64)
            for k, axis in enumerate(axes):
                path = ent.truth_path(vehicle, axis, quantity)
                self._style(path, rr.SeriesLines, colors=[styles.TRUTH], names=["truth"], widths=[styles.TRUTH_WIDTH])
                self._send_scalars(path, t_ns, values[:, k])

    def _send_params(self, key: tuple[Any, ...], t_ns: np.ndarray, items: list[Any]) -> None:
        (vehicle,) = key
        view = self._vehicles.get(vehicle)
        axes = view.axes if view is not None else ()
        series: dict[tuple[str, str, str | None], tuple[list[int], list[tuple[float, float]]]] = {}
        for row, report in enumerate(items):
            for owner, params in {"motion": report.motion, **report.sensors}.items():
                for name, param in params.items():
                    for axis, value, se in _per_axis(param.value, param.se, axes):
                        rows, values = series.setdefault((name, owner, axis), ([], []))
                        rows.append(row)
                        values.append((value, se))
        for (name, owner, axis), (rows, values) in series.items():
            path = ent.params_path(vehicle, name, owner, axis)
            value, se = np.array(values, dtype=np.float64).T
            bands = log10_band(value, se)
            if path not in self._styled and not np.isfinite(bands[:, 1]).any():
                continue  # never positive (a B2 of 0): no line to draw, so no legend entry either
            if view is not None and name not in view.params:  # the first line of its kind: a plot for it
                view.params = sorted([*view.params, name], key=_kind_order)
                self._send_blueprint()
            label = owner if axis is None else f"{owner} {axis}"
            unit = param_unit(name, self._kinds.get((vehicle, owner)))
            named = f"{label} [{unit}]" if unit else label
            index = 0 if owner == "motion" or view is None else 1 + self._sensor_index(view, owner)
            line = styles.ESTIMATE if index == 0 else styles.colour(styles.SENSORS, index - 1)
            light = styles.light(line)
            self._style(path, rr.SeriesLines, colors=[line, light], widths=[2.0, 1.0],
                        names=[named, f"{label} +2 SE"])
            self._send_scalars(path, t_ns[rows], bands[:, 1:])
            lower = f"{path}/{ent.LOWER_BAND}"
            if lower in self._styled or np.isfinite(bands[:, 0]).any():  # value - 2 SE > 0 somewhere
                self._style(lower, rr.SeriesLines, colors=[light], widths=[1.0], names=[f"{label} −2 SE"])
                self._send_scalars(lower, t_ns[rows], bands[:, 0])

    def _send_events(self, key: tuple[Any, ...], t_ns: np.ndarray, items: list[Any]) -> None:
        (vehicle,) = key
        texts, levels = [], []
        end = self._run_ends.get(vehicle)
        for event, t in zip(items, t_ns, strict=True):
            head = f"{t / 1e9:.1f} s  {event.type} {event.sensor}" if event.sensor else f"{t / 1e9:.1f} s  {event.type}"
            code = f" [{event.code}]" if event.code else ""
            if event.type == EventType.SENSOR_LEFT and end is not None and event.t >= end:
                texts.append(f"{head}{code}: the simulation ended (its publisher closed), not a loss")
                levels.append(str(rr.TextLogLevel.INFO))
                continue
            texts.append(f"{head}{code}: {event.detail}" if event.detail else head + code)
            levels.append(str(rr.TextLogLevel.WARN if event.type in _WARNING_EVENTS else rr.TextLogLevel.INFO))
        columns = rr.TextLog.columns(text=texts, level=levels)
        self.recording.send_columns(ent.events_path(vehicle), indexes=_indexes(t_ns), columns=columns)

    def _send_states(self, key: tuple[Any, ...], t_ns: np.ndarray, items: list[Any]) -> None:
        (path,) = key
        self.recording.send_columns(path, indexes=_indexes(t_ns), columns=rr.StateChange.columns(state=items))

    def _send_scalars(self, path: str, t_ns: np.ndarray, values: np.ndarray) -> None:
        self.recording.send_columns(path, indexes=_indexes(t_ns), columns=rr.Scalars.columns(scalars=values))

    # structure and layout --------------------------------------------------------------------------

    def _states(self, view: _VehicleView, vehicle: str, estimate: Estimate, t_ns: int) -> None:
        """Queue the mode and structure states that changed with this estimate."""
        if estimate.mode != view.mode:
            view.mode = estimate.mode
            for path in (ent.mode_path(vehicle), ent.fleet_mode_path(vehicle)):
                self._style_states(path, [str(m) for m in styles.MODE_COLOURS], list(styles.MODE_COLOURS.values()))
                self._append(("state", path), t_ns, str(estimate.mode))
        in_use = set(estimate.sensors)
        for sensor in estimate.sensors:
            self._sensor_index(view, sensor)
        for sensor in view.sensors:
            state = "in use" if sensor in in_use else view.gone.get(sensor, "not used")
            if sensor in in_use:
                view.gone.pop(sensor, None)
            if view.states.get(sensor) != state:
                view.states[sensor] = state
                path = ent.structure_path(vehicle, sensor)
                self._style_states(path, list(styles.STRUCTURE_STATES), list(styles.STRUCTURE_COLOURS))
                self._append(("state", path), t_ns, state)

    def _view(self, vehicle: str, n_axes: int) -> _VehicleView:
        view = self._vehicles.get(vehicle)
        if view is None or len(view.axes) != n_axes:
            axes = ent.axis_names(n_axes, self._axis_hint.get(vehicle))
            view = self._vehicles[vehicle] = _VehicleView(axes)
            self._send_blueprint()
        return view

    def _axes_of(self, vehicle: str, n_axes: int) -> tuple[str, ...]:
        return self._view(vehicle, n_axes).axes

    def _sensor_index(self, view: _VehicleView, sensor: str) -> int:
        index = view.sensors.get(sensor)
        if index is None:
            index = view.sensors[sensor] = len(view.sensors)
        return index

    def _send_blueprint(self) -> None:
        vehicles = sorted(self._vehicles)
        span = None
        if self._run_ends and self._origin_ns is not None:
            span = (seconds_to_ns(max(self._run_ends.values())) - self._origin_ns) / 1e9
        ranges = {v: {axis: (lo, hi) for axis, lo, hi in zip(self._vehicles[v].axes, track.lo, track.hi,
                                                               strict=False) if math.isfinite(lo + hi)}
                  for v, track in self._truth.items() if v in self._vehicles and
                  len(track.lo) == len(self._vehicles[v].axes)}
        self._sent_ranges = ranges
        blueprint = build_blueprint(vehicles, {v: self._vehicles[v].axes for v in vehicles},
                                    {v: self._vehicles[v].params for v in vehicles}, errors=set(self._truth),
                                    span_s=span, truth_ranges=ranges)
        self.recording.send_blueprint(blueprint, make_active=True, make_default=True)

    def _style(self, path: str, archetype: type[rr.SeriesLines] | type[rr.SeriesPoints], **style: Any) -> None:
        """Log the series style of ``path`` once, when the entity first appears (built only then)."""
        if path not in self._styled:
            self._styled.add(path)
            self.recording.log(path, archetype(**style), static=True)

    def _style_states(self, path: str, values: list[str], colours: list[int]) -> None:
        if path not in self._styled:
            self._styled.add(path)
            colors = np.array(colours, dtype=np.uint32)
            self.recording.log(path, rr.StateConfiguration(values=values, labels=values, colors=colors), static=True)


def _kind_order(name: str) -> tuple[int, str]:
    """Parameter kinds in the order of :data:`DEFAULT_PARAMS`, any other after them by name."""
    return (DEFAULT_PARAMS.index(name), "") if name in DEFAULT_PARAMS else (len(DEFAULT_PARAMS), name)


def _per_axis(value: float | tuple[float, ...], se: float | tuple[float, ...],
              axes: Sequence[str]) -> list[tuple[str | None, float, float]]:
    """A parameter's (axis, value, se) triples: one with axis None when every axis has the same value."""
    if not isinstance(value, tuple) and not isinstance(se, tuple):
        return [(None, float(value), float(se))]
    values = value if isinstance(value, tuple) else (value,) * len(se)  # type: ignore[arg-type]
    ses = se if isinstance(se, tuple) else (se,) * len(values)
    if len(set(values)) == 1 and len(set(ses)) == 1:
        return [(None, float(values[0]), float(ses[0]))]
    names = ent.axis_names(len(values), axes or None)
    return [(names[k], float(v), float(s)) for k, (v, s) in enumerate(zip(values, ses, strict=False))]


def _indexes(t_ns: np.ndarray) -> list[rr.TimeColumn]:
    return [rr.TimeColumn(ent.TIMELINE, duration=t_ns.astype("timedelta64[ns]"))]
