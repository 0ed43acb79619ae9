"""The contenders of ``adaptnav bench accuracy``: adaptnav's indicators with true, wrong or learned
parameters, and the peers users pick today.

Learned parameters are emulated (:class:`EmulatedLearning`) until a self-tuner learns them in the same
run: every ``every`` seconds the vehicle is handed parameter values drawn as a learned estimate would
be, theta_hat = theta (1 + s(t) z) with z ~ N(0, 1) fixed per run and parameter (the estimate's error
persists, it is not redrawn), and their standard errors SE = s(t) theta_hat, where the relative SE
s(t) = s0 sqrt(t0 / max(t, t0)) shrinks like 1/sqrt(samples); values are kept above 5 % of the truth.
The parameters drawn are every sensor's sigma2 and B2 (when it has one) and the motion's C2 and beta.
With the self-tuner of :mod:`adaptnav.tuning` installed (``auto``), adaptnav learning every parameter
itself from no knowledge is a contender too, with each indicator, and with the honest one behind the
fault-detection policy (``fdi``): the intended defaults.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from adaptnav.apps.bench import harness as h
from adaptnav.config import EngineConfig, VehicleConfig
from adaptnav.engine import Engine
from adaptnav.models.params import MotionParams, SensorParams
from adaptnav.models.state import MOTION
from adaptnav.settings.accuracy import AccuracySettings
from adaptnav.types import Code, Command, Output, SensorSample

HONEST = "adaptnav honest"
COVARIANCE = "adaptnav covariance"
HONEST_LEARNED = "adaptnav honest, learned"
COVARIANCE_LEARNED = "adaptnav covariance, learned"
HONEST_WRONG = "adaptnav honest, wrong fixed"
COVARIANCE_TUNED = "adaptnav covariance, auto-tuned"
HONEST_TUNED = "adaptnav honest, auto-tuned"
HONEST_TUNED_FDI = "adaptnav honest, auto-tuned, fdi"
"""The intended defaults: the self-tuner, the honest indicator and the fault-detection policy."""
NOMINAL_WRONG = "KF wrong fixed"
SAGE_HUSA_WRONG = "Sage-Husa"

WRONG_SIGMA2 = 0.25
"""The wrong fixed parameters: every sensor's white intensity and slow-error variance a quarter of the
truth (a data sheet twice too optimistic in sigma and B)."""


@dataclass(frozen=True)
class LearningSchedule:
    s0: float = 0.5
    """Relative standard error of the learned values at ``t0``."""
    t0: float = 300.0
    every: float = 60.0
    """Seconds between two retunes."""
    floor: float = 0.05


def with_accuracy(config: EngineConfig, accuracy: str, settings: AccuracySettings | None = None) -> EngineConfig:
    update: dict = {"accuracy": accuracy}
    if settings is not None:
        update["accuracy_settings"] = settings
    return config.model_copy(update=update)


def wrong(config: EngineConfig, factor: float = WRONG_SIGMA2) -> EngineConfig:
    """Every sensor's sigma2 and B2 times ``factor``."""
    from adaptnav.apps.bench.harness_configs import map_sensors

    return map_sensors(config, lambda s, p: p.replace(sigma2=p.sigma2 * factor, B2=p.B2 * factor))


class EmulatedLearning:
    """An Engine whose vehicles are retuned with emulated learned values (module docstring)."""

    def __init__(self, setup: h.RunSetup, accuracy: str, schedule: LearningSchedule,
                 settings: AccuracySettings | None = None) -> None:
        self.setup = setup
        self.engine = Engine(with_accuracy(setup.true_config, accuracy, settings))
        self.schedule = schedule
        rng = np.random.default_rng(np.random.SeedSequence(setup.seed, spawn_key=(77,)))
        self.z: dict[tuple[str, str, str], float] = {}
        for vehicle, sensors in sorted(setup.sensors.items()):
            for name in ("C2", "beta"):
                self.z[vehicle, MOTION, name] = float(rng.standard_normal())
            for sensor in sorted(sensors):
                for name in ("sigma2", "B2"):
                    self.z[vehicle, sensor, name] = float(rng.standard_normal())
        self._next: dict[str, float] = {}

    def _s(self, t: float) -> float:
        sch = self.schedule
        return sch.s0 * math.sqrt(sch.t0 / max(t, sch.t0))

    def _draw(self, vehicle: str, owner: str, name: str, value: float, s: float) -> tuple[float, float]:
        if value <= 0.0:
            return value, 0.0
        v = max(value * (1.0 + s * self.z[vehicle, owner, name]), value * self.schedule.floor)
        return v, s * v

    def _retune(self, vehicle: str, t: float) -> list[Output]:
        v = self.engine.vehicles.get(vehicle)
        if v is None:
            return []
        truth = self.setup.sim.engine_config(t).vehicles[vehicle]
        s = self._s(t)
        axes = v.n_axes
        se: dict[tuple[str, str], tuple[float, ...]] = {}
        motion: MotionParams = truth.motion or MotionParams()
        changes = {}
        for name in ("C2", "beta"):
            value, err = self._draw(vehicle, MOTION, name, getattr(motion, name), s)
            changes[name] = value
            se[MOTION, name] = (err,) * axes
        motion = motion.replace(**changes)  # type: ignore[assignment]
        sensors: dict[str, SensorParams] = {}
        for sensor in v.params.sensors:
            p = truth.sensors.get(sensor)
            if p is None:
                continue
            new = {}
            for name in ("sigma2", "B2"):
                value, err = self._draw(vehicle, sensor, name, getattr(p, name), s)
                new[name] = value
                if err > 0.0:
                    se[sensor, name] = (err,) * axes
            sensors[sensor] = p.replace(**new)  # type: ignore[assignment]
        return v.set_params(motion, sensors, t, "learned values (emulated)", "learned", se, code=Code.LEARNED)

    def feed(self, vehicle: str, sensor: str, sample: SensorSample) -> list[Output]:
        out = self.engine.feed(vehicle, sensor, sample)
        due = self._next.get(vehicle, -math.inf)
        if sample.t >= due and vehicle in self.engine.vehicles:
            self._next[vehicle] = sample.t + self.schedule.every
            out += self._retune(vehicle, sample.t)
        return out

    def command(self, vehicle: str, command: Command) -> list[Output]:
        return self.engine.command(vehicle, command)


