"""The ideal filter that knows a scenario's schedule: the yardstick of every benchmark with faults or
changing parameters.

:class:`~adaptnav.apps.bench.reference.ReferenceFilter` knows the true model and the true parameters of
a stationary run. :class:`ScheduledReference` is the same filter told everything the simulator knows
about the run besides the truth itself:

* the parameters in effect at every sample (a sensor's sigma2 drifting (scenario 7), any B2, gamma, C2,
  beta change): the measurement variance sigma2(t) / period of each point sample and the model of each
  prediction step are the true ones, the model held at its value at the step's start, as the simulator
  holds it (adaptnav/sim/scenarios/README.md);
* which samples are faulty: a sample whose reported value differs from what the same run reports with
  its output faults removed (same seed: the simulator's random streams are independent per purpose, so
  removing a fault changes nothing else) is left out. That is exactly the spiked samples of a
  ``spikes`` fault, every sample of a ``bias_step`` or ``stuck`` window but the first stuck one, every
  sample of a ``ramp`` after t0;
* a ``noise_burst`` is not a wrong value but a known larger variance: its samples are used with their
  true variance sigma2 (1 + (factor - 1) overlap / period) / period, the best a linear filter can do with
  them. A ``dropout`` leaves nothing to know (its samples never arrive).

So no linear estimator of the same samples beats it: efficiency = MSE(ideal) / MSE <= 1 (docs/design.md,
"How we measure"). Prediction steps use the exact Van Loan discretisation, computed once per model and
step length.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from adaptnav.apps.bench.reference import ReferenceFilter
from adaptnav.config import EngineConfig
from adaptnav.filters.discretize import van_loan
from adaptnav.models.statespace import StateSpaceModel
from adaptnav.sim import Scenario, Simulation, simulate
from adaptnav.sim.scenario import Dropout, NoiseBurst
from adaptnav.sim.timeline import NS
from adaptnav.types import Estimate, Output, SensorSample


@dataclass(frozen=True, eq=False)
class KnownSamples:
    """What the simulator knows of one sensor's reported samples (arrays in sample order)."""

    t_ns: np.ndarray
    leave_out: np.ndarray
    """True for a faulty sample."""
    variance: np.ndarray | None
    """True per-sample measurement variance of a point sensor (sigma2(t) / period plus a noise burst's
    share); for an accelerometer the extra variance of its value times dt^2 (its own white noise is in
    the model's integrator)."""


@dataclass(frozen=True, eq=False)
class VehicleSchedule:
    """The true schedule of one vehicle: per sensor its :class:`KnownSamples`, and the model in effect at
    each sample time (ns) when the parameters change during the run (None when they never do)."""

    sensors: Mapping[str, KnownSamples]
    models: Mapping[int, StateSpaceModel] | None


def without_value_faults(scenario: Scenario) -> Scenario:
    """The scenario with every output fault but dropouts and noise bursts moved after the end of the run.

    The fault list keeps its length and order, so every fault keeps its random stream."""
    never = scenario.duration + 1.0
    vehicles = []
    for v in scenario.vehicles:
        sensors = []
        for s in v.sensors:
            faults = [f if isinstance(f, Dropout | NoiseBurst) else f.model_copy(update={"t0": never, "t1": never})
                      for f in s.faults]
            sensors.append(s.model_copy(update={"faults": faults}))
        vehicles.append(v.model_copy(update={"sensors": sensors}))
    return scenario.model_copy(update={"vehicles": vehicles})


def _has_value_faults(scenario: Scenario) -> bool:
    return any(not isinstance(f, Dropout | NoiseBurst)
               for v in scenario.vehicles for s in v.sensors for f in s.faults)


