"""The models contenders assume: the true configuration of a simulated run, changed the way a user's
nominal model differs from the truth.

Every function takes and returns an :class:`~adaptnav.config.EngineConfig` (a value; nothing is changed in
place). :func:`nominal` combines them into what :func:`~adaptnav.apps.bench.harness.peer` and
:func:`~adaptnav.apps.bench.harness.engine` accept: a function of the run.
"""

from __future__ import annotations

from collections.abc import Callable, Collection
from typing import TYPE_CHECKING

from adaptnav.config import EngineConfig, VehicleConfig
from adaptnav.models.params import SensorParams

if TYPE_CHECKING:
    from adaptnav.apps.bench.harness import RunSetup


def map_sensors(config: EngineConfig, change: Callable[[str, SensorParams], SensorParams]) -> EngineConfig:
    """The configuration with every sensor's error model ``p`` of name ``s`` replaced by ``change(s, p)``."""
    vehicles = {
        name: VehicleConfig(axes=v.axes, motion=v.motion,
                            sensors={s: change(s, p) for s, p in v.sensors.items()})
        for name, v in config.vehicles.items()
    }
    return config.model_copy(update={
        "vehicles": vehicles, "sensors": {s: change(s, p) for s, p in config.sensors.items()}})


def scaled_white(config: EngineConfig, factor: float, sensors: Collection[str] | None = None) -> EngineConfig:
    """Every sensor's (or the named sensors') white intensity sigma2 multiplied by ``factor``: a sigma
    wrong by sqrt(factor)."""
    if not factor > 0.0:
        raise ValueError(f"factor must be positive, got {factor}")
    return map_sensors(config, lambda s, p: p.replace(sigma2=p.sigma2 * factor)
                       if sensors is None or s in sensors else p)


def white_only(config: EngineConfig, sensors: Collection[str] | None = None) -> EngineConfig:
    """Every sensor's (or the named sensors') slow error component (B2, gamma (2.61)) left out of the
    model: the white-noise model a user configures who does not know the slow part is there. A
    gyro-inertial drift model (2.74) is kept."""
    return map_sensors(config, lambda s, p: p.replace(B2=0.0, gamma=0.0)
                       if sensors is None or s in sensors else p)


def nominal(sigma2_factor: float = 1.0, slow: bool = True, sensors: Collection[str] | None = None
            ) -> Callable[[RunSetup], EngineConfig]:
    """The run's true configuration with the white intensities of ``sensors`` (all by default) times
    ``sigma2_factor`` and, when ``slow`` is False, their slow components left out."""
    def build(setup: RunSetup) -> EngineConfig:
        config = setup.true_config
        if not slow:
            config = white_only(config, sensors)
        if sigma2_factor != 1.0:
            config = scaled_white(config, sigma2_factor, sensors)
        return config

    return build


def describe(sigma2_factor: float = 1.0, slow: bool = True) -> str:
    """A short description of a :func:`nominal` model, for tables."""
    parts = []
    if sigma2_factor != 1.0:
        parts.append(f"sigma2 x {sigma2_factor:g}")
    if not slow:
        parts.append("no slow error states")
    return ", ".join(parts) or "true parameters"
