"""``adaptnav evaluate IN.mcap OUT.mcap --allan``: each sensor's Allan deviation against its learned noise model.

For every vehicle, sensor and axis of IN's ``<prefix>/<vehicle>/sensor/<sensor>`` channels, the overlapping
Allan deviation (:func:`adaptnav.evaluation.allan.empirical_adev`, octaves tau = dt 2^k) of

* ``raw``: the sensor's samples themselves: its noise only where the device rests (otherwise the motion
  adds to it and the ratio says how much);
* ``resid``: the samples minus the published estimate at their time (OUT's ``estimate`` channel, one
  estimate at each sample's time; the last at that time, those still initializing left out): the position
  estimate for a position sensor, the velocity estimate for a velocity sensor, from the first sample whose
  estimate's variance is below that of one sample's error (before, the estimate is its prior's).
  Accelerometers observe no state directly and have no residual here. Where a sensor's delay is learned,
  its estimate is published at the stamp, predicted over the delay, so the residual also holds the motion
  over the delay.

beside the Allan deviation implied by the sensor's noise model (white, slow OU part and, for a
gyro-inertial accelerometer, the drift whose integral is a random walk:
:class:`adaptnav.evaluation.allan_model.NoiseModel`, exact for point samples of a position or velocity
meter and for an accelerometer's interval means), with their ratio and its interval per octave
(:func:`adaptnav.evaluation.allan.ratio_table`). sigma2, B2 and gamma come from the last ParamReport of OUT
(``params`` channel, with their SEs); the gyro drift, which no ParamReport carries, from ``--config``
(the configuration the replay ran with), if given. The residual is the innovation after the update: at
tau well below the filter's time constant it carries the sensor's noise (less the gain's share); beyond
it the estimate follows the sensor's slow errors and the residual's deviation falls below the model.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from adaptnav.evaluation.allan import (
    ONE_SIGMA,
    AllanCurve,
    AllanEntry,
    RatioRow,
    empirical_adev,
    median_interval,
    ratio_table,
)
from adaptnav.evaluation.allan_model import NoiseModel
from adaptnav.io.rerun.entities import axis_names
from adaptnav.models.params import SensorParams
from adaptnav.types import ParamReport, SensorSample
from adaptnav.wire.parse import Rejection, parse_sample
from adaptnav.wire.schema import decode_params

if TYPE_CHECKING:
    from adaptnav.apps.evaluate import VehicleRecord
    from adaptnav.config import EngineConfig

OBSERVED = {"position": "position", "velocity": "velocity"}
"""The estimated quantity a sensor kind observes directly (its residual is the sample minus it)."""
MIN_SAMPLES = 16
UNEVEN = 0.1
"""A series is noted as unevenly sampled when more than this share of its intervals is not within 10 % of
its period (the ADEV reads the samples as evenly spaced)."""


@dataclass
class SensorSeries:
    """The samples of one sensor (time x axis)."""

    kind: str
    t: list[float] = field(default_factory=list)
    values: list[tuple[float, ...]] = field(default_factory=list)


@dataclass
class AllanInputs:
    """The sensors' samples per prefix/vehicle and sensor, and the last ParamReport per prefix/vehicle."""

    sensors: dict[str, dict[str, SensorSeries]] = field(default_factory=dict)
    params: dict[str, ParamReport] = field(default_factory=dict)
    skipped: int = 0
    warnings: list[str] = field(default_factory=list)