def engine(name: str, accuracy: str, config: Callable[[h.RunSetup], EngineConfig] | None = None,
           settings: AccuracySettings | None = None) -> h.Contender:
    """adaptnav with the ``accuracy`` indicator on the run's true configuration (or ``config``'s)."""
    def build(setup: h.RunSetup) -> Engine:
        base = setup.true_config if config is None else config(setup)
        return Engine(with_accuracy(base, accuracy, settings))

    return h.Contender(name, build)


def learned(name: str, accuracy: str, schedule: LearningSchedule = LearningSchedule(),
            settings: AccuracySettings | None = None) -> h.Contender:
    return h.Contender(name, lambda setup: EmulatedLearning(setup, accuracy, schedule, settings))


def peer(name: str, cls: str, config: Callable[[h.RunSetup], EngineConfig]) -> h.Contender | None:
    """A peer of :mod:`adaptnav.apps.bench.peers`, or None when this installation does not have it."""
    try:
        from adaptnav.apps.bench.peers import PEERS
    except ImportError:
        return None
    if cls not in PEERS:
        return None
    return h.peer(name, cls, config=config)


def no_knowledge(config: EngineConfig) -> EngineConfig:
    """Only the vehicles' axes: every parameter from the defaults of :mod:`adaptnav.models.params`."""
    return EngineConfig(vehicles={name: VehicleConfig(axes=v.axes) for name, v in config.vehicles.items()})


def tuned(name: str, accuracy: str, tuner: str = "auto", settings: AccuracySettings | None = None,
          structure: str | None = None) -> h.Contender | None:
    """adaptnav learning every parameter with the self-tuner ``tuner`` from no knowledge (as the tuning
    benchmark and the demo start), with the structure policy ``structure`` (None: the default), or None
    when this installation has no such tuner or policy."""
    from adaptnav.structure import POLICIES
    from adaptnav.tuning import TUNERS

    if tuner not in TUNERS or (structure is not None and structure not in POLICIES):
        return None
    update = {"tuning": tuner} if structure is None else {"tuning": tuner, "structure": structure}
    return engine(name, accuracy, lambda setup: no_knowledge(setup.true_config).model_copy(update=update),
                  settings)


def contenders(settings: AccuracySettings | None = None, with_tuner: bool = True) -> list[h.Contender]:
    """Every contender of the calibration table (the ideal filter first: the harness's reference)."""
    wrong_config: Callable[[h.RunSetup], EngineConfig] = lambda setup: wrong(setup.true_config)  # noqa: E731
    out = [
        h.ideal(),
        engine(COVARIANCE, "covariance"),
        engine(HONEST, "honest", settings=settings),
        learned(COVARIANCE_LEARNED, "covariance"),
        learned(HONEST_LEARNED, "honest", settings=settings),
        engine(HONEST_WRONG, "honest", wrong_config, settings=settings),
    ]
    nominal = peer(NOMINAL_WRONG, "nominal", wrong_config)
    out.append(nominal if nominal is not None else engine(NOMINAL_WRONG, "covariance", wrong_config))
    sage_husa = peer(SAGE_HUSA_WRONG, "sage_husa", wrong_config)
    if sage_husa is not None:
        out.append(sage_husa)
    if with_tuner:
        out += [c for c in (tuned(COVARIANCE_TUNED, "covariance"), tuned(HONEST_TUNED, "honest", settings=settings),
                            tuned(HONEST_TUNED_FDI, "honest", settings=settings, structure="fdi"))
                if c is not None]
    return out
