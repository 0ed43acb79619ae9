"""Run an estimator over a simulation with known truth and pair every estimate with the truth."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np

from adaptnav.engine import Engine
from adaptnav.types import Command, Estimate, Output, SensorSample, Truth


@dataclass
class Track:
    """Estimates of one vehicle paired with the truth at the same times (arrays: time x axis)."""

    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    var_position: np.ndarray
    var_velocity: np.ndarray
    true_position: np.ndarray
    true_velocity: np.ndarray
    modes: list[str] = field(default_factory=list)

    @property
    def position_error(self) -> np.ndarray:
        return self.position - self.true_position

    @property
    def velocity_error(self) -> np.ndarray:
        return self.velocity - self.true_velocity

    def after(self, t0: float) -> Track:
        """The part of the track from time ``t0`` on."""
        k = self.t >= t0
        modes = [m for m, keep in zip(self.modes, k, strict=True) if keep]
        return Track(self.t[k], self.position[k], self.velocity[k], self.var_position[k], self.var_velocity[k],
                     self.true_position[k], self.true_velocity[k], modes)


Feed = Callable[[str, str, SensorSample], list[Output]]


def run_against_truth(messages: Iterable, engine: Engine | None = None, feed: Feed | None = None) -> dict[str, Track]:
    """Feed simulated messages (``SimMessage``) to ``engine`` (or any ``feed(vehicle, sensor, sample)``)
    and return one :class:`Track` per vehicle with every estimate whose time has a truth record."""
    if feed is None:
        engine = engine or Engine()
        feed = engine.feed
    truth: dict[tuple[str, float], Truth] = {}
    estimates: dict[str, list[Estimate]] = {}
    for msg in messages:
        if msg.topic_kind == "truth":
            truth[msg.vehicle, msg.t] = msg.payload
        elif msg.topic_kind == "sensor":
            for out in feed(msg.vehicle, msg.sensor, msg.payload):
                if isinstance(out, Estimate):
                    estimates.setdefault(msg.vehicle, []).append(out)
        elif msg.topic_kind == "command" and engine is not None and isinstance(msg.payload, Command):
            engine.command(msg.vehicle, msg.payload)
    tracks = {}
    for vehicle, ests in estimates.items():
        paired = [(e, truth[vehicle, e.t]) for e in ests if (vehicle, e.t) in truth]
        if not paired:
            continue
        tracks[vehicle] = Track(
            t=np.array([e.t for e, _ in paired]),
            position=np.array([e.position for e, _ in paired]),
            velocity=np.array([e.velocity for e, _ in paired]),
            var_position=np.array([e.var_position for e, _ in paired]),
            var_velocity=np.array([e.var_velocity for e, _ in paired]),
            true_position=np.array([tr.position for _, tr in paired]),
            true_velocity=np.array([tr.velocity for _, tr in paired]),
            modes=[e.mode for e, _ in paired],
        )
    return tracks