def read_inputs(input_path: str, output_path: str) -> AllanInputs:
    """IN's sensor samples and OUT's last ParamReport of each vehicle."""
    from adaptnav.apps.evaluate import topic_messages

    inputs = AllanInputs()
    for key, _, sensor, data in topic_messages(input_path, ("sensor",), inputs.warnings):
        s = parse_sample(data)
        if isinstance(s, Rejection) or sensor is None or not all(map(math.isfinite, s.value)):
            inputs.skipped += 1
            continue
        assert isinstance(s, SensorSample)
        series = inputs.sensors.setdefault(key, {}).setdefault(sensor, SensorSeries(s.kind))
        if s.kind != series.kind or (series.values and len(s.value) != len(series.values[0])):
            inputs.skipped += 1
            continue
        series.t.append(s.t)
        series.values.append(s.value)
    for key, _, _, data in topic_messages(output_path, ("params",), inputs.warnings):
        try:
            report = decode_params(data, key.rsplit("/", 1)[1])
        except ValueError:
            inputs.skipped += 1
            continue
        if key not in inputs.params or report.t >= inputs.params[key].t:
            inputs.params[key] = report
    return inputs


def _axis_value(value: float | tuple[float, ...], axis: int) -> float:
    """The value on ``axis`` (nan where a per-axis list is too short or the value is not finite)."""
    if isinstance(value, tuple):
        value = value[axis] if axis < len(value) else math.nan
    return float(value) if math.isfinite(value) else math.nan


def noise_model(report: ParamReport | None, sensor: str, axis: int, kind: str,
                configured: SensorParams | None = None) -> NoiseModel | None:
    """The sensor's noise model on ``axis``: sigma2, B2 and gamma with their SEs from a ParamReport (None: the
    report does not name it), the gyro drift from ``configured``; interval means for an accelerometer."""
    if report is None or sensor not in report.sensors or "sigma2" not in report.sensors[sensor]:
        return None
    p = report.sensors[sensor]

    def get(name: str) -> tuple[float, float]:
        if name not in p:
            return 0.0, 0.0
        return _axis_value(p[name].value, axis), _axis_value(p[name].se, axis)

    (s2, s2_se), (b2, b2_se), (g, g_se) = get("sigma2"), get("B2"), get("gamma")
    if not (s2 > 0.0 and b2 >= 0.0 and g >= 0.0):
        return None
    gyro = configured.gyro if configured is not None and kind == "acceleration" else None
    return NoiseModel(s2, b2, g, gyro.B1_2 if gyro else 0.0, gyro.B2 if gyro else 0.0, gyro.gamma if gyro else 0.0,
                      kind == "acceleration", *(se if se > 0.0 else 0.0 for se in (s2_se, b2_se, g_se)))


Pair = tuple[tuple[float, ...], tuple[float, ...]]
"""An estimate of one quantity per axis and its variance per axis."""


def _estimates_at(record: VehicleRecord | None, quantity: str) -> dict[int, Pair]:
    """The published estimate of ``quantity`` and its variance at each time (integer ns; the last at that
    time), those still initializing left out."""
    if record is None:
        return {}
    out: dict[int, Pair] = {}
    for t, est, var, init in zip(record.t, record.estimate[quantity], record.variance[quantity],
                                 record.initializing, strict=True):
        if not init:
            out[round(t * 1e9)] = (est, var)
    return out


def _residual(t: np.ndarray, z: np.ndarray, est: np.ndarray, var: np.ndarray, model: NoiseModel | None,
              dt: float) -> tuple[AllanCurve | None, str]:
    """The residuals' curve from the first sample whose estimate knows more than one sample does (its
    published variance below that of one sample's error, sigma2 / dt + B2 (2.61)-(2.62): before, the
    estimate is still the prior's), and a note saying where it starts."""
    start, note = 0, ""
    if model is not None:
        settled = np.flatnonzero(var <= model.sigma2 / dt + model.B2)
        if settled.size == 0:
            return None, "no residual: the estimate's variance never fell below that of one sample's error"
        start = int(settled[0])
        if start > 0:
            note = (f"residuals from t = {t[start]:.6g} s, where the estimate's variance first falls below that "
                    "of one sample's error")
    resid = _curve(t[start:], z[start:] - est[start:])
    if resid is None:
        return None, f"no residual: {np.isfinite(est[start:]).sum()} samples have an estimate at their time"
    return resid, note