def known_schedules(sim: Simulation) -> dict[str, VehicleSchedule]:
    """Everything :class:`ScheduledReference` may know of a simulated run, per vehicle."""
    scenario = sim.scenario
    clean = simulate(without_value_faults(scenario), seed=sim.seed) if _has_value_faults(scenario) else None
    schedules = {}
    for vehicle in scenario.vehicles:
        run = sim.vehicles[vehicle.name]
        known = {}
        for s in vehicle.sensors:
            out = run.sensors[s.name]
            if clean is not None:
                reference = clean.vehicles[vehicle.name].sensors[s.name].value
                leave_out = (out.value != reference).any(axis=1)
            else:
                leave_out = np.zeros(out.t_ns.size, dtype=bool)
            t = out.t_ns / NS
            period = 1.0 / s.rate
            if s.kind == "acceleration":
                start = np.concatenate(([t[0] - period], t[:-1])) if t.size else t
                dt = t - start
                variance = np.zeros(t.size)
            else:
                start, dt = t - period, np.full(t.size, period)
                variance = run.params.sigma2(s.name, t) / period
            for f in s.faults:
                if isinstance(f, NoiseBurst):
                    overlap = np.clip(np.minimum(t, f.t1) - np.maximum(start, f.t0), 0.0, None)
                    extra = (f.factor - 1.0) * run.params.sigma2(s.name, t) * overlap / dt**2
                    variance = variance + (extra if s.kind != "acceleration" else extra * dt**2)
            known[s.name] = KnownSamples(out.t_ns, leave_out, variance)
        models = None
        if run.params.breakpoints():
            times = np.unique(np.concatenate([out.t_ns for out in run.sensors.values()]))
            models = dict(zip(times.tolist(), run.params.models(times / NS), strict=True))
        schedules[vehicle.name] = VehicleSchedule(known, models)
    return schedules


class ScheduledReference(ReferenceFilter):
    """:class:`ReferenceFilter` that also knows the run's schedule (see the module docstring)."""

    def __init__(self, config: EngineConfig, vehicle: str, sensors: dict[str, str], n_axes: int,
                 schedule: VehicleSchedule | None = None) -> None:
        super().__init__(config, vehicle, sensors, n_axes)
        self.schedule = schedule
        self.left_out: dict[str, int] = dict.fromkeys(sensors, 0)
        self._index: dict[str, int] = dict.fromkeys(sensors, 0)
        self._steps: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}

    def _predict(self, t: float) -> None:
        if self.t is not None and t > self.t:
            key = (id(self.model), round((t - self.t) * NS))
            step = self._steps.get(key)
            if step is None:
                step = self._steps[key] = van_loan(self.model.F, self.model.Qc, t - self.t)
            Phi, Q = step
            self.x = self.x @ Phi.T
            self.P = Phi @ self.P @ Phi.T + Q
        self.t = t if self.t is None else max(self.t, t)

    def _known(self, sensor: str, t: float) -> tuple[bool, float | None]:
        """(leave out?, true variance) of this sensor's next sample, when the schedule knows it."""
        if self.schedule is None or sensor not in self.schedule.sensors:
            return False, None
        known = self.schedule.sensors[sensor]
        i = self._index[sensor]
        t_ns = round(t * NS)
        while i < known.t_ns.size and known.t_ns[i] < t_ns:
            i += 1
        self._index[sensor] = i
        if i >= known.t_ns.size or known.t_ns[i] != t_ns:
            return False, None
        variance = None if known.variance is None else float(known.variance[i])
        return bool(known.leave_out[i]), variance

    def feed(self, vehicle: str, sensor: str, sample: SensorSample) -> list[Output]:
        if self.schedule is not None and self.schedule.models is not None and self.t is not None:
            self.model = self.schedule.models.get(round(self.t * NS), self.model)
        self._predict(sample.t)
        m = self.model.measurements[sensor]
        p = self.params[sensor]
        leave_out, variance = self._known(sensor, sample.t)
        self.left_out[sensor] += leave_out
        prev = self.last.get(sensor)
        self.last[sensor] = sample.t
        if m.integrator is not None:
            if prev is not None and not leave_out:
                self._update(m.h, np.asarray(sample.value) * (sample.t - prev), variance or 0.0)
            for a in range(len(self.x)):
                self.x[a, m.integrator] = 0.0
                self.P[a, m.integrator, :] = 0.0
                self.P[a, :, m.integrator] = 0.0
        elif not leave_out:
            r = variance if variance is not None else (p.sigma2 / p.period if p.period is not None else None)
            if r is not None:
                self._update(m.h, np.asarray(sample.value), r)
        self.seq += 1
        hv = self.model.velocity
        return [Estimate(
            vehicle, sample.t, self.seq,
            tuple(self.x[:, 0]), tuple(self.x @ hv),
            tuple(self.P[:, 0, 0]), tuple(np.einsum("i,aij,j->a", hv, self.P, hv)),
            tuple(self.params), "ideal",
        )]
