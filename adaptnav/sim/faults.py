"""What a sensor reports: its clean samples, less the dropped ones, with the scenario's output faults.

Faults change only the reported values, never the truth. Dropouts remove samples first; an
accelerometer keeps integrating through a dropout, so its next reported sample is the mean over the
whole interval since its previous reported one (exactly what a real integrating output does). The
other faults then apply in the order listed.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from adaptnav.sim.scenario import (
    BiasStep,
    Dropout,
    NoiseBurst,
    RampFault,
    ScenarioSensor,
    Spikes,
    Stuck,
    per_axis,
)
from adaptnav.sim.timeline import NS, SensorSchedule


@dataclass(frozen=True, eq=False)
class SensorOutput:
    """The samples one sensor reports: times (ns), values (one column per axis), sequence numbers."""

    t_ns: np.ndarray
    value: np.ndarray
    seq: np.ndarray


def _merge_integrated(schedule: SensorSchedule, clean: np.ndarray, keep: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Accelerometer means over the actual intervals between reported samples; returns (values, starts)."""
    values, starts = [], []
    integral, window, opened = np.zeros(clean.shape[1]), -1, 0
    for k in range(schedule.t_ns.size):
        t = int(schedule.t_ns[k])
        if schedule.window[k] != window:
            window, opened = int(schedule.window[k]), int(schedule.start_ns[k])
            integral = np.zeros(clean.shape[1])
        integral += clean[k] * ((t - int(schedule.start_ns[k])) / NS)
        if keep[k]:
            values.append(integral / ((t - opened) / NS))
            starts.append(opened)
            integral = np.zeros(clean.shape[1])
            opened = t
    return np.array(values).reshape(-1, clean.shape[1]), np.array(starts, dtype=np.int64)


def report(
    sensor: ScenarioSensor,
    schedule: SensorSchedule,
    clean: np.ndarray,
    sigma2: Callable[[np.ndarray], np.ndarray],
    fault_rng: Callable[[int], np.random.Generator],
) -> SensorOutput:
    """The reported samples of ``sensor``, from its ``clean`` outputs at every scheduled sample.

    ``sigma2(t)`` gives the true white intensity at times t (s); ``fault_rng(i)`` the random
    generator of the i-th fault, so that faults never disturb the truth or each other's draws.
    """
    t = schedule.t_ns / NS
    keep = np.ones(t.size, dtype=bool)
    for f in sensor.faults:
        if isinstance(f, Dropout):
            keep &= ~((t >= f.t0) & (t <= f.t1))
    if sensor.kind == "acceleration":
        value, start_ns = _merge_integrated(schedule, clean, keep)
    else:
        value, start_ns = clean[keep].copy(), schedule.start_ns[keep]
    t_ns, t = schedule.t_ns[keep], t[keep]
    n_axes = clean.shape[1]
    for i, f in enumerate(sensor.faults):
        active = (t >= f.t0) & (t <= (np.inf if f.t1 is None else f.t1))
        if isinstance(f, BiasStep):
            value[active] += per_axis(f.value, n_axes)
        elif isinstance(f, RampFault):
            value[active] += np.outer(t[active] - f.t0, per_axis(f.rate, n_axes))
        elif isinstance(f, NoiseBurst):
            start = start_ns / NS
            overlap = np.clip(np.minimum(t, f.t1) - np.maximum(start, f.t0), 0.0, None)
            extra = (f.factor - 1.0) * sigma2(t) * overlap / (t - start) ** 2
            value += np.sqrt(extra)[:, None] * fault_rng(i).standard_normal(value.shape)
        elif isinstance(f, Spikes):
            rng = fault_rng(i)
            hit = (rng.random(value.shape) < f.p) & active[:, None]
            sign = rng.choice([-1.0, 1.0], size=value.shape)
            value += np.where(hit, sign * f.magnitude, 0.0)
        elif isinstance(f, Stuck) and active.any():
            value[active] = value[np.flatnonzero(active)[0]]
    return SensorOutput(t_ns=t_ns, value=value, seq=np.flatnonzero(keep))