def _curve(t: np.ndarray, y: np.ndarray) -> AllanCurve | None:
    finite = np.isfinite(y)
    if finite.sum() < MIN_SAMPLES:
        return None
    return empirical_adev(y[finite], median_interval(t[finite]))


def _uneven(t: np.ndarray, dt: float) -> str:
    """A note when the sample times are not evenly spaced at ``dt`` (gaps, jitter), else ''."""
    off = np.abs(np.diff(t) / dt - 1.0) > 0.1
    if off.mean() <= UNEVEN:
        return ""
    return f"{off.mean():.0%} of the intervals are not within 10 % of dt: read as evenly spaced"


def _entries(key: str, sensor: str, series: SensorSeries, inputs: AllanInputs, record: VehicleRecord | None,
             names: list[str] | None, config: EngineConfig | None) -> list[AllanEntry]:
    """The entries of one sensor's axes."""
    vehicle = key.rsplit("/", 1)[1]
    t = np.asarray(series.t, dtype=float)
    order = np.argsort(t, kind="stable")
    t, values = t[order], np.asarray(series.values, dtype=float)[order]
    dt = median_interval(t) if np.unique(t).size > 1 else math.nan
    quantity = OBSERVED.get(series.kind)
    at = _estimates_at(record, quantity) if quantity else {}
    paired = [at.get(round(ti * 1e9)) for ti in t]
    configured = config.sensor_for(vehicle, sensor, series.kind) if config is not None else None
    entries = []
    for a, axis in enumerate(axis_names(values.shape[1], names)):
        notes = [_uneven(t, dt)] if math.isfinite(dt) else []
        model = noise_model(inputs.params.get(key), sensor, a, series.kind, configured)
        raw = _curve(t, values[:, a]) if math.isfinite(dt) else None
        resid = None
        if quantity is None:
            notes.append(f"no residual: {series.kind} sensors observe no estimated state directly")
        elif math.isfinite(dt):
            est, var = (np.array([p[j][a] if p is not None and len(p[j]) > a else math.nan for p in paired])
                        for j in (0, 1))
            resid, note = _residual(t, values[:, a], est, var, model, dt)
            notes.append(note)
        if model is None:
            notes.append("no noise model for it in OUT's params")
        entries.append(AllanEntry(
            vehicle, sensor, series.kind, axis, dt, t.size, raw, resid, model,
            ratio_table(raw, model) if raw is not None and model is not None else [],
            ratio_table(resid, model) if resid is not None and model is not None else [],
            "; ".join(n for n in notes if n)))
    return entries


def allan_entries(inputs: AllanInputs, estimates: Mapping[str, VehicleRecord],
                  axes: Mapping[str, list[str]] | None = None, config: EngineConfig | None = None) -> list[AllanEntry]:
    """Every vehicle's sensor axes with their raw and residual curves, model and ratio tables (the gyro drift
    of the models from ``config``)."""
    entries = []
    for key in sorted(inputs.sensors):
        names = (axes or {}).get(key.rsplit("/", 1)[1])
        for sensor in sorted(inputs.sensors[key]):
            entries += _entries(key, sensor, inputs.sensors[key][sensor], inputs, estimates.get(key), names, config)
    return entries


# ---------------------------------------------------------------- printing

METHOD = (
    "Allan deviation: overlapping ADEV (IEEE Std 952/1293; allantools oadev, the samples read as evenly\n"
    "spaced at dt = their median interval) at octaves tau = dt 2^k, against the noise model: white sigma2,\n"
    "slow OU part (B2, gamma) of the last ParamReport, and the gyro drift of --config (its integral a random\n"
    "walk), exact for point samples and for an accelerometer's interval means. ratio = empirical / model with\n"
    "its {ci:.0%} interval (Greenhall edf of the noise type identified per tau, chi-square; widened by the\n"
    "parameters' SEs). raw: the samples (the noise alone only where the device rests); resid: the samples\n"
    "minus the estimate at their time (position or velocity meters), the sensor's noise at tau below the\n"
    "filter's time constant, below the model beyond it (the estimate follows the slow errors)."
)
_RATIO_HEAD = f"{'ADEV':>10s} {'ratio':>6s} {'[interval]':>16s}"


