"""The randomized family of streams of ``adaptnav bench family``: what is drawn, and how.

A stream is one vehicle with 1-4 axes observed by 2-5 sensors, simulated from a seed. Everything the
estimator could be told is drawn far from the defaults of :mod:`adaptnav.models.params`, so that the
defaults are the truth no more often than chance:

* **sensors**: 2-5, each a position meter, a velocity meter, an accelerometer (Omega = 0) or sparse
  position fixes (every 100-1000 s); at least one continuous position meter, so that the position is
  observable for every contender. Rates log-uniform over 0.05-50 Hz (fixes excepted).
* **white levels**: sigma2 log-uniform over four decades around the kind's default (x 10^[-2, 2]).
* **slow components**: in each sensor with probability 1/2 (fixes never), an OU error (2.61) with
  gamma log-uniform over 1e-4 - 1e-1 1/s and a visibility 2 B2 / (gamma sigma2) (its spectrum at zero
  frequency against the white level) log-uniform over 1e-1 - 1e3; **none** in the others.
* **motion**: per axis, C2 = 100 x 10^[-2, 2] m^2/s^2 and beta = 1e-3 x 10^[-2, 2] 1/s, drawn
  independently for every axis; the initial position and velocity drawn with SDs of 1 km and 10 m/s,
  unknown to every contender (the ideal filter too: diffuse priors, as the book's unbiasedness
  conditions (3.2) have them).
* **axes that differ**: with probability 0.3, each sensor's white level differs between the axes by a
  factor 10^[-1, 1] (the simulator keeps one set of parameters per vehicle: each axis is simulated as a
  one-axis vehicle and the samples of equal sensor and time are joined, as ``bench tuning`` does).
* **events**, each in the stated share of streams: a step of one sensor's sigma2 by 10^[-1.5, 1.5]
  (0.15), a geometric ramp of it over a third of the run (0.10), an announced dropout of a sensor for
  5-20 % of the run (0.10), an unannounced one (0.10), each of a position or velocity meter (an
  accelerometer's unannounced window restarts its integrator, which no filter can know), and a fault
  of one position meter (0.25: a bias step of 3-10 per-sample sigmas, a ramp, a stuck value, a noise
  burst x30 or spikes, equally likely).
* **length**: 1-3 h, then cut so that the stream holds at most ``max_samples`` sensor samples (the
  family's rates reach 50 Hz; a 3 h stream of five 50 Hz sensors would be 2.7 million samples), never
  below 30 min; the fastest sensors' rates are lowered when even 30 min would exceed it.

What the family does not cover: accelerometers with the Schuler loop (Omega > 0) and gyro-inertial
drift models, motion models with stationary acceleration, more than one vehicle, junk wire input (the
replay tests cover it), sensor time offsets and quantisation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from adaptnav.models.params import DEFAULT_SIGMA2
from adaptnav.sim import Scenario

TRAINING_SEEDS = 10_000
"""Seeds from here on are the training seeds (every constant of the tuner is chosen on them); the
figures quoted come from seeds below it (held out)."""
KINDS = ("position", "velocity", "acceleration", "fixes")
KIND_WEIGHTS = (0.4, 0.3, 0.15, 0.15)
SLOW_SHARE = 0.5
DIFFERENT_AXES_SHARE = 0.3
EVENT_SHARES = {"sigma_step": 0.15, "sigma_ramp": 0.10, "dropout_announced": 0.10,
                "dropout_unannounced": 0.10, "fault": 0.25}
FAULTS = ("bias_step", "ramp", "stuck", "noise_burst", "spikes")
MAX_SAMPLES = 20_000
MIN_DURATION = 1800.0


@dataclass
class StreamSensor:
    """One drawn sensor: its kind, rate, per-axis levels and slow component, and what happens to it."""

    name: str
    kind: str
    rate: float
    sigma2: list[float]
    B2: float = 0.0
    gamma: float = 0.0
    changes: list[dict[str, Any]] = field(default_factory=list)
    faults: list[dict[str, Any]] = field(default_factory=list)
    on: list[tuple[float, float]] | None = None
    announced: bool = False

    @property
    def has_slow(self) -> bool:
        return self.B2 > 0.0 and self.gamma > 0.0

    @property
    def estimator_kind(self) -> str:
        return "position" if self.kind == "fixes" else self.kind


@dataclass
class Stream:
    """One stream of the family: its seed, axes, motion per axis, sensors and events."""

    seed: int
    duration: float
    C2: list[float]
    beta: list[float]
    sensors: list[StreamSensor]
    events: list[str]

    @property
    def axes(self) -> int:
        return len(self.C2)

    @property
    def has_fault(self) -> bool:
        return "fault" in self.events

    def describe(self) -> str:
        kinds = "+".join(f"{s.kind[0].upper()}{'*' if s.has_slow else ''}" for s in self.sensors)
        return f"{self.axes}ax {kinds} {self.duration / 3600:.1f}h {','.join(self.events) or '-'}"

    def axis_names(self) -> list[str]:
        return [f"axis{a}" for a in range(self.axes)]

    def scenario(self) -> Scenario:
        """The stream as a scenario of one one-axis vehicle per axis (joined by the benchmark)."""
        vehicles = []
        for a, name in enumerate(self.axis_names()):
            sensors = []
            for s in self.sensors:
                entry: dict[str, Any] = {"name": s.name, "kind": s.estimator_kind, "rate": s.rate,
                                         "sigma2": s.sigma2[a], "announced": s.announced}
                if s.has_slow:
                    entry.update(B2=s.B2, gamma=s.gamma)
                if s.on is not None:
                    entry["on"] = [list(w) for w in s.on]
                changes = [dict(c, to=c["to"] * s.sigma2[a]) if c["param"] == "sigma2" else dict(c)
                           for c in s.changes]
                entry["changes"] = changes
                entry["faults"] = [dict(f) for f in s.faults]
                sensors.append(entry)
            vehicles.append({"name": name, "axes": ["x"],
                             "motion": {"C2": self.C2[a], "beta": self.beta[a]},
                             "truth": {"c0_std": 1000.0, "c1_std": 10.0},
                             "sensors": sensors})
        return Scenario.model_validate({"name": f"family_{self.seed}", "description": self.describe(),
                                        "duration": self.duration, "seed": self.seed, "vehicles": vehicles})


def _log_uniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def _sensor(rng: np.random.Generator, name: str, kind: str, axes: int, differ: bool) -> StreamSensor:
    default = DEFAULT_SIGMA2["position" if kind == "fixes" else kind]
    base = default * 10.0 ** rng.uniform(-2.0, 2.0)
    sigma2 = [base * (10.0 ** rng.uniform(-1.0, 1.0) if differ and a else 1.0) for a in range(axes)]
    rate = 1.0 / rng.uniform(100.0, 1000.0) if kind == "fixes" else _log_uniform(rng, 0.05, 50.0)
    s = StreamSensor(name, kind, rate, sigma2)
    if kind != "fixes" and rng.random() < SLOW_SHARE:
        s.gamma = _log_uniform(rng, 1e-4, 1e-1)
        visibility = _log_uniform(rng, 1e-1, 1e3)
        s.B2 = 0.5 * visibility * s.gamma * base
    return s


def _fault(rng: np.random.Generator, s: StreamSensor, duration: float, axes: int) -> dict[str, Any]:
    kind = FAULTS[int(rng.integers(len(FAULTS)))]
    t0 = float(rng.uniform(0.3, 0.6) * duration)
    t1 = float(t0 + rng.uniform(0.05, 0.2) * duration)
    per_sample = math.sqrt(min(s.sigma2) * s.rate)
    if kind == "bias_step":
        return {"type": kind, "t0": t0, "t1": t1, "value": float(rng.uniform(3.0, 10.0)) * per_sample}
    if kind == "ramp":
        return {"type": kind, "t0": t0, "t1": t1, "rate": 10.0 * per_sample / (t1 - t0)}
    if kind == "stuck":
        return {"type": kind, "t0": t0, "t1": t1}
    if kind == "noise_burst":
        return {"type": kind, "t0": t0, "t1": t1, "factor": 900.0}
    return {"type": kind, "t0": t0, "p": 0.05, "magnitude": 10.0 * per_sample}


def _fit_length(sensors: list[StreamSensor], duration: float, max_samples: int) -> float:
    """The duration cut to hold at most ``max_samples`` (at least :data:`MIN_DURATION`); the fastest
    rates lowered when even that is too many."""
    total = sum(s.rate for s in sensors)
    if total * duration <= max_samples:
        return duration
    duration = max(MIN_DURATION, max_samples / total)
    while sum(s.rate for s in sensors) * duration > max_samples:
        fastest = max(sensors, key=lambda s: s.rate)
        fastest.rate *= 0.5
    return duration


def draw_stream(seed: int, max_samples: int = MAX_SAMPLES) -> Stream:
    """Stream ``seed`` of the family (see the module docstring)."""
    rng = np.random.default_rng([20261222, seed])
    axes = int(rng.integers(1, 5))
    n = int(rng.integers(2, 6))
    differ = axes > 1 and rng.random() < DIFFERENT_AXES_SHARE
    kinds = ["position"] + [KINDS[int(rng.choice(len(KINDS), p=KIND_WEIGHTS))] for _ in range(n - 1)]
    sensors = [_sensor(rng, f"{k[:3]}{i}", k, axes, differ) for i, k in enumerate(kinds)]
    duration = _fit_length(sensors, float(rng.uniform(3600.0, 10800.0)), max_samples)
    C2 = [100.0 * 10.0 ** rng.uniform(-2.0, 2.0) for _ in range(axes)]
    beta = [1e-3 * 10.0 ** rng.uniform(-2.0, 2.0) for _ in range(axes)]
    events = [e for e, share in EVENT_SHARES.items() if rng.random() < share]
    continuous = [s for s in sensors if s.kind != "fixes"]
    for event in events:
        pool = [c for c in continuous if c.kind != "acceleration"] if event.startswith("dropout") else continuous
        s = pool[int(rng.integers(len(pool)))]
        t0 = float(rng.uniform(0.3, 0.7) * duration)
        if event == "sigma_step" and not s.changes:
            s.changes.append({"param": "sigma2", "t0": t0, "to": 10.0 ** rng.uniform(-1.5, 1.5)})
        elif event == "sigma_ramp" and not s.changes:
            s.changes.append({"param": "sigma2", "t0": t0 * 0.5, "t1": t0 * 0.5 + duration / 3.0,
                              "to": 10.0 ** rng.uniform(-2.0, 2.0), "shape": "geometric"})
        elif event.startswith("dropout") and s.on is None:
            length = float(rng.uniform(0.05, 0.2) * duration)
            s.on = [(0.0, t0), (t0 + length, duration)]
            s.announced = event == "dropout_announced"
        elif event == "fault":
            positions = [p for p in sensors if p.kind == "position"]
            target = positions[int(rng.integers(len(positions)))]
            target.faults.append(_fault(rng, target, duration, axes))
    return Stream(seed, duration, C2, beta, sensors, events)
