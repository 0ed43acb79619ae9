"""The contenders and runs of ``adaptnav bench tuning``.

* adaptnav with ``tuning = "auto"`` and no configuration at all: every parameter from the data
  (the defaults of :mod:`adaptnav.models.params` are only weak priors);
* the peers of :mod:`adaptnav.apps.bench.peers`, each assuming the same default model (no knowledge):
  a fixed nominal Kalman filter, Sage-Husa, Myers-Tapley covariance matching, the variational-Bayes
  adaptive filter and pykalman's EM offline over the whole record;
* the ideal filter (true model, true parameters and their changes) as the yardstick.

A contender that records what it published (:class:`RecordingEngine`) keeps every ParamReport, so that
the parameter accuracy and the time to re-learn a stepped sigma can be read off the same runs.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from typing import Any

from adaptnav.config import EngineConfig
from adaptnav.engine import Engine
from adaptnav.types import Command, Output, ParamReport, SensorSample

SCENARIOS = ("tuning_two_position", "tuning_pos_vel_bias", "tuning_sigma_ramp", "tuning_sigma_step",
             "tuning_three_position", "tuning_two_axes", "tuning_g_50hz")
"""The built-in scenarios of the benchmark (adaptnav/sim/scenarios/tuning_*.toml)."""
PEER_NAMES = ("nominal", "sage_husa", "covariance_matching", "vbakf", "em_offline")
"""Peers in the table, by their names in :data:`adaptnav.apps.bench.peers.PEERS`."""
MERGED_AXES = {"tuning_two_axes": ("along", "cross")}
"""Scenarios whose one-axis vehicles are joined into one vehicle with these axes (the simulator gives
one set of parameters per vehicle; per-axis parameters are simulated as one vehicle per axis)."""


def auto_config() -> EngineConfig:
    """adaptnav with no configuration but the tuner."""
    return EngineConfig(tuning="auto")


@dataclass
class Published:
    """What one recording engine published in one run."""

    reports: list[ParamReport] = field(default_factory=list)


class RecordingEngine:
    """An :class:`~adaptnav.engine.Engine` that keeps the ParamReports it publishes."""

    def __init__(self, config: EngineConfig, store: Published) -> None:
        self.engine = Engine(config)
        self.store = store

    def feed(self, vehicle: str, sensor: str, sample: SensorSample) -> list[Output]:
        out = self.engine.feed(vehicle, sensor, sample)
        for o in out:
            if type(o) is ParamReport:
                self.store.reports.append(o)
        return out

    def command(self, vehicle: str, command: Command) -> list[Output]:
        return self.engine.command(vehicle, command)


def harness() -> Any | None:
    """The shared benchmark harness, or None where it (or its peers) is not installed."""
    try:
        return importlib.import_module("adaptnav.apps.bench.harness")
    except ImportError:
        return None


def peer_contenders(h: Any) -> tuple[list[Any], list[str]]:
    """The peers that exist (as harness contenders) and the names of those that do not."""
    try:
        peers = importlib.import_module("adaptnav.apps.bench.peers")
    except ImportError:
        return [], list(PEER_NAMES)
    have, missing = [], []
    for name in PEER_NAMES:
        if name in getattr(peers, "PEERS", {}):
            have.append(h.peer(name, config=EngineConfig()))
        else:
            missing.append(name)
    return have, missing


def recording_contender(h: Any, name: str, config: EngineConfig,
                        stores: dict[int, Published]) -> Any:
    """adaptnav as a harness contender whose ParamReports land in ``stores[seed]``."""
    def build(setup: Any) -> RecordingEngine:
        store = stores.setdefault(setup.seed, Published())
        return RecordingEngine(config, store)

    return h.Contender(name, build)