def _fmt(x: float, width: int = 10) -> str:
    return f"{x:{width}.4g}" if math.isfinite(x) else f"{'-':>{width}s}"


def _ratio(r: RatioRow | None) -> str:
    if r is None or not math.isfinite(r.ratio):
        return f"{_fmt(r.empirical) if r is not None else '-':>10s} {'-':>6s} {'-':>16s}"
    return f"{_fmt(r.empirical)} {r.ratio:6.3f} [{r.ratio_lo:6.3f}, {r.ratio_hi:6.3f}]"


def format_entry(e: AllanEntry) -> str:
    """One sensor axis: a heading and one row per octave (model ADEV, raw and residual ADEV with ratios)."""
    lines = [f"{e.vehicle} {e.sensor} ({e.kind}) axis {e.axis}: {e.n} samples, dt {e.dt:.4g} s; model "
             + (e.model.describe() if e.model is not None else "none")]
    if e.note:
        lines.append(f"  note: {e.note}")
    curves = [c for c in (e.raw, e.residual) if c is not None]
    if not curves:
        lines.append("  too few samples for an Allan deviation")
        return "\n".join(lines)
    if e.model is None:
        lines.append(f"  {'tau s':>9s} {'raw ADEV':>10s} {'resid ADEV':>10s}")
        for i, m in enumerate(curves[0].m):
            r_adev = e.raw.adev[i] if e.raw is not None else math.nan
            s_adev = e.residual.adev[i] if e.residual is not None and i < e.residual.adev.size else math.nan
            lines.append(f"  {m * e.dt:9.4g} {_fmt(r_adev)} {_fmt(s_adev)}")
        return "\n".join(lines)
    raw = {r.m: r for r in e.raw_rows}
    resid = {r.m: r for r in e.residual_rows}
    lines.append(f"  {'':9s} {'model':>20s}   {'raw':^35s}   {'resid':^35s}".rstrip())
    lines.append(f"  {'tau s':>9s} {'ADEV':>10s} {'+-se':>9s} | {_RATIO_HEAD} | {_RATIO_HEAD}")
    for m in sorted(set(raw) | set(resid)):
        row = raw.get(m) or resid[m]
        lines.append(f"  {row.tau:9.4g} {_fmt(row.model)} {_fmt(row.model_se, 9)} | {_ratio(raw.get(m))} | "
                     f"{_ratio(resid.get(m))}")
    return "\n".join(lines)


def print_allan(entries: list[AllanEntry], inputs: AllanInputs, ci: float = ONE_SIGMA) -> None:
    """The method, then every sensor axis's table."""
    print(METHOD.format(ci=ci))
    if not entries:
        print("note: no sensor samples in the input recording: no Allan deviation")
    for e in entries:
        print(format_entry(e))
    if inputs.skipped:
        print(f"note: {inputs.skipped} malformed or inconsistent sensor or params messages skipped")
    for w in inputs.warnings:
        print(f"note: {w}")


def compute_allan(input_path: str, output_path: str, estimates: Mapping[str, VehicleRecord],
                  axes: Mapping[str, list[str]] | None = None,
                  config: EngineConfig | None = None) -> tuple[list[AllanEntry], AllanInputs]:
    """Read IN's samples and OUT's parameters, and compute every sensor axis's curves and tables."""
    inputs = read_inputs(input_path, output_path)
    return allan_entries(inputs, estimates, axes, config), inputs


def write_allan_png(entries: list[AllanEntry], path: str) -> str | None:
    """Write the Allan plot as a PNG (matplotlib, checked by the caller); the one-line reason when it cannot be
    written (None: written)."""
    from adaptnav.evaluation.allan_plot import save_png

    try:
        save_png(entries, path)
    except OSError as e:
        return e.strerror or str(e)
    return None
